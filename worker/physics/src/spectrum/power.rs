//! The power spectrum `S = |V|^2` on SPEC's axes, per direction (SPEC section 5, "Axes").

use std::f64::consts::PI;

use super::taper;
use super::transform::dft2;
use super::window::WindowSlice;
use crate::dem::Recording;
use crate::error::{Error, Result};
use crate::experiment::{ColumnShape, Direction, Taper, Window};

/// The power `S = |V[p][q]|^2` of one windowed, tapered recording (SPEC section 5), with the
/// axes and cell sizes needed to read it:
///
/// - wavenumber rows `p = 0 ..= n_z / 2`, `mu_p / pi = 2 p / n_z`;
/// - frequency columns `q = 0 .. ceil(n_t / 2)` (that is `0 <= q < n_t / 2`),
///   `Omega_q = 8 q / n_t` (`= 2 pi q / (n_t dt_s w_ref)` with `dt_s = pi / (4 w_ref)`);
/// - forward `S(mu_p, Omega_q) = |V[p][(n_t - q) mod n_t]|^2`, backward `|V[p][q]|^2`, both the
///   sum with the shared `q = 0` column once.
#[derive(Debug, Clone, PartialEq)]
pub struct Spectrum {
    n_z: usize,
    n_t: usize,
    taper: Taper,
    /// `|V[p][q]|^2` for every `p < n_z`, `q < n_t`, row-major `[p][q]`.
    power: Vec<f64>,
}

/// One direction of a [`Spectrum`] on its axes, for plots and the HTTP `spectrum` field.
///
/// `energy` is row-major: row `i` is wavenumber `mu_over_pi[i]`, column `j` is frequency
/// `omega[j]`, so `energy[i * omega.len() + j] = S(mu_i, Omega_j)`. It holds `S = |V|^2`
/// itself; a cell's contribution to a band integral is `S * d_mu * d_omega`, so summing
/// `energy` over a band's cells times `d_mu * d_omega` gives [`Spectrum::band_energy`].
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    /// `mu_p / pi = 2 p / n_z`, `p = 0 ..= n_z / 2` (units of pi).
    pub mu_over_pi: Vec<f64>,
    /// `Omega_q = 8 q / n_t`, `0 <= q < n_t / 2` (units of `w_ref`).
    pub omega: Vec<f64>,
    /// Cell width along mu, `2 pi / n_z`, radians (SPEC section 6).
    pub d_mu: f64,
    /// Cell width along Omega, `8 / n_t` (SPEC section 6).
    pub d_omega: f64,
    /// `S`, row-major `[mu][omega]`, `mu_over_pi.len() * omega.len()` values.
    pub energy: Vec<f64>,
}

impl Grid {
    /// `S` at row `i` (wavenumber `mu_over_pi[i]`) and column `j` (frequency `omega[j]`).
    ///
    /// # Panics
    /// If `i` or `j` is out of range.
    pub fn at(&self, i: usize, j: usize) -> f64 {
        assert!(j < self.omega.len(), "omega index {j} out of range");
        self.energy[i * self.omega.len() + j]
    }
}

impl Spectrum {
    /// The spectrum of `rec` (a recording of `column`) over `window` with `taper`
    /// (SPEC section 5): selects the [`WindowSlice`], then [`Spectrum::from_array`].
    ///
    /// Errors as [`WindowSlice::select`], plus [`Error::Simulation`] for a non-finite velocity
    /// inside the window.
    pub fn compute(
        rec: &Recording,
        column: &ColumnShape,
        window: Window,
        taper: Taper,
    ) -> Result<Spectrum> {
        let slice = WindowSlice::select(rec, column, window)?;
        let v = slice.extract(rec)?;
        Spectrum::from_array(&v, slice.n_z(), slice.n_t(), taper)
    }

