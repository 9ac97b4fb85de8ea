//! # physics
//!
//! The granular phononic-crystal column and the spectral objective read from it (SPEC.md
//! sections 1-6), as a library of pure computation: no IO, no async, no serde, no HTTP.
//! The worker wraps it in a command line and a service; the coordinator uses its
//! validation ([`Experiment`]) and never its simulation.
//!
//! The path of one evaluation, one module each:
//! - [`experiment::Experiment`]: the validated description of one column, material, pulse
//!   and spectrum window (the worker's `wire` converts the JSON form into it).
//! - [`dem`]: the FCC [`dem::Column`], the Hertz-Mindlin [`dem::HertzMindlin`] contact law,
//!   preparation to the confining stress ([`dem::prepare`]), the pulse simulation
//!   ([`dem::simulate`]) and the exact chain model ([`dem::simulate_chain`]).
//! - [`spectrum`]: windows, the 2D DFT and band integrals of the recorded layer velocities.
//! - [`evaluation`]: the two put together, prepared column -> band energies.
//! - [`cost`]: what an evaluation will cost (contacts x steps, memory), from the
//!   experiment alone, and the caps a worker refuses work above.
//! - [`cancel`]: the [`Cancel`] token the long loops check, so a caller can stop a run.
//!
//! Dependency rule (ARCHITECTURE.md, checked by `tests/dependencies.rs`): numerics crates
//! only; nothing of tokio, axum, hyper, sqlx or serde.

pub mod cancel;
pub mod cost;
pub mod dem;
pub mod error;
pub mod evaluation;
pub mod experiment;
pub mod spectrum;

pub use cancel::Cancel;
pub use error::{Error, Result};
pub use experiment::Experiment;
