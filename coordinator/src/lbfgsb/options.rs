//! Options, result and error types of the L-BFGS-B search, and their validation.

use std::fmt;

/// SciPy's message when the projected gradient is small enough (`task` 4, msg 401).
pub const MSG_CONV_GRAD: &str = "CONVERGENCE: NORM OF PROJECTED GRADIENT <= PGTOL";
/// SciPy's message when the relative decrease of `f` is small enough (`task` 4, msg 402).
pub const MSG_CONV_F: &str = "CONVERGENCE: RELATIVE REDUCTION OF F <= FACTR*EPSMCH";
/// SciPy's message when `maxfun` is exceeded (`task` 5, msg 502).
pub const MSG_MAXFUN: &str = "STOP: TOTAL NO. OF F,G EVALUATIONS EXCEEDS LIMIT";
/// SciPy's message when `maxiter` is reached (`task` 5, msg 504).
pub const MSG_MAXITER: &str = "STOP: TOTAL NO. OF ITERATIONS REACHED LIMIT";
/// SciPy's message when the line search fails with an empty memory (`task` 8, msg 0): the
/// status word, a colon, a space and an empty explanation.
pub const MSG_ABNORMAL: &str = "ABNORMAL: ";

/// Options of [`minimize_lbfgsb`](super::minimize_lbfgsb), named and defaulted as in
/// `scipy.optimize.minimize(method="L-BFGS-B", options={...})`.
#[derive(Debug, Clone, PartialEq)]
pub struct LbfgsbOptions {
    /// Number of correction pairs kept in the limited-memory matrix (SciPy's `maxcor`,
    /// the `m` of L-BFGS-B). At least 1. Default 10.
    pub maxcor: usize,
    /// Stop when `(f_k - f_{k+1}) / max(|f_k|, |f_{k+1}|, 1) <= ftol`. As in SciPy it is
    /// passed on as `factr = ftol / eps` and used as `factr * eps`. Finite, `>= 0`.
    /// Default `2.220446049250313e-09` (SciPy's, i.e. `factr = 1e7`).
    pub ftol: f64,
    /// Stop when the largest component of the projected gradient is `<= gtol` (SciPy's
    /// `gtol`, L-BFGS-B's `pgtol`). Finite, `>= 0`. Default `1e-5`.
    pub gtol: f64,
    /// Maximum number of trial points of one line search. At least 1. Default 20.
    pub maxls: usize,
    /// Stop once this many iterations are completed (checked after each iteration, so 0
    /// behaves like 1, as in SciPy). Default 15000.
    pub maxiter: u64,
    /// Stop after the first iteration that ends with more than this many evaluations
    /// (checked only between iterations, so it can be exceeded, as in SciPy). Default 15000.
    pub maxfun: u64,
}

impl Default for LbfgsbOptions {
    fn default() -> Self {
        Self {
            maxcor: 10,
            ftol: 2.220446049250313e-09,
            gtol: 1e-5,
            maxls: 20,
            maxiter: 15000,
            maxfun: 15000,
        }
    }
}

impl LbfgsbOptions {
    /// Checks every option against its rule; the error names the option and the rule.
    ///
    /// Rules: `maxcor >= 1`, `maxls >= 1` (SciPy raises on `maxls <= 0` and reports an
    /// error on `maxcor <= 0`), `ftol` and `gtol` finite and `>= 0` (SciPy reports an error
    /// on a negative `ftol` and silently never converges on a negative `gtol`).
    pub fn validate(&self) -> Result<(), LbfgsbError> {
        if self.maxcor < 1 {
            return Err(invalid_option("maxcor", "must be at least 1"));
        }
        if self.maxls < 1 {
            return Err(invalid_option("maxls", "must be at least 1"));
        }
        for (field, v) in [("ftol", self.ftol), ("gtol", self.gtol)] {
            if !v.is_finite() || v < 0.0 {
                return Err(invalid_option(
                    field,
                    format!("must be finite and >= 0, got {v}"),
                ));
            }
        }
        Ok(())
    }
}

/// Why a search stopped: SciPy's `status` (`warnflag`) of `_minimize_lbfgsb`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum LbfgsbStatus {
    /// `0`: one of the two convergence tests held (see the message for which).
    Converged,
    /// `1`: `maxfun` was exceeded or `maxiter` reached. As in SciPy this is also the
    /// status of an abnormal stop that happens after one of those limits was passed.
    Limit,
    /// `2`: the line search failed with no correction pairs left to drop (`ABNORMAL`).
    Abnormal,
}

