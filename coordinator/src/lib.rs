//! # coordinator
//!
//! The service users talk to (API.md "Coordinator"): it turns a job into a Powell search
//! over crystal densities (SPEC sections 6-7) whose every evaluated point is durably
//! stored, spreads the evaluations over a pool of workers, and resumes exactly after a
//! crash.
//!
//! A guided tour:
//! - [`powell`]: SciPy's Powell method, point by point, bit-faithful (a finished port).
//! - [`spec::JobSpec`]: a job request validated once at the door, the `X -> d(X)` map and
//!   the bands every evaluation asks for.
//! - [`objective::Objective`]: what a job minimises (a band's `L^` or a filter's `F`), its
//!   value and gradient from a simulation's band energies and the job's baselines.
//! - [`store::Store`]: SQLite (sqlx): jobs, evaluation rows, the shared simulation cache,
//!   workers. Only this module speaks SQL; exact numbers are kept as bits ([`bits`]).
//! - [`pool::Pool`]: the workers, their slots, the queue fair across jobs, retries and
//!   health.
//! - [`search`]: what a job searches with (Powell, multi-start, the global screen), pure.
//! - [`jobs::Jobs`]: a job's searches (the screen's batches, each Powell search on a
//!   blocking thread); their evaluations replay stored rows, then serve the cache or a
//!   simulation in flight, then ask the pool, storing every row before use.
//! - [`api`]: the axum router, strict JSON extraction, bearer auth, `/openapi.json`,
//!   [`serve`].
//! - [`app`]: the assembled service, free of HTTP; [`api::serve`] runs the REST API on it.
//! - [`report`]: everything drawn or written for people, from stored results: the folder of
//!   `coordinator run`, the campaign report ([`report::campaign`], `coordinator report`)
//!   and the REST archives ([`report::Reports`]).
//! - [`campaign`]: campaign files (many jobs and fixed evaluations), submitting them (REST
//!   and `coordinator run`) and their views.
//! - [`fixed`]: campaigns' fixed evaluations, run in the background and resumed at start.
//! - [`bench`]: the overhead benchmark of `coordinator bench`.
//! - [`local`]: in-process worker services on loopback for `coordinator run` and tests.
//! - [`dashboard`]: the page at `/` (HTML, script, style embedded), open; its data come
//!   from `/v1` with the bearer.
//! - [`error::Error`]: the one error type, mapped to HTTP status in one `match`.
//!
//! Invariants: the search never sees a value that is not committed to the store; a job has
//! at most one search running in the process; stored points are never simulated again for
//! the same job.

#![deny(missing_docs)]

pub mod api;
pub mod app;
pub mod bench;
pub mod bits;
pub mod campaign;
pub mod dashboard;
pub mod error;
pub mod fixed;
pub mod jobs;
pub mod lbfgsb;
pub mod local;
pub mod metrics;
pub mod objective;
pub mod pool;
pub mod powell;
pub mod report;
pub mod search;
pub mod spec;
pub mod store;

pub use api::serve;
pub use app::{App, Config};
pub use error::{Error, Result};
