//! Subspace minimisation over the variables free at the Cauchy point (the direct primal
//! method of L-BFGS-B 3.0): the free set (`freev`), the factorisation of the middle
//! matrix restricted to it (`formk`), the reduced gradient (`cmprlb`) and the projected
//! Newton step with Morales and Nocedal's backtracking into the box (`subsm`).

use super::bfgs::bmv;
use super::blas::{ddot, dpotrf_upper, dscal, dtrtrs_upper, fmax, fmin};
use super::bounds::{Bounds, Nbd};

/// What `freev` tells the rest of the iteration.
#[derive(Debug, Clone, Copy)]
pub(crate) struct FreeSet {
    /// Number of free variables at the Cauchy point.
    pub(crate) nfree: usize,
    /// `indx2[..nenter]` entered the free set since the last iteration.
    pub(crate) nenter: usize,
    /// `indx2[ileave..]` left it.
    pub(crate) ileave: usize,
    /// Whether `formk` must refactor (the set changed or the matrix was updated).
    pub(crate) wrk: bool,
}

/// L-BFGS-B's `freev`: counts the variables entering and leaving the free set (after the
/// first iteration, with bounds) and rebuilds `index` (free variables first, then the
/// active ones from the end).
pub(crate) fn freev(
    nfree_prev: usize,
    index: &mut [usize],
    indx2: &mut [usize],
    iwhere: &[i32],
    updatd: bool,
    cnstnd: bool,
    iter: u64,
) -> FreeSet {
    let n = index.len();
    let mut nenter = 0;
    let mut ileave = n;
    if iter > 0 && cnstnd {
        for &k in &index[..nfree_prev] {
            if iwhere[k] > 0 {
                ileave -= 1;
                indx2[ileave] = k;
            }
        }
        for &k in &index[nfree_prev..] {
            if iwhere[k] <= 0 {
                indx2[nenter] = k;
                nenter += 1;
            }
        }
    }
    let wrk = ileave < n || nenter > 0 || updatd;
    let mut nfree = 0;
    let mut iact = n;
    for (i, &w) in iwhere.iter().enumerate() {
        if w <= 0 {
            index[nfree] = i;
            nfree += 1;
        } else {
            iact -= 1;
            index[iact] = i;
        }
    }
    FreeSet {
        nfree,
        nenter,
        ileave,
        wrk,
    }
}

/// The limited-memory matrix as the subspace step reads it.
pub(crate) struct Memory<'a> {
    pub(crate) n: usize,
    pub(crate) m: usize,
    pub(crate) ws: &'a [f64],
    pub(crate) wy: &'a [f64],
    pub(crate) sy: &'a [f64],
    pub(crate) wt: &'a [f64],
    pub(crate) theta: f64,
    pub(crate) col: usize,
    pub(crate) head: usize,
}

