//! The driver: L-BFGS-B's `mainlb` with SciPy's Python loop around it
//! (`_minimize_lbfgsb`), as one direct loop instead of reverse communication.
//!
//! SciPy calls `setulb` repeatedly; each call runs `mainlb` until it needs `f, g` at a new
//! `x` (`FG`) or finishes an iteration (`NEW_X`), where Python counts the iteration and
//! checks `maxiter` and `maxfun`. Here the evaluation happens where `mainlb` returns with
//! `FG`, and the checks where it returns with `NEW_X`; the order of every test and update
//! is SciPy's. Two details of the Python side matter for the results and are kept:
//!
//! * evaluations go through `ScalarFunction`'s memory of the last evaluated point: a
//!   request for that same point (elementwise `==`) is answered without a call and is not
//!   counted;
//! * `f` is handed to `setulb` by value, so `mainlb`'s restoring of `f` after a failed line
//!   search is invisible to Python: the reported `fun` is always the last evaluated value.

use super::bfgs::{formt, matupd, Dims, Ring, Store};
use super::blas::{dnrm2, dscal, fmax};
use super::bounds::{active, clip, projgr, Bounds};
use super::cauchy::{cauchy, CauchyArrays, CauchyWork, Model};
use super::linesearch::{LineSearch, LsArrays, LsOutcome};
use super::objective::TryGradObjective;
use super::options::{
    invalid_input, invalid_option, LbfgsbError, LbfgsbOptions, LbfgsbResult, LbfgsbStatus,
    TryLbfgsbError, MSG_ABNORMAL, MSG_CONV_F, MSG_CONV_GRAD, MSG_MAXFUN, MSG_MAXITER,
};
use super::subspace::{cmprlb, formk, freev, subsm, FreeSet, Memory};

/// The machine epsilon of L-BFGS-B's C (`epsmach`) and NumPy's `finfo(float).eps`.
const EPS: f64 = f64::EPSILON;

/// How `mainlb` ended (`task`, `task_msg`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum End {
    ConvGrad,
    ConvF,
    MaxIter,
    MaxFun,
    Abnormal,
}

/// SciPy's `ScalarFunction` memory in front of the objective: evaluates at a point unless
/// it is the last point evaluated, and counts the calls.
struct Evaluator<'a, O: ?Sized> {
    f: &'a mut O,
    n: usize,
    nfev: u64,
    x: Vec<f64>,
    fx: f64,
    gx: Vec<f64>,
}

impl<'a, O: TryGradObjective + ?Sized> Evaluator<'a, O> {
    /// The initial evaluation (`ScalarFunction.__init__`), always made.
    fn first(f: &'a mut O, x: &[f64]) -> Result<Self, TryLbfgsbError<O::Error>> {
        let mut ev = Evaluator {
            f,
            n: x.len(),
            nfev: 0,
            x: x.to_vec(),
            fx: 0.0,
            gx: Vec::new(),
        };
        ev.call(x)?;
        Ok(ev)
    }

    /// `fun_and_grad(x)`: the memorised pair when `x` equals the last evaluated point.
    fn at(&mut self, x: &[f64]) -> Result<(), TryLbfgsbError<O::Error>> {
        if x.iter().zip(&self.x).all(|(a, b)| a == b) {
            return Ok(());
        }
        self.call(x)
    }

    fn call(&mut self, x: &[f64]) -> Result<(), TryLbfgsbError<O::Error>> {
        self.nfev += 1;
        let (fx, gx) = self
            .f
            .try_evaluate(x)
            .map_err(|error| TryLbfgsbError::Objective {
                error,
                nfev: self.nfev,
            })?;
        if gx.len() != self.n {
            return Err(TryLbfgsbError::Lbfgsb(LbfgsbError::GradientLength {
                expected: self.n,
                got: gx.len(),
                nfev: self.nfev,
            }));
        }
        self.x.copy_from_slice(x);
        self.fx = fx;
        self.gx = gx;
        Ok(())
    }
}

/// A zero-filled workspace of `len` doubles, or an error naming `maxcor` when it cannot
/// be allocated.
fn zeros(len: Option<usize>) -> Result<Vec<f64>, LbfgsbError> {
    let too_large = || invalid_option("maxcor", "the workspace it needs is too large");
    let len = len.ok_or_else(too_large)?;
    let mut v = Vec::new();
    v.try_reserve_exact(len).map_err(|_| too_large())?;
    v.resize(len, 0.0);
    Ok(v)
}

