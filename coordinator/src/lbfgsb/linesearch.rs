//! The line search of L-BFGS-B: `lnsrlb` (the step bound that keeps trial points in the
//! box, the first step, the trial points) around Moré and Thuente's `dcsrch`/`dcstep`
//! (MINPACK-2), with L-BFGS-B's constants `ftol = 1e-3`, `gtol = 0.9`, `xtol = 0.1`.

use super::blas::{ddot, dnrm2, fmax, fmin};
use super::bounds::{Bounds, Nbd};

/// `dcsrch`'s `task` (its messages are not used by L-BFGS-B).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(crate) enum SearchTask {
    /// A new line search.
    #[default]
    Start,
    /// Evaluate at the new `stp`.
    Fg,
    /// The strong Wolfe conditions hold.
    Convergence,
    /// No further progress possible (rounding, `xtol`, `stpmax` or `stpmin`).
    Warning,
    /// Invalid arguments at `Start`; nothing was saved and the saved state is stale.
    Error,
}

/// The variables `dcsrch` keeps between calls (`isave`/`dsave`). They live as long as the
/// whole minimisation, as SciPy's arrays do: after an `Error` at `Start` the next call
/// resumes from the previous line search's values, exactly as the C does.
#[derive(Debug, Clone, Default)]
pub(crate) struct Dcsrch {
    brackt: bool,
    stage: i32,
    ginit: f64,
    gtest: f64,
    gx: f64,
    gy: f64,
    finit: f64,
    fx: f64,
    fy: f64,
    stx: f64,
    sty: f64,
    stmin: f64,
    stmax: f64,
    width: f64,
    width1: f64,
}

const XTRAPL: f64 = 1.1;
const XTRAPU: f64 = 4.0;

impl Dcsrch {
    /// One call of `dcsrch` with the value `f` and slope `g` at `stp`; updates `stp` and
    /// `task`.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn step(
        &mut self,
        f: f64,
        g: f64,
        stp: &mut f64,
        ftol: f64,
        gtol: f64,
        xtol: f64,
        stpmin: f64,
        stpmax: f64,
        task: &mut SearchTask,
    ) {
        if *task == SearchTask::Start {
            let bad = *stp < stpmin
                || *stp > stpmax
                || g >= 0.0
                || ftol < 0.0
                || gtol < 0.0
                || xtol < 0.0
                || stpmin < 0.0
                || stpmax < stpmin;
            if bad {
                *task = SearchTask::Error;
                return;
            }
            self.brackt = false;
            self.stage = 1;
            self.finit = f;
            self.ginit = g;
            self.gtest = ftol * self.ginit;
            self.width = stpmax - stpmin;
            self.width1 = self.width / 0.5;
            self.stx = 0.0;
            self.fx = self.finit;
            self.gx = self.ginit;
            self.sty = 0.0;
            self.fy = self.finit;
            self.gy = self.ginit;
            self.stmin = 0.0;
            self.stmax = *stp + XTRAPU * *stp;
            *task = SearchTask::Fg;
            return;
        }

        let ftest = self.finit + *stp * self.gtest;
        if self.stage == 1 && f <= ftest && g >= 0.0 {
            self.stage = 2;
        }
        // Warnings and convergence, in MINPACK-2's order (the last one that holds wins).
        if self.brackt && (*stp <= self.stmin || *stp >= self.stmax) {
            *task = SearchTask::Warning;
        }
        if self.brackt && (self.stmax - self.stmin) <= xtol * self.stmax {
            *task = SearchTask::Warning;
        }
        if *stp == stpmax && f <= ftest && g <= self.gtest {
            *task = SearchTask::Warning;
        }
        if *stp == stpmin && (f > ftest || g >= self.gtest) {
            *task = SearchTask::Warning;
        }
        if f <= ftest && g.abs() <= gtol * (-self.ginit) {
            *task = SearchTask::Convergence;
        }
        if matches!(*task, SearchTask::Warning | SearchTask::Convergence) {
            return;
        }

        // A modified function in the first stage, when the step has a lower value but
        // the sufficient decrease does not hold.
        if self.stage == 1 && f <= self.fx && f > ftest {
            let gtest = self.gtest;
            let fm = f - *stp * gtest;
            let mut fxm = self.fx - self.stx * gtest;
            let mut fym = self.fy - self.sty * gtest;
            let gm = g - gtest;
            let mut gxm = self.gx - gtest;
            let mut gym = self.gy - gtest;
            dcstep(
                &mut self.stx,
                &mut fxm,
                &mut gxm,
                &mut self.sty,
                &mut fym,
                &mut gym,
                stp,
                fm,
                gm,
                &mut self.brackt,
                self.stmin,
                self.stmax,
            );
            self.fx = fxm + self.stx * gtest;
            self.fy = fym + self.sty * gtest;
            self.gx = gxm + gtest;
            self.gy = gym + gtest;
        } else {
            dcstep(
                &mut self.stx,
                &mut self.fx,
                &mut self.gx,
                &mut self.sty,
                &mut self.fy,
                &mut self.gy,
                stp,
                f,
                g,
                &mut self.brackt,
                self.stmin,
                self.stmax,
            );
        }

        // Force a sufficient decrease of the interval.
        if self.brackt {
            if (self.sty - self.stx).abs() >= 0.66 * self.width1 {
                *stp = self.stx + 0.5 * (self.sty - self.stx);
            }
            self.width1 = self.width;
            self.width = (self.sty - self.stx).abs();
        }
        if self.brackt {
            self.stmin = fmin(self.stx, self.sty);
            self.stmax = fmax(self.stx, self.sty);
        } else {
            self.stmin = *stp + XTRAPL * (*stp - self.stx);
            self.stmax = *stp + XTRAPU * (*stp - self.stx);
        }
        *stp = fmax(*stp, stpmin);
        *stp = fmin(*stp, stpmax);
        // No further progress: take the best step so far.
        if self.brackt
            && (*stp <= self.stmin
                || *stp >= self.stmax
                || self.stmax - self.stmin <= xtol * self.stmax)
        {
            *stp = self.stx;
        }
        *task = SearchTask::Fg;
    }
}

