//! The dispersion branch of the homogeneous column (SPEC section 4), drawn over a spectrum.
//!
//! - P waves (and S waves without friction) follow the chain of one mass per particle layer:
//!   `Omega = sqrt(2 (1 - cos mu))`.
//! - S waves with friction see the spheres roll: the layer chain has two degrees of freedom per
//!   particle layer `j`, the y translation `y_j` and the rotation `phi_j` about x, common to
//!   all spheres of the layer. Linearised from the FCC contact geometry (below), its lower
//!   branch is the S branch.
//!
//! ## The chain with rotations
//!
//! Particle layers are (100) planes of the FCC lattice. A sphere touches 4 spheres of the
//! layer above, along `n = (+-1, 0, 1)/sqrt 2` and `(0, +-1, 1)/sqrt 2`, 4 below, and 4 in its
//! own layer along `(+-1, +-1, 0)/sqrt 2`. A contact from sphere `i` to `j` (normal `n`, arm
//! `R`) has the relative displacement of the contact points
//! `D = u_j - u_i - R (theta_i + theta_j) x n`, and stores `k_n (D.n)^2 / 2` plus
//! `k_s |D - (D.n) n|^2 / 2`, plus `k_m |theta_j - theta_i|^2 / 2` with rolling stiffness.
//! With `u = (0, y, 0)`, `theta = (phi, 0, 0)` per layer and `psi = R phi`, summing the
//! contacts of one sphere gives, per gap `j -> j + 1` with `dy = y_{j+1} - y_j` and
//! `s = (psi_j + psi_{j+1}) / sqrt 2`, and per layer:
//!
//! ```text
//! E_gap   = 2 k_s (dy + s)^2 + k_s s^2 + (k_n - k_s) dy^2 / 2 + 2 (k_m / R^2) (psi_{j+1} - psi_j)^2
//! E_layer = 2 k_s psi_j^2                       (the 4 in-plane contacts, each shared by 2)
//! ```
//!
//! For a Bloch wave `(Y, Psi) e^{i mu j}`, with `|A|^2 = 2 (1 - cos mu)` and
//! `|B|^2 = 2 (1 + cos mu)`, the stiffness matrix per sphere is
//!
//! ```text
//! K_yy = (k_n + 3 k_s) |A|^2
//! K_pp = 3 k_s |B|^2 + 4 k_s + 4 (k_m / R^2) |A|^2
//! |K_yp|^2 = 32 k_s^2 sin^2 mu
//! ```
//!
//! and the mass matrix `diag(M, 2/5 M)`. Checks: without rotations `K_yy` is SPEC's
//! `k_S = k_n + 3 k_s` (the zone edge); eliminating `psi` at long wavelength leaves
//! `(k_n + k_s) mu^2`, SPEC's long-wave S stiffness (speed `0.718 w_ref` with defaults); at
//! `mu = pi` the modes decouple into the translation at `Omega = 2` and the rotation at
//! `Omega^2 = 10 k_s / (k_n + 3 k_s)`, which is where the lower branch tops out
//! (`1.557` with defaults, SPEC: "near 1.56").
//!
//! Neglected, each below `2e-4` relative with defaults: the geometric stiffness of the
//! prestress (`F_n / l ~ k_n u / (3 R)`), and the DEM's torque arm `R - u / 2` against its
//! kinematic arm `R` (both taken as `R` here).

use physics::dem::{HertzMindlin, PreparedColumn};
use physics::experiment::{Material, Wave};

/// Moment of inertia of a solid sphere over `M R^2`.
const INERTIA: f64 = 0.4;

/// The dispersion branch `Omega(mu)` of a homogeneous column, `Omega = w / w_ref` with the
/// experiment's `w_ref` (SPEC section 4) and `mu = kappa h` in radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Branch {
    /// `Omega = sqrt(2 (1 - cos mu))`: P waves, and S waves without friction.
    Chain,
    /// The lower branch of the layer chain with rotations: S waves with friction.
    Rotational {
        /// `k_s / (k_n + 3 k_s)`.
        shear: f64,
        /// `k_m / (R^2 (k_n + 3 k_s))`, the rolling stiffness as a translational one.
        rolling: f64,
    },
}