/// Runs the search; see [`super::try_minimize_lbfgsb`].
pub(crate) fn run<O: TryGradObjective + ?Sized>(
    obj: &mut O,
    x0: &[f64],
    bounds: &[(f64, f64)],
    opts: &LbfgsbOptions,
) -> Result<LbfgsbResult, TryLbfgsbError<O::Error>> {
    opts.validate()?;
    let n = x0.len();
    if n == 0 {
        return Err(invalid_input("x0", "must have at least one coordinate").into());
    }
    let b = Bounds::new(bounds, n)?;
    // np.clip(x0, lo, hi) with SciPy's infinite bounds.
    let mut x: Vec<f64> = x0
        .iter()
        .zip(bounds)
        .map(|(&v, &(lo, hi))| clip(v, lo, hi))
        .collect();
    if let Some(i) = x.iter().position(|v| !v.is_finite()) {
        return Err(invalid_input(
            "x0",
            format!("entry {i} is {} and no finite bound clips it", x0[i]),
        )
        .into());
    }
    let m = opts.maxcor;
    let mn = m.checked_mul(n);
    let mm = m.checked_mul(m);
    let mm4 = mm.and_then(|v| v.checked_mul(4));
    let mut ws = zeros(mn)?;
    let mut wy = zeros(mn)?;
    let mut sy = zeros(mm)?;
    let mut ss = zeros(mm)?;
    let mut wt = zeros(mm)?;
    let mut wn = zeros(mm4)?;
    let mut snd = zeros(mm4)?;
    let mut wa = zeros(m.checked_mul(8))?;
    let mut z = vec![0.0; n];
    let mut r = vec![0.0; n];
    let mut d = vec![0.0; n];
    let mut t = vec![0.0; n];
    let mut xp = vec![0.0; n];
    let mut index = vec![0usize; n];
    let mut iwhere = vec![0i32; n];
    let mut indx2 = vec![0usize; n];

    let factr = opts.ftol / EPS;
    let tol = factr * EPS;
    let pgtol = opts.gtol;
    let maxls = i64::try_from(opts.maxls).unwrap_or(i64::MAX);
    let dims = Dims { n, m };

    // ScalarFunction evaluates at the clipped x0 when it is built.
    let mut ev = Evaluator::first(obj, &x)?;
    let mut nit: u64 = 0;

    // mainlb's saved variables.
    let mut ring = Ring::default();
    let mut theta = 1.0;
    let mut iupdat: usize = 0;
    let mut updatd = false;
    let mut iter: u64 = 0;
    let mut fs = FreeSet {
        nfree: n,
        nenter: 0,
        ileave: 0,
        wrk: false,
    };
    let mut fold;
    let mut ls = LineSearch::default();

    // START: project x0 (already clipped) and classify the variables.
    let shape = active(&b, &mut x, &mut iwhere);
    let (cnstnd, boxed) = (shape.constrained, shape.boxed);

    // FG_START: f and g at x0 (from ScalarFunction's memory).
    ev.at(&x)?;
    let mut f = ev.fx;
    let mut g = ev.gx.clone();
    let mut sbgnrm = projgr(&b, &x, &g);

    let end = 'run: {
        if sbgnrm <= pgtol {
            break 'run End::ConvGrad;
        }
        'iteration: loop {
            // LINE222: the generalized Cauchy point and the free set.
            if !cnstnd && ring.col > 0 {
                z.copy_from_slice(&x);
                fs.wrk = updatd;
            } else {
                let (p, rest) = wa.split_at_mut(2 * m);
                let (c, rest) = rest.split_at_mut(2 * m);
                let (wbp, v) = rest.split_at_mut(2 * m);
                let ok = cauchy(
                    &b,
                    &x,
                    &g,
                    CauchyArrays {
                        iorder: &mut indx2,
                        iwhere: &mut iwhere,
                        t: &mut t,
                        d: &mut d,
                        xcp: &mut z,
                    },
                    &Model {
                        m,
                        ws: &ws,
                        wy: &wy,
                        sy: &sy,
                        wt: &wt,
                        theta,
                        col: ring.col,
                        head: ring.head,
                    },
                    CauchyWork { p, c, wbp, v },
                    sbgnrm,
                );
                if ok.is_none() {
                    // Singular triangular system: refresh the memory.
                    reset(&mut ring, &mut theta, &mut iupdat, &mut updatd);
                    continue 'iteration;
                }
                fs = freev(
                    fs.nfree, &mut index, &mut indx2, &iwhere, updatd, cnstnd, iter,
                );
            }

            // LINE333: subspace minimisation unless no variable is free or B = theta I.
            if fs.nfree != 0 && ring.col != 0 {
                let mem = Memory {
                    n,
                    m,
                    ws: &ws,
                    wy: &wy,
                    sy: &sy,
                    wt: &wt,
                    theta,
                    col: ring.col,
                    head: ring.head,
                };
                if fs.wrk
                    && !formk(
                        &mem, fs.nfree, &index, &fs, &indx2, iupdat, updatd, &mut wn, &mut snd,
                    )
                {
                    reset(&mut ring, &mut theta, &mut iupdat, &mut updatd);
                    continue 'iteration;
                }
                let (p, rest) = wa.split_at_mut(2 * m);
                let c = &rest[..2 * m];
                let ok = cmprlb(&mem, &x, &g, &z, &mut r, c, p, &index, fs.nfree, cnstnd)
                    && subsm(
                        &mem, fs.nfree, &index, &b, &mut z, &mut r, &mut xp, &x, &g, p, &wn,
                    );
                if !ok {
                    reset(&mut ring, &mut theta, &mut iupdat, &mut updatd);
                    continue 'iteration;
                }
            }

            // LINE555: the search direction and the line search.
            for i in 0..n {
                d[i] = z[i] - x[i];
            }
            fold = ls.start(
                &b,
                &mut LsArrays {
                    x: &mut x,
                    g: &g,
                    d: &d,
                    r: &mut r,
                    t: &mut t,
                    z: &z,
                },
                f,
                iter,
                boxed,
                cnstnd,
            );
            loop {
                // LINE666.
                let outcome = ls.advance(
                    &b,
                    &mut LsArrays {
                        x: &mut x,
                        g: &g,
                        d: &d,
                        r: &mut r,
                        t: &mut t,
                        z: &z,
                    },
                    f,
                );
                let not_descent = outcome == LsOutcome::NotDescent;
                if not_descent || ls.iback >= maxls {
                    // Restore the iterate the line search started from.
                    x.copy_from_slice(&t);
                    g.copy_from_slice(&r);
                    f = fold;
                    // (mainlb also corrects its evaluation counters here; they are only
                    // diagnostics and SciPy reports its own count.)
                    if ring.col == 0 {
                        break 'run End::Abnormal;
                    }
                    reset(&mut ring, &mut theta, &mut iupdat, &mut updatd);
                    continue 'iteration;
                }
                if outcome == LsOutcome::Evaluate {
                    // FG_LNSRCH: Python evaluates and calls setulb again with the new f.
                    ev.at(&x)?;
                    f = ev.fx;
                    g.copy_from_slice(&ev.gx);
                    continue;
                }
                // NEW_X.
                iter += 1;
                sbgnrm = projgr(&b, &x, &g);
                break;
            }

            // Python's loop at NEW_X.
            nit += 1;
            if nit >= opts.maxiter {
                break 'run End::MaxIter;
            }
            if ev.nfev > opts.maxfun {
                break 'run End::MaxFun;
            }
            f = ev.fx;

            // LINE777: termination tests.
            if sbgnrm <= pgtol {
                break 'run End::ConvGrad;
            }
            let ddum = fmax(fmax(fold.abs(), f.abs()), 1.0);
            if fold - f <= tol * ddum {
                break 'run End::ConvF;
            }

            // The correction pair: d = s (x_new - x_old), r = y (g_new - g_old).
            for i in 0..n {
                r[i] = g[i] - r[i];
            }
            let rnorm = dnrm2(&r);
            let rr = rnorm * rnorm;
            let (dr, ddum) = if ls.stp == 1.0 {
                (ls.gd - ls.gdold, -ls.gdold)
            } else {
                let dr = (ls.gd - ls.gdold) * ls.stp;
                dscal(ls.stp, &mut d);
                (dr, -ls.gdold * ls.stp)
            };
            if dr <= EPS * ddum {
                // Skip the update: the curvature condition failed numerically.
                updatd = false;
                continue 'iteration;
            }
            updatd = true;
            iupdat += 1;
            theta = matupd(
                dims,
                Store {
                    ws: &mut ws,
                    wy: &mut wy,
                    sy: &mut sy,
                    ss: &mut ss,
                },
                &d,
                &r,
                &mut ring,
                iupdat,
                rr,
                dr,
                ls.stp,
                ls.dtd,
            );
            if !formt(m, &mut wt, &sy, &ss, ring.col, theta) {
                reset(&mut ring, &mut theta, &mut iupdat, &mut updatd);
                continue 'iteration;
            }
        }
    };
    let message = match end {
        End::ConvGrad => MSG_CONV_GRAD,
        End::ConvF => MSG_CONV_F,
        End::MaxIter => MSG_MAXITER,
        End::MaxFun => MSG_MAXFUN,
        End::Abnormal => MSG_ABNORMAL,
    };
    let status = if matches!(end, End::ConvGrad | End::ConvF) {
        LbfgsbStatus::Converged
    } else if ev.nfev > opts.maxfun || nit >= opts.maxiter {
        LbfgsbStatus::Limit
    } else {
        LbfgsbStatus::Abnormal
    };
    Ok(LbfgsbResult {
        x,
        fun: ev.fx,
        jac: g,
        nfev: ev.nfev,
        njev: ev.nfev,
        nit,
        status,
        message: message.to_owned(),
    })
}

/// Forgets all correction pairs (after a singular or indefinite system, or a failed
/// line search with pairs stored), as `mainlb` does before restarting the iteration.
fn reset(ring: &mut Ring, theta: &mut f64, iupdat: &mut usize, updatd: &mut bool) {
    ring.col = 0;
    ring.head = 0;
    *theta = 1.0;
    *iupdat = 0;
    *updatd = false;
}
