//! The few BLAS/LAPACK routines L-BFGS-B calls, computed in the order SciPy's wheels
//! compute them.
//!
//! SciPy links L-BFGS-B against OpenBLAS (`scipy-openblas`, `DYNAMIC_ARCH`); on an
//! x86-64 machine with AVX2/AVX-512 it runs the Haswell/SkylakeX kernels. Their rounding
//! differs from a textbook loop in ways that change the last bit of a result, and one
//! changed bit changes an optimisation's later points. So each routine here follows the
//! kernel's own operation order:
//!
//! * `ddot`: a fused multiply-add chain; from 16 elements on, 16 (or 32) lane
//!   accumulators folded in the kernel's order (`ddot_microk_skylakex-2.c`).
//! * `daxpy`: `y = fma(alpha, x, y)`; the interface returns early when `alpha == 0`.
//! * `dscal`: a plain product; the interface returns early when `alpha == 1`.
//! * `dnrm2`: the x87 kernel (`nrm2.S`): squares and four partial sums in extended
//!   precision, square root there, one rounding to double ([`super::x87`]).
//! * `dpotrf` (upper): OpenBLAS's unblocked `potf2_U` (used up to order 32), with its
//!   `dgemv_t` kernel (`dgemv_t_4.c`) and a reciprocal scaling of each row.
//! * `dtrtrs` (upper, non-unit): one right-hand side goes to `dtrsv` (dot-product form
//!   when transposed, axpy form otherwise); several go to `dtrsm`, whose kernel multiplies
//!   by the reciprocal of the diagonal and updates blocks of 16, 8, 4, 2, 1 rows.
//!
//! The fused multiply-adds are [`f64::mul_add`], correctly rounded on every platform, so
//! the results are the same everywhere; they equal OpenBLAS's on the machines SciPy's
//! wheels pick these kernels on. Beyond the sizes L-BFGS-B uses with `maxcor <= 32` and
//! `n <= 10000` (larger Cholesky orders are blocked, larger dots threaded in OpenBLAS)
//! the routines stay deterministic but no longer mirror OpenBLAS bit for bit.

use super::x87::Ext;

/// C's `fmax` as glibc's x86-64 `fmax` computes it: a NaN argument is ignored, otherwise
/// `x > y ? x : y` (so `fmax(-0.0, 0.0)` is `0.0` and `fmax(0.0, -0.0)` is `-0.0`).
pub(crate) fn fmax(x: f64, y: f64) -> f64 {
    if x.is_nan() {
        y
    } else if y.is_nan() || x > y {
        x
    } else {
        y
    }
}

/// C's `fmin` as glibc's x86-64 `fmin` computes it: a NaN argument is ignored, otherwise
/// `x < y ? x : y`.
pub(crate) fn fmin(x: f64, y: f64) -> f64 {
    if x.is_nan() {
        y
    } else if y.is_nan() || x < y {
        x
    } else {
        y
    }
}

/// `x . y` over the common length, in OpenBLAS's order.
pub(crate) fn ddot(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len().min(y.len());
    let (x, y) = (&x[..n], &y[..n]);
    let n1 = n & !15;
    let mut dot = 0.0;
    if n1 > 0 {
        dot = ddot_block(&x[..n1], &y[..n1]);
    }
    for (a, b) in x[n1..].iter().zip(&y[n1..]) {
        dot = b.mul_add(*a, dot);
    }
    dot
}

/// The vector part of the dot kernel, for a length that is a multiple of 16: four 8-lane
/// accumulators over blocks of 32, folded to four 4-lane ones, then blocks of 16.
fn ddot_block(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len();
    let n32 = n & !31;
    let mut wide = [[0.0f64; 8]; 4];
    let mut i = 0;
    while i < n32 {
        for (b, acc) in wide.iter_mut().enumerate() {
            for (l, a) in acc.iter_mut().enumerate() {
                let k = i + 8 * b + l;
                *a = x[k].mul_add(y[k], *a);
            }
        }
        i += 32;
    }
    let mut acc = [[0.0f64; 4]; 4];
    for (b, a) in acc.iter_mut().enumerate() {
        for (l, v) in a.iter_mut().enumerate() {
            *v = wide[b][l] + wide[b][l + 4];
        }
    }
    while i < n {
        for (b, a) in acc.iter_mut().enumerate() {
            for (l, v) in a.iter_mut().enumerate() {
                let k = i + 4 * b + l;
                *v = x[k].mul_add(y[k], *v);
            }
        }
        i += 16;
    }
    let mut s = [0.0f64; 4];
    for (l, v) in s.iter_mut().enumerate() {
        *v = acc[0][l] + acc[1][l] + acc[2][l] + acc[3][l];
    }
    (s[0] + s[2]) + (s[1] + s[3])
}

