//! Spectral energy of the recorded layer velocities (SPEC sections 5-6).
//!
//! The pipeline, one file per idea:
//! - `window.rs`: which layers and samples of a [`Recording`](crate::dem::Recording) are
//!   transformed ([`WindowSlice`], SPEC section 5, "Window").
//! - `taper.rs`: the optional Hann window applied along both axes before the DFT ([`hann`]).
//! - `transform.rs`: the 2D DFT `V[p][q]` of the real space-time array, with rustfft.
//! - `power.rs`: [`Spectrum`], `S = |V|^2` on the SPEC axes, read per [`Direction`] as a
//!   [`Grid`] (SPEC section 5, "Axes").
//! - `band.rs`: band integrals `L(X, Gamma)` over a [`Band`] (SPEC section 6).
//!
//! Everything here is pure: no IO, no serde, no threads, and the same input gives the same
//! bits.
//!
//! ```
//! use physics::experiment::{Direction, Taper};
//! use physics::spectrum::{Band, Spectrum};
//!
//! // A forward wave cos(mu0 k - w0 t) on an 8 x 16 grid, mu0 = 2 pi 2/8, w0 dt = 2 pi 3/16.
//! let (n_z, n_t) = (8, 16);
//! let v: Vec<f64> = (0..n_z * n_t)
//!     .map(|i| {
//!         let (k, l) = ((i / n_t) as f64, (i % n_t) as f64);
//!         (2.0 * std::f64::consts::PI * (2.0 * k / 8.0 - 3.0 * l / 16.0)).cos()
//!     })
//!     .collect();
//! let s = Spectrum::from_array(&v, n_z, n_t, Taper::None).unwrap();
//! // The wave sits at mu/pi = 0.5, Omega = 8 * 3 / 16 = 1.5, in the forward quadrant only.
//! let band = Band { omega: (1.0, 2.0), mu_over_pi: (0.4, 0.6) };
//! assert!(s.band_energy(&band, Direction::Forward) > 0.0);
//! assert!(s.band_energy(&band, Direction::Backward) < 1e-20);
//! ```
//!
//! [`Direction`]: crate::experiment::Direction

mod band;
mod gradient;
mod power;
mod taper;
mod transform;
mod window;

pub use power::{Grid, Spectrum};
pub use taper::hann;
pub use window::WindowSlice;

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
