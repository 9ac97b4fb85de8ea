//! L-BFGS-B, a behaviour-faithful port of SciPy's
//! `scipy.optimize.minimize(fun, x0, jac=True, method="L-BFGS-B", bounds=...)`.
//!
//! # What is ported
//!
//! The port follows SciPy 1.17.1: the C translation of L-BFGS-B 3.0
//! (`scipy/optimize/__lbfgsb.c`, Zhu, Byrd, Lu, Nocedal; Morales and Nocedal's 2011
//! subspace step) and its Python driver (`_minimize_lbfgsb` in `_lbfgsb_py.py`),
//! routine by routine and statement by statement:
//!
//! * the box (`bounds.rs`): `lo`/`hi` pairs with infinite ends meaning "no bound", the
//!   start point clipped into the box as `np.clip` does, `active` and `projgr`;
//! * the generalized Cauchy point (`cauchy.rs`: `cauchy`, `hpsolb`);
//! * the subspace minimisation (`subspace.rs`: `freev`, `formk`, `cmprlb`, `subsm`);
//! * the compact limited-memory matrix (`bfgs.rs`: `matupd`, `formt`, `bmv`);
//! * the line search (`linesearch.rs`: `lnsrlb` around Moré–Thuente's `dcsrch`/`dcstep`);
//! * `mainlb`'s loop with its restarts (memory refreshed after a singular system or a
//!   failed line search), SciPy's stops (checked after each iteration: `maxiter` first,
//!   then `maxfun`), `factr = ftol / eps`, `pgtol = gtol`, SciPy's messages and `status`
//!   0/1/2, and SciPy's counting of evaluations (`driver.rs`).
//!
//! The BLAS and LAPACK routines L-BFGS-B calls are computed in the order of the OpenBLAS
//! kernels SciPy's wheels run on x86-64 with AVX2/AVX-512 (`blas.rs`, with the x87
//! extended-precision `dnrm2` in `x87.rs`), fused multiply-adds included where those
//! kernels fuse. With the objective values and gradients SciPy sees, the port asks for
//! SciPy's points bit for bit on such a machine (the `lbfgsb_scipy` integration test
//! checks this) as long as `maxcor <= 32` and `n <= 10000`, beyond which OpenBLAS blocks
//! or threads differently; on other machines SciPy itself rounds differently, the port
//! does not.
//!
//! # Determinism and replay
//!
//! The sequence of points handed to the objective is a pure function of `x0`, the bounds,
//! the options and the values and gradients the objective returned: no randomness, no
//! clock, no threads, and every floating-point operation is fixed (the fused
//! multiply-adds are [`f64::mul_add`], correctly rounded on every platform; the x87
//! arithmetic is emulated with integers). Replaying a search against stored
//! `(x, f, g)` triples therefore asks for the stored points again, bit for bit and in the
//! same order, on any machine; a replaying objective can compare `x` with the stored point
//! and only call a worker once the stored history is exhausted. The coordinator relies on
//! this to resume a search after a restart. (The sign and payload of a NaN coordinate,
//! which only arises from NaN values or gradients, are not part of this contract.)
//!
//! # Evaluations
//!
//! One call of the objective gives the value and the gradient. As in SciPy, a request for
//! the point evaluated last (elementwise equal) is answered from memory and not counted;
//! `nfev` and `njev` are SciPy's counts and are always equal. NaN and infinite values
//! and gradients go through the same comparisons as in SciPy, so they take SciPy's paths
//! (typically a restart, then `ABNORMAL`); nothing panics. After an `ABNORMAL` stop SciPy
//! reports the restored `x` and `jac` but the last evaluated `fun`; so does the port
//! ([`LbfgsbResult::fun`]). An evaluation error of a [`TryGradObjective`] aborts the
//! search at once with [`TryLbfgsbError::Objective`].
//!
//! # Deliberate differences from SciPy
//!
//! * Inputs are validated up front ([`LbfgsbOptions::validate`], [`LbfgsbError`]): SciPy
//!   accepts a negative `gtol`, NaN tolerances and a NaN or unbounded-infinite `x0`;
//!   bounds must have one pair per variable, no NaN, `lo <= hi`, `lo < +inf`, `hi > -inf`.
//! * One call per evaluation: with `jac=True` SciPy's `MemoizeJac` calls the function a
//!   second time for the gradient when `x` contains NaN (counting one evaluation).
//! * No callback, no `hess_inv`, no finite-difference gradients.
//!
//! # Example
//!
//! ```
//! use coordinator::lbfgsb::{minimize_lbfgsb, LbfgsbOptions, LbfgsbStatus};
//!
//! // (x0 - 1)^2 + 10 (x1 + 2)^2 with x1 kept in [-1, 3]: the bound x1 = -1 is active.
//! let mut f = |x: &[f64]| {
//!     let (a, b) = (x[0] - 1.0, x[1] + 2.0);
//!     (a * a + 10.0 * b * b, vec![2.0 * a, 20.0 * b])
//! };
//! let bounds = [(-5.0, 5.0), (-1.0, 3.0)];
//! let res = minimize_lbfgsb(&mut f, &[0.0, 0.0], &bounds, &LbfgsbOptions::default()).unwrap();
//! assert_eq!(res.status, LbfgsbStatus::Converged);
//! assert!((res.x[0] - 1.0).abs() < 1e-6 && res.x[1] == -1.0);
//! ```