impl Branch {
    /// The branch of `wave` for contact stiffnesses `k_n`, `k_s` (N/m), rolling stiffness
    /// `k_m` (N m/rad) and sphere radius `radius` (m). `k_s = 0` (no friction) gives
    /// [`Branch::Chain`] for either wave: the rotations then decouple from the y translation
    /// and a y-drive never excites them.
    pub fn from_stiffness(wave: Wave, k_n: f64, k_s: f64, k_m: f64, radius: f64) -> Branch {
        match wave {
            Wave::S if k_s > 0.0 => {
                let k_mode = k_n + 3.0 * k_s;
                Branch::Rotational {
                    shear: k_s / k_mode,
                    rolling: k_m / (radius * radius * k_mode),
                }
            }
            _ => Branch::Chain,
        }
    }

    /// The branch of `wave` on a prepared column: its equilibrium `k_n`, `k_s` from
    /// [`PreparedColumn::stiffness`] and the material's rolling stiffness and radius.
    pub fn homogeneous(wave: Wave, column: &PreparedColumn) -> Branch {
        let (k_n, k_s) = column.stiffness();
        let m = &column.material;
        Branch::from_stiffness(wave, k_n, k_s, m.rolling_stiffness, m.radius)
    }

    /// The branch of `wave` for beads of `material` at the equilibrium overlap `overlap`
    /// (m), as an evaluation response reports it (`equilibrium_overlap`): what
    /// [`Branch::homogeneous`] gives for the column prepared to that overlap, with no column.
    pub fn at_overlap(wave: Wave, material: &Material, overlap: f64) -> Branch {
        let law = HertzMindlin::new(material);
        Branch::from_stiffness(
            wave,
            law.normal_stiffness(overlap),
            law.shear_stiffness(overlap),
            material.rolling_stiffness,
            material.radius,
        )
    }

    /// `Omega(mu)`, `mu` in radians.
    pub fn omega(&self, mu: f64) -> f64 {
        let a2 = 2.0 * (1.0 - mu.cos());
        match *self {
            Branch::Chain => a2.sqrt(),
            Branch::Rotational { shear, rolling } => {
                let b2 = 2.0 * (1.0 + mu.cos());
                // Mass-normalised 2 x 2 matrix [[a, c], [c*, d]] (units of k_S / M).
                let a = a2;
                let d = (3.0 * shear * b2 + 4.0 * shear + 4.0 * rolling * a2) / INERTIA;
                let c2 = 32.0 * shear * shear * mu.sin().powi(2) / INERTIA;
                let mean = 0.5 * (a + d);
                let high = mean + (0.25 * (a - d) * (a - d) + c2).sqrt();
                // The lower eigenvalue as det / high: no cancellation at small mu.
                let low = if high > 0.0 {
                    ((a * d - c2) / high).max(0.0)
                } else {
                    0.0
                };
                low.sqrt()
            }
        }
    }

    /// The highest `Omega` of the branch over `0 <= mu <= pi` (2 for the chain), sampled at
    /// 2001 points (the branch is smooth; both SPEC branches peak at `mu = pi`).
    pub fn top(&self) -> f64 {
        (0..=2000)
            .map(|i| self.omega(std::f64::consts::PI * i as f64 / 2000.0))
            .fold(0.0, f64::max)
    }

