//! Options, result and error types of the Powell search, and option validation.

use std::fmt;

/// SciPy's `_status_message['success']`.
pub const MSG_SUCCESS: &str = "Optimization terminated successfully.";
/// SciPy's `_status_message['maxfev']`.
pub const MSG_MAXFEV: &str = "Maximum number of function evaluations has been exceeded.";
/// SciPy's `_status_message['maxiter']`.
pub const MSG_MAXITER: &str = "Maximum number of iterations has been exceeded.";
/// SciPy's `_status_message['nan']`.
pub const MSG_NAN: &str = "NaN result encountered.";
/// The `RuntimeError` text SciPy's `bracket` raises after `maxiter = 1000` growth steps.
pub const MSG_BRACKET_LIMIT: &str = "No valid bracket was found before the iteration limit \
     was reached. Consider trying different initial points or increasing `maxiter`.";

/// Options of [`minimize_powell`](super::minimize_powell), named and defaulted as in
/// `scipy.optimize.minimize(method="Powell", options={...})`.
#[derive(Debug, Clone, PartialEq)]
pub struct PowellOptions {
    /// Relative tolerance on the solution. As in SciPy it is only used through the line
    /// searches: every Brent line search runs with tolerance `xtol * 100` (relative to the
    /// step length along the direction, plus Brent's absolute `1e-11`). Default `1e-4`.
    pub xtol: f64,
    /// Relative tolerance on the objective: the search stops after an iteration (one sweep
    /// over all directions) that lowered the value from `fx` to `fval` with
    /// `2 (fx - fval) <= ftol (|fx| + |fval|) + 1e-20`. Default `1e-4`.
    pub ftol: f64,
    /// Maximum number of iterations. When both `maxiter` and `maxfev` are `None` both default
    /// to `N * 1000` (`N = x0.len()`); when only one is given the other is unlimited.
    pub maxiter: Option<usize>,
    /// Maximum number of objective evaluations (never exceeded: the evaluation that would
    /// exceed it is not made). Must be at least 1. Defaulting as for `maxiter`.
    pub maxfev: Option<usize>,
    /// Initial direction set, one direction per row (`direc[i]` is searched `i`-th).
    /// Default: the identity (the coordinate axes). Must be `N x N`, finite and
    /// non-singular.
    pub direc: Option<Vec<Vec<f64>>>,
}

impl Default for PowellOptions {
    fn default() -> Self {
        Self {
            xtol: 1e-4,
            ftol: 1e-4,
            maxiter: None,
            maxfev: None,
            direc: None,
        }
    }
}

/// Why a search stopped: SciPy's `status` / `warnflag` codes of `_minimize_powell`.
///
/// SciPy's code 4 (result out of bounds) cannot occur: this port is unbounded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PowellStatus {
    /// `0`: the `ftol` criterion was met (or the search left a NaN region, see
    /// [`PowellStatus::Nan`] for the precedence).
    Success,
    /// `1`: the evaluation budget `maxfev` is used up. Checked first.
    MaxFev,
    /// `2`: `maxiter` iterations were made. Checked second.
    MaxIter,
    /// `3`: the final `fun` or a coordinate of the final `x` is NaN. Checked third.
    Nan,
}

impl PowellStatus {
    /// SciPy's integer code: 0 success, 1 maxfev, 2 maxiter, 3 NaN.
    pub fn code(self) -> i32 {
        match self {
            Self::Success => 0,
            Self::MaxFev => 1,
            Self::MaxIter => 2,
            Self::Nan => 3,
        }
    }

    /// SciPy's message for this status (`_status_message[...]`).
    pub fn message(self) -> &'static str {
        match self {
            Self::Success => MSG_SUCCESS,
            Self::MaxFev => MSG_MAXFEV,
            Self::MaxIter => MSG_MAXITER,
            Self::Nan => MSG_NAN,
        }
    }
}

impl fmt::Display for PowellStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.message())
    }
}

