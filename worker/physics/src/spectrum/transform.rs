//! The 2D DFT of the windowed space-time array (SPEC section 5):
//! `V[p][q] = sum_k sum_l v[k][l] exp(-2 pi i (p k / n_z + q l / n_t))`.
//!
//! Computed with rustfft: one forward FFT of length `n_t` per layer, then one of length `n_z`
//! per frequency. The plans come from a per-thread [`FftPlannerScalar`], so each size is
//! planned once per thread and reused by every later spectrum. The scalar planner (not the
//! SIMD-detecting `FftPlanner`) is deliberate: its algorithm choice does not depend on the CPU's
//! instruction set, so the same binary gives the same bits on every machine of a cluster, not
//! only the same bits on one machine; at these sizes (about 100 x 200) the speed difference is
//! microseconds against a simulation of seconds.

use std::cell::RefCell;

use rustfft::num_complex::Complex;
use rustfft::{FftDirection, FftPlannerScalar};

thread_local! {
    static PLANNER: RefCell<FftPlannerScalar<f64>> = RefCell::new(FftPlannerScalar::new());
}

/// `V[p][q]`, row-major `[p][q]`, of the real row-major `n_z x n_t` array `v`.
/// Callers guarantee `n_z, n_t >= 1` and `v.len() == n_z * n_t`.
pub(super) fn dft2(v: &[f64], n_z: usize, n_t: usize) -> Vec<Complex<f64>> {
    let rows: Vec<Complex<f64>> = v.iter().map(|&x| Complex::new(x, 0.0)).collect();
    transform2(rows, n_z, n_t, FftDirection::Forward)
}

/// `sum_p sum_q X[p][q] exp(+2 pi i (p k / n_z + q l / n_t))`, row-major `[k][l]`: the
/// unnormalised inverse of [`dft2`] (the transpose of the DFT's matrix, conjugated), which
/// the band energy's adjoint applies (`gradient.rs`). Same planner, same layout.
pub(super) fn idft2(x: &[Complex<f64>], n_z: usize, n_t: usize) -> Vec<Complex<f64>> {
    transform2(x.to_vec(), n_z, n_t, FftDirection::Inverse)
}

/// The 2D transform of the row-major `n_z x n_t` array `rows` in `direction`
/// (unnormalised): along the second axis for every row, then along the first for every
/// column, on the transpose.
fn transform2(
    mut rows: Vec<Complex<f64>>,
    n_z: usize,
    n_t: usize,
    direction: FftDirection,
) -> Vec<Complex<f64>> {
    debug_assert!(n_z >= 1 && n_t >= 1 && rows.len() == n_z * n_t);
    let (fft_t, fft_z) = PLANNER.with(|p| {
        let mut p = p.borrow_mut();
        (p.plan_fft(n_t, direction), p.plan_fft(n_z, direction))
    });
    let zero = Complex::new(0.0, 0.0);
    let mut scratch = vec![
        zero;
        fft_t
            .get_inplace_scratch_len()
            .max(fft_z.get_inplace_scratch_len())
    ];

    // Along l (time), every layer: rows[k][q] = sum_l v[k][l] exp(-+2 pi i q l / n_t).
    fft_t.process_with_scratch(&mut rows, &mut scratch);

    // Along k (space), every frequency q, on the transpose cols[q][k].
    let mut cols = vec![zero; n_z * n_t];
    for k in 0..n_z {
        for q in 0..n_t {
            cols[q * n_z + k] = rows[k * n_t + q];
        }
    }
    fft_z.process_with_scratch(&mut cols, &mut scratch);
    for q in 0..n_t {
        for p in 0..n_z {
            rows[p * n_t + q] = cols[q * n_z + p];
        }
    }
    rows
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// Deterministic pseudo-random numbers in [-1, 1) (splitmix64), so tests need no crate.
    pub(crate) fn noise(seed: u64, n: usize) -> Vec<f64> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
                let mut z = s;
                z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
                z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
                z ^= z >> 31;
                (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
            })
            .collect()
    }

    /// SPEC section 5's double sum, term by term, O(n_z^2 n_t^2). The phase is reduced modulo
    /// one turn in integers first so that it stays accurate.
    pub(crate) fn direct_dft2(v: &[f64], n_z: usize, n_t: usize) -> Vec<Complex<f64>> {
        let mut out = vec![Complex::new(0.0, 0.0); n_z * n_t];
        for p in 0..n_z {
            for q in 0..n_t {
                let mut acc = Complex::new(0.0, 0.0);
                for k in 0..n_z {
                    for l in 0..n_t {
                        // p k / n_z + q l / n_t = ((p k mod n_z) n_t + (q l mod n_t) n_z) / (n_z n_t)
                        let num = ((p * k) % n_z) * n_t + ((q * l) % n_t) * n_z;
                        let phase = -2.0 * PI * num as f64 / (n_z * n_t) as f64;
                        acc += Complex::new(phase.cos(), phase.sin()) * v[k * n_t + l];
                    }
                }
                out[p * n_t + q] = acc;
            }
        }
        out
    }

    #[test]
    fn spectrum_fft_matches_direct_dft() {
        // Even and odd sizes, a prime, and the degenerate 1-point axes.
        for (i, &(n_z, n_t)) in [(6, 10), (5, 7), (4, 13), (1, 6), (7, 1), (1, 1)]
            .iter()
            .enumerate()
        {
            let v = noise(17 + i as u64, n_z * n_t);
            let fast = dft2(&v, n_z, n_t);
            let slow = direct_dft2(&v, n_z, n_t);
            // |V| <= sum |v| =: scale. Both sums round at ~1e-16 per term, so the absolute
            // error of either is a few 1e-16 * scale; 1e-12 * scale is the brief's bound with
            // three orders of margin.
            let scale: f64 = v.iter().map(|x| x.abs()).sum();
            for (a, b) in fast.iter().zip(&slow) {
                assert!((a - b).norm() <= 1e-12 * scale, "{n_z}x{n_t}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn spectrum_fft_is_deterministic() {
        let v = noise(3, 76 * 116);
        let a = dft2(&v, 76, 116);
        let b = dft2(&v, 76, 116);
        // A fresh thread has a fresh planner: still the same bits.
        let c = std::thread::spawn(move || dft2(&v, 76, 116))
            .join()
            .expect("thread");
        for ((x, y), z) in a.iter().zip(&b).zip(&c) {
            assert_eq!(x.re.to_bits(), y.re.to_bits());
            assert_eq!(x.im.to_bits(), y.im.to_bits());
            assert_eq!(x.re.to_bits(), z.re.to_bits());
            assert_eq!(x.im.to_bits(), z.im.to_bits());
        }
    }
}
