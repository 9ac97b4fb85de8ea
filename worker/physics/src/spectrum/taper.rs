//! The taper applied before the DFT (SPEC section 5, "Taper").
//!
//! SPEC asks for "a Hann window along both axes" without saying which Hann. We use the
//! **periodic** (DFT-even) Hann, `w_j = 0.5 - 0.5 cos(2 pi j / n)`, `j = 0 .. n-1`
//! (Harris 1978; `scipy.signal.get_window("hann", n)`; `numpy.hanning(n + 1)[:-1]`), not the
//! symmetric one `0.5 - 0.5 cos(2 pi j / (n - 1))` (`numpy.hanning(n)`), because:
//!
//! - its DFT has exactly three non-zero coefficients, `(-1/4, 1/2, -1/4)` at bins `-1, 0, 1`,
//!   so the tapered spectrum is the untapered `V` convolved with that kernel along each axis:
//!   a wave on a grid frequency stays inside its 3 x 3 neighbourhood of cells, and the
//!   sidelobes of off-grid waves fall as `1/f^3`, which is what lets deep gaps show;
//! - the symmetric window is meant for filter design; on a DFT grid its kernel is not finite
//!   and it wastes one sample (both ends are zero).
//!
//! A window of length 1 is `[1]` (there is nothing to taper along an axis of one point, and
//! the periodic formula would zero the whole array).

use std::f64::consts::PI;

use crate::experiment::Taper;

/// The periodic Hann window of length `n`, `w_j = 0.5 - 0.5 cos(2 pi j / n)` for
/// `j = 0 .. n-1`, and `[1]` for `n = 1` (see the module notes for why periodic).
pub fn hann(n: usize) -> Vec<f64> {
    if n == 1 {
        return vec![1.0];
    }
    (0..n)
        .map(|j| 0.5 - 0.5 * (2.0 * PI * j as f64 / n as f64).cos())
        .collect()
}

/// Multiplies the row-major `n_z x n_t` array `v` by `w_z[k] w_t[l]` (SPEC section 5: Hann
/// along both axes), or leaves it alone for [`Taper::None`].
pub(super) fn apply(v: &mut [f64], n_z: usize, n_t: usize, taper: Taper) {
    match taper {
        Taper::None => {}
        Taper::Hann => {
            let (w_z, w_t) = (hann(n_z), hann(n_t));
            for (row, wk) in v.chunks_exact_mut(n_t).zip(&w_z) {
                for (x, wl) in row.iter_mut().zip(&w_t) {
                    *x *= wk * wl;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spectrum_hann_is_periodic() {
        // w_0 = 0, peak 1 at j = n/2, and w_j = w_{n-j}: DFT-even. 1e-15: a few ulp of cos.
        for n in [2, 5, 8, 116] {
            let w = hann(n);
            assert_eq!(w.len(), n);
            assert_eq!(w[0], 0.0);
            for j in 1..n {
                assert!((w[j] - w[n - j]).abs() < 1e-15, "n {n} j {j}");
            }
            if n % 2 == 0 {
                assert!((w[n / 2] - 1.0).abs() < 1e-15);
            }
        }
        assert_eq!(hann(1), vec![1.0]);
        assert!(hann(0).is_empty());
    }

    #[test]
    fn spectrum_taper_applies_along_both_axes() {
        let (n_z, n_t) = (3, 4);
        let mut v = vec![1.0; n_z * n_t];
        apply(&mut v, n_z, n_t, Taper::Hann);
        let (w_z, w_t) = (hann(n_z), hann(n_t));
        for k in 0..n_z {
            for l in 0..n_t {
                assert_eq!(v[k * n_t + l], w_z[k] * w_t[l]);
            }
        }
        let mut u = vec![2.5; 6];
        apply(&mut u, 2, 3, Taper::None);
        assert_eq!(u, vec![2.5; 6]);
    }
}