/// Outcome of a search: the fields of SciPy's `OptimizeResult` for Powell.
#[derive(Debug, Clone, PartialEq)]
pub struct PowellResult {
    /// Final point: the point reached by the last *completed* line search (when the
    /// evaluation budget runs out inside a line search, that line search is discarded, as
    /// SciPy does). Not necessarily the best point ever evaluated.
    pub x: Vec<f64>,
    /// Objective value at `x` (as returned by the objective, never re-evaluated).
    pub fun: f64,
    /// Number of objective evaluations made.
    pub nfev: usize,
    /// Number of completed iterations (sweeps over the direction set).
    pub nit: usize,
    /// Why the search stopped.
    pub status: PowellStatus,
    /// SciPy's message for `status`.
    pub message: String,
    /// Final direction set, one direction per row.
    pub direc: Vec<Vec<f64>>,
}

impl PowellResult {
    /// SciPy's `success`: `status == Success`.
    pub fn success(&self) -> bool {
        self.status == PowellStatus::Success
    }
}

/// A search that could not start, or that SciPy would have aborted with an exception.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PowellError {
    /// An option is out of its domain; `field` is the option's name in [`PowellOptions`].
    #[error("invalid Powell option `{field}`: {reason}")]
    InvalidOption {
        /// Name of the offending option (`"xtol"`, `"ftol"`, `"maxfev"` or `"direc"`).
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// `x0` has no coordinates (SciPy fails on this with a `_MaxFuncCallError`).
    #[error("x0 must have at least one coordinate")]
    EmptyX0,
    /// SciPy's `bracket` raised `RuntimeError` (the objective kept decreasing for more than
    /// 1000 bracket growth steps). `nfev` evaluations had been made.
    #[error("{MSG_BRACKET_LIMIT} ({nfev} evaluations made)")]
    BracketIterationLimit {
        /// Objective evaluations made before the search was aborted.
        nfev: usize,
    },
}

/// Error of [`try_minimize_powell`](super::try_minimize_powell): either the search itself
/// failed ([`PowellError`]) or an evaluation of the objective failed with `E`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TryPowellError<E> {
    /// The search could not start or was aborted, as with [`minimize_powell`](super::minimize_powell).
    #[error(transparent)]
    Powell(#[from] PowellError),
    /// The objective returned this error; the search was abandoned at once.
    #[error("objective evaluation failed: {error} (after {nfev} evaluations)")]
    Objective {
        /// The objective's error.
        #[source]
        error: E,
        /// Evaluations attempted, including the failed one.
        nfev: usize,
    },
}

fn invalid(field: &'static str, reason: impl Into<String>) -> PowellError {
    PowellError::InvalidOption {
        field,
        reason: reason.into(),
    }
}

/// Effective limits and directions after validation and SciPy's defaulting.
#[derive(Debug, Clone)]
pub(crate) struct Resolved {
    pub(crate) maxiter: usize,
    pub(crate) maxfev: usize,
    pub(crate) direc: Vec<Vec<f64>>,
}

impl PowellOptions {
    /// Checks the options for a problem with `n` unknowns; see [`PowellError`].
    ///
    /// Rules: `xtol` and `ftol` finite and `>= 0` (SciPy itself accepts 0 and rejects a
    /// negative `xtol`); `maxfev >= 1` when given (SciPy raises on its first evaluation
    /// otherwise); `direc`, when given, `n x n`, finite and of full rank by NumPy's
    /// `matrix_rank` rule (singular values above `s_max * n * eps`).
    pub fn validate(&self, n: usize) -> Result<(), PowellError> {
        self.resolve(n).map(|_| ())
    }

