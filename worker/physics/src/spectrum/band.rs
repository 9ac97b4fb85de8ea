//! Band integrals `L(X, Gamma)` (SPEC section 6) with SPEC section 5's cell assignment.
//!
//! A cell belongs to a band by its index: its coordinate is computed from the integers
//! (`mu_p / pi = 2 p / n_z`, `Omega_q = 8 q / n_t`) and it is inside `[a, b)` when the
//! coordinate is `>= a - 1e-9` and `< b - 1e-9`. The shift by `-1e-9` puts a cell that sits on
//! an edge (up to rounding of `a` or `b`, e.g. `0.2 * 3 = 0.6000000000000001`) in the band
//! that starts there: `mu = 0.6 pi` is in `Gamma_4`, not `Gamma_3`.

use std::ops::Range;

use super::{Band, Spectrum};
use crate::error::{Error, Result};
use crate::experiment::Direction;

/// SPEC section 5: the shift of both band edges, in the coordinate's units.
const EDGE: f64 = 1e-9;

/// The indices `i < count` whose coordinate `coord(i)` (increasing in `i`) is inside
/// `[a, b)` by the SPEC section 5 rule. Empty for NaN edges.
fn index_range(count: usize, coord: impl Fn(usize) -> f64, (a, b): (f64, f64)) -> Range<usize> {
    let first = (0..count).find(|&i| coord(i) >= a - EDGE).unwrap_or(count);
    // Coordinates increase with i: the cells below b - EDGE are a prefix.
    let end = (0..count).take_while(|&i| coord(i) < b - EDGE).count();
    first..end.max(first)
}

impl Band {
    /// Checks both intervals are finite and non-empty (`min < max`); errors name the field
    /// `band.omega` or `band.mu_over_pi`.
    pub fn validate(&self) -> Result<()> {
        for (field, (lo, hi)) in [
            ("band.omega", self.omega),
            ("band.mu_over_pi", self.mu_over_pi),
        ] {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(Error::invalid(
                    field,
                    format!("must be a finite half-open interval [min, max) with min < max, got [{lo}, {hi})"),
                ));
            }
        }
        Ok(())
    }
}

impl Spectrum {
    /// The wavenumber rows `p` of the grid inside `band.mu_over_pi` (SPEC section 5).
    pub fn mu_range(&self, band: &Band) -> Range<usize> {
        index_range(self.mu_count(), |p| self.mu_over_pi(p), band.mu_over_pi)
    }

    /// The frequency columns `q` of the grid inside `band.omega` (SPEC section 5).
    pub fn omega_range(&self, band: &Band) -> Range<usize> {
        index_range(self.omega_count(), |q| self.omega(q), band.omega)
    }

    /// `L(X, Gamma) = sum over the cells inside band of S * dOmega * dmu` (SPEC section 6),
    /// `dmu = 2 pi / n_z` radians, `dOmega = 8 / n_t`, on the `direction` spectrum. A band
    /// holding no cell (or an invalid one, see [`Band::validate`]) gives 0.
    pub fn band_energy(&self, band: &Band, direction: Direction) -> f64 {
        let qs = self.omega_range(band);
        let mut sum = 0.0;
        for p in self.mu_range(band) {
            for q in qs.clone() {
                sum += self.cell(direction, p, q);
            }
        }
        sum * self.d_omega() * self.d_mu()
    }