/// L-BFGS-B's `formk`: updates `wn1` (inner products of the stored pairs over the free
/// and active sets) and factors the indefinite `2 col x 2 col` matrix `K` into `wn`.
/// Returns false when one of its two Cholesky factorisations fails.
#[allow(clippy::too_many_arguments)]
pub(crate) fn formk(
    mem: &Memory<'_>,
    nsub: usize,
    ind: &[usize],
    fs: &FreeSet,
    indx2: &[usize],
    iupdat: usize,
    updatd: bool,
    wn: &mut [f64],
    wn1: &mut [f64],
) -> bool {
    let Memory {
        n,
        m,
        ws,
        wy,
        sy,
        theta,
        col,
        head,
        ..
    } = *mem;
    let (nenter, ileave) = (fs.nenter, fs.ileave);
    let m2 = 2 * m;
    let upcl;
    if updatd {
        if iupdat > m {
            // Shift the old part of WN1.
            for jy in 0..m - 1 {
                let js = m + jy;
                let len = m - (jy + 1);
                wn1.copy_within(
                    (jy + 1) + m2 * (jy + 1)..(jy + 1) + m2 * (jy + 1) + len,
                    jy + m2 * jy,
                );
                wn1.copy_within(
                    (js + 1) + m2 * (js + 1)..(js + 1) + m2 * (js + 1) + len,
                    js + m2 * js,
                );
                wn1.copy_within(
                    (m + 1) + m2 * (jy + 1)..(m + 1) + m2 * (jy + 1) + (m - 1),
                    m + m2 * jy,
                );
            }
        }
        // New rows in blocks (1,1), (2,1) and (2,2).
        let iy = col - 1;
        let is = m + col - 1;
        let mut ipntr = head + col - 1;
        if ipntr >= m {
            ipntr -= m;
        }
        let mut jpntr = head;
        for jy in 0..col {
            let js = m + jy;
            let (mut temp1, mut temp2, mut temp3) = (0.0, 0.0, 0.0);
            for &k1 in &ind[..nsub] {
                temp1 += wy[k1 + n * ipntr] * wy[k1 + n * jpntr];
            }
            for &k1 in &ind[nsub..n] {
                temp2 += ws[k1 + n * ipntr] * ws[k1 + n * jpntr];
                temp3 += ws[k1 + n * ipntr] * wy[k1 + n * jpntr];
            }
            wn1[iy + m2 * jy] = temp1;
            wn1[is + m2 * js] = temp2;
            wn1[is + m2 * jy] = temp3;
            jpntr = (jpntr + 1) % m;
        }
        // New column in block (2,1).
        let jy = col - 1;
        let mut jpntr = head + col - 1;
        if jpntr >= m {
            jpntr -= m;
        }
        let mut ipntr = head;
        for i in 0..col {
            let is = m + i;
            let mut temp3 = 0.0;
            for &k1 in &ind[..nsub] {
                temp3 += ws[k1 + n * ipntr] * wy[k1 + n * jpntr];
            }
            ipntr = (ipntr + 1) % m;
            wn1[is + m2 * jy] = temp3;
        }
        upcl = col - 1;
    } else {
        upcl = col;
    }

    // Old parts of blocks (1,1) and (2,2), for the change of the free set.
    let mut ipntr = head;
    for iy in 0..upcl {
        let is = m + iy;
        let mut jpntr = head;
        for jy in 0..=iy {
            let js = m + jy;
            let (mut temp1, mut temp2, mut temp3, mut temp4) = (0.0, 0.0, 0.0, 0.0);
            for &k1 in &indx2[..nenter] {
                temp1 += wy[k1 + n * ipntr] * wy[k1 + n * jpntr];
                temp2 += ws[k1 + n * ipntr] * ws[k1 + n * jpntr];
            }
            for &k1 in &indx2[ileave..n] {
                temp3 += wy[k1 + n * ipntr] * wy[k1 + n * jpntr];
                temp4 += ws[k1 + n * ipntr] * ws[k1 + n * jpntr];
            }
            wn1[iy + m2 * jy] = wn1[iy + m2 * jy] + temp1 - temp3;
            wn1[is + m2 * js] = wn1[is + m2 * js] - temp2 + temp4;
            jpntr = (jpntr + 1) % m;
        }
        ipntr = (ipntr + 1) % m;
    }

    // Old part of block (2,1).
    let mut ipntr = head;
    for is in m..m + upcl {
        let mut jpntr = head;
        for jy in 0..upcl {
            let (mut temp1, mut temp3) = (0.0, 0.0);
            for &k1 in &indx2[..nenter] {
                temp1 += ws[k1 + n * ipntr] * wy[k1 + n * jpntr];
            }
            for &k1 in &indx2[ileave..n] {
                temp3 += ws[k1 + n * ipntr] * wy[k1 + n * jpntr];
            }
            if is <= jy + m {
                wn1[is + m2 * jy] = wn1[is + m2 * jy] + temp1 - temp3;
            } else {
                wn1[is + m2 * jy] = wn1[is + m2 * jy] - temp1 + temp3;
            }
            jpntr = (jpntr + 1) % m;
        }
        ipntr = (ipntr + 1) % m;
    }

    // Upper triangle of WN = [D + Y'ZZ'Y/theta, -L_a' + R_z'; ., S'AA'S theta].
    for iy in 0..col {
        let is = col + iy;
        let is1 = m + iy;
        for jy in 0..=iy {
            let js = col + jy;
            let js1 = m + jy;
            wn[jy + m2 * iy] = wn1[iy + m2 * jy] / theta;
            wn[js + m2 * is] = wn1[is1 + m2 * js1] * theta;
        }
        for jy in 0..iy {
            wn[jy + m2 * is] = -wn1[is1 + m2 * jy];
        }
        for jy in iy..col {
            wn[jy + m2 * is] = wn1[is1 + m2 * jy];
        }
        wn[iy + m2 * iy] += sy[iy + m * iy];
    }

    // Cholesky of the (1,1) block, then L^-1 (-L_a' + R_z') in the (1,2) block.
    if dpotrf_upper(wn, m2, col) != 0 {
        return false;
    }
    let col2 = 2 * col;
    {
        let (a, b) = wn.split_at_mut(m2 * col);
        // Its info is not checked (overwritten by the next factorisation), as in SciPy.
        let _ = dtrtrs_upper(true, a, m2, col, b, m2, col);
    }
    // (2,2) block: S'AA'S theta + (L^-1(-L_a'+R_z'))' L^-1(-L_a'+R_z'), then Cholesky.
    for is in col..col2 {
        for js in is..col2 {
            let dot = ddot(&wn[m2 * is..m2 * is + col], &wn[m2 * js..m2 * js + col]);
            wn[is + m2 * js] += dot;
        }
    }
    dpotrf_upper(&mut wn[col + m2 * col..], m2, col) == 0
}