/// `y += alpha * x` (the BLAS interface: nothing happens when `alpha == 0`).
pub(crate) fn daxpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    if alpha == 0.0 {
        return;
    }
    daxpy_kernel(alpha, x, y);
}

/// The axpy kernel: `y = fma(alpha, x, y)` element by element, even for `alpha == 0`.
fn daxpy_kernel(alpha: f64, x: &[f64], y: &mut [f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi = alpha.mul_add(*xi, *yi);
    }
}

/// `x *= alpha` (the BLAS interface: nothing happens when `alpha == 1`).
pub(crate) fn dscal(alpha: f64, x: &mut [f64]) {
    if alpha == 1.0 {
        return;
    }
    for v in x {
        *v *= alpha;
    }
}

/// The Euclidean norm as OpenBLAS's x87 kernel computes it.
pub(crate) fn dnrm2(x: &[f64]) -> f64 {
    match x.len() {
        0 => return 0.0,
        1 => return x[0].abs(),
        _ => {}
    }
    if x.iter().any(|v| v.is_nan()) {
        return f64::NAN;
    }
    if x.iter().any(|v| v.is_infinite()) {
        return f64::INFINITY;
    }
    // The four x87 accumulators: `d` takes elements 0, 4, ... of each block of 8 and the
    // tail, `c` 1, 5, `b` 2, 6, `a` 3, 7.
    let (mut a, mut b, mut c, mut d) = (Ext::ZERO, Ext::ZERO, Ext::ZERO, Ext::ZERO);
    let blocks = x.len() / 8;
    for blk in x.chunks_exact(8).take(blocks) {
        for half in [&blk[..4], &blk[4..]] {
            a = a.add(Ext::square_of(half[3]));
            b = b.add(Ext::square_of(half[2]));
            c = c.add(Ext::square_of(half[1]));
            d = d.add(Ext::square_of(half[0]));
        }
    }
    for v in &x[blocks * 8..] {
        d = d.add(Ext::square_of(*v));
    }
    a.add(b.add(d).add(c)).sqrt().to_f64()
}

/// OpenBLAS's transposed matrix-vector kernel (`dgemv_t_4.c` with the Haswell 4x4
/// micro-kernel): `y[j] += alpha * (A[:, j] . x)` for the `cols` columns of the
/// `rows x cols` column-major matrix `a` (leading dimension `lda`). `strided` tells
/// whether the caller's `y` has a stride other than 1 (here gathered into a contiguous
/// `y`): the kernel then adds the products with a fused multiply-add.
#[allow(clippy::too_many_arguments)]
fn dgemv_t(
    rows: usize,
    cols: usize,
    alpha: f64,
    a: &[f64],
    lda: usize,
    x: &[f64],
    y: &mut [f64],
    strided: bool,
) {
    const NBMAX: usize = 2048;
    if rows == 0 || cols == 0 {
        return;
    }
    let m3 = rows & 3;
    let mut m1 = (rows & !3) as isize;
    let m2 = (rows & (NBMAX - 1)) - m3;
    let n0 = cols / NBMAX;
    let n1 = (cols % NBMAX) >> 2;
    let n2 = cols & 3;
    let mut nb = NBMAX;
    let mut row0 = 0; // first row of the current block
    let mut ytemp = vec![0.0f64; 4 * (NBMAX / 4).max(n1)];
    while nb == NBMAX {
        m1 -= NBMAX as isize;
        if m1 < 0 {
            if m2 == 0 {
                break;
            }
            nb = m2;
        }
        let xb = &x[row0..row0 + nb];
        let mut col = 0;
        let mut yi = 0; // index of the next y element (in elements, times incy)
        let add_y = |count: usize, ytemp: &[f64], y: &mut [f64], yi: &mut usize| {
            for t in ytemp.iter().take(count) {
                let e = &mut y[*yi];
                *e = if strided {
                    t.mul_add(alpha, *e)
                } else {
                    *e + t * alpha
                };
                *yi += 1;
            }
        };
        for _ in 0..n0 {
            for g in 0..NBMAX / 4 {
                gemv_kernel_4x4(a, lda, row0, nb, col, xb, &mut ytemp[4 * g..4 * g + 4]);
                col += 4;
            }
            add_y(NBMAX, &ytemp, y, &mut yi);
        }
        for g in 0..n1 {
            gemv_kernel_4x4(a, lda, row0, nb, col, xb, &mut ytemp[4 * g..4 * g + 4]);
            col += 4;
        }
        if n1 > 0 {
            add_y(n1 * 4, &ytemp, y, &mut yi);
        }
        if n2 & 2 != 0 {
            let (s0, s1) = gemv_kernel_4x2(a, lda, row0, nb, col, xb);
            col += 2;
            let e = &mut y[yi];
            *e = s0.mul_add(alpha, *e);
            yi += 1;
            let e = &mut y[yi];
            *e = s1.mul_add(alpha, *e);
            yi += 1;
        }
        if n2 & 1 != 0 {
            let s = gemv_kernel_4x1(a, lda, row0, nb, col, xb);
            let e = &mut y[yi];
            *e = s.mul_add(alpha, *e);
        }
        row0 += nb;
    }
    // The last rows % 4 rows, column by column, as GCC contracts the C expressions.
    match m3 {
        3 => {
            let (t0, t1, t2) = (x[row0] * alpha, x[row0 + 1] * alpha, x[row0 + 2] * alpha);
            for j in 0..cols {
                let aj = &a[row0 + j * lda..];
                let s = aj[2].mul_add(t2, aj[0].mul_add(t0, aj[1] * t1));
                y[j] += s;
            }
        }
        2 => {
            let (t0, t1) = (x[row0] * alpha, x[row0 + 1] * alpha);
            for j in 0..cols {
                let aj = &a[row0 + j * lda..];
                let s = aj[0].mul_add(t0, aj[1] * t1);
                y[j] += s;
            }
        }
        1 => {
            let t = x[row0] * alpha;
            for j in 0..cols {
                let e = &mut y[j];
                *e = a[row0 + j * lda].mul_add(t, *e);
            }
        }
        _ => {}
    }
}

