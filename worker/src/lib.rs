//! # worker
//!
//! The discrete element simulation of a granular phononic-crystal column and the spectral
//! objective read from it (SPEC.md sections 1-6).
//!
//! A guided tour:
//! - [`experiment::Experiment`]: the validated description of one column, material, pulse and
//!   spectrum window; the wire form in `proto` converts into it.
//! - [`dem`]: the FCC [`dem::Column`], the Hertz-Mindlin contact law, preparation to the
//!   confining stress ([`dem::prepare`]) and the pulse simulation ([`dem::simulate`]).
//! - [`spectrum`]: windows, the 2D DFT and band integrals of the recorded layer velocities.
//!
//! Invariant: `dem` and `spectrum` do no IO and know nothing of HTTP, tokio or serde.

pub mod bench;
pub mod dem;
pub mod error;
pub mod evaluation;
pub mod experiment;
pub mod plot;
pub mod service;
pub mod spectrum;
pub mod wire;

pub use error::{Error, Result};
pub use experiment::Experiment;
