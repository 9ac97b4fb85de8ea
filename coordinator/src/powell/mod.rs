//! Powell's conjugate-direction search, a behaviour-faithful port of SciPy's
//! `scipy.optimize.minimize(method="Powell")` without bounds (SPEC section 7).
//!
//! # What is ported
//!
//! The port follows SciPy 1.17.1 (`scipy/optimize/_optimize.py`) statement by statement:
//!
//! * `_minimize_powell`: the direction set (`direc`, default identity, one direction per
//!   row), one sweep of line searches per iteration with the `fval`/`fx`/`delta`/`bigind`
//!   bookkeeping, the termination tests in SciPy's order (`2 (fx - fval) <= ftol (|fx| +
//!   |fval|) + 1e-20`, then `nfev >= maxfev`, then `nit >= maxiter`, then "both `fx` and
//!   `fval` are NaN"), the extrapolated point `2x - x1` and the `t`/`temp` test that decides
//!   whether to search along `x - x1` and put it in place of the direction of largest
//!   decrease, and the final status (maxfev first, then maxiter, then NaN, else success);
//! * `_linesearch_powell` (unbounded branch) with Brent tolerance `xtol * 100`;
//! * `bracket` (`xa = 0`, `xb = 1`, golden ratio `1.618034`, `grow_limit = 110`,
//!   `_verysmall_num = 1e-21`, at most 1000 growth steps) and the validity test whose
//!   failure SciPy recovers from in `_recover_from_bracket_error` (use the best of the three
//!   bracket points, or NaN if any is NaN);
//! * `Brent.optimize` (`_mintol = 1e-11`, `_cg = 0.3819660`, `maxiter = 500`);
//! * the evaluation counter, which refuses the evaluation that would exceed `maxfev`; when
//!   that happens inside a line search the partial line search is discarded and the search
//!   returns the point and value of the last completed one, as SciPy does.
//!
//! NaN and infinite objective values go through the same comparisons as in SciPy (any
//! comparison with NaN is false in both languages), so they take the same code paths. The
//! only SciPy exception that can occur at run time, `bracket`'s `RuntimeError` after 1000
//! growth steps, becomes [`PowellError::BracketIterationLimit`]; nothing panics.
//!
//! # Determinism and replay
//!
//! The sequence of points handed to the objective is a pure function of `x0`, the options
//! and the values the objective returned: no randomness, no clock, no parallelism, and the
//! floating-point expressions keep SciPy's operand order (no fused multiply-add). Replaying
//! a search against stored `(x, value)` pairs therefore asks for the stored points again,
//! bit for bit, in the same order; a replaying objective can check `x` against the stored
//! point and only call a worker once the stored history is exhausted. Given the same values
//! as SciPy's objective returns, the trajectory is SciPy's, bit for bit.
//!
//! # Objectives in an async world
//!
//! The objective is called synchronously, one point at a time ([`Objective`] for
//! infallible closures, [`TryObjective`] when an evaluation can fail). A caller whose
//! evaluations are remote runs the search on a blocking thread (e.g.
//! `tokio::task::spawn_blocking`) and blocks on each evaluation (e.g. a channel round trip
//! or `Handle::block_on`); an evaluation error (worker down, cancelled) returned from
//! [`TryObjective::try_evaluate`] aborts the search at once with
//! [`TryPowellError::Objective`].
//!
//! # Deliberate differences from SciPy
//!
//! * Options are validated up front ([`PowellOptions::validate`]): SciPy only warns on a
//!   rank-deficient `direc` (here an error), does not check tolerances' finiteness or
//!   `ftol >= 0`, and raises an internal exception on `maxfev = 0` or an empty `x0`.
//! * No bounds, no callback, no `disp`, no `return_all`.
//!
//! # Example
//!
//! ```
//! use coordinator::powell::{minimize_powell, PowellOptions, PowellStatus};
//!
//! let mut f = |x: &[f64]| (x[0] - 1.0).powi(2) + 10.0 * (x[1] + 2.0).powi(2);
//! let res = minimize_powell(&mut f, &[0.0, 0.0], &PowellOptions::default()).unwrap();
//! assert_eq!(res.status, PowellStatus::Success);
//! assert!((res.x[0] - 1.0).abs() < 1e-4 && (res.x[1] + 2.0).abs() < 1e-4);
//! ```

mod line;
mod objective;
mod options;

pub use objective::{Objective, TryObjective};
pub use options::{
    PowellError, PowellOptions, PowellResult, PowellStatus, TryPowellError, MSG_BRACKET_LIMIT,
    MSG_MAXFEV, MSG_MAXITER, MSG_NAN, MSG_SUCCESS,
};

use line::{linesearch_powell, Counted, Stop};
use objective::Infallible;

/// Minimises `f` from `x0` with Powell's method, as
/// `scipy.optimize.minimize(f, x0, method="Powell", options=opts)` does.
///
/// Errors: invalid options or an empty `x0` ([`PowellError::InvalidOption`],
/// [`PowellError::EmptyX0`]), or the rare bracket failure SciPy raises as an exception
/// ([`PowellError::BracketIterationLimit`]). Hitting `maxfev` or `maxiter`, or NaN values,
/// are not errors: they are reported in [`PowellResult::status`].
pub fn minimize_powell<O: Objective + ?Sized>(
    f: &mut O,
    x0: &[f64],
    opts: &PowellOptions,
) -> Result<PowellResult, PowellError> {
    match try_minimize_powell(&mut Infallible(f), x0, opts) {
        Ok(r) => Ok(r),
        Err(TryPowellError::Powell(e)) => Err(e),
        Err(TryPowellError::Objective { error, .. }) => match error {},
    }
}

