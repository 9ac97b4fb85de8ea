//! The Hertz-Mindlin no-slip contact law (SPEC section 2), as YADE's
//! `Ip2_FrictMat_FrictMat_MindlinPhys` + `Law2_ScGeom_MindlinPhys_Mindlin` for identical spheres.

use nalgebra::Vector3;

use crate::experiment::Material;

type V3 = Vector3<f64>;

/// Coefficients of the law for one material, precomputed once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HertzMindlin {
    /// Sphere radius `R`, m.
    pub radius: f64,
    /// `F_n = normal_coef u^(3/2)`: `normal_coef = (2E / (3(1 - nu^2))) sqrt(R/2)` (SPEC 2).
    pub normal_coef: f64,
    /// `k_s = shear_coef u^(1/2)`: `shear_coef = (2E / ((1 + nu)(2 - nu))) sqrt(R/2)` (SPEC 2);
    /// zero when the friction angle is zero (SPEC 4: `k_s = 0` when `phi = 0`).
    pub shear_coef: f64,
    /// Coulomb cap `tan(phi)` on `|F_s| / |F_n|`.
    pub friction: f64,
    /// Rolling stiffness `k_m`, N m/rad.
    pub rolling_stiffness: f64,
    /// Rolling cap `R eta_m`, m: `|M| <= R eta_m |F_n|`.
    pub rolling_cap: f64,
}

impl HertzMindlin {
    /// The law for a (validated) material.
    pub fn new(m: &Material) -> Self {
        let root = (m.radius / 2.0).sqrt();
        let friction = m.friction_coefficient();
        HertzMindlin {
            radius: m.radius,
            normal_coef: 2.0 * m.young / (3.0 * (1.0 - m.poisson * m.poisson)) * root,
            shear_coef: if friction > 0.0 {
                2.0 * m.young / ((1.0 + m.poisson) * (2.0 - m.poisson)) * root
            } else {
                0.0
            },
            friction,
            rolling_stiffness: m.rolling_stiffness,
            rolling_cap: m.radius * m.rolling_friction,
        }
    }

    /// Normal force magnitude `F_n(u)` for overlap `u > 0` (SPEC 2).
    pub fn normal_force(&self, u: f64) -> f64 {
        self.normal_coef * u * u.sqrt()
    }

    /// Normal stiffness `k_n = dF_n/du = (E / (1 - nu^2)) sqrt(R u / 2)` (SPEC 2).
    pub fn normal_stiffness(&self, u: f64) -> f64 {
        1.5 * self.normal_coef * u.sqrt()
    }

    /// Tangential stiffness `k_s(u)` (SPEC 2), zero without friction.
    pub fn shear_stiffness(&self, u: f64) -> f64 {
        self.shear_coef * u.sqrt()
    }

    /// Elastic energy stored in the normal spring, `(2/5) F_n u`.
    pub fn normal_energy(&self, u: f64) -> f64 {
        0.4 * self.normal_force(u) * u
    }

    /// The overlap at which a perfect FCC lattice carries isotropic stress `sigma`:
    /// solves `F_n(u) = sqrt(2) sigma (2R - u)^2 / 4` (SPEC 3) by Newton's method.
    pub fn fcc_equilibrium_overlap(&self, sigma: f64) -> f64 {
        let r2 = 2.0 * self.radius;
        let g = |u: f64| self.normal_force(u) - 2f64.sqrt() * sigma * (r2 - u).powi(2) / 4.0;
        let dg = |u: f64| self.normal_stiffness(u) + 2f64.sqrt() * sigma * (r2 - u) / 2.0;
        // Start from the solution with l = 2R, which is within u/R of the root.
        let mut u = self.fcc_equilibrium_overlap_guess(sigma);
        for _ in 0..50 {
            let step = g(u) / dg(u);
            u -= step;
            if step.abs() <= 1e-15 * u {
                break;
            }
        }
        u
    }

    /// The closed-form overlap with the centre distance taken as `2R`,
    /// `(sqrt(2) sigma (2R)^2 / 4 / normal_coef)^(2/3)`: within `u/R` of
    /// [`HertzMindlin::fcc_equilibrium_overlap`] and increasing with `sigma`, whatever its size.
    pub fn fcc_equilibrium_overlap_guess(&self, sigma: f64) -> f64 {
        let r2 = 2.0 * self.radius;
        (2f64.sqrt() * sigma * r2 * r2 / 4.0 / self.normal_coef).powf(2.0 / 3.0)
    }
}

/// The state of one contact, as a plain view (the step keeps it in
/// [`super::kernel::ContactBlock`]s).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactState {
    /// Accumulated tangential force on sphere `j`, N, kept in the current contact plane.
    pub shear: V3,
    /// Accumulated rolling moment on sphere `j`, N m.
    pub moment: V3,
    /// Unit normal from `i` to `j` at the last evaluation (zero when apart).
    pub normal: V3,
    /// Overlap `u` at the last evaluation, m (<= 0 when apart).
    pub overlap: f64,
    /// Normal force magnitude `F_n(u)` (0 when apart), N.
    pub normal_force: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stiffness_is_derivative_of_force() {
        let law = HertzMindlin::new(&Material::default());
        let u = 2.5e-7;
        let h = 1e-12;
        let numeric = (law.normal_force(u + h) - law.normal_force(u - h)) / (2.0 * h);
        // Central difference error is O(h^2 F'''): far below 1e-6 relative at this h.
        assert!((numeric / law.normal_stiffness(u) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn default_equilibrium_overlap_matches_spec() {
        let law = HertzMindlin::new(&Material::default());
        let u = law.fcc_equilibrium_overlap(1.0e5);
        // SPEC 3 quotes u_eq = 2.567e-7 m for the defaults (four significant digits).
        assert!((u - 2.567e-7).abs() < 0.0006e-7, "u_eq = {u}");
        let l = 2.0e-3 - u;
        let f = 2f64.sqrt() * 1.0e5 * l * l / 4.0;
        assert!((law.normal_force(u) / f - 1.0).abs() < 1e-12);
    }
}
