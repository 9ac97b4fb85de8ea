//! The adjoint of the band energy (SPEC sections 5-6): `dL(X, Gamma) / dv[k][l]` for every
//! recorded layer velocity, the seed of the pulse's reverse pass (`dem::adjoint`).
//!
//! `L = c sum_{(p, q) in W} |V[p][q]|^2` over the raw DFT cells `W` the band and direction
//! select (`c = dOmega dmu`; a forward cell `(p, q)` is raw `(p, (n_t - q) mod n_t)`, `both`
//! counts `q = 0` once), with `V = DFT2(taper * v)`. For real input,
//! `d|V[p][q]|^2 / dx[k][l] = 2 Re(conj(V[p][q]) e^{-i theta}) = 2 Re(V[p][q] e^{+i theta})`,
//! `theta = 2 pi (p k / n_z + q l / n_t)`, so
//! `dL / dx = 2 Re(IDFT2(c W V))` (the unnormalised inverse) and `dL / dv = taper * dL / dx`,
//! scattered back into the window's place in the recording (zero elsewhere).

use rustfft::num_complex::Complex;

use super::taper;
use super::transform::{dft2, idft2};
use super::window::WindowSlice;
use super::{Band, Spectrum};
use crate::dem::Recording;
use crate::error::Result;
use crate::experiment::{ColumnShape, Direction, Taper, Window};

impl Spectrum {
    /// `dL_b / dv[k][l]` for each band of `bands` on `direction`, row-major
    /// `[layer][sample]` like `rec.velocity`; `self` must be the spectrum of `rec` over
    /// `window` (its taper is used).
    pub fn band_seeds(
        &self,
        rec: &Recording,
        column: &ColumnShape,
        window: Window,
        bands: &[Band],
        direction: Direction,
    ) -> Result<Vec<Vec<f64>>> {
        let slice = WindowSlice::select(rec, column, window)?;
        let (n_z, n_t) = (slice.n_z(), slice.n_t());
        let mut v = slice.extract(rec)?;
        taper::apply(&mut v, n_z, n_t, self.taper());
        let spectrum = dft2(&v, n_z, n_t);
        let weights = match self.taper() {
            Taper::None => None,
            Taper::Hann => Some((taper::hann(n_z), taper::hann(n_t))),
        };
        let c = self.d_omega() * self.d_mu();
        let zero = Complex::new(0.0, 0.0);
        Ok(bands
            .iter()
            .map(|band| {
                let mut x = vec![zero; n_z * n_t];
                let qs = self.omega_range(band);
                for p in self.mu_range(band) {
                    for q in qs.clone() {
                        let forward = p * n_t + (n_t - q) % n_t;
                        let backward = p * n_t + q;
                        match direction {
                            Direction::Forward => x[forward] += spectrum[forward] * c,
                            Direction::Backward => x[backward] += spectrum[backward] * c,
                            Direction::Both => {
                                x[forward] += spectrum[forward] * c;
                                if q != 0 {
                                    x[backward] += spectrum[backward] * c;
                                }
                            }
                        }
                    }
                }
                let g = idft2(&x, n_z, n_t);
                let mut seed = vec![0.0; rec.velocity.len()];
                for (kk, k) in slice.layers.clone().enumerate() {
                    for (ll, l) in slice.samples.clone().enumerate() {
                        let w = weights.as_ref().map_or(1.0, |(wz, wt)| wz[kk] * wt[ll]);
                        seed[k * rec.samples + l] = 2.0 * g[kk * n_t + ll].re * w;
                    }
                }
                seed
            })
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::Experiment;

    /// A recording of the default column filled with noise.
    fn recording(seed: u64) -> (Recording, ColumnShape) {
        let exp = Experiment::default();
        let layers = exp.column.particle_layers();
        let samples = 150;
        let w_ref = 5.3e5;
        let mut s = seed;
        let velocity = (0..layers * samples)
            .map(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            })
            .collect();
        let rec = Recording {
            layers,
            samples,
            dt_s: std::f64::consts::PI / (4.0 * w_ref),
            w_ref,
            w_travel: w_ref,
            pulse_period: 2.0 * std::f64::consts::PI / (0.4 * w_ref),
            velocity,
        };
        (rec, exp.column)
    }

    /// The seed against central differences of the band energy itself, on every window,
    /// taper and direction: the band energy is quadratic in the velocities, so a central
    /// difference is exact up to round-off.
    #[test]
    fn seeds_are_the_band_energy_derivative() {
        let (rec, column) = recording(3);
        let bands = [
            Band::stripe(2),
            Band {
                omega: (0.0, 1.3),
                mu_over_pi: (0.0, 0.45),
            },
        ];
        for window in [Window::Detector, Window::Full] {
            for taper in [Taper::None, Taper::Hann] {
                for direction in [Direction::Forward, Direction::Backward, Direction::Both] {
                    let energy = |r: &Recording| {
                        Spectrum::compute(r, &column, window, taper)
                            .expect("spectrum")
                            .band_energies(&bands, direction)
                    };
                    let s = Spectrum::compute(&rec, &column, window, taper).expect("spectrum");
                    let seeds = s
                        .band_seeds(&rec, &column, window, &bands, direction)
                        .expect("seeds");
                    let base = energy(&rec);
                    // Probe a spread of entries: inside the window, at its edges, outside.
                    for idx in (0..rec.velocity.len()).step_by(97) {
                        let h = 1e-4;
                        let mut up = rec.clone();
                        up.velocity[idx] += h;
                        let mut down = rec.clone();
                        down.velocity[idx] -= h;
                        let (eu, ed) = (energy(&up), energy(&down));
                        for b in 0..bands.len() {
                            let numeric = (eu[b] - ed[b]) / (2.0 * h);
                            let analytic = seeds[b][idx];
                            // Round-off of L (~1e-16 L) over 2h.
                            let tol = 1e-9 * base[b].abs().max(1e-300) / h + 1e-7 * analytic.abs();
                            assert!(
                                (numeric - analytic).abs() <= tol,
                                "{window:?} {taper:?} {direction:?} band {b} idx {idx}: \
                                 {analytic} vs {numeric}"
                            );
                        }
                    }
                }
            }
        }
    }
}
