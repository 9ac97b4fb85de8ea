//! A stand-in for `crate::lbfgsb` (SciPy's L-BFGS-B, being ported on branch `lbfgsb`) with
//! the port's API, so the jobs that run it can be built and tested first: a deterministic
//! projected-gradient descent with a backtracking line search. Removed when the port is
//! merged; nothing outside this file depends on how it searches.

/// Options, named and defaulted as SciPy's `minimize(method="L-BFGS-B")`.
#[derive(Debug, Clone, PartialEq)]
pub struct LbfgsbOptions {
    /// Corrections kept.
    pub maxcor: usize,
    /// Relative reduction of `f` that stops the search.
    pub ftol: f64,
    /// Projected-gradient norm that stops the search.
    pub gtol: f64,
    /// Evaluations per line search.
    pub maxls: usize,
    /// Iterations.
    pub maxiter: u64,
    /// Evaluations.
    pub maxfun: u64,
}

impl Default for LbfgsbOptions {
    fn default() -> Self {
        LbfgsbOptions {
            maxcor: 10,
            ftol: 2.220446049250313e-09,
            gtol: 1e-5,
            maxls: 20,
            maxiter: 15000,
            maxfun: 15000,
        }
    }
}

/// Why the search could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LbfgsbError {
    /// An option out of its range.
    #[error("{field}: {reason}")]
    InvalidOption {
        /// The option.
        field: &'static str,
        /// Its rule.
        reason: String,
    },
    /// Bounds that do not fit `x0`.
    #[error("bounds: {0}")]
    Bounds(String),
}

impl LbfgsbOptions {
    /// Checks every option.
    pub fn validate(&self) -> Result<(), LbfgsbError> {
        let bad = |field, reason: &str| {
            Err(LbfgsbError::InvalidOption {
                field,
                reason: reason.to_owned(),
            })
        };
        if self.maxcor == 0 {
            return bad("maxcor", "must be positive");
        }
        if !(self.ftol.is_finite() && self.ftol >= 0.0) {
            return bad("ftol", "must be finite and non-negative");
        }
        if !(self.gtol.is_finite() && self.gtol >= 0.0) {
            return bad("gtol", "must be finite and non-negative");
        }
        if self.maxls == 0 {
            return bad("maxls", "must be positive");
        }
        Ok(())
    }
}

/// How the search ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LbfgsbStatus {
    /// A tolerance was met.
    Converged,
    /// `maxiter` or `maxfun` reached.
    Limit,
    /// The line search failed.
    Abnormal,
}

impl LbfgsbStatus {
    /// SciPy's status code.
    pub fn code(self) -> i64 {
        match self {
            LbfgsbStatus::Converged => 0,
            LbfgsbStatus::Limit => 1,
            LbfgsbStatus::Abnormal => 2,
        }
    }
}

/// SciPy's `OptimizeResult` fields.
#[derive(Debug, Clone, PartialEq)]
pub struct LbfgsbResult {
    /// The final point.
    pub x: Vec<f64>,
    /// `f(x)`.
    pub fun: f64,
    /// The gradient at `x`.
    pub jac: Vec<f64>,
    /// Evaluations.
    pub nfev: u64,
    /// Gradient evaluations.
    pub njev: u64,
    /// Iterations.
    pub nit: u64,
    /// How it ended.
    pub status: LbfgsbStatus,
    /// Why.
    pub message: String,
}

/// Error of [`try_minimize_lbfgsb`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TryLbfgsbError<E> {
    /// The search could not start.
    #[error(transparent)]
    Lbfgsb(#[from] LbfgsbError),
    /// The objective failed.
    #[error("objective evaluation failed: {error} (after {nfev} evaluations)")]
    Objective {
        /// Its error.
        #[source]
        error: E,
        /// Evaluations attempted.
        nfev: u64,
    },
}

/// A fallible objective with its gradient.
pub trait TryGradObjective {
    /// Its error.
    type Error;
    /// `f(x)` and its gradient.
    fn try_evaluate(&mut self, x: &[f64]) -> Result<(f64, Vec<f64>), Self::Error>;
}