/// Four columns at once, each with four fused accumulators (lane `l` takes the rows
/// `l mod 4`), folded as `(l0 + l2) + (l1 + l3)`.
fn gemv_kernel_4x4(
    a: &[f64],
    lda: usize,
    row0: usize,
    nb: usize,
    col: usize,
    x: &[f64],
    out: &mut [f64],
) {
    for (c, o) in out.iter_mut().enumerate().take(4) {
        let ac = &a[row0 + (col + c) * lda..row0 + (col + c) * lda + nb];
        let mut acc = [0.0f64; 4];
        for (ra, rx) in ac.chunks_exact(4).zip(x.chunks_exact(4)) {
            for l in 0..4 {
                acc[l] = ra[l].mul_add(rx[l], acc[l]);
            }
        }
        *o = (acc[0] + acc[2]) + (acc[1] + acc[3]);
    }
}

/// Two columns, SSE2 (no fusion): two lanes per column (even and odd rows).
fn gemv_kernel_4x2(
    a: &[f64],
    lda: usize,
    row0: usize,
    nb: usize,
    col: usize,
    x: &[f64],
) -> (f64, f64) {
    let mut out = [0.0f64; 2];
    for (c, o) in out.iter_mut().enumerate() {
        let ac = &a[row0 + (col + c) * lda..row0 + (col + c) * lda + nb];
        let mut acc = [0.0f64; 2];
        for (ra, rx) in ac.chunks_exact(2).zip(x.chunks_exact(2)) {
            acc[0] += ra[0] * rx[0];
            acc[1] += ra[1] * rx[1];
        }
        *o = acc[0] + acc[1];
    }
    (out[0], out[1])
}

/// One column, SSE2 (no fusion): two 2-lane accumulators for rows `0,1` and `2,3` of each
/// group of four, added lane-wise, then the two lanes.
fn gemv_kernel_4x1(a: &[f64], lda: usize, row0: usize, nb: usize, col: usize, x: &[f64]) -> f64 {
    let ac = &a[row0 + col * lda..row0 + col * lda + nb];
    let mut lo = [0.0f64; 2];
    let mut hi = [0.0f64; 2];
    for (ra, rx) in ac.chunks_exact(4).zip(x.chunks_exact(4)) {
        lo[0] += ra[0] * rx[0];
        lo[1] += ra[1] * rx[1];
        hi[0] += ra[2] * rx[2];
        hi[1] += ra[3] * rx[3];
    }
    (lo[0] + hi[0]) + (lo[1] + hi[1])
}