    /// A short legend label.
    pub fn label(&self) -> &'static str {
        match self {
            Branch::Chain => "homogeneous chain  Ω = √(2(1 − cos μ))",
            Branch::Rotational { .. } => "homogeneous chain with rotations (lower branch)",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn default_s() -> Branch {
        let m = Material::default();
        let law = HertzMindlin::new(&m);
        let u = law.fcc_equilibrium_overlap(1.0e5);
        Branch::from_stiffness(
            Wave::S,
            law.normal_stiffness(u),
            law.shear_stiffness(u),
            m.rolling_stiffness,
            m.radius,
        )
    }

    #[test]
    fn the_stored_overlap_gives_the_prepared_columns_branch() {
        // What the coordinator draws from a response's `equilibrium_overlap` must be the
        // branch of the column the worker prepared, bit for bit (S with friction: the one
        // case where the branch depends on the stiffnesses).
        let exp = physics::Experiment {
            wave: Wave::S,
            ..physics::Experiment::default()
        };
        let column = physics::evaluation::prepare_column(&exp).expect("prepare");
        assert_eq!(
            Branch::at_overlap(Wave::S, &exp.material, column.overlap),
            Branch::homogeneous(Wave::S, &column)
        );
        assert!(matches!(
            Branch::at_overlap(Wave::S, &exp.material, column.overlap),
            Branch::Rotational { .. }
        ));
    }

    #[test]
    fn s_branch_tops_out_near_1_56() {
        // SPEC 4: "with defaults it tops out near Omega = 1.56"; analytically
        // sqrt(10 k_s / (k_n + 3 k_s)) = sqrt(10 * 0.8889 / 3.6667) = 1.5570. The 0.01 is the
        // brief's tolerance on SPEC's two-digit figure.
        let b = default_s();
        let top = b.top();
        assert!((top - 1.56).abs() < 0.01, "top {top}");
        let Branch::Rotational { shear, .. } = b else {
            panic!("S with friction must be rotational");
        };
        let exact = (10.0 * shear).sqrt();
        // Sampled maximum vs the closed form at mu = pi: the peak is at a sample point.
        assert!((top - exact).abs() < 1e-12, "{top} vs {exact}");
        assert!((b.omega(PI) - exact).abs() < 1e-12);
    }

    #[test]
    fn s_branch_long_waves_see_kn_plus_ks() {
        // SPEC 4: long S waves travel at sqrt((k_n + k_s) / M0) = 0.718 w_ref with defaults.
        // The slope Omega / mu at mu = 1e-4 differs from the limit by O(mu^2) ~ 1e-8.
        let b = default_s();
        let Branch::Rotational { shear, .. } = b else {
            panic!("rotational");
        };
        let expect = (1.0 - 2.0 * shear).sqrt(); // (k_n + k_s) / (k_n + 3 k_s)
        let mu = 1e-4;
        assert!((b.omega(mu) / mu - expect).abs() < 1e-6);
        assert!((expect - 0.718).abs() < 5e-4, "{expect}");
    }

    #[test]
    fn s_branch_is_monotone_and_below_the_chain() {
        let b = default_s();
        let mut last = 0.0;
        for i in 1..=1000 {
            let mu = PI * i as f64 / 1000.0;
            let w = b.omega(mu);
            assert!(w >= last, "not monotone at mu = {mu}");
            // Rotations soften: the lower branch is below the rotation-free chain.
            assert!(w <= Branch::Chain.omega(mu) + 1e-12);
            last = w;
        }
    }

    #[test]
    fn chain_branch_and_frictionless_s() {
        assert_eq!(
            Branch::from_stiffness(Wave::P, 1.0, 0.9, 0.0, 1e-3),
            Branch::Chain
        );
        assert_eq!(
            Branch::from_stiffness(Wave::S, 1.0, 0.0, 1e-9, 1e-3),
            Branch::Chain
        );
        assert!((Branch::Chain.omega(PI) - 2.0).abs() < 1e-15);
        assert!((Branch::Chain.top() - 2.0).abs() < 1e-15);
        // Exact: 2 (1 - cos(pi / 2)) = 2.
        assert!((Branch::Chain.omega(PI / 2.0) - 2f64.sqrt()).abs() < 1e-15);
    }

    #[test]
    fn rolling_stiffness_stiffens_the_s_branch() {
        let b = default_s();
        let Branch::Rotational { shear, .. } = b else {
            panic!("rotational");
        };
        let stiff = Branch::Rotational {
            shear,
            rolling: 0.1,
        };
        assert!(stiff.omega(PI / 2.0) > b.omega(PI / 2.0));
    }
}
