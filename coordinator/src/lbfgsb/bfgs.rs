//! The limited-memory BFGS matrix in compact form: storing a correction pair (`matupd`),
//! the Cholesky factor of its middle matrix (`formt`) and products with that matrix
//! (`bmv`).
//!
//! Storage is L-BFGS-B's, column-major: `ws`, `wy` are `n x m` (the `s` and `y` vectors,
//! a circular buffer of `col` columns starting at `head`), `sy = S'Y` and `ss = S'S` are
//! `m x m` (lower and upper triangles used), `wt` holds `J'` with
//! `J J' = theta S'S + L D^-1 L'` in its upper triangle.

use super::blas::{ddot, dpotrf_upper, dtrtrs_upper};

/// The shape of the correction storage.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Dims {
    /// Number of variables.
    pub(crate) n: usize,
    /// Capacity of the memory (`maxcor`).
    pub(crate) m: usize,
}

/// The position of the stored pairs in the circular buffer.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Ring {
    /// Number of stored pairs.
    pub(crate) col: usize,
    /// Column of the oldest pair.
    pub(crate) head: usize,
    /// Column of the newest pair.
    pub(crate) itail: usize,
}

/// L-BFGS-B's `bmv`: `p = M v` for the `2 col` vector `v`, `M` the middle matrix of the
/// compact formula. Returns false when a triangular solve meets a zero pivot.
pub(crate) fn bmv(m: usize, sy: &[f64], wt: &[f64], col: usize, v: &[f64], p: &mut [f64]) -> bool {
    if col == 0 {
        return true;
    }
    // Solve J p2 = v2 + L D^-1 v1.
    p[col] = v[col];
    for i in 1..col {
        let i2 = col + i;
        let mut sum = 0.0;
        for k in 0..i {
            sum += sy[i + m * k] * v[k] / sy[k + m * k];
        }
        p[i2] = v[i2] + sum;
    }
    if dtrtrs_upper(true, wt, m, col, &mut p[col..2 * col], col, 1) != 0 {
        return false;
    }
    // Solve D^(1/2) p1 = v1.
    for i in 0..col {
        p[i] = v[i] / sy[i + m * i].sqrt();
    }
    // Solve J' p2 = p2.
    if dtrtrs_upper(false, wt, m, col, &mut p[col..2 * col], col, 1) != 0 {
        return false;
    }
    // p1 = -D^(-1/2) p1 + D^-1 L' p2.
    for i in 0..col {
        p[i] = -p[i] / sy[i + m * i].sqrt();
    }
    for i in 0..col {
        let mut sum = 0.0;
        for k in i + 1..col {
            sum += sy[k + m * i] * p[col + k] / sy[i + m * i];
        }
        p[i] += sum;
    }
    true
}

/// The arrays `matupd` updates.
pub(crate) struct Store<'a> {
    pub(crate) ws: &'a mut [f64],
    pub(crate) wy: &'a mut [f64],
    pub(crate) sy: &'a mut [f64],
    pub(crate) ss: &'a mut [f64],
}

/// L-BFGS-B's `matupd`: stores the new pair `(d, r)` (`s` already scaled by the step),
/// sets `theta = y'y / y's` and appends the new row of `S'Y` and column of `S'S`.
/// Returns the new `theta`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn matupd(
    dims: Dims,
    st: Store<'_>,
    d: &[f64],
    r: &[f64],
    ring: &mut Ring,
    iupdat: usize,
    rr: f64,
    dr: f64,
    stp: f64,
    dtd: f64,
) -> f64 {
    let Dims { n, m } = dims;
    if iupdat <= m {
        ring.col = iupdat;
        ring.itail = (ring.head + iupdat - 1) % m;
    } else {
        ring.itail = (ring.itail + 1) % m;
        ring.head = (ring.head + 1) % m;
    }
    let itail = ring.itail;
    st.ws[itail * n..itail * n + n].copy_from_slice(&d[..n]);
    st.wy[itail * n..itail * n + n].copy_from_slice(&r[..n]);
    let theta = rr / dr;
    let col = ring.col;
    if iupdat > m {
        // Drop the oldest pair: shift the upper triangle of SS and the lower of SY.
        for j in 1..col {
            st.ss.copy_within(1 + m * j..1 + m * j + j, m * (j - 1));
            st.sy
                .copy_within(j + m * j..j + m * j + (col - j), (j - 1) + m * (j - 1));
        }
    }
    let mut pointr = ring.head;
    for j in 0..col - 1 {
        st.sy[col - 1 + m * j] = ddot(&d[..n], &st.wy[pointr * n..pointr * n + n]);
        st.ss[j + m * (col - 1)] = ddot(&st.ws[pointr * n..pointr * n + n], &d[..n]);
        pointr = (pointr + 1) % m;
    }
    st.ss[(col - 1) + m * (col - 1)] = if stp == 1.0 { dtd } else { stp * stp * dtd };
    st.sy[(col - 1) + m * (col - 1)] = dr;
    theta
}

/// L-BFGS-B's `formt`: `T = theta S'S + L D^-1 L'` in the upper triangle of `wt`, then its
/// Cholesky factor `J'`. Returns false when `T` is not positive definite.
pub(crate) fn formt(
    m: usize,
    wt: &mut [f64],
    sy: &[f64],
    ss: &[f64],
    col: usize,
    theta: f64,
) -> bool {
    for j in 0..col {
        wt[m * j] = theta * ss[m * j];
    }
    for i in 1..col {
        for j in i..col {
            let k1 = i.min(j);
            let mut ddum = 0.0;
            for k in 0..k1 {
                ddum += (sy[i + m * k] * sy[j + m * k]) / sy[k + m * k];
            }
            wt[i + m * j] = ddum + theta * ss[i + m * j];
        }
    }
    dpotrf_upper(wt, m, col) == 0
}