/// Cholesky factorisation `A = U'U` of the leading `n x n` block of `a` (column-major,
/// leading dimension `lda`), upper triangle in place, as OpenBLAS's `potf2_U`. Returns
/// LAPACK's `info`: 0, or `j + 1` when the `j`-th pivot is not positive (a NaN pivot is
/// not detected, as in OpenBLAS).
pub(crate) fn dpotrf_upper(a: &mut [f64], lda: usize, n: usize) -> usize {
    for j in 0..n {
        let cj = j * lda;
        let dot = ddot(&a[cj..cj + j], &a[cj..cj + j]);
        let mut ajj = a[cj + j] - dot;
        if ajj <= 0.0 {
            a[cj + j] = ajj;
            return j + 1;
        }
        ajj = ajj.sqrt();
        a[cj + j] = ajj;
        let rest = n - j - 1;
        if rest > 0 {
            // Row j of the columns right of j: a[j, j+1..] -= A[0..j, j+1..]' a[0..j, j].
            let (left, right) = a.split_at_mut(cj + lda);
            let xcol = &left[cj..cj + j];
            let mut row: Vec<f64> = (0..rest).map(|k| right[j + k * lda]).collect();
            dgemv_t(j, rest, -1.0, right, lda, xcol, &mut row, true);
            let inv = 1.0 / ajj;
            for (k, v) in row.iter().enumerate() {
                right[j + k * lda] = v * inv;
            }
        }
    }
    0
}

/// Solves `op(U) X = B` in place for the upper-triangular, non-unit `n x n` matrix `U`
/// (leading block of `a`, leading dimension `lda`) and the `nrhs` columns of `b` (leading
/// dimension `ldb`); `op(U) = U'` when `trans`. Returns LAPACK's `info`: 0, or `i + 1`
/// when `U[i, i] == 0` (then `b` is left unchanged).
#[allow(clippy::too_many_arguments)]
pub(crate) fn dtrtrs_upper(
    trans: bool,
    a: &[f64],
    lda: usize,
    n: usize,
    b: &mut [f64],
    ldb: usize,
    nrhs: usize,
) -> usize {
    if n == 0 {
        return 0;
    }
    if let Some(i) = (0..n).find(|&i| a[i + i * lda] == 0.0) {
        return i + 1;
    }
    if nrhs == 1 {
        if trans {
            trsv_upper_trans(a, lda, n, b);
        } else {
            trsv_upper(a, lda, n, b);
        }
    } else if trans {
        for j in 0..nrhs {
            trsm_upper_trans_column(a, lda, n, &mut b[j * ldb..j * ldb + n]);
        }
    } else {
        // L-BFGS-B never solves with U and several right-hand sides; keep it simple.
        for j in 0..nrhs {
            trsv_upper(a, lda, n, &mut b[j * ldb..j * ldb + n]);
        }
    }
    0
}

/// OpenBLAS's block size of the triangular solves with one right-hand side.
const DTB_ENTRIES: usize = 64;

/// `U' x = b` (OpenBLAS `dtrsv_TUN`): forward substitution, each unknown from a dot
/// product with the solved ones, in blocks of [`DTB_ENTRIES`] rows.
fn trsv_upper_trans(a: &[f64], lda: usize, n: usize, b: &mut [f64]) {
    let mut is = 0;
    while is < n {
        let min_i = (n - is).min(DTB_ENTRIES);
        if is > 0 {
            let (solved, rest) = b.split_at_mut(is);
            dgemv_t(is, min_i, -1.0, &a[is * lda..], lda, solved, rest, false);
        }
        for i in 0..min_i {
            let col = (is + i) * lda + is;
            if i > 0 {
                let dot = ddot(&a[col..col + i], &b[is..is + i]);
                b[is + i] -= dot;
            }
            b[is + i] /= a[col + i];
        }
        is += DTB_ENTRIES;
    }
}

/// `U x = b` (OpenBLAS `dtrsv_NUN`): back substitution, each solved unknown removed from
/// the rows above by an axpy, in blocks of [`DTB_ENTRIES`] rows.
fn trsv_upper(a: &[f64], lda: usize, n: usize, b: &mut [f64]) {
    let mut is = n;
    while is > 0 {
        let min_i = is.min(DTB_ENTRIES);
        let top = is - min_i;
        for i in 0..min_i {
            let k = is - i - 1;
            b[k] /= a[k + k * lda];
            if i < min_i - 1 {
                let alpha = -b[k];
                let (head, _) = b.split_at_mut(k);
                daxpy_kernel(alpha, &a[top + k * lda..k + k * lda], &mut head[top..]);
            }
        }
        if top > 0 {
            // The rows above the block (only reached for n > 64, maxcor > 32): a plain
            // column-by-column update, not OpenBLAS's dgemv_n order.
            for c in top..is {
                let v = b[c];
                for r in 0..top {
                    b[r] -= a[r + c * lda] * v;
                }
            }
        }
        is = top;
    }
}

