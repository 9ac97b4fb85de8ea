//! What a job searches with (SPEC section 7), apart from how its evaluations are served:
//! the resolved [`Method`], the screen of binary layouts ([`screen`]) and the seeded points
//! ([`seeds`]). Pure: no IO, no clock, so every point is a function of the job and the
//! values returned.

pub mod screen;
pub mod seeds;

/// Default `optimizer.screen_budget`.
pub const DEFAULT_SCREEN_BUDGET: u64 = 4096;
/// Largest `optimizer.screen_budget`: a job's work is bounded.
pub const MAX_SCREEN_BUDGET: u64 = 1 << 20;
/// Default `optimizer.polish`.
pub const DEFAULT_POLISH: u64 = 4;
/// Largest `optimizer.polish`, and largest number of `optimizer.starts`.
pub const MAX_STARTS: u64 = 64;

/// How a job searches, resolved from its options.
#[derive(Debug, Clone, PartialEq)]
pub enum Method {
    /// One Powell search from `x0`: rows `phase = "powell"`, `start = 0`, no `phases` in
    /// the result (as before multi-start existed).
    Powell,
    /// Concurrent Powell searches from these points (`starts`); the best point wins.
    MultiStart(Vec<Vec<f64>>),
    /// A screen of binary layouts, then Powell polishes from the best distinct ones.
    Global {
        /// Most layouts screened.
        budget: u64,
        /// Polishes.
        polish: usize,
        /// Seed of a seeded screen.
        seed: u64,
    },
}
