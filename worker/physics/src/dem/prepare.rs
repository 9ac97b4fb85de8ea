//! Preparation of the column under the confining stress (SPEC section 3): a fully periodic
//! box compressed by a stress controller while local damping takes the kinetic energy out.
//! Done once per (shape, material, stress) and reused for every density vector.

use nalgebra::Vector3;

use super::assembly::Assembly;
use super::column::{Column, Role};
use super::contact::HertzMindlin;
use crate::cancel::{Cancel, CHECK_EVERY};
use crate::error::{Error, Result};
use crate::experiment::{
    check_confining_stress, check_simulated_spheres, ColumnShape, Lateral, Material,
};

type V3 = Vector3<f64>;

/// Relative stress error the controller drives below. SPEC asks for 1e-4; we go two orders
/// further, which costs a few controller steps, so checks at 1e-4 have a wide margin.
pub const STRESS_TOLERANCE: f64 = 1e-6;
/// Unbalanced force (mean net force over mean contact force) required at the end.
pub const UNBALANCED_TOLERANCE: f64 = 1e-5;
/// YADE local damping coefficient during relaxation (SPEC section 3).
pub const PREPARATION_DAMPING: f64 = 0.2;
/// The relaxation starts from the lattice whose overlap is this fraction of the analytic
/// equilibrium, so the numerical controller has real work to do (SPEC: it "must run and agree").
const START_FRACTION: f64 = 0.8;
/// Fraction of the predicted strain correction applied per controller step.
const GAIN: f64 = 0.5;
/// Largest strain applied in one controller step.
const MAX_STRAIN_STEP: f64 = 1e-4;
const MAX_ITERATIONS: usize = 100_000;
/// The settling phase's target for the unbalanced force (about 45 eps): with overlaps
/// resolved from the displacements (`kernel`), the floor is a few eps. 1e-14 takes ~2,500
/// steps (20-30 ms on the reduced cell, 0.4-0.5 s on the full default column); what is left
/// sets spheres drifting by ~1e-15 of a pulse's velocities. At 1e-12 the deepest band of
/// the fig6 campaign (11 orders below Gamma_1) still differed by 1.5e-6 between the two
/// lateral cells; at 1e-14, 2e-8.
const SETTLE_TARGET: f64 = 1e-14;
/// The settling phase also ends after this many steps without a new lowest unbalanced force
/// (the floor fluctuates; a target just below it would never be met).
const SETTLE_PATIENCE: usize = 200;
/// Steps the settling phase may take at most; with defaults it ends after about 2,500.
const MAX_SETTLE_STEPS: usize = 20_000;

/// A column relaxed to the confining stress, at rest, fully periodic.
#[derive(Debug, Clone)]
pub struct PreparedColumn {
    /// The shape it was built from.
    pub shape: ColumnShape,
    /// The lateral cell it was built on.
    pub lateral: Lateral,
    /// The material.
    pub material: Material,
    /// Confining stress `sigma`, Pa.
    pub confining_stress: f64,
    /// Box stress after relaxation (x, y, z), Pa.
    pub stress: V3,
    /// Mean contact overlap `u_eq`, m.
    pub overlap: f64,
    /// Mean normal contact force, N.
    pub contact_force: f64,
    /// Mean centre distance `l = 2R - u`, m.
    pub contact_distance: f64,
    /// Unbalanced force at the end.
    pub unbalanced_force: f64,
    /// Controller steps taken.
    pub iterations: usize,
    /// Damped steps with the box fixed after the controller converged.
    pub settle_steps: usize,
    /// The relaxed fully periodic assembly (reference density everywhere, at rest).
    pub assembly: Assembly,
}

/// Relaxes a `shape` column of `material` to isotropic stress `sigma` (SPEC section 3), on the
/// `lateral` cell.
pub fn prepare(
    shape: &ColumnShape,
    material: &Material,
    sigma: f64,
    lateral: Lateral,
) -> Result<PreparedColumn> {
    prepare_cancellable(shape, material, sigma, lateral, &Cancel::new())
}