/// L-BFGS-B's `cmprlb`: `r = -Z'B(xcp - x) - Z'g` over the free variables, using
/// `c = W'(xcp - x)` left by `cauchy`; `p_out` is scratch (`wa[0..2m]`). Returns false when
/// `bmv` fails.
#[allow(clippy::too_many_arguments)]
pub(crate) fn cmprlb(
    mem: &Memory<'_>,
    x: &[f64],
    g: &[f64],
    z: &[f64],
    r: &mut [f64],
    c: &[f64],
    p_out: &mut [f64],
    index: &[usize],
    nfree: usize,
    cnstnd: bool,
) -> bool {
    let Memory {
        n,
        m,
        ws,
        wy,
        sy,
        wt,
        theta,
        col,
        head,
    } = *mem;
    if !cnstnd && col > 0 {
        for (ri, gi) in r.iter_mut().zip(g) {
            *ri = -gi;
        }
        return true;
    }
    for i in 0..nfree {
        let k = index[i];
        r[i] = -theta * (z[k] - x[k]) - g[k];
    }
    if !bmv(m, sy, wt, col, c, p_out) {
        return false;
    }
    let mut pointr = head;
    for j in 0..col {
        let a1 = p_out[j];
        let a2 = theta * p_out[col + j];
        for i in 0..nfree {
            let k = index[i];
            r[i] = r[i] + wy[k + n * pointr] * a1 + ws[k + n * pointr] * a2;
        }
        pointr = (pointr + 1) % m;
    }
    true
}

