//! Wire types shared by the worker and the coordinator (API.md).