/// [`prepare`], stopping with [`Error::Cancelled`] within [`CHECK_EVERY`] steps once
/// `cancel` is cancelled. The same bits as [`prepare`] when it is not.
pub fn prepare_cancellable(
    shape: &ColumnShape,
    material: &Material,
    sigma: f64,
    lateral: Lateral,
    cancel: &Cancel,
) -> Result<PreparedColumn> {
    shape.validate()?;
    material.validate()?;
    check_confining_stress(material, sigma)?;
    check_simulated_spheres(shape, lateral)?;
    let law = HertzMindlin::new(material);
    let r = material.radius;
    let u_analytic = law.fcc_equilibrium_overlap(sigma);
    let a = 2f64.sqrt() * (2.0 * r - START_FRACTION * u_analytic);
    let column = Column::fcc(*shape, a, lateral);
    let m0 = material.mass(1.0);
    let masses = vec![m0; column.len()];
    // A stable relaxation step: the stiffest mode of the lattice is below
    // sqrt(60 k_n / M) (translations and rotations, k_s <= k_n), so 2 / that, times 0.2.
    let kn = law.normal_stiffness(u_analytic);
    let dt = 0.2 * 2.0 / (60.0 * kn / m0).sqrt();
    let mut asm = Assembly::new(
        law,
        column.positions.clone(),
        column.cell,
        &masses,
        vec![Role::Free; column.len()],
        column.particle_layer.clone(),
        dt,
    );
    asm.set_damping(PREPARATION_DAMPING);

    let mut iterations = 0;
    loop {
        let stress = asm.stress();
        let rel = stress / sigma - V3::repeat(1.0);
        let unbalanced = asm.unbalanced_force();
        if rel.amax() < STRESS_TOLERANCE && unbalanced < UNBALANCED_TOLERANCE {
            break;
        }
        if iterations % CHECK_EVERY == 0 {
            cancel.check(|| format!("preparation stopped after {iterations} controller steps"))?;
        }
        if iterations >= MAX_ITERATIONS || !rel.amax().is_finite() {
            return Err(Error::Simulation(format!(
                "preparation did not converge after {iterations} steps \
                 (stress error {:.3e}, unbalanced force {unbalanced:.3e})",
                rel.amax()
            )));
        }
        let modulus = asm.isotropic_modulus();
        let mut factor = V3::zeros();
        for ax in 0..3 {
            let strain = if modulus[ax] > 0.0 {
                GAIN * (stress[ax] - sigma) / modulus[ax]
            } else {
                // Nothing touches along this axis yet: close in at the largest step.
                -MAX_STRAIN_STEP
            };
            factor[ax] = 1.0 + strain.clamp(-MAX_STRAIN_STEP, MAX_STRAIN_STEP);
        }
        asm.scale_box(factor);
        asm.step();
        iterations += 1;
    }
    // Settle with the box fixed: rescaling the box re-rounds every absolute position (about
    // 3e-17 m at z = 0.14 m), which leaves an unbalanced force near 2e-10 whatever the
    // controller's tolerance; with the box fixed the damped spheres find the balance
    // (measured: 2.5e-10 -> 1e-14 in ~2,500 steps). Left unbalanced, that residue sets
    // spheres drifting by ~1e-11 m/s before the pulse arrives, 1e-8 of the pulse's
    // velocities, differently on every lateral cell.
    let (mut settle_steps, mut lowest, mut since_lowest) = (0, f64::INFINITY, 0);
    while settle_steps < MAX_SETTLE_STEPS && since_lowest < SETTLE_PATIENCE {
        let unbalanced = asm.unbalanced_force();
        if unbalanced < SETTLE_TARGET {
            break;
        }
        if settle_steps % CHECK_EVERY == 0 {
            cancel.check(|| {
                format!(
                    "preparation stopped after {iterations} controller steps and \
                     {settle_steps} settling steps"
                )
            })?;
        }
        if unbalanced < lowest {
            (lowest, since_lowest) = (unbalanced, 0);
        } else {
            since_lowest += 1;
        }
        asm.step();
        settle_steps += 1;
    }
    asm.stop();
    asm.set_damping(0.0);

    let stress = asm.stress();
    let unbalanced_force = asm.unbalanced_force();
    let states = asm.contact_states();
    let touching: Vec<_> = states.iter().filter(|s| s.overlap > 0.0).collect();
    let count = touching.len().max(1) as f64;
    let overlap = touching.iter().map(|s| s.overlap).sum::<f64>() / count;
    let contact_force = touching.iter().map(|s| s.normal_force).sum::<f64>() / count;
    Ok(PreparedColumn {
        shape: *shape,
        lateral,
        material: *material,
        confining_stress: sigma,
        stress,
        overlap,
        contact_force,
        contact_distance: 2.0 * r - overlap,
        unbalanced_force,
        iterations,
        settle_steps,
        assembly: asm,
    })
}

impl PreparedColumn {
    /// Equilibrium normal and tangential contact stiffnesses `(k_n, k_s)` at `u_eq`
    /// (`k_s = 0` without friction).
    pub fn stiffness(&self) -> (f64, f64) {
        let law = self.assembly.law();
        (
            law.normal_stiffness(self.overlap),
            law.shear_stiffness(self.overlap),
        )
    }

    /// Particle-layer spacing `h = a / 2`, m: the cell's height over its `2N` layers.
    pub fn layer_spacing(&self) -> f64 {
        self.assembly.cell().vectors[2].z / self.shape.particle_layers() as f64
    }

    /// The column ready for a pulse (SPEC section 3, step 2): contacts across z dropped,
    /// grips rigid, no damping, sphere masses from the relative density of each cell layer.
    pub fn pulse_assembly(&self, cell_layer_density: &[f64]) -> Assembly {
        let mut asm = self.assembly.clone();
        asm.open_axis(2);
        let layers = asm.layers().to_vec();
        let roles = layers.iter().map(|&l| Role::of(&self.shape, l)).collect();
        let masses: Vec<f64> = layers
            .iter()
            .map(|&l| {
                self.material
                    .mass(cell_layer_density[Column::cell_layer(l)])
            })
            .collect();
        asm.set_roles(roles);
        asm.set_masses(&masses);
        asm.set_damping(0.0);
        asm.refresh_forces();
        asm
    }

    /// The pulse-time column the time step is estimated on (SPEC sections 1-2): the pulse
    /// assembly itself on the full cell; on the reduced cell, two copies of it side by side
    /// (the `1 x 1` cubic cell, [`Column::cubic_from_reduced`]), wide enough for the
    /// stiffest lattice mode, whose neighbours within a layer move against each other.
    pub fn stiffness_probe(&self, cell_layer_density: &[f64]) -> Assembly {
        let asm = self.pulse_assembly(cell_layer_density);
        match self.lateral {
            Lateral::Full => asm,
            Lateral::Reduced => {
                let (offsets, cell) = Column::cubic_from_reduced(asm.cell());
                asm.tiled(&offsets, cell)
            }
        }
    }
}