/// One right-hand side of OpenBLAS's `dtrsm_LTUN` (`trsm_kernel_LT`, `GEMM_UNROLL_M =
/// 16`): rows in blocks of 16, then 8, 4, 2, 1 as the bits of `n` allow; each block first
/// subtracts the fused dot product with the solved rows (the GEMM kernel), then solves
/// itself in axpy form, multiplying by the reciprocal of the diagonal.
fn trsm_upper_trans_column(a: &[f64], lda: usize, n: usize, c: &mut [f64]) {
    let mut blocks = vec![16usize; n >> 4];
    for s in [8usize, 4, 2, 1] {
        if n & s != 0 {
            blocks.push(s);
        }
    }
    let mut r0 = 0;
    for bs in blocks {
        if r0 > 0 {
            for r in r0..r0 + bs {
                let mut acc = 0.0f64;
                for k in 0..r0 {
                    acc = a[k + r * lda].mul_add(c[k], acc);
                }
                c[r] = acc.mul_add(-1.0, c[r]);
            }
        }
        for i in 0..bs {
            let row = r0 + i;
            let inv = 1.0 / a[row + row * lda];
            let bb = c[row] * inv;
            c[row] = bb;
            for k in i + 1..bs {
                let rk = r0 + k;
                c[rk] = (-bb).mul_add(a[row + rk * lda], c[rk]);
            }
        }
        r0 += bs;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fmax_fmin_follow_glibc() {
        assert_eq!(fmax(-0.0, 0.0).to_bits(), 0.0f64.to_bits());
        assert_eq!(fmax(0.0, -0.0).to_bits(), (-0.0f64).to_bits());
        assert_eq!(fmin(0.0, -0.0).to_bits(), (-0.0f64).to_bits());
        assert_eq!(fmax(f64::NAN, 1.0), 1.0);
        assert_eq!(fmin(2.0, f64::NAN), 2.0);
    }

    #[test]
    fn small_exact_cases() {
        assert_eq!(ddot(&[1.0, 2.0, 3.0], &[4.0, 5.0, 6.0]), 32.0);
        let v: Vec<f64> = (1..=40).map(f64::from).collect();
        assert_eq!(ddot(&v, &v), (1..=40).map(|k| (k * k) as f64).sum::<f64>());
        assert_eq!(dnrm2(&[3.0, 4.0]), 5.0);
        assert_eq!(dnrm2(&[-7.0]), 7.0);
        assert!(dnrm2(&[1.0, f64::NAN]).is_nan());
        let mut y = [1.0, 1.0];
        daxpy(2.0, &[3.0, 4.0], &mut y);
        assert_eq!(y, [7.0, 9.0]);
    }

    #[test]
    fn cholesky_and_solves_agree_with_the_definition() {
        // A = U'U with U = [[2, 1, -1], [0, 3, 2], [0, 0, 1]].
        let u = [2.0, 0.0, 0.0, 1.0, 3.0, 0.0, -1.0, 2.0, 1.0];
        let mut a = [0.0; 9];
        for i in 0..3 {
            for j in 0..3 {
                a[i + 3 * j] = (0..3).map(|k| u[k + 3 * i] * u[k + 3 * j]).sum();
            }
        }
        assert_eq!(dpotrf_upper(&mut a, 3, 3), 0);
        for j in 0..3 {
            for i in 0..=j {
                assert!((a[i + 3 * j] - u[i + 3 * j]).abs() < 1e-12);
            }
        }
        let mut b = [0.0, 9.0, 3.0];
        assert_eq!(dtrtrs_upper(false, &u, 3, 3, &mut b, 3, 1), 0);
        assert_eq!(b, [1.0, 1.0, 3.0]);
        let mut b2 = [2.0, 4.0, 4.0, 2.0, 4.0, 4.0];
        assert_eq!(dtrtrs_upper(true, &u, 3, 3, &mut b2, 3, 2), 0);
        assert_eq!(b2, [1.0, 1.0, 3.0, 1.0, 1.0, 3.0]);
        let mut not_pd = [1.0, 2.0, 2.0, 1.0];
        assert_eq!(dpotrf_upper(&mut not_pd, 2, 2), 2);
        let singular = [1.0, 0.0, 0.0, 0.0];
        assert_eq!(
            dtrtrs_upper(true, &singular, 2, 2, &mut [1.0, 1.0], 2, 1),
            2
        );
    }
}
