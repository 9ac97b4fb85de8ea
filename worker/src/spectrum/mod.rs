//! Spectral energy of the recorded layer velocities (SPEC sections 5-6).

/// A rectangle of the (mu, Omega) plane, half-open on both axes (SPEC section 6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Band {
    /// `[Omega_min, Omega_max)`, in units of `w_ref`.
    pub omega: (f64, f64),
    /// `[mu_min, mu_max)`, in units of pi.
    pub mu_over_pi: (f64, f64),
}

impl Band {
    /// The paper's stripe `Gamma_i`, `i = 1..=5`: `Omega in [0, 2)`, `mu/pi in [0.2 (i-1), 0.2 i)`.
    pub fn stripe(i: usize) -> Band {
        Band {
            omega: (0.0, 2.0),
            mu_over_pi: (0.2 * (i as f64 - 1.0), 0.2 * i as f64),
        }
    }
}
