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
        let mut u = (2f64.sqrt() * sigma * r2 * r2 / 4.0 / self.normal_coef).powf(2.0 / 3.0);
        for _ in 0..50 {
            let step = g(u) / dg(u);
            u -= step;
            if step.abs() <= 1e-15 * u {
                break;
            }
        }
        u
    }
}

/// The persistent state of one contact between steps.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactState {
    /// Accumulated tangential force on sphere `j`, N, kept in the current contact plane.
    pub shear: V3,
    /// Accumulated rolling moment on sphere `j`, N m.
    pub moment: V3,
    /// Unit normal from `i` to `j` at the previous step (zero before the first touch).
    pub normal: V3,
    /// Current overlap `u`, m (<= 0 when apart).
    pub overlap: f64,
    /// Current normal force magnitude, N.
    pub normal_force: f64,
}

/// What one contact exerts this step: the force on `j` (the force on `i` is its opposite) and
/// the torque of the tangential force, which is the same on both spheres for equal radii.
/// A rolling moment, when on, is kept in [`ContactState::moment`] and acts `+` on `j`, `-` on `i`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactOutput {
    /// Force on sphere `j`, N.
    pub force_j: V3,
    /// Torque of the tangential force on each sphere, N m.
    pub torque: V3,
}

/// Kinematics of one contact for one step.
pub struct Kinematics {
    /// Branch vector `x_j - x_i` (periodic image applied), m.
    pub branch: V3,
    /// Velocity of `j` minus velocity of `i` over the step, m/s.
    pub dv: V3,
    /// Angular velocities of `i` and `j` over the step, rad/s.
    pub wi: V3,
    /// See `wi`.
    pub wj: V3,
}

impl HertzMindlin {
    /// Advances one contact by a step `dt` and returns what it exerts (SPEC 2).
    ///
    /// Order as YADE: rotate the stored shear force with the contact frame (normal change and
    /// twist), add `-k_s du_s` from the tangential relative displacement of the contact points,
    /// cap at `tan(phi) F_n`; the rolling moment likewise with `k_m` and `R eta_m F_n`.
    /// Torques act at the middle of the overlap; the incident velocity uses the full radius
    /// (YADE's `avoidGranularRatcheting`).
    #[inline]
    pub fn interact(&self, s: &mut ContactState, k: &Kinematics, dt: f64) -> ContactOutput {
        let dist2 = k.branch.norm_squared();
        let dist = dist2.sqrt();
        let u = 2.0 * self.radius - dist;
        if u <= 0.0 {
            *s = ContactState {
                overlap: u,
                ..ContactState::default()
            };
            return ContactOutput::default();
        }
        let n = k.branch * (1.0 / dist);
        let sqrt_u = u.sqrt();
        let fn_mag = self.normal_coef * u * sqrt_u;
        let mut out = ContactOutput {
            force_j: n * fn_mag,
            torque: V3::zeros(),
        };
        let fresh = s.normal == V3::zeros();
        // The contact frame turned by `s.normal x n` (the normal's change) plus the twist of
        // the pair about n by its mean spin; applied as one small rotation (ScGeom::rotate
        // applies the two in turn: the difference is their product, ~1e-12 here).
        let turn = if fresh {
            V3::zeros()
        } else {
            s.normal.cross(&n) + n * (0.5 * dt * (k.wi + k.wj).dot(&n))
        };

        if self.shear_coef > 0.0 {
            let mut shear = s.shear;
            shear -= shear.cross(&turn);
            // Velocity of j's contact point relative to i's (arms of full radius).
            let vc = k.dv - (k.wi + k.wj).cross(&n) * self.radius;
            let vt = vc - n * vc.dot(&n);
            shear -= vt * (self.shear_coef * sqrt_u * dt);
            let cap = self.friction * fn_mag;
            let mag2 = shear.norm_squared();
            if mag2 > cap * cap {
                shear *= cap / mag2.sqrt();
            }
            s.shear = shear;
            out.force_j += shear;
            // Torque of the force on i at the overlap's middle, (arm n) x (-shear); j has the
            // arm -arm n and the force +shear, hence the same torque.
            out.torque = shear.cross(&n) * (self.radius - 0.5 * u);
        }

        if self.rolling_stiffness > 0.0 {
            let mut m = s.moment;
            m -= m.cross(&turn);
            m -= (k.wj - k.wi) * (self.rolling_stiffness * dt);
            let cap = self.rolling_cap * fn_mag;
            let mag2 = m.norm_squared();
            if mag2 > cap * cap {
                m *= cap / mag2.sqrt();
            }
            s.moment = m;
        }

        s.normal = n;
        s.overlap = u;
        s.normal_force = fn_mag;
        out
    }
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

    #[test]
    fn shear_force_is_capped_by_friction() {
        let law = HertzMindlin::new(&Material::default());
        let mut s = ContactState::default();
        let k = Kinematics {
            branch: V3::new(0.0, 0.0, 2.0e-3 - 2.5e-7),
            dv: V3::new(1.0, 0.0, 0.0),
            wi: V3::zeros(),
            wj: V3::zeros(),
        };
        let out = law.interact(&mut s, &k, 1e-3);
        let fs = (out.force_j - s.normal * s.normal_force).norm();
        assert!((fs / (law.friction * s.normal_force) - 1.0).abs() < 1e-12);
        // Resists the sliding of j along +x.
        assert!(out.force_j.x < 0.0);
    }

    #[test]
    fn separated_pair_exerts_nothing_and_forgets() {
        let law = HertzMindlin::new(&Material::default());
        let mut s = ContactState {
            shear: V3::new(1.0, 0.0, 0.0),
            ..Default::default()
        };
        let k = Kinematics {
            branch: V3::new(0.0, 0.0, 2.1e-3),
            dv: V3::zeros(),
            wi: V3::zeros(),
            wj: V3::zeros(),
        };
        let out = law.interact(&mut s, &k, 1e-9);
        assert_eq!(out, ContactOutput::default());
        assert_eq!(s.shear, V3::zeros());
    }
}