/// MINPACK-2's `dcstep`: a safeguarded step from the interval `[stx, sty]` (best step,
/// other end) and the new trial `stp` (value `fp`, slope `dp`); updates the interval.
#[allow(clippy::too_many_arguments)]
fn dcstep(
    stx: &mut f64,
    fx: &mut f64,
    dx: &mut f64,
    sty: &mut f64,
    fy: &mut f64,
    dy: &mut f64,
    stp: &mut f64,
    fp: f64,
    dp: f64,
    brackt: &mut bool,
    stpmin: f64,
    stpmax: f64,
) {
    let sgnd = dp * (*dx / dx.abs());
    let stpf;
    if fp > *fx {
        // Higher value: the minimum is bracketed; cubic or cubic/quadratic average.
        let theta = 3.0 * (*fx - fp) / (*stp - *stx) + *dx + dp;
        let s = fmax(theta.abs(), fmax(dx.abs(), dp.abs()));
        let mut gamma = s * ((theta / s) * (theta / s) - (*dx / s) * (dp / s)).sqrt();
        if *stp < *stx {
            gamma = -gamma;
        }
        let p = (gamma - *dx) + theta;
        let q = ((gamma - *dx) + gamma) + dp;
        let r = p / q;
        let stpc = *stx + r * (*stp - *stx);
        let stpq = *stx + ((*dx / ((*fx - fp) / (*stp - *stx) + *dx)) / 2.0) * (*stp - *stx);
        stpf = if (stpc - *stx).abs() < (stpq - *stx).abs() {
            stpc
        } else {
            stpc + (stpq - stpc) / 2.0
        };
        *brackt = true;
    } else if sgnd < 0.0 {
        // Lower value, slopes of opposite sign: bracketed; cubic or secant.
        let theta = 3.0 * (*fx - fp) / (*stp - *stx) + *dx + dp;
        let s = fmax(theta.abs(), fmax(dx.abs(), dp.abs()));
        let mut gamma = s * ((theta / s) * (theta / s) - (*dx / s) * (dp / s)).sqrt();
        if *stp > *stx {
            gamma = -gamma;
        }
        let p = (gamma - dp) + theta;
        let q = ((gamma - dp) + gamma) + *dx;
        let r = p / q;
        let stpc = *stp + r * (*stx - *stp);
        let stpq = *stp + (dp / (dp - *dx)) * (*stx - *stp);
        stpf = if (stpc - *stp).abs() > (stpq - *stp).abs() {
            stpc
        } else {
            stpq
        };
        *brackt = true;
    } else if dp.abs() < dx.abs() {
        // Lower value, same sign, smaller slope: cubic if it heads the right way.
        let theta = 3.0 * (*fx - fp) / (*stp - *stx) + *dx + dp;
        let s = fmax(theta.abs(), fmax(dx.abs(), dp.abs()));
        let mut gamma = s * fmax(0.0, (theta / s) * (theta / s) - (*dx / s) * (dp / s)).sqrt();
        if *stp > *stx {
            gamma = -gamma;
        }
        let p = (gamma - dp) + theta;
        let q = (gamma + (*dx - dp)) + gamma;
        let r = p / q;
        let stpc = if r < 0.0 && gamma != 0.0 {
            *stp + r * (*stx - *stp)
        } else if *stp > *stx {
            stpmax
        } else {
            stpmin
        };
        let stpq = *stp + (dp / (dp - *dx)) * (*stx - *stp);
        if *brackt {
            let mut f = if (stpc - *stp).abs() < (stpq - *stp).abs() {
                stpc
            } else {
                stpq
            };
            if *stp > *stx {
                f = fmin(*stp + 0.66 * (*sty - *stp), f);
            } else {
                f = fmax(*stp + 0.66 * (*sty - *stp), f);
            }
            stpf = f;
        } else {
            let mut f = if (stpc - *stp).abs() > (stpq - *stp).abs() {
                stpc
            } else {
                stpq
            };
            f = fmin(stpmax, f);
            f = fmax(stpmin, f);
            stpf = f;
        }
    } else if *brackt {
        // Lower value, same sign, no smaller slope: cubic towards sty if bracketed.
        let theta = 3.0 * (fp - *fy) / (*sty - *stp) + *dy + dp;
        let s = fmax(theta.abs(), fmax(dy.abs(), dp.abs()));
        let mut gamma = s * ((theta / s) * (theta / s) - (*dy / s) * (dp / s)).sqrt();
        if *stp > *sty {
            gamma = -gamma;
        }
        let p = (gamma - dp) + theta;
        let q = ((gamma - dp) + gamma) + *dy;
        let r = p / q;
        stpf = *stp + r * (*sty - *stp);
    } else if *stp > *stx {
        stpf = stpmax;
    } else {
        stpf = stpmin;
    }

    // Update the interval.
    if fp > *fx {
        *sty = *stp;
        *fy = fp;
        *dy = dp;
    } else {
        if sgnd < 0.0 {
            *sty = *stx;
            *fy = *fx;
            *dy = *dx;
        }
        *stx = *stp;
        *fx = fp;
        *dx = dp;
    }
    *stp = stpf;
}