mod bfgs;
mod blas;
mod bounds;
mod cauchy;
mod driver;
mod linesearch;
mod objective;
mod options;
mod subspace;
#[cfg(test)]
mod tests;
mod x87;

pub use objective::{GradObjective, TryGradObjective};
pub use options::{
    LbfgsbError, LbfgsbOptions, LbfgsbResult, LbfgsbStatus, TryLbfgsbError, MSG_ABNORMAL,
    MSG_CONV_F, MSG_CONV_GRAD, MSG_MAXFUN, MSG_MAXITER,
};

use objective::Infallible;

/// Minimises `f` from `x0` within `bounds` (one `(lo, hi)` pair per variable) with
/// L-BFGS-B, as `scipy.optimize.minimize(f, x0, jac=True, method="L-BFGS-B",
/// bounds=bounds, options=opts)` does; `x0` is first clipped into the bounds.
///
/// Errors: invalid options, bounds or `x0`, or a gradient of the wrong length
/// ([`LbfgsbError`]). Hitting `maxiter` or `maxfun`, an abnormal line search, NaN values:
/// these are not errors, they are reported in [`LbfgsbResult::status`] and
/// [`LbfgsbResult::message`].
pub fn minimize_lbfgsb<O: GradObjective + ?Sized>(
    f: &mut O,
    x0: &[f64],
    bounds: &[(f64, f64)],
    opts: &LbfgsbOptions,
) -> Result<LbfgsbResult, LbfgsbError> {
    match try_minimize_lbfgsb(&mut Infallible(f), x0, bounds, opts) {
        Ok(r) => Ok(r),
        Err(TryLbfgsbError::Lbfgsb(e)) => Err(e),
        Err(TryLbfgsbError::Objective { error, .. }) => match error {},
    }
}

/// [`minimize_lbfgsb`] for an objective whose evaluations can fail: the first evaluation
/// error aborts the search and is returned as [`TryLbfgsbError::Objective`]. With an
/// objective that never fails the two functions make exactly the same evaluations.
pub fn try_minimize_lbfgsb<O: TryGradObjective + ?Sized>(
    f: &mut O,
    x0: &[f64],
    bounds: &[(f64, f64)],
    opts: &LbfgsbOptions,
) -> Result<LbfgsbResult, TryLbfgsbError<O::Error>> {
    driver::run(f, x0, bounds, opts)
}
