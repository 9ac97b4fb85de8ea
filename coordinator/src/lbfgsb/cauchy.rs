//! The generalized Cauchy point: the first local minimiser of the quadratic model along
//! the projected steepest-descent path `P(x - t g)` (L-BFGS-B's `cauchy`, with the
//! breakpoint heap `hpsolb`).

use super::bfgs::bmv;
use super::blas::{daxpy, ddot, dscal, fmax};
use super::bounds::{Bounds, Nbd};

/// The vectors of L-BFGS-B's `wa` that `cauchy` fills: `p = W'd`, `c = W'(xcp - x)`
/// (read later by `cmprlb`), `wbp` (a row of `W`) and `v` (scratch), each `2m` long.
pub(crate) struct CauchyWork<'a> {
    pub(crate) p: &'a mut [f64],
    pub(crate) c: &'a mut [f64],
    pub(crate) wbp: &'a mut [f64],
    pub(crate) v: &'a mut [f64],
}

/// The limited-memory matrix as `cauchy` reads it.
pub(crate) struct Model<'a> {
    pub(crate) m: usize,
    pub(crate) ws: &'a [f64],
    pub(crate) wy: &'a [f64],
    pub(crate) sy: &'a [f64],
    pub(crate) wt: &'a [f64],
    pub(crate) theta: f64,
    pub(crate) col: usize,
    pub(crate) head: usize,
}

/// The in/out arrays of `cauchy`.
pub(crate) struct CauchyArrays<'a> {
    pub(crate) iorder: &'a mut [usize],
    pub(crate) iwhere: &'a mut [i32],
    pub(crate) t: &'a mut [f64],
    pub(crate) d: &'a mut [f64],
    pub(crate) xcp: &'a mut [f64],
}