    /// The spectrum of a real row-major array `v[k][l]` (`k < n_z` layers, `l < n_t` samples,
    /// sampled at `dt_s = pi / (4 w_ref)`), tapered first.
    ///
    /// Errors ([`Error::Invalid`], field `velocity`): an empty axis, `v.len() != n_z * n_t`,
    /// or a non-finite value.
    pub fn from_array(v: &[f64], n_z: usize, n_t: usize, taper: Taper) -> Result<Spectrum> {
        if n_z == 0 || n_t == 0 {
            return Err(Error::invalid(
                "velocity",
                format!("the spectrum needs at least one layer and one sample, got {n_z} x {n_t}"),
            ));
        }
        if n_z.checked_mul(n_t) != Some(v.len()) {
            return Err(Error::invalid(
                "velocity",
                format!("expected n_z x n_t = {n_z} x {n_t} values, got {}", v.len()),
            ));
        }
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(Error::invalid(
                "velocity",
                format!("non-finite value {} at [{}][{}]", v[i], i / n_t, i % n_t),
            ));
        }
        let mut v = v.to_vec();
        taper::apply(&mut v, n_z, n_t, taper);
        let power = dft2(&v, n_z, n_t).iter().map(|c| c.norm_sqr()).collect();
        Ok(Spectrum {
            n_z,
            n_t,
            taper,
            power,
        })
    }

    /// Layers in the window, `n_z`.
    pub fn n_z(&self) -> usize {
        self.n_z
    }

    /// Samples in the window, `n_t`.
    pub fn n_t(&self) -> usize {
        self.n_t
    }

    /// The taper applied before the DFT.
    pub fn taper(&self) -> Taper {
        self.taper
    }

    /// Number of wavenumber rows, `p = 0 ..= n_z / 2`.
    pub fn mu_count(&self) -> usize {
        self.n_z / 2 + 1
    }

    /// Number of frequency columns, `0 <= q < n_t / 2`, i.e. `ceil(n_t / 2)`.
    pub fn omega_count(&self) -> usize {
        self.n_t.div_ceil(2)
    }

    /// `mu_p / pi = 2 p / n_z` (SPEC section 5), computed from the integers.
    pub fn mu_over_pi(&self, p: usize) -> f64 {
        (2 * p) as f64 / self.n_z as f64
    }

    /// `Omega_q = 8 q / n_t` (SPEC section 5), computed from the integers.
    pub fn omega(&self, q: usize) -> f64 {
        (8 * q) as f64 / self.n_t as f64
    }

    /// `dmu = 2 pi / n_z`, radians (SPEC section 6).
    pub fn d_mu(&self) -> f64 {
        2.0 * PI / self.n_z as f64
    }

    /// `dOmega = 8 / n_t` (SPEC section 6).
    pub fn d_omega(&self) -> f64 {
        8.0 / self.n_t as f64
    }

    /// The raw `|V[p][q]|^2`, any `p < n_z`, `q < n_t`.
    ///
    /// # Panics
    /// If `p` or `q` is out of range.
    pub fn power(&self, p: usize, q: usize) -> f64 {
        assert!(
            p < self.n_z && q < self.n_t,
            "({p}, {q}) outside {} x {}",
            self.n_z,
            self.n_t
        );
        self.power[p * self.n_t + q]
    }

    /// `S(mu_p, Omega_q)` for `direction` (SPEC section 5): forward
    /// `|V[p][(n_t - q) mod n_t]|^2`, backward `|V[p][q]|^2`, both their sum with `q = 0` once.
    ///
    /// # Panics
    /// If `p >= mu_count()` or `q >= omega_count()`.
    pub fn cell(&self, direction: Direction, p: usize, q: usize) -> f64 {
        assert!(
            p < self.mu_count() && q < self.omega_count(),
            "({p}, {q}) outside the {} x {} grid",
            self.mu_count(),
            self.omega_count()
        );
        let row = &self.power[p * self.n_t..(p + 1) * self.n_t];
        let forward = row[(self.n_t - q) % self.n_t];
        let backward = row[q];
        match direction {
            Direction::Forward => forward,
            Direction::Backward => backward,
            Direction::Both if q == 0 => forward,
            Direction::Both => forward + backward,
        }
    }

    /// `S` for `direction` on the whole grid of SPEC section 5 (rows mu, columns Omega).
    pub fn energy(&self, direction: Direction) -> Grid {
        let (rows, cols) = (self.mu_count(), self.omega_count());
        let mut energy = Vec::with_capacity(rows * cols);
        for p in 0..rows {
            energy.extend((0..cols).map(|q| self.cell(direction, p, q)));
        }
        Grid {
            mu_over_pi: (0..rows).map(|p| self.mu_over_pi(p)).collect(),
            omega: (0..cols).map(|q| self.omega(q)).collect(),
            d_mu: self.d_mu(),
            d_omega: self.d_omega(),
            energy,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::transform::tests::{direct_dft2, noise};
    use super::*;
    use rustfft::num_complex::Complex;

    /// `cos(2 pi (p0 k / n_z - s q0 l / n_t))`: forward for `s = 1`, backward for `s = -1`.
    fn wave(n_z: usize, n_t: usize, p0: usize, q0: usize, s: f64) -> Vec<f64> {
        let mut v = Vec::with_capacity(n_z * n_t);
        for k in 0..n_z {
            for l in 0..n_t {
                let mu0 = 2.0 * PI * p0 as f64 / n_z as f64;
                let w0dt = 2.0 * PI * q0 as f64 / n_t as f64;
                v.push((mu0 * k as f64 - s * w0dt * l as f64).cos());
            }
        }
        v
    }

    fn total(grid: &Grid) -> f64 {
        grid.energy.iter().sum()
    }

    #[test]
    fn spectrum_forward_wave_lands_in_forward_cell() {
        // cos(mu0 k - w0 t) must appear at (mu0, Omega0) of the forward quadrant (SPEC 5).
        for &(n_z, n_t, p0, q0) in &[(76, 116, 20, 17), (9, 15, 2, 3), (76, 116, 1, 57)] {
            let s = Spectrum::from_array(&wave(n_z, n_t, p0, q0, 1.0), n_z, n_t, Taper::None)
                .expect("spectrum");
            let both = s.energy(Direction::Both);
            let fwd = s.cell(Direction::Forward, p0, q0);
            // On grid frequencies an untapered DFT has no leakage: the only energy elsewhere
            // is rounding, relative ~1e-30. The brief asks for >= 99%; 1 - 1e-12 also holds.
            assert!(fwd / total(&both) >= 0.99, "{n_z}x{n_t}");
            assert!(fwd / total(&both) > 1.0 - 1e-12, "{n_z}x{n_t}");
            // Its amplitude: half of cos at (p0, -q0): |V| = n_z n_t / 2.
            let expect = (n_z * n_t) as f64 * (n_z * n_t) as f64 / 4.0;
            assert!((fwd - expect).abs() < 1e-9 * expect);
            assert!(s.cell(Direction::Backward, p0, q0) < 1e-12 * fwd);
        }
    }

    #[test]
    fn spectrum_backward_wave_lands_in_backward_cell() {
        for &(n_z, n_t, p0, q0) in &[(76, 116, 20, 17), (9, 15, 2, 3)] {
            let s = Spectrum::from_array(&wave(n_z, n_t, p0, q0, -1.0), n_z, n_t, Taper::None)
                .expect("spectrum");
            let both = s.energy(Direction::Both);
            let bwd = s.cell(Direction::Backward, p0, q0);
            // Same reasoning as the forward case.
            assert!(bwd / total(&both) >= 0.99);
            assert!(bwd / total(&both) > 1.0 - 1e-12);
            assert!(s.cell(Direction::Forward, p0, q0) < 1e-12 * bwd);
        }
    }

    #[test]
    fn spectrum_hann_wave_stays_in_its_neighbourhood() {
        // Periodic Hann: a grid wave spreads over exactly the 3 x 3 cells around it
        // (kernel (-1/4, 1/2, -1/4) per axis), the centre keeping (1/2 * 1/2)^2 of the
        // untapered power. 1e-12: rounding only, as above.
        let (n_z, n_t, p0, q0) = (76, 116, 20, 17);
        let v = wave(n_z, n_t, p0, q0, 1.0);
        let plain = Spectrum::from_array(&v, n_z, n_t, Taper::None).expect("none");
        let hann = Spectrum::from_array(&v, n_z, n_t, Taper::Hann).expect("hann");
        let mut near = 0.0;
        for p in p0 - 1..=p0 + 1 {
            for q in q0 - 1..=q0 + 1 {
                near += hann.cell(Direction::Forward, p, q);
            }
        }
        assert!(near / total(&hann.energy(Direction::Both)) > 1.0 - 1e-12);
        let centre = hann.cell(Direction::Forward, p0, q0);
        let ratio = centre / plain.cell(Direction::Forward, p0, q0);
        assert!((ratio - 1.0 / 16.0).abs() < 1e-12, "{ratio}");
    }

    #[test]
    fn spectrum_hann_is_the_three_point_convolution() {
        // The tapered V equals the untapered V convolved with (-1/4, 1/2, -1/4) along each
        // axis (periodic Hann; a symmetric Hann would fail this). Tolerance: 1e-12 of
        // sum |v|, the bound on |V|, as in the FFT test.
        let (n_z, n_t) = (6, 9);
        let v = noise(5, n_z * n_t);
        let plain = direct_dft2(&v, n_z, n_t);
        let hann = Spectrum::from_array(&v, n_z, n_t, Taper::Hann).expect("hann");
        let c = [(-1isize, -0.25), (0, 0.5), (1, -0.25)];
        let scale: f64 = v.iter().map(|x| x.abs()).sum();
        for p in 0..n_z {
            for q in 0..n_t {
                let mut acc = Complex::new(0.0, 0.0);
                for &(a, ca) in &c {
                    for &(b, cb) in &c {
                        let pp = (p as isize + a).rem_euclid(n_z as isize) as usize;
                        let qq = (q as isize + b).rem_euclid(n_t as isize) as usize;
                        acc += plain[pp * n_t + qq] * (ca * cb);
                    }
                }
                let err = (acc.norm_sqr() - hann.power(p, q)).abs();
                assert!(err <= 1e-12 * scale * scale, "({p}, {q})");
            }
        }
    }

    #[test]
    fn spectrum_parseval() {
        // sum_pq |V|^2 = n_z n_t sum_kl v^2. Every term is positive, so both sums are
        // accurate to ~n eps relative; 1e-12 relative leaves ample margin.
        for &(n_z, n_t) in &[(76, 116), (5, 7), (100, 173)] {
            for taper in [Taper::None, Taper::Hann] {
                let v = noise(11, n_z * n_t);
                let s = Spectrum::from_array(&v, n_z, n_t, taper).expect("spectrum");
                let mut tapered = v.clone();
                super::super::taper::apply(&mut tapered, n_z, n_t, taper);
                let lhs: f64 = s.power.iter().sum();
                let rhs = (n_z * n_t) as f64 * tapered.iter().map(|x| x * x).sum::<f64>();
                assert!(((lhs - rhs) / rhs).abs() < 1e-12, "{n_z}x{n_t} {taper:?}");
            }
        }
    }

    #[test]
    fn spectrum_axes_and_both() {
        let (n_z, n_t) = (76, 116);
        let s = Spectrum::from_array(&noise(2, n_z * n_t), n_z, n_t, Taper::None).expect("s");
        let g = s.energy(Direction::Forward);
        assert_eq!(g.mu_over_pi.len(), 39); // p = 0..=38, mu = pi included
        assert_eq!(g.omega.len(), 58); // q = 0..=57, Omega = 4 excluded
        assert_eq!(g.mu_over_pi[38], 1.0);
        assert_eq!(g.omega[29], 2.0);
        assert_eq!(g.energy.len(), 39 * 58);
        assert_eq!(g.d_omega, 8.0 / 116.0);
        // Odd sizes: p <= 2.5, q < 3.5.
        let odd = Spectrum::from_array(&noise(2, 35), 5, 7, Taper::None).expect("odd");
        assert_eq!((odd.mu_count(), odd.omega_count()), (3, 4));
        // Forward reads q from the top, backward from the bottom, both sums, q = 0 once.
        let f = s.energy(Direction::Forward);
        let b = s.energy(Direction::Backward);
        let both = s.energy(Direction::Both);
        for p in 0..39 {
            assert_eq!(f.at(p, 0), s.power(p, 0));
            assert_eq!(both.at(p, 0), s.power(p, 0));
            for q in 1..58 {
                assert_eq!(f.at(p, q), s.power(p, n_t - q));
                assert_eq!(b.at(p, q), s.power(p, q));
                assert_eq!(both.at(p, q), f.at(p, q) + b.at(p, q));
            }
        }
    }

    #[test]
    fn spectrum_compute_uses_the_window() {
        // A recording whose value encodes (k, l): compute() must transform exactly the
        // selected block, with k and l restarted at 0.
        let column = ColumnShape {
            k: 2,
            n: 8,
            buffer: 1,
            crystal: 2,
            detector: 3,
        };
        let w_ref = 2.0;
        let (layers, samples) = (16, 60);
        let velocity: Vec<f64> = (0..layers * samples)
            .map(|i| ((i * 7919) % 101) as f64 - 50.0)
            .collect();
        let rec = Recording {
            layers,
            samples,
            dt_s: PI / (4.0 * w_ref),
            w_ref,
            w_travel: w_ref,
            pulse_period: 2.0 * PI / (0.4 * w_ref),
            velocity,
        };
        for window in [Window::Detector, Window::Full] {
            for taper in [Taper::None, Taper::Hann] {
                let slice = WindowSlice::select(&rec, &column, window).expect("slice");
                let mut block = Vec::new();
                for k in slice.layers.clone() {
                    block.extend_from_slice(&rec.layer(k)[slice.samples.clone()]);
                }
                let a = Spectrum::compute(&rec, &column, window, taper).expect("compute");
                let b = Spectrum::from_array(&block, slice.n_z(), slice.n_t(), taper).expect("b");
                assert_eq!(a, b);
            }
        }
        // Detector: k0 = 2 (1 + 1 + 2) = 8 .. 2N - 3 = 13;
        // samples (7 / 2) / (pi / 8) = 8.9 -> 9 .. (12 / 2 + 5 pi / 2) / (pi / 8) = 35.3 -> 35.
        let slice = WindowSlice::select(&rec, &column, Window::Detector).expect("slice");
        assert_eq!((slice.layers, slice.samples), (8..14, 9..36));
    }

    #[test]
    fn spectrum_from_array_rejects_bad_input() {
        for (v, n_z, n_t) in [
            (vec![], 0, 3),
            (vec![], 3, 0),
            (vec![1.0; 5], 2, 3),
            (vec![1.0, f64::INFINITY, 0.0, 0.0], 2, 2),
        ] {
            let err = Spectrum::from_array(&v, n_z, n_t, Taper::None).expect_err("bad");
            assert_eq!(err.field(), Some("velocity"), "{err}");
        }
        // usize overflow of n_z * n_t is an error, not a panic.
        assert!(Spectrum::from_array(&[], usize::MAX, 2, Taper::None).is_err());
    }

    #[test]
    fn spectrum_is_deterministic() {
        let v = noise(9, 76 * 116);
        let a = Spectrum::from_array(&v, 76, 116, Taper::Hann).expect("a");
        let b = Spectrum::from_array(&v, 76, 116, Taper::Hann).expect("b");
        assert!(a
            .power
            .iter()
            .zip(&b.power)
            .all(|(x, y)| x.to_bits() == y.to_bits()));
    }
}
