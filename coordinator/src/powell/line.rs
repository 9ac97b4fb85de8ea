//! One-dimensional machinery, ported statement by statement from SciPy 1.17
//! (`scipy/optimize/_optimize.py`): the evaluation counter
//! `_wrap_scalar_function_maxfun_validation`, `bracket`, `Brent.optimize`,
//! `_recover_from_bracket_error` + `_minimize_scalar_brent`, and the unbounded branch of
//! `_linesearch_powell`.
//!
//! Every floating-point expression keeps SciPy's operand order (Python evaluates left to
//! right and NumPy's element-wise `p + alpha * xi` is one multiply then one add per
//! element, no fused multiply-add), so for the same objective values the evaluated points
//! are bit-identical to SciPy's.

use super::objective::TryObjective;

/// Why a line search did not return normally (SciPy: an exception).
#[derive(Debug)]
pub(crate) enum Stop<E> {
    /// The evaluation budget is used up (`_MaxFuncCallError`).
    MaxFev,
    /// `bracket` made more than 1000 growth steps (`RuntimeError`).
    BracketLimit,
    /// The objective failed.
    Objective(E),
}

/// Counts evaluations and refuses the one that would exceed `maxfev`, like SciPy's
/// `function_wrapper` (which raises *before* calling, so `nfev <= maxfev` always).
pub(crate) struct Counted<'a, O: ?Sized> {
    f: &'a mut O,
    pub(crate) nfev: usize,
    maxfev: usize,
}

impl<'a, O: TryObjective + ?Sized> Counted<'a, O> {
    pub(crate) fn new(f: &'a mut O, maxfev: usize) -> Self {
        Self { f, nfev: 0, maxfev }
    }

    /// One evaluation of the objective at `x`.
    pub(crate) fn call(&mut self, x: &[f64]) -> Result<f64, Stop<O::Error>> {
        if self.nfev >= self.maxfev {
            return Err(Stop::MaxFev);
        }
        self.nfev += 1;
        self.f.try_evaluate(x).map_err(Stop::Objective)
    }
}

/// Three points and their values as returned by `bracket`, with SciPy's validity verdict.
#[derive(Debug, Clone, Copy)]
struct Bracket {
    xa: f64,
    xb: f64,
    xc: f64,
    fa: f64,
    fb: f64,
    fc: f64,
    /// SciPy's `cond1 and cond2 and cond3`; `false` is a `BracketError`.
    valid: bool,
}

/// SciPy's `bracket(func, xa=0.0, xb=1.0, grow_limit=110.0, maxiter=1000)`.
fn bracket<E>(f: &mut impl FnMut(f64) -> Result<f64, Stop<E>>) -> Result<Bracket, Stop<E>> {
    const GOLD: f64 = 1.618034;
    const VERYSMALL_NUM: f64 = 1e-21;
    const GROW_LIMIT: f64 = 110.0;
    const MAXITER: usize = 1000;

    let mut xa = 0.0f64;
    let mut xb = 1.0f64;
    let mut fa = f(xa)?;
    let mut fb = f(xb)?;
    if fa < fb {
        std::mem::swap(&mut xa, &mut xb);
        std::mem::swap(&mut fa, &mut fb);
    }
    let mut xc = xb + GOLD * (xb - xa);
    let mut fc = f(xc)?;
    let mut iter = 0usize;
    while fc < fb {
        let tmp1 = (xb - xa) * (fb - fc);
        let tmp2 = (xb - xc) * (fb - fa);
        let val = tmp2 - tmp1;
        let denom = if val.abs() < VERYSMALL_NUM {
            2.0 * VERYSMALL_NUM
        } else {
            2.0 * val
        };
        let mut w = xb - ((xb - xc) * tmp2 - (xb - xa) * tmp1) / denom;
        let wlim = xb + GROW_LIMIT * (xc - xb);
        if iter > MAXITER {
            return Err(Stop::BracketLimit);
        }
        iter += 1;
        let fw;
        if (w - xc) * (xb - w) > 0.0 {
            let fw1 = f(w)?;
            if fw1 < fc {
                xa = xb;
                xb = w;
                fa = fb;
                fb = fw1;
                break;
            } else if fw1 > fb {
                xc = w;
                fc = fw1;
                break;
            }
            w = xc + GOLD * (xc - xb);
            fw = f(w)?;
        } else if (w - wlim) * (wlim - xc) >= 0.0 {
            w = wlim;
            fw = f(w)?;
        } else if (w - wlim) * (xc - w) > 0.0 {
            let fw1 = f(w)?;
            if fw1 < fc {
                xb = xc;
                xc = w;
                w = xc + GOLD * (xc - xb);
                fb = fc;
                fc = fw1;
                fw = f(w)?;
            } else {
                fw = fw1;
            }
        } else {
            w = xc + GOLD * (xc - xb);
            fw = f(w)?;
        }
        xa = xb;
        xb = xc;
        xc = w;
        fa = fb;
        fb = fc;
        fc = fw;
    }
    let cond1 = (fb < fc && fb <= fa) || (fb < fa && fb <= fc);
    let cond2 = (xa < xb && xb < xc) || (xc < xb && xb < xa);
    let cond3 = xa.is_finite() && xb.is_finite() && xc.is_finite();
    Ok(Bracket {
        xa,
        xb,
        xc,
        fa,
        fb,
        fc,
        valid: cond1 && cond2 && cond3,
    })
}