/// L-BFGS-B's `cauchy` as SciPy 1.17's C translation has it. Returns the number of
/// segments explored, or `None` when `bmv` meets a singular system.
///
/// The C's test for "all variables fixed" compares the 0-based index of the last
/// breakpoint with `n` and so never holds; it is kept as written, which makes the last
/// segment go through the general update (as SciPy runs it) rather than the Fortran's
/// early exit.
pub(crate) fn cauchy(
    b: &Bounds,
    x: &[f64],
    g: &[f64],
    arr: CauchyArrays<'_>,
    model: &Model<'_>,
    work: CauchyWork<'_>,
    sbgnrm: f64,
) -> Option<usize> {
    let n = x.len();
    let CauchyArrays {
        iorder,
        iwhere,
        t,
        d,
        xcp,
    } = arr;
    let CauchyWork { p, c, wbp, v } = work;
    let Model {
        m,
        ws,
        wy,
        sy,
        wt,
        theta,
        col,
        head,
    } = *model;
    let (l, u, nbd) = (&b.l, &b.u, &b.nbd);

    if sbgnrm <= 0.0 {
        xcp.copy_from_slice(x);
        return Some(0);
    }
    let mut bnded = true;
    let mut nfree = n;
    let mut nbreak: isize = -1;
    let mut ibkmin: usize = 0;
    let mut bkmin = 0.0;
    let col2 = 2 * col;
    let mut f1 = 0.0;
    let (mut tl, mut tu) = (0.0, 0.0);

    for pj in p.iter_mut().take(col2) {
        *pj = 0.0;
    }

    // Bound status and breakpoint of each variable; p accumulates -W'g on the free ones.
    for i in 0..n {
        let neggi = -g[i];
        if iwhere[i] != 3 && iwhere[i] != -1 {
            if nbd[i].has_lower() || nbd[i] == Nbd::Free {
                // nbd <= 2
                tl = x[i] - l[i];
            }
            if nbd[i].has_upper() {
                tu = u[i] - x[i];
            }
            let xlower = (nbd[i].has_lower() || nbd[i] == Nbd::Free) && tl <= 0.0;
            let xupper = nbd[i].has_upper() && tu <= 0.0;
            iwhere[i] = 0;
            if xlower {
                if neggi <= 0.0 {
                    iwhere[i] = 1;
                }
            } else if xupper {
                if neggi >= 0.0 {
                    iwhere[i] = 2;
                }
            } else if neggi.abs() <= 0.0 {
                iwhere[i] = -3;
            }
        }
        let mut pointr = head;
        if iwhere[i] != 0 && iwhere[i] != -1 {
            d[i] = 0.0;
        } else {
            d[i] = neggi;
            f1 -= neggi * neggi;
            for j in 0..col {
                p[j] += wy[i + n * pointr] * neggi;
                p[col + j] += ws[i + n * pointr] * neggi;
                pointr = (pointr + 1) % m;
            }
            if nbd[i].has_lower() && neggi < 0.0 {
                // x(i) + d(i) is bounded below: breakpoint.
                nbreak += 1;
                let nb = nbreak as usize;
                iorder[nb] = i;
                t[nb] = tl / (-neggi);
                if nbreak == 0 || t[nb] < bkmin {
                    bkmin = t[nb];
                    ibkmin = nb;
                }
            } else if nbd[i].has_upper() && neggi > 0.0 {
                nbreak += 1;
                let nb = nbreak as usize;
                iorder[nb] = i;
                t[nb] = tu / neggi;
                if nbreak == 0 || t[nb] < bkmin {
                    bkmin = t[nb];
                    ibkmin = nb;
                }
            } else {
                // x(i) + d(i) is not bounded.
                nfree -= 1;
                iorder[nfree] = i;
                if neggi.abs() > 0.0 {
                    bnded = false;
                }
            }
        }
    }

    if theta != 1.0 {
        dscal(theta, &mut p[col..col2]);
    }
    xcp.copy_from_slice(x);
    if nbreak == -1 && nfree == n {
        // d is zero: the GCP is x.
        return Some(0);
    }
    for cj in c.iter_mut().take(col2) {
        *cj = 0.0;
    }

    let mut f2 = -theta * f1;
    let f2_org = f2;
    if col > 0 {
        if !bmv(m, sy, wt, col, p, v) {
            return None;
        }
        f2 -= ddot(&v[..col2], &p[..col2]);
    }
    let mut dtm = -f1 / f2;
    let mut tsum = 0.0;
    let mut nseg = 1;

    if nbreak != -1 {
        let mut nleft = nbreak;
        let mut iter = 0usize;
        let mut tj = 0.0;
        let mut reached_all = false;
        loop {
            // Next smallest breakpoint.
            let tj0 = tj;
            let ibp;
            if iter == 0 {
                tj = bkmin;
                ibp = iorder[ibkmin];
            } else {
                if iter == 1 && ibkmin != nbreak as usize {
                    // Replace the used smallest breakpoint by the last one before the heap.
                    let nb = nbreak as usize;
                    t[ibkmin] = t[nb];
                    iorder[ibkmin] = iorder[nb];
                }
                let nl = nleft as usize;
                hpsolb(nl, t, iorder, iter - 1);
                tj = t[nl];
                ibp = iorder[nl];
            }
            let dt = tj - tj0;

            // A minimiser within this interval: the GCP.
            if dtm < dt {
                break;
            }

            // Fix one more variable.
            tsum += dt;
            nleft -= 1;
            iter += 1;
            let mut dibp = d[ibp];
            d[ibp] = 0.0;
            let zibp;
            if dibp > 0.0 {
                zibp = u[ibp] - x[ibp];
                xcp[ibp] = u[ibp];
                iwhere[ibp] = 2;
            } else {
                zibp = l[ibp] - x[ibp];
                xcp[ibp] = l[ibp];
                iwhere[ibp] = 1;
            }
            // As in SciPy's C (never true: nbreak <= n - 1).
            if nleft == -1 && nbreak == n as isize {
                dtm = dt;
                reached_all = true;
                break;
            }

            nseg += 1;
            let dibp2 = dibp * dibp;
            f1 = f1 + dt * f2 + dibp2 - theta * dibp * zibp;
            f2 -= theta * dibp2;
            if col > 0 {
                daxpy(dt, &p[..col2], &mut c[..col2]);
                // The row of W at the breakpoint.
                let mut pointr = head;
                for j in 0..col {
                    wbp[j] = wy[ibp + n * pointr];
                    wbp[col + j] = theta * ws[ibp + n * pointr];
                    pointr = (pointr + 1) % m;
                }
                if !bmv(m, sy, wt, col, wbp, v) {
                    return None;
                }
                let wmc = ddot(&c[..col2], &v[..col2]);
                let wmp = ddot(&p[..col2], &v[..col2]);
                let wmw = ddot(&wbp[..col2], &v[..col2]);
                // p -= dibp * wbp.
                dibp = -dibp;
                daxpy(dibp, &wbp[..col2], &mut p[..col2]);
                dibp = -dibp;
                f1 += dibp * wmc;
                f2 = f2 + dibp * 2.0 * wmp - dibp2 * wmw;
            }
            f2 = fmax(f64::EPSILON * f2_org, f2);
            if nleft >= 0 {
                dtm = -f1 / f2;
            } else if bnded {
                dtm = 0.0;
                break;
            } else {
                dtm = -f1 / f2;
                break;
            }
        }
        if reached_all {
            if col > 0 {
                daxpy(dtm, &p[..col2], &mut c[..col2]);
            }
            return Some(nseg);
        }
    }

    if dtm <= 0.0 {
        dtm = 0.0;
    }
    tsum += dtm;
    // Move the free variables and those whose breakpoints were not reached.
    daxpy(tsum, d, xcp);
    if col > 0 {
        daxpy(dtm, &p[..col2], &mut c[..col2]);
    }
    Some(nseg)
}

/// L-BFGS-B's `hpsolb`: moves the least of `t[0..=n]` to `t[n]` and keeps `t[0..n]` a heap
/// (built first when `iheap == 0`); `iorder` follows the permutation.
pub(crate) fn hpsolb(n: usize, t: &mut [f64], iorder: &mut [usize], iheap: usize) {
    if iheap == 0 {
        // Build the heap from t[0..=n] (1-based positions 1..=n+1).
        for k in 2..=n + 1 {
            let ddum = t[k - 1];
            let indxin = iorder[k - 1];
            let mut i = k;
            while i > 1 {
                let j = i / 2;
                if ddum < t[j - 1] {
                    t[i - 1] = t[j - 1];
                    iorder[i - 1] = iorder[j - 1];
                    i = j;
                } else {
                    break;
                }
            }
            t[i - 1] = ddum;
            iorder[i - 1] = indxin;
        }
    }
    if n > 0 {
        let mut i = 1;
        let out = t[0];
        let indxout = iorder[0];
        let ddum = t[n];
        let indxin = iorder[n];
        loop {
            let mut j = i + i;
            if j <= n {
                if t[j] < t[j - 1] {
                    j += 1;
                }
                if t[j - 1] < ddum {
                    t[i - 1] = t[j - 1];
                    iorder[i - 1] = iorder[j - 1];
                    i = j;
                } else {
                    break;
                }
            } else {
                break;
            }
        }
        t[i - 1] = ddum;
        iorder[i - 1] = indxin;
        t[n] = out;
        iorder[n] = indxout;
    }
}