    /// [`Spectrum::band_energy`] of every band, in order (SPEC section 6: one simulation,
    /// every band).
    pub fn band_energies(&self, bands: &[Band], direction: Direction) -> Vec<f64> {
        bands
            .iter()
            .map(|b| self.band_energy(b, direction))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::super::transform::tests::noise;
    use super::*;
    use crate::experiment::Taper;

    fn spectrum(n_z: usize, n_t: usize, seed: u64) -> Spectrum {
        Spectrum::from_array(&noise(seed, n_z * n_t), n_z, n_t, Taper::None).expect("spectrum")
    }

    fn band(omega: (f64, f64), mu_over_pi: (f64, f64)) -> Band {
        Band { omega, mu_over_pi }
    }

    #[test]
    fn spectrum_band_mu_edge_goes_up() {
        // n_z = 10: mu/pi = 0, 0.2, 0.4, 0.6, 0.8, 1.0 exactly at p = 0..=5, while the stripe
        // edges are 0.2 * i, e.g. 0.6000000000000001: every edge cell starts its stripe.
        let s = spectrum(10, 16, 1);
        assert_eq!(Band::stripe(4).mu_over_pi.0, 0.2 * 3.0);
        assert_ne!(0.2 * 3.0, 0.6);
        for i in 1..=5 {
            assert_eq!(s.mu_range(&Band::stripe(i)), i - 1..i, "Gamma_{i}");
        }
        // mu = 0.6 pi in Gamma_4, not Gamma_3, also for n_z = 20 and 50.
        for n_z in [20, 50] {
            let s = spectrum(n_z, 4, 2);
            let p06 = 3 * n_z / 10;
            assert_eq!(s.mu_over_pi(p06), 0.6);
            assert!(s.mu_range(&Band::stripe(4)).contains(&p06));
            assert!(!s.mu_range(&Band::stripe(3)).contains(&p06));
        }
        // A value a hair (< 1e-9) below the edge still counts as the edge.
        let r = s.mu_range(&band((0.0, 2.0), (0.6 - 1e-12, 0.8 + 1e-12)));
        assert_eq!(r, 3..4);
        // Default detector: n_z = 76, Gamma_4 = p 23..=30 (2 * 23 / 76 = 0.605).
        assert_eq!(spectrum(76, 4, 3).mu_range(&Band::stripe(4)), 23..31);
    }

    #[test]
    fn spectrum_band_omega_edges() {
        // n_t = 116 (default): Omega_q = 8 q / 116, Omega = 2 exactly at q = 29, which
        // belongs to [2, 4), not [0, 2); q = 58 (Omega = 4, Nyquist) is not on the grid.
        let s = spectrum(4, 116, 4);
        assert_eq!(s.omega(29), 2.0);
        assert_eq!(s.omega_range(&band((0.0, 2.0), (0.0, 1.0))), 0..29);
        assert_eq!(s.omega_range(&band((2.0, 4.0), (0.0, 1.0))), 29..58);
        assert_eq!(s.omega_range(&band((2.0, 10.0), (0.0, 1.0))), 29..58);
        // 0.1 * 3 = 0.30000000000000004 vs Omega = 8 * 3 / 80 = 0.3: the edge cell goes up.
        let s = spectrum(4, 80, 5);
        assert_eq!(s.omega(3), 0.3);
        assert_eq!(s.omega_range(&band((0.1 * 3.0, 1.0), (0.0, 1.0))), 3..10);
        assert_eq!(s.omega_range(&band((0.0, 0.1 * 3.0), (0.0, 1.0))), 0..3);
        // Empty and NaN bands hold nothing and integrate to 0.
        assert_eq!(s.omega_range(&band((1.0, 1.0), (0.0, 1.0))).len(), 0);
        assert_eq!(s.omega_range(&band((f64::NAN, 1.0), (0.0, 1.0))).len(), 0);
        assert_eq!(
            s.band_energy(&band((1.0, 0.5), (0.0, 1.0)), Direction::Both),
            0.0
        );
    }

    #[test]
    fn spectrum_stripes_sum_to_the_half_plane() {
        // Gamma_1..5 tile mu/pi in [0, 1) x Omega in [0, 2): their integrals sum to the
        // forward energy of all cells with Omega < 2 and mu < pi. With an even n_z the row
        // mu = pi (p = n_z / 2) is in no stripe ([0.8, 1.0) is half-open); with an odd n_z
        // that row does not exist and the stripes cover the whole Omega < 2 half-plane.
        // 1e-12 relative: the same positive terms summed in another order.
        for &(n_z, n_t) in &[(76, 116), (75, 117), (10, 16)] {
            let s = spectrum(n_z, n_t, 6);
            for direction in [Direction::Forward, Direction::Backward, Direction::Both] {
                let stripes: f64 = s
                    .band_energies(&(1..=5).map(Band::stripe).collect::<Vec<_>>(), direction)
                    .iter()
                    .sum();
                let g = s.energy(direction);
                let mut plane = 0.0;
                for (i, &mu) in g.mu_over_pi.iter().enumerate() {
                    for (j, &omega) in g.omega.iter().enumerate() {
                        if omega < 2.0 && (mu < 1.0 || n_z % 2 == 1) {
                            plane += g.at(i, j);
                        }
                    }
                }
                plane *= g.d_mu * g.d_omega;
                assert!(
                    ((stripes - plane) / plane).abs() < 1e-12,
                    "{n_z}x{n_t} {direction:?}: {stripes} vs {plane}"
                );
            }
        }
    }

    #[test]
    fn spectrum_band_energy_weights() {
        // L is S dOmega dmu: a band holding exactly one cell gives that cell times
        // (8 / n_t)(2 pi / n_z), bit for bit the same product.
        let s = spectrum(76, 116, 7);
        let one = band(
            (8.0 * 5.0 / 116.0, 8.0 * 6.0 / 116.0),
            (2.0 * 7.0 / 76.0, 2.0 * 8.0 / 76.0),
        );
        assert_eq!((s.mu_range(&one), s.omega_range(&one)), (7..8, 5..6));
        for d in [Direction::Forward, Direction::Backward, Direction::Both] {
            let expect = s.cell(d, 7, 5) * s.d_omega() * s.d_mu();
            assert_eq!(s.band_energy(&one, d), expect);
        }
        assert_eq!(s.d_mu(), 2.0 * std::f64::consts::PI / 76.0);
        // Both = forward + backward except the q = 0 column, counted once.
        let all = band((0.0, 4.0), (0.0, 1.5));
        let zero = band((0.0, 1e-6), (0.0, 1.5));
        let f = s.band_energy(&all, Direction::Forward);
        let b = s.band_energy(&all, Direction::Backward);
        let z = s.band_energy(&zero, Direction::Forward);
        let both = s.band_energy(&all, Direction::Both);
        assert!(((f + b - z - both) / both).abs() < 1e-12);
    }

    #[test]
    fn spectrum_band_validate() {
        Band::stripe(1).validate().expect("stripe");
        let e = band((2.0, 1.0), (0.0, 1.0)).validate().expect_err("omega");
        assert_eq!(e.field(), Some("band.omega"));
        let e = band((0.0, 1.0), (0.5, f64::NAN))
            .validate()
            .expect_err("mu");
        assert_eq!(e.field(), Some("band.mu_over_pi"));
    }
}