impl LbfgsbStatus {
    /// SciPy's integer code: 0 converged, 1 limit, 2 abnormal.
    pub fn code(&self) -> i64 {
        match self {
            Self::Converged => 0,
            Self::Limit => 1,
            Self::Abnormal => 2,
        }
    }
}

impl fmt::Display for LbfgsbStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Converged => "converged",
            Self::Limit => "iteration or evaluation limit",
            Self::Abnormal => "abnormal termination",
        })
    }
}

/// Outcome of a search: the fields of SciPy's `OptimizeResult` for L-BFGS-B (without
/// `hess_inv` and `success`, see [`LbfgsbResult::success`]).
#[derive(Debug, Clone, PartialEq)]
pub struct LbfgsbResult {
    /// Final point: the last accepted iterate (after an abnormal stop, the iterate the
    /// failed line search started from, as in SciPy).
    pub x: Vec<f64>,
    /// SciPy's `fun`: the value returned by the last evaluation. That is `f(x)` except
    /// after an abnormal stop, where SciPy restores `x` and `jac` but not `fun`, which is
    /// then the value at the last trial point of the failed line search.
    pub fun: f64,
    /// Gradient at `x`.
    pub jac: Vec<f64>,
    /// Number of objective evaluations (a repeated request for the last evaluated point is
    /// answered from memory and not counted, as SciPy's `ScalarFunction` does).
    pub nfev: u64,
    /// Number of gradient evaluations: equal to `nfev`, one call gives both.
    pub njev: u64,
    /// Number of completed iterations.
    pub nit: u64,
    /// Why the search stopped.
    pub status: LbfgsbStatus,
    /// SciPy's message, e.g. [`MSG_CONV_F`].
    pub message: String,
}

impl LbfgsbResult {
    /// SciPy's `success`: `status == Converged`.
    pub fn success(&self) -> bool {
        self.status == LbfgsbStatus::Converged
    }
}

/// A search that could not start, or whose objective broke the contract.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LbfgsbError {
    /// An option is out of its domain; `field` is the option's name in [`LbfgsbOptions`].
    #[error("invalid L-BFGS-B option {field}: {reason}")]
    InvalidOption {
        /// Name of the offending option (`"maxcor"`, `"ftol"`, `"gtol"` or `"maxls"`).
        field: &'static str,
        /// The rule it breaks.
        reason: String,
    },
    /// The problem itself is malformed: `field` is `"x0"` or `"bounds"`.
    #[error("invalid L-BFGS-B input {field}: {reason}")]
    InvalidInput {
        /// `"x0"` or `"bounds"`.
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// The objective returned a gradient whose length is not `x0.len()`.
    #[error(
        "the objective's gradient has {got} components, expected {expected} (evaluation {nfev})"
    )]
    GradientLength {
        /// `x0.len()`.
        expected: usize,
        /// The length returned.
        got: usize,
        /// Evaluations made, including the offending one.
        nfev: u64,
    },
}

/// Error of [`try_minimize_lbfgsb`](super::try_minimize_lbfgsb): either the search itself
/// failed ([`LbfgsbError`]) or an evaluation of the objective failed with `E`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TryLbfgsbError<E> {
    /// The search could not start or was aborted, as with
    /// [`minimize_lbfgsb`](super::minimize_lbfgsb).
    #[error(transparent)]
    Lbfgsb(#[from] LbfgsbError),
    /// The objective returned this error; the search was abandoned at once.
    #[error("objective evaluation failed: {error} (after {nfev} evaluations)")]
    Objective {
        /// The objective's error.
        #[source]
        error: E,
        /// Evaluations attempted, including the failed one.
        nfev: u64,
    },
}

pub(crate) fn invalid_option(field: &'static str, reason: impl Into<String>) -> LbfgsbError {
    LbfgsbError::InvalidOption {
        field,
        reason: reason.into(),
    }
}

pub(crate) fn invalid_input(field: &'static str, reason: impl Into<String>) -> LbfgsbError {
    LbfgsbError::InvalidInput {
        field,
        reason: reason.into(),
    }
}