    pub(crate) fn resolve(&self, n: usize) -> Result<Resolved, PowellError> {
        if n == 0 {
            return Err(PowellError::EmptyX0);
        }
        for (field, v) in [("xtol", self.xtol), ("ftol", self.ftol)] {
            if !v.is_finite() || v < 0.0 {
                return Err(invalid(field, format!("must be finite and >= 0, got {v}")));
            }
        }
        if self.maxfev == Some(0) {
            return Err(invalid("maxfev", "must be at least 1"));
        }
        let default = n.saturating_mul(1000);
        let (maxiter, maxfev) = match (self.maxiter, self.maxfev) {
            (None, None) => (default, default),
            (None, Some(f)) => (usize::MAX, f),
            (Some(i), None) => (i, usize::MAX),
            (Some(i), Some(f)) => (i, f),
        };
        let direc = match &self.direc {
            None => (0..n)
                .map(|i| (0..n).map(|j| if i == j { 1.0 } else { 0.0 }).collect())
                .collect(),
            Some(d) => {
                if d.len() != n {
                    return Err(invalid(
                        "direc",
                        format!("must have {n} rows (one per unknown), got {}", d.len()),
                    ));
                }
                if let Some((i, row)) = d.iter().enumerate().find(|(_, r)| r.len() != n) {
                    return Err(invalid(
                        "direc",
                        format!("row {i} must have {n} entries, got {}", row.len()),
                    ));
                }
                if d.iter().flatten().any(|v| !v.is_finite()) {
                    return Err(invalid("direc", "entries must be finite"));
                }
                let rank = matrix_rank(d);
                if rank != n {
                    return Err(invalid(
                        "direc",
                        format!("must be non-singular, but its rank is {rank} < {n}"),
                    ));
                }
                d.clone()
            }
        };
        Ok(Resolved {
            maxiter,
            maxfev,
            direc,
        })
    }
}