/// The line-search state of `lnsrlb` that outlives one call (part of `mainlb`'s saved
/// variables).
#[derive(Debug, Clone, Default)]
pub(crate) struct LineSearch {
    /// `||d||`.
    pub(crate) dnorm: f64,
    /// `d'd`.
    pub(crate) dtd: f64,
    /// The largest step keeping the trial points in the box (`1e10` when unbounded).
    pub(crate) stpmx: f64,
    /// The current step.
    pub(crate) stp: f64,
    /// `g'd` at the current trial point.
    pub(crate) gd: f64,
    /// `g'd` at the start.
    pub(crate) gdold: f64,
    /// Trial points evaluated in this line search.
    pub(crate) ifun: i64,
    /// `ifun - 1` once a trial point was requested.
    pub(crate) iback: i64,
    /// `dcsrch`'s task.
    pub(crate) task: SearchTask,
    /// `dcsrch`'s saved variables.
    pub(crate) csrch: Dcsrch,
}

/// What one entry into `lnsrlb` asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum LsOutcome {
    /// `x` holds a new trial point to evaluate (`task = FG_LNSRCH`).
    Evaluate,
    /// The search is over; `x`, `g` are the new iterate (`task = NEW_X`).
    Done,
    /// The direction is not a descent direction (`info = -4`).
    NotDescent,
}