impl<E, F: FnMut(&[f64]) -> Result<(f64, Vec<f64>), E>> TryGradObjective for F {
    type Error = E;
    fn try_evaluate(&mut self, x: &[f64]) -> Result<(f64, Vec<f64>), E> {
        self(x)
    }
}

fn project(x: &[f64], bounds: &[(f64, f64)]) -> Vec<f64> {
    x.iter()
        .zip(bounds)
        .map(|(&v, &(lo, hi))| v.clamp(lo, hi))
        .collect()
}

/// Minimises `f` within `bounds` from `x0`.
pub fn try_minimize_lbfgsb<O: TryGradObjective + ?Sized>(
    f: &mut O,
    x0: &[f64],
    bounds: &[(f64, f64)],
    opts: &LbfgsbOptions,
) -> Result<LbfgsbResult, TryLbfgsbError<O::Error>> {
    opts.validate()?;
    if bounds.len() != x0.len()
        || bounds
            .iter()
            .any(|(lo, hi)| lo.is_nan() || hi.is_nan() || lo > hi)
    {
        return Err(LbfgsbError::Bounds("one [lo, hi] per unknown".into()).into());
    }
    let mut nfev = 0u64;
    let eval = |f: &mut O, x: &[f64], nfev: &mut u64| {
        *nfev += 1;
        f.try_evaluate(x)
            .map_err(|error| TryLbfgsbError::Objective { error, nfev: *nfev })
    };
    let mut x = project(x0, bounds);
    let (mut fx, mut g) = eval(f, &x, &mut nfev)?;
    let mut nit = 0u64;
    let mut step = 1.0;
    let end = |x, fun, jac, nfev, nit, status, message: &str| LbfgsbResult {
        x,
        fun,
        jac,
        nfev,
        njev: nfev,
        nit,
        status,
        message: message.to_owned(),
    };
    loop {
        let pg = x
            .iter()
            .zip(&g)
            .zip(bounds)
            .map(|((&xi, &gi), &(lo, hi))| ((xi - gi).clamp(lo, hi) - xi).abs())
            .fold(0.0, f64::max);
        if pg <= opts.gtol {
            let m = "CONVERGENCE: NORM OF PROJECTED GRADIENT <= PGTOL";
            return Ok(end(x, fx, g, nfev, nit, LbfgsbStatus::Converged, m));
        }
        if nit >= opts.maxiter || nfev >= opts.maxfun {
            let m = "STOP: TOTAL NO. OF ITERATIONS REACHED LIMIT";
            return Ok(end(x, fx, g, nfev, nit, LbfgsbStatus::Limit, m));
        }
        let mut accepted = None;
        for _ in 0..opts.maxls {
            if nfev >= opts.maxfun {
                break;
            }
            let trial: Vec<f64> = project(
                &x.iter()
                    .zip(&g)
                    .map(|(xi, gi)| xi - step * gi)
                    .collect::<Vec<_>>(),
                bounds,
            );
            let decrease: f64 = x
                .iter()
                .zip(&trial)
                .zip(&g)
                .map(|((a, b), gi)| gi * (a - b))
                .sum();
            let (ft, gt) = eval(f, &trial, &mut nfev)?;
            if ft.is_finite() && ft <= fx - 1e-4 * decrease {
                accepted = Some((trial, ft, gt));
                break;
            }
            step *= 0.5;
        }
        let Some((xn, fnew, gn)) = accepted else {
            let m = "ABNORMAL_TERMINATION_IN_LNSRCH";
            return Ok(end(x, fx, g, nfev, nit, LbfgsbStatus::Abnormal, m));
        };
        nit += 1;
        let reduction = (fx - fnew) / fx.abs().max(fnew.abs()).max(1.0);
        x = xn;
        fx = fnew;
        g = gn;
        step *= 2.0;
        if reduction <= opts.ftol {
            let m = "CONVERGENCE: RELATIVE REDUCTION OF F <= FACTR*EPSMCH";
            return Ok(end(x, fx, g, nfev, nit, LbfgsbStatus::Converged, m));
        }
    }
}