/// SciPy's `Brent.optimize` on a valid bracket: returns `(xmin, fval)`.
fn brent_optimize<E>(
    f: &mut impl FnMut(f64) -> Result<f64, Stop<E>>,
    br: &Bracket,
    tol: f64,
) -> Result<(f64, f64), Stop<E>> {
    const MINTOL: f64 = 1.0e-11;
    const CG: f64 = 0.3819660;
    const MAXITER: usize = 500;

    let (xa, xb, xc, fb) = (br.xa, br.xb, br.xc, br.fb);
    let (mut x, mut w, mut v) = (xb, xb, xb);
    let (mut fw, mut fv, mut fx) = (fb, fb, fb);
    let (mut a, mut b) = if xa < xc { (xa, xc) } else { (xc, xa) };
    let mut deltax = 0.0f64;
    // SciPy leaves `rat` unbound until the first golden-section step; the parabolic branch
    // that reads it cannot run first because `|deltax| = 0 <= tol1` (tol1 > 0 for the finite
    // `x` a valid bracket guarantees). The initial value here is therefore never read.
    let mut rat = 0.0f64;
    let mut iter = 0usize;
    while iter < MAXITER {
        let tol1 = tol * x.abs() + MINTOL;
        let tol2 = 2.0 * tol1;
        let xmid = 0.5 * (a + b);
        if (x - xmid).abs() < (tol2 - 0.5 * (b - a)) {
            break;
        }
        if deltax.abs() <= tol1 {
            deltax = if x >= xmid { a - x } else { b - x };
            rat = CG * deltax;
        } else {
            let tmp1 = (x - w) * (fx - fv);
            let mut tmp2 = (x - v) * (fx - fw);
            let mut p = (x - v) * tmp2 - (x - w) * tmp1;
            tmp2 = 2.0 * (tmp2 - tmp1);
            if tmp2 > 0.0 {
                p = -p;
            }
            tmp2 = tmp2.abs();
            let dx_temp = deltax;
            deltax = rat;
            if (p > tmp2 * (a - x))
                && (p < tmp2 * (b - x))
                && (p.abs() < (0.5 * tmp2 * dx_temp).abs())
            {
                rat = p * 1.0 / tmp2;
                let u = x + rat;
                if (u - a) < tol2 || (b - u) < tol2 {
                    rat = if xmid - x >= 0.0 { tol1 } else { -tol1 };
                }
            } else {
                deltax = if x >= xmid { a - x } else { b - x };
                rat = CG * deltax;
            }
        }
        let u = if rat.abs() < tol1 {
            if rat >= 0.0 {
                x + tol1
            } else {
                x - tol1
            }
        } else {
            x + rat
        };
        let fu = f(u)?;
        if fu > fx {
            if u < x {
                a = u;
            } else {
                b = u;
            }
            if (fu <= fw) || (w == x) {
                v = w;
                w = u;
                fv = fw;
                fw = fu;
            } else if (fu <= fv) || (v == x) || (v == w) {
                v = u;
                fv = fu;
            }
        } else {
            if u >= x {
                a = x;
            } else {
                b = x;
            }
            v = w;
            w = x;
            x = u;
            fv = fw;
            fw = fx;
            fx = fu;
        }
        iter += 1;
    }
    Ok((x, fx))
}

/// SciPy's `_recover_from_bracket_error(_minimize_scalar_brent, f, None, (), xtol=tol)`:
/// `(x, fun)` of the scalar minimisation, from Brent on a valid bracket, else from the best
/// bracket point (NaN, NaN if any bracket point or value is NaN).
fn minimize_scalar_brent<E>(
    f: &mut impl FnMut(f64) -> Result<f64, Stop<E>>,
    tol: f64,
) -> Result<(f64, f64), Stop<E>> {
    let br = bracket(f)?;
    if br.valid {
        return brent_optimize(f, &br, tol);
    }
    let xs = [br.xa, br.xb, br.xc];
    let fs = [br.fa, br.fb, br.fc];
    if xs.iter().chain(fs.iter()).any(|v| v.is_nan()) {
        return Ok((f64::NAN, f64::NAN));
    }
    // np.argmin: first index of the minimum (no NaN here).
    let mut imin = 0;
    for i in 1..3 {
        if fs[i] < fs[imin] {
            imin = i;
        }
    }
    Ok((xs[imin], fs[imin]))
}

/// What `_linesearch_powell` returns: `(fret, p + alpha * xi, alpha * xi)`.
pub(crate) struct LineMin {
    /// Objective value at `x`.
    pub(crate) fval: f64,
    /// The new point `p + alpha * xi`.
    pub(crate) x: Vec<f64>,
    /// The step taken, `alpha * xi`.
    pub(crate) step: Vec<f64>,
}

