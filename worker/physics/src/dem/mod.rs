//! Discrete element simulation of the FCC bead column (SPEC sections 1-4).
//!
//! Prepare once per column ([`prepare`]), plan once per experiment ([`Plan::new`]: scales and
//! time step), simulate once per density vector ([`simulate`]).

mod adjoint;
mod assembly;
mod cell;
mod chain;
mod column;
mod contact;
mod kernel;
mod neighbours;
mod prepare;
mod pulse;
mod recording;
mod team;
mod timestep;
mod velocity;

pub use adjoint::{memory_bytes, segment_length, simulate_taped, Gradient, Tape};
pub use assembly::{Assembly, Drive, Energy};
pub use cell::PeriodicCell;
pub use chain::simulate_chain;
pub use column::{Column, Role};
pub use contact::{ContactState, HertzMindlin};
pub use kernel::{ContactBlock, ContactForce, Kin, StepInput, LANES};
pub use neighbours::{find_pairs, Pair};
pub use prepare::{prepare, prepare_cancellable, PreparedColumn, STRESS_TOLERANCE};
pub use pulse::{simulate, simulate_cancellable, Plan};
pub use recording::Recording;
pub use timestep::{stiffest_mode, stiffest_mode_with};
pub use velocity::group_velocity;
