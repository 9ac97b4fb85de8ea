//! # worker
//!
//! The evaluation service and command line around the [`physics`] crate (API.md "Worker"):
//! JSON in, band energies out.
//!
//! A guided tour:
//! - [`wire`]: the one door between the wire types of `proto` and the validated
//!   [`physics::Experiment`]: conversions both ways, error bodies and status codes.
//! - [`service`]: the stateless axum service (`POST /v1/evaluate`), its slots, caps,
//!   prepared-column cache, registration with a coordinator, `/healthz` and `/metrics`.
//! - [`bench`]: the `worker bench` measurement (full against reduced lateral cell).
//!
//! The simulation itself (`dem`, `spectrum`, `evaluation`) lives in `physics`, which knows
//! nothing of HTTP, tokio or serde; the pictures in `plot`.

pub mod bench;
pub mod service;
pub mod wire;