/// L-BFGS-B 3.0's `subsm`: the Newton step `d` on the free variables from the reduced
/// gradient (in `d` on entry), projected onto the box; if the projected step is not a
/// descent direction, the step is instead cut back to the first bound met. `x` is the
/// Cauchy point on entry and the subspace minimiser on exit; `xx`, `gg` the current
/// iterate and gradient. Returns false when a triangular solve is singular.
#[allow(clippy::too_many_arguments)]
pub(crate) fn subsm(
    mem: &Memory<'_>,
    nsub: usize,
    ind: &[usize],
    b: &Bounds,
    x: &mut [f64],
    d: &mut [f64],
    xp: &mut [f64],
    xx: &[f64],
    gg: &[f64],
    wv: &mut [f64],
    wn: &[f64],
) -> bool {
    let Memory {
        n,
        m,
        ws,
        wy,
        theta,
        col,
        head,
        ..
    } = *mem;
    let (l, u, nbd) = (&b.l, &b.u, &b.nbd);
    if nsub == 0 {
        return true;
    }
    // wv = W'Zd.
    let mut pointr = head;
    for i in 0..col {
        let (mut temp1, mut temp2) = (0.0, 0.0);
        for j in 0..nsub {
            let k = ind[j];
            temp1 += wy[k + n * pointr] * d[j];
            temp2 += ws[k + n * pointr] * d[j];
        }
        wv[i] = temp1;
        wv[col + i] = theta * temp2;
        pointr = (pointr + 1) % m;
    }
    // wv = K^-1 wv.
    let m2 = 2 * m;
    let col2 = 2 * col;
    if dtrtrs_upper(true, wn, m2, col2, &mut wv[..col2], m2, 1) != 0 {
        return false;
    }
    for w in wv.iter_mut().take(col) {
        *w = -*w;
    }
    if dtrtrs_upper(false, wn, m2, col2, &mut wv[..col2], m2, 1) != 0 {
        return false;
    }
    // d = (1/theta) d + (1/theta^2) Z'W wv.
    let mut pointr = head;
    for jy in 0..col {
        let js = col + jy;
        for i in 0..nsub {
            let k = ind[i];
            d[i] = d[i] + (wy[k + n * pointr] * wv[jy] / theta) + (ws[k + n * pointr] * wv[js]);
        }
        pointr = (pointr + 1) % m;
    }
    dscal(1.0 / theta, &mut d[..nsub]);

    // Project the Newton point onto the box.
    let mut iword = false;
    xp.copy_from_slice(x);
    for i in 0..nsub {
        let k = ind[i];
        let dk = d[i];
        let xk = x[k];
        match nbd[k] {
            Nbd::Lower => {
                x[k] = fmax(l[k], xk + dk);
                if x[k] == l[k] {
                    iword = true;
                }
            }
            Nbd::Both => {
                let xk = fmax(l[k], xk + dk);
                x[k] = fmin(u[k], xk);
                if x[k] == l[k] || x[k] == u[k] {
                    iword = true;
                }
            }
            Nbd::Upper => {
                x[k] = fmin(u[k], xk + dk);
                if x[k] == u[k] {
                    iword = true;
                }
            }
            Nbd::Free => {
                x[k] = xk + dk;
            }
        }
    }
    if !iword {
        return true;
    }

    // Is the projected step a descent direction?
    let mut dd_p = 0.0;
    for i in 0..n {
        dd_p += (x[i] - xx[i]) * gg[i];
    }
    if dd_p > 0.0 {
        x.copy_from_slice(xp);
    } else {
        return true;
    }

    // Otherwise go from the Cauchy point along d up to the first bound.
    let mut alpha = 1.0;
    let mut temp1 = 1.0;
    let mut ibd = 0;
    for i in 0..nsub {
        let k = ind[i];
        let dk = d[i];
        if nbd[k] != Nbd::Free {
            if dk < 0.0 && nbd[k].has_lower() {
                let temp2 = l[k] - x[k];
                if temp2 >= 0.0 {
                    temp1 = 0.0;
                } else if dk * alpha < temp2 {
                    temp1 = temp2 / dk;
                }
            } else if dk > 0.0 && nbd[k].has_upper() {
                let temp2 = u[k] - x[k];
                if temp2 <= 0.0 {
                    temp1 = 0.0;
                } else if dk * alpha > temp2 {
                    temp1 = temp2 / dk;
                }
            }
            if temp1 < alpha {
                alpha = temp1;
                ibd = i;
            }
        }
    }
    if alpha < 1.0 {
        let dk = d[ibd];
        let k = ind[ibd];
        if dk > 0.0 {
            x[k] = u[k];
            d[ibd] = 0.0;
        } else if dk < 0.0 {
            x[k] = l[k];
            d[ibd] = 0.0;
        }
    }
    for i in 0..nsub {
        let k = ind[i];
        x[k] += alpha * d[i];
    }
    true
}
