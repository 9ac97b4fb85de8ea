//! What a job searches with (SPEC section 7), apart from how its evaluations are served:
//! the resolved [`Method`] and its [`Local`] search, the screen of binary layouts
//! ([`screen`]) and the seeded points ([`seeds`]). Pure: no IO, no clock, so every point is
//! a function of the job and the values returned.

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

/// The local search a job runs from each starting point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Local {
    /// Powell's method over the unknowns `X` (`crate::powell`), values only.
    Powell,
    /// L-BFGS-B over the densities, bounded by `density_range` (`crate::lbfgsb`), with the
    /// gradient of every value: each evaluation asks a worker for `band_gradient`.
    Lbfgsb,
}

impl Local {
    /// The phase of its rows when it is the job's search (a global job's polishes are
    /// `polish` whatever their local search).
    pub fn phase(self) -> proto::Phase {
        match self {
            Local::Powell => proto::Phase::Powell,
            Local::Lbfgsb => proto::Phase::Lbfgsb,
        }
    }

    /// Whether its evaluations need the gradient.
    pub fn needs_gradient(self) -> bool {
        self == Local::Lbfgsb
    }

    /// Its name in messages.
    pub fn name(self) -> &'static str {
        match self {
            Local::Powell => "Powell",
            Local::Lbfgsb => "L-BFGS-B",
        }
    }
}

/// How a job searches, resolved from its options.
#[derive(Debug, Clone, PartialEq)]
pub enum Method {
    /// One local search from `x0`: rows of its phase (`"powell"` or `"lbfgsb"`),
    /// `start = 0`, no `phases` in the result (as before multi-start existed).
    Single(Local),
    /// Concurrent local searches from these points (`starts`); the best point wins.
    MultiStart(Local, Vec<Vec<f64>>),
    /// A screen of binary layouts, then local polishes from the best distinct ones.
    Global {
        /// Most layouts screened.
        budget: u64,
        /// Polishes.
        polish: usize,
        /// Seed of a seeded screen.
        seed: u64,
        /// The polishes' local search (`polish_method`).
        local: Local,
        /// Flips a ranked screen asks per walker and round (`screen_flips`); `None`: the
        /// plain descent.
        flips: Option<usize>,
    },
}

impl Method {
    /// The local search it runs.
    pub fn local(&self) -> Local {
        match self {
            Method::Single(l) | Method::MultiStart(l, _) | Method::Global { local: l, .. } => *l,
        }
    }
}
