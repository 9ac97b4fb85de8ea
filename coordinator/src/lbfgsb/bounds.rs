//! The box: SciPy's conversion of `(lo, hi)` pairs to L-BFGS-B's `l`, `u`, `nbd`, the
//! projection of the start point, and the projected-gradient norm.

use super::blas::{fmax, fmin};
use super::options::{invalid_input, LbfgsbError};

/// Kind of bound on one variable, L-BFGS-B's `nbd`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Nbd {
    /// `0`: unbounded.
    Free,
    /// `1`: lower bound only.
    Lower,
    /// `2`: both bounds.
    Both,
    /// `3`: upper bound only.
    Upper,
}

impl Nbd {
    /// Has a lower bound (`nbd` 1 or 2).
    pub(crate) fn has_lower(self) -> bool {
        matches!(self, Nbd::Lower | Nbd::Both)
    }

    /// Has an upper bound (`nbd` 2 or 3).
    pub(crate) fn has_upper(self) -> bool {
        matches!(self, Nbd::Both | Nbd::Upper)
    }
}

/// The bounds as L-BFGS-B sees them: an infinite bound is "no bound" and its entry in `l`
/// or `u` is 0, as SciPy fills them.
#[derive(Debug, Clone)]
pub(crate) struct Bounds {
    pub(crate) l: Vec<f64>,
    pub(crate) u: Vec<f64>,
    pub(crate) nbd: Vec<Nbd>,
}

impl Bounds {
    /// Validates `(lo, hi)` pairs for `n` variables and converts them as
    /// `_minimize_lbfgsb` does. `-inf`/`+inf` mean no bound; NaN, `lo > hi`, `lo = +inf`
    /// and `hi = -inf` are errors (SciPy raises on the last three).
    pub(crate) fn new(bounds: &[(f64, f64)], n: usize) -> Result<Bounds, LbfgsbError> {
        if bounds.len() != n {
            return Err(invalid_input(
                "bounds",
                format!(
                    "must have one (lo, hi) pair per variable: {} pairs for {n} variables",
                    bounds.len()
                ),
            ));
        }
        let mut b = Bounds {
            l: vec![0.0; n],
            u: vec![0.0; n],
            nbd: vec![Nbd::Free; n],
        };
        for (i, &(lo, hi)) in bounds.iter().enumerate() {
            if lo.is_nan() || hi.is_nan() {
                return Err(invalid_input("bounds", format!("pair {i} contains NaN")));
            }
            if lo > hi {
                return Err(invalid_input(
                    "bounds",
                    format!("pair {i} has lo > hi ({lo} > {hi})"),
                ));
            }
            if lo == f64::INFINITY || hi == f64::NEG_INFINITY {
                return Err(invalid_input(
                    "bounds",
                    format!("pair {i} ({lo}, {hi}) leaves no feasible value"),
                ));
            }
            let has_lo = lo.is_finite();
            let has_hi = hi.is_finite();
            if has_lo {
                b.l[i] = lo;
            }
            if has_hi {
                b.u[i] = hi;
            }
            b.nbd[i] = match (has_lo, has_hi) {
                (false, false) => Nbd::Free,
                (true, false) => Nbd::Lower,
                (true, true) => Nbd::Both,
                (false, true) => Nbd::Upper,
            };
        }
        Ok(b)
    }
}

/// NumPy's `np.clip(x, lo, hi)`: `min(max(x, lo), hi)` with NumPy's `_NPY_MAX`/`_NPY_MIN`
/// (`a > b ? a : b`, NaN in `x` kept).
pub(crate) fn clip(x: f64, lo: f64, hi: f64) -> f64 {
    let m = if x.is_nan() || x > lo { x } else { lo };
    if m.is_nan() || m < hi {
        m
    } else {
        hi
    }
}

/// What `active` reports about the problem.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Shape {
    /// Some variable has a bound (`cnstnd`).
    pub(crate) constrained: bool,
    /// Every variable has both bounds (`boxed`).
    pub(crate) boxed: bool,
}

/// L-BFGS-B's `active`: projects `x` onto the box and initialises `iwhere` (-1 unbounded,
/// 3 fixed by `l = u`, 0 otherwise).
pub(crate) fn active(b: &Bounds, x: &mut [f64], iwhere: &mut [i32]) -> Shape {
    for (i, xi) in x.iter_mut().enumerate() {
        let nbd = b.nbd[i];
        if nbd != Nbd::Free {
            if nbd.has_lower() && *xi <= b.l[i] {
                if *xi < b.l[i] {
                    *xi = b.l[i];
                }
            } else if nbd.has_upper() && *xi >= b.u[i] && *xi > b.u[i] {
                *xi = b.u[i];
            }
        }
    }
    let mut shape = Shape {
        constrained: false,
        boxed: true,
    };
    for (i, w) in iwhere.iter_mut().enumerate() {
        let nbd = b.nbd[i];
        if nbd != Nbd::Both {
            shape.boxed = false;
        }
        if nbd == Nbd::Free {
            *w = -1;
        } else {
            shape.constrained = true;
            *w = if nbd == Nbd::Both && b.u[i] - b.l[i] <= 0.0 {
                3
            } else {
                0
            };
        }
    }
    shape
}

/// L-BFGS-B's `projgr`: the infinity norm of the projected gradient. A NaN component is
/// returned as is, as SciPy's C does.
pub(crate) fn projgr(b: &Bounds, x: &[f64], g: &[f64]) -> f64 {
    let mut norm = 0.0;
    for i in 0..x.len() {
        let mut gi = g[i];
        if gi.is_nan() {
            return gi;
        }
        let nbd = b.nbd[i];
        if nbd != Nbd::Free {
            if gi < 0.0 {
                if nbd.has_upper() {
                    gi = fmax(x[i] - b.u[i], gi);
                }
            } else if nbd.has_lower() {
                gi = fmin(x[i] - b.l[i], gi);
            }
        }
        norm = fmax(norm, gi.abs());
    }
    norm
}