/// Rank of a square finite matrix by NumPy's default rule: the number of singular values
/// greater than `s_max * n * eps`. Singular values by one-sided Jacobi rotations.
pub(crate) fn matrix_rank(a: &[Vec<f64>]) -> usize {
    let n = a.len();
    let scale = a.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    if scale == 0.0 {
        return 0;
    }
    // Rows of A are the columns of A^T, which has the same singular values.
    let mut u: Vec<Vec<f64>> = a
        .iter()
        .map(|r| r.iter().map(|v| v / scale).collect())
        .collect();
    let dot = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(a, b)| a * b).sum::<f64>();
    for _sweep in 0..60 {
        let mut rotated = false;
        for p in 0..n {
            for q in p + 1..n {
                let alpha = dot(&u[p], &u[p]);
                let beta = dot(&u[q], &u[q]);
                let gamma = dot(&u[p], &u[q]);
                if gamma == 0.0 || gamma.abs() <= f64::EPSILON * (alpha * beta).sqrt() {
                    continue;
                }
                rotated = true;
                let zeta = (beta - alpha) / (2.0 * gamma);
                let t = zeta.signum() / (zeta.abs() + (1.0 + zeta * zeta).sqrt());
                let c = 1.0 / (1.0 + t * t).sqrt();
                let s = c * t;
                let (lo, hi) = u.split_at_mut(q);
                for (x, y) in lo[p].iter_mut().zip(hi[0].iter_mut()) {
                    let (xp, xq) = (*x, *y);
                    *x = c * xp - s * xq;
                    *y = s * xp + c * xq;
                }
            }
        }
        if !rotated {
            break;
        }
    }
    let sv: Vec<f64> = u.iter().map(|r| dot(r, r).sqrt()).collect();
    let smax = sv.iter().copied().fold(0.0f64, f64::max);
    let tol = smax * n as f64 * f64::EPSILON;
    sv.iter().filter(|&&s| s > tol).count()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field_of(e: PowellError) -> &'static str {
        match e {
            PowellError::InvalidOption { field, .. } => field,
            other => panic!("expected InvalidOption, got {other:?}"),
        }
    }

    #[test]
    fn defaults_are_scipys() {
        let o = PowellOptions::default();
        assert_eq!((o.xtol, o.ftol), (1e-4, 1e-4));
        let r = o.resolve(3).expect("valid");
        assert_eq!((r.maxiter, r.maxfev), (3000, 3000));
        assert_eq!(
            r.direc,
            vec![
                vec![1.0, 0.0, 0.0],
                vec![0.0, 1.0, 0.0],
                vec![0.0, 0.0, 1.0]
            ]
        );
        let r = PowellOptions {
            maxfev: Some(10),
            ..o.clone()
        }
        .resolve(3)
        .expect("valid");
        assert_eq!((r.maxiter, r.maxfev), (usize::MAX, 10));
        let r = PowellOptions {
            maxiter: Some(0),
            ..o
        }
        .resolve(3)
        .expect("valid");
        assert_eq!((r.maxiter, r.maxfev), (0, usize::MAX));
    }

    #[test]
    fn bad_tolerances_name_their_field() {
        for (xtol, ftol, field) in [
            (f64::NAN, 1e-4, "xtol"),
            (-1e-4, 1e-4, "xtol"),
            (f64::INFINITY, 1e-4, "xtol"),
            (1e-4, f64::NAN, "ftol"),
            (1e-4, -1.0, "ftol"),
            (1e-4, f64::NEG_INFINITY, "ftol"),
        ] {
            let o = PowellOptions {
                xtol,
                ftol,
                ..Default::default()
            };
            assert_eq!(field_of(o.validate(2).expect_err("invalid")), field);
        }
        // Zero tolerances are accepted, as in SciPy.
        PowellOptions {
            xtol: 0.0,
            ftol: 0.0,
            ..Default::default()
        }
        .validate(2)
        .expect("zero tolerances are valid");
    }

    #[test]
    fn maxfev_zero_and_empty_x0_are_rejected() {
        let o = PowellOptions {
            maxfev: Some(0),
            ..Default::default()
        };
        assert_eq!(field_of(o.validate(2).expect_err("invalid")), "maxfev");
        assert_eq!(
            PowellOptions::default().validate(0),
            Err(PowellError::EmptyX0)
        );
    }

    #[test]
    fn direc_shape_finiteness_and_rank() {
        let check = |d: Vec<Vec<f64>>, n: usize| {
            PowellOptions {
                direc: Some(d),
                ..Default::default()
            }
            .validate(n)
        };
        assert_eq!(
            field_of(check(vec![vec![1.0, 0.0]], 2).expect_err("rows")),
            "direc"
        );
        assert_eq!(
            field_of(check(vec![vec![1.0, 0.0], vec![1.0]], 2).expect_err("cols")),
            "direc"
        );
        assert_eq!(
            field_of(check(vec![vec![1.0, f64::NAN], vec![0.0, 1.0]], 2).expect_err("nan")),
            "direc"
        );
        assert_eq!(
            field_of(check(vec![vec![1.0, 2.0], vec![2.0, 4.0]], 2).expect_err("singular")),
            "direc"
        );
        assert_eq!(
            field_of(check(vec![vec![0.0; 3]; 3], 3).expect_err("zero")),
            "direc"
        );
        check(vec![vec![1.0, 2.0], vec![2.0, 4.000001]], 2).expect("nearly singular is fine");
        check(vec![vec![0.0, 3.0], vec![-2.0, 0.0]], 2).expect("permuted scaled identity");
    }

    #[test]
    fn rank_matches_numpy_rule() {
        assert_eq!(matrix_rank(&[vec![1.0, 0.0], vec![0.0, 1e-300]]), 1);
        assert_eq!(matrix_rank(&[vec![1e200, 0.0], vec![0.0, 1e200]]), 2);
        let a = vec![
            vec![1.0, 2.0, 3.0],
            vec![4.0, 5.0, 6.0],
            vec![7.0, 8.0, 9.0],
        ];
        assert_eq!(matrix_rank(&a), 2);
        let b = vec![
            vec![2.0, -1.0, 0.0],
            vec![-1.0, 2.0, -1.0],
            vec![0.0, -1.0, 2.0],
        ];
        assert_eq!(matrix_rank(&b), 3);
    }

    #[test]
    fn status_codes_and_messages() {
        assert_eq!(PowellStatus::Success.code(), 0);
        assert_eq!(PowellStatus::MaxFev.code(), 1);
        assert_eq!(PowellStatus::MaxIter.code(), 2);
        assert_eq!(PowellStatus::Nan.code(), 3);
        assert_eq!(PowellStatus::Nan.to_string(), "NaN result encountered.");
    }
}