/// The unbounded branch of SciPy's `_linesearch_powell(func, p, xi, tol, fval=fval)`:
/// minimise `func(p + alpha * xi)` over `alpha`. A zero direction costs nothing and
/// returns `(fval, p, xi)`.
pub(crate) fn linesearch_powell<O: TryObjective + ?Sized>(
    f: &mut Counted<'_, O>,
    p: &[f64],
    xi: &[f64],
    tol: f64,
    fval: f64,
) -> Result<LineMin, Stop<O::Error>> {
    // np.any(xi): NaN counts as non-zero, -0.0 as zero; both hold for `v != 0.0`.
    if !xi.iter().any(|&v| v != 0.0) {
        return Ok(LineMin {
            fval,
            x: p.to_vec(),
            step: xi.to_vec(),
        });
    }
    let mut buf = vec![0.0f64; p.len()];
    let mut myfunc = |alpha: f64| {
        for ((b, &pi), &di) in buf.iter_mut().zip(p).zip(xi) {
            *b = pi + alpha * di;
        }
        f.call(&buf)
    };
    let (alpha_min, fret) = minimize_scalar_brent(&mut myfunc, tol)?;
    let step: Vec<f64> = xi.iter().map(|&di| alpha_min * di).collect();
    let x: Vec<f64> = p.iter().zip(&step).map(|(&pi, &si)| pi + si).collect();
    Ok(LineMin {
        fval: fret,
        x,
        step,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::convert::Infallible;

    fn scalar(g: impl Fn(f64) -> f64) -> impl FnMut(f64) -> Result<f64, Stop<Infallible>> {
        move |a| Ok(g(a))
    }

    #[test]
    fn bracket_matches_scipy_on_a_parabola() {
        // scipy.optimize.bracket(lambda x: (x - 3.0)*(x - 3.0)), as float.hex():
        let expect = [
            "0x1.4f1bbcf4e874cp+1",
            "0x1.8000000000000p+1",
            "0x1.cf1bbcbee2cc9p+1",
            "0x1.2acc9574c49eep-3",
            "0x0.0p+0",
            "0x1.872217f2b6703p-2",
        ];
        let mut calls = 0;
        let br = bracket(&mut |x: f64| -> Result<f64, Stop<Infallible>> {
            calls += 1;
            Ok((x - 3.0) * (x - 3.0))
        })
        .expect("no stop");
        assert!(br.valid);
        let got = [br.xa, br.xb, br.xc, br.fa, br.fb, br.fc];
        for (g, e) in got.iter().zip(expect) {
            assert_eq!(g.to_bits(), hex_f64(e), "{g} vs {e}");
        }
        assert_eq!(calls, 5);
    }

    /// Parses Python's `float.hex()` output (normal numbers and zero only).
    fn hex_f64(s: &str) -> u64 {
        let body = s.strip_prefix("0x").expect("0x");
        let (mant, exp) = body.split_once('p').expect("p");
        let (int, frac) = mant.split_once('.').expect(".");
        let exp: i32 = exp.parse().expect("exp");
        let frac = u64::from_str_radix(frac, 16).expect("frac");
        if int == "0" && frac == 0 {
            return 0;
        }
        assert_eq!(int, "1");
        (((exp + 1023) as u64) << 52) | frac
    }

    #[test]
    fn brent_matches_scipy_on_a_parabola() {
        // scipy.optimize.brent(lambda x: (x-3.0)*(x-3.0) + 1.0, tol=1e-8, full_output=True)
        // -> (3.0, 1.0, 4 iterations, 9 evaluations).
        let mut calls = 0;
        let (x, fx) = minimize_scalar_brent(
            &mut |x: f64| -> Result<f64, Stop<Infallible>> {
                calls += 1;
                Ok((x - 3.0) * (x - 3.0) + 1.0)
            },
            1e-8,
        )
        .expect("no stop");
        assert_eq!((x, fx, calls), (3.0, 1.0, 9));
    }

    #[test]
    fn invalid_bracket_recovers_like_scipy() {
        // Constant function: bracket invalid (cond1 false); argmin is the first point.
        let (x, fx) = minimize_scalar_brent(&mut scalar(|_| 2.0), 0.01).expect("no stop");
        assert_eq!((x, fx), (0.0, 2.0));
        // NaN everywhere: (nan, nan).
        let (x, fx) = minimize_scalar_brent(&mut scalar(|_| f64::NAN), 0.01).expect("no stop");
        assert!(x.is_nan() && fx.is_nan());
    }

    #[test]
    fn counter_refuses_beyond_budget() {
        let mut g = |x: &[f64]| -> Result<f64, Infallible> { Ok(x[0]) };
        let mut c = Counted::new(&mut g, 2);
        assert!(c.call(&[1.0]).is_ok());
        assert!(c.call(&[1.0]).is_ok());
        assert!(matches!(c.call(&[1.0]), Err(Stop::MaxFev)));
        assert_eq!(c.nfev, 2);
    }
}