/// The arrays `lnsrlb` reads and writes.
pub(crate) struct LsArrays<'a> {
    pub(crate) x: &'a mut [f64],
    pub(crate) g: &'a [f64],
    pub(crate) d: &'a [f64],
    pub(crate) r: &'a mut [f64],
    pub(crate) t: &'a mut [f64],
    pub(crate) z: &'a [f64],
}

impl LineSearch {
    /// The first part of `lnsrlb` (entered with a new direction `d`): the norm of `d`,
    /// the step bound `stpmx`, the first step, and saving `x`, `g`, `f` into `t`, `r`,
    /// `fold`. Returns `fold`.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn start(
        &mut self,
        b: &Bounds,
        arr: &mut LsArrays<'_>,
        f: f64,
        iter: u64,
        boxed: bool,
        cnstnd: bool,
    ) -> f64 {
        let d = arr.d;
        let x = &*arr.x;
        self.dnorm = dnrm2(d);
        self.dtd = self.dnorm * self.dnorm;
        self.stpmx = 1.0e10;
        if cnstnd {
            if iter == 0 {
                self.stpmx = 1.0;
            } else {
                for i in 0..x.len() {
                    let a1 = d[i];
                    let nbd = b.nbd[i];
                    if nbd != Nbd::Free {
                        if a1 < 0.0 && nbd.has_lower() {
                            let a2 = b.l[i] - x[i];
                            if a2 >= 0.0 {
                                self.stpmx = 0.0;
                            } else if a1 * self.stpmx < a2 {
                                self.stpmx = a2 / a1;
                            }
                        } else if a1 > 0.0 && nbd.has_upper() {
                            let a2 = b.u[i] - x[i];
                            if a2 <= 0.0 {
                                self.stpmx = 0.0;
                            } else if a1 * self.stpmx > a2 {
                                self.stpmx = a2 / a1;
                            }
                        }
                    }
                }
            }
        }
        self.stp = if iter == 0 && !boxed {
            fmin(1.0 / self.dnorm, self.stpmx)
        } else {
            1.0
        };
        arr.t.copy_from_slice(x);
        arr.r.copy_from_slice(arr.g);
        self.ifun = 0;
        self.iback = 0;
        self.task = SearchTask::Start;
        f
    }

    /// The rest of `lnsrlb` (entered on every call): the slope, one `dcsrch` step and the
    /// next trial point `x = t + stp d` (clamped to the box; `z` itself when `stp = 1`).
    pub(crate) fn advance(&mut self, b: &Bounds, arr: &mut LsArrays<'_>, f: f64) -> LsOutcome {
        self.gd = ddot(arr.g, arr.d);
        if self.ifun == 0 {
            self.gdold = self.gd;
            if self.gd >= 0.0 {
                return LsOutcome::NotDescent;
            }
        }
        let mut task = self.task;
        self.csrch.step(
            f,
            self.gd,
            &mut self.stp,
            1e-3,
            0.9,
            0.1,
            0.0,
            self.stpmx,
            &mut task,
        );
        self.task = task;
        if task != SearchTask::Convergence && task != SearchTask::Warning {
            self.ifun += 1;
            self.iback = self.ifun - 1;
            if self.stp == 1.0 {
                arr.x.copy_from_slice(arr.z);
            } else {
                for i in 0..arr.x.len() {
                    let mut xi = self.stp * arr.d[i] + arr.t[i];
                    let nbd = b.nbd[i];
                    if nbd.has_lower() {
                        xi = fmax(xi, b.l[i]);
                    }
                    if nbd.has_upper() {
                        xi = fmin(xi, b.u[i]);
                    }
                    arr.x[i] = xi;
                }
            }
            LsOutcome::Evaluate
        } else {
            LsOutcome::Done
        }
    }
}