/// [`minimize_powell`] for an objective whose evaluations can fail: the first evaluation
/// error aborts the search and is returned as [`TryPowellError::Objective`]. With an
/// objective that never fails the two functions make exactly the same evaluations.
pub fn try_minimize_powell<O: TryObjective + ?Sized>(
    f: &mut O,
    x0: &[f64],
    opts: &PowellOptions,
) -> Result<PowellResult, TryPowellError<O::Error>> {
    let n = x0.len();
    let resolved = opts.resolve(n)?;
    let (maxiter, maxfun) = (resolved.maxiter, resolved.maxfev);
    let direc = resolved.direc;
    let tol = opts.xtol * 100.0;
    let ftol = opts.ftol;

    let mut fcalls = Counted::new(f, maxfun);
    let x: Vec<f64> = x0.to_vec();
    // Outside SciPy's try block; cannot hit the budget because maxfev >= 1.
    let fval = match fcalls.call(&x) {
        Ok(v) => v,
        Err(stop) => return Err(fail(stop, fcalls.nfev)),
    };
    let mut st = Search {
        x1: x.clone(),
        x,
        fval,
        iter: 0,
        direc,
        tol,
        ftol,
        maxiter,
        maxfun,
    };
    loop {
        match st.iterate(&mut fcalls) {
            Ok(false) => {}
            Ok(true) | Err(Stop::MaxFev) => break,
            Err(stop) => return Err(fail(stop, fcalls.nfev)),
        }
    }

    let status = if fcalls.nfev >= maxfun {
        PowellStatus::MaxFev
    } else if st.iter >= maxiter {
        PowellStatus::MaxIter
    } else if st.fval.is_nan() || st.x.iter().any(|v| v.is_nan()) {
        PowellStatus::Nan
    } else {
        PowellStatus::Success
    };
    Ok(PowellResult {
        x: st.x,
        fun: st.fval,
        nfev: fcalls.nfev,
        nit: st.iter,
        status,
        message: status.message().to_owned(),
        direc: st.direc,
    })
}

/// The state SciPy's `_minimize_powell` keeps across iterations.
struct Search {
    x: Vec<f64>,
    fval: f64,
    /// The point at the end of the previous sweep (before its extrapolation search).
    x1: Vec<f64>,
    iter: usize,
    direc: Vec<Vec<f64>>,
    /// Brent tolerance `xtol * 100`.
    tol: f64,
    ftol: f64,
    maxiter: usize,
    maxfun: usize,
}

impl Search {
    /// One pass of SciPy's `while True: try: ... except _MaxFuncCallError: break`.
    /// `Ok(true)`: break; `Ok(false)`: go on; `Err(Stop::MaxFev)`: break (budget hit inside
    /// the pass, whose incomplete line search is discarded); other errors abort.
    fn iterate<O: TryObjective + ?Sized>(
        &mut self,
        fcalls: &mut Counted<'_, O>,
    ) -> Result<bool, Stop<O::Error>> {
        let n = self.x.len();
        let fx = self.fval;
        let mut bigind = 0usize;
        let mut delta = 0.0f64;
        for i in 0..n {
            let fx2 = self.fval;
            let lm = linesearch_powell(fcalls, &self.x, &self.direc[i], self.tol, fx2)?;
            self.fval = lm.fval;
            self.x = lm.x;
            if (fx2 - self.fval) > delta {
                delta = fx2 - self.fval;
                bigind = i;
            }
        }
        self.iter += 1;
        let fval = self.fval;
        let bnd = self.ftol * (fx.abs() + fval.abs()) + 1e-20;
        if 2.0 * (fx - fval) <= bnd {
            return Ok(true);
        }
        if fcalls.nfev >= self.maxfun {
            return Ok(true);
        }
        if self.iter >= self.maxiter {
            return Ok(true);
        }
        if fx.is_nan() && fval.is_nan() {
            // Ended up in a NaN region: bail out.
            return Ok(true);
        }
        // Extrapolated point. SciPy's `lmax = 1` when unbounded, and `min(lmax, 1) * direc1`
        // is `1 * direc1`, equal to `direc1` bit for bit.
        let direc1: Vec<f64> = self.x.iter().zip(&self.x1).map(|(a, b)| a - b).collect();
        self.x1.clone_from(&self.x);
        let x2: Vec<f64> = self.x.iter().zip(&direc1).map(|(a, d)| a + d).collect();
        let fx2 = fcalls.call(&x2)?;
        if fx > fx2 {
            let mut t = 2.0 * (fx + fx2 - 2.0 * fval);
            let mut temp = fx - fval - delta;
            t *= temp * temp;
            temp = fx - fx2;
            t -= delta * temp * temp;
            if t < 0.0 {
                let lm = linesearch_powell(fcalls, &self.x, &direc1, self.tol, fval)?;
                self.fval = lm.fval;
                self.x = lm.x;
                // np.any(direc1): NaN counts as non-zero.
                if lm.step.iter().any(|&v| v != 0.0) {
                    self.direc[bigind] = self.direc[n - 1].clone();
                    self.direc[n - 1] = lm.step;
                }
            }
        }
        Ok(false)
    }
}

fn fail<E>(stop: Stop<E>, nfev: usize) -> TryPowellError<E> {
    match stop {
        Stop::Objective(error) => TryPowellError::Objective { error, nfev },
        Stop::BracketLimit => PowellError::BracketIterationLimit { nfev }.into(),
        // Only reachable for the first evaluation, which validation (maxfev >= 1) rules out.
        Stop::MaxFev => PowellError::InvalidOption {
            field: "maxfev",
            reason: "must be at least 1".to_owned(),
        }
        .into(),
    }
}

#[cfg(test)]
mod tests;
