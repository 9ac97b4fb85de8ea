//! The reduced lateral cell against the full `K x K` column it stands for (SPEC section 1,
//! "Lateral symmetry"; issue 13). Run in release: `cargo test --release`.
//!
//! The reduced cell integrates one sphere per particle layer and the full one `2 K^2`; they
//! agree only if the explicit periodic images, the self-contacts and the time step on the
//! wider probe cell are right. Tolerances (issue 13): band energies within 1e-7 relative
//! (SPEC section 1), recorded layer velocities within 1e-9 of their maximum. Each case prints
//! what it measured; a defect in the images, self-contacts or step moves values by orders of
//! magnitude more.

use physics::dem::{stiffest_mode_with, Plan, PreparedColumn};
use physics::evaluation::{self, PreparedExperiment};
use physics::experiment::{Experiment, Lateral, Taper, Wave};
use physics::spectrum::Band;

fn with_lateral(exp: &Experiment, lateral: Lateral) -> Experiment {
    Experiment {
        lateral,
        ..exp.clone()
    }
}

/// The paper's five stripes (SPEC section 6).
fn stripes() -> Vec<Band> {
    (1..=5).map(Band::stripe).collect()
}

/// Relative difference of every band energy and the largest velocity difference over the
/// largest velocity, reduced against full.
fn compare(exp: &Experiment, densities: &[f64]) -> (f64, f64) {
    let reduced = PreparedExperiment::new(&with_lateral(exp, Lateral::Reduced)).expect("reduced");
    let full = PreparedExperiment::new(&with_lateral(exp, Lateral::Full)).expect("full");
    assert_eq!(reduced.column.assembly.len(), 2 * exp.column.n);
    assert_eq!(full.column.assembly.len(), exp.column.particles());
    // The same step, the full lattice's, found on the reduced cell's wider probe.
    assert_eq!(reduced.plan.steps_per_sample, full.plan.steps_per_sample);
    assert!((reduced.plan.dt / full.plan.dt - 1.0).abs() < 1e-12);
    let bands = stripes();
    let r = evaluation::evaluate(&reduced, densities, &bands).expect("reduced run");
    let f = evaluation::evaluate(&full, densities, &bands).expect("full run");
    let band = r
        .band_energy
        .iter()
        .zip(&f.band_energy)
        .map(|(a, b)| (a / b - 1.0).abs())
        .fold(0.0f64, f64::max);
    let vmax = f
        .recording
        .velocity
        .iter()
        .fold(0.0f64, |m, v| m.max(v.abs()));
    let dv = r
        .recording
        .velocity
        .iter()
        .zip(&f.recording.velocity)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f64, f64::max);
    (band, dv / vmax)
}

fn check(label: &str, exp: &Experiment, densities: &[f64]) {
    let (band, velocity) = compare(exp, densities);
    println!("{label}: band energies {band:.2e} relative, velocities {velocity:.2e} of max");
    assert!(band < 1e-7, "{label}: band energies differ by {band:e}");
    assert!(
        velocity < 1e-9,
        "{label}: velocities differ by {velocity:e} of max"
    );
}

/// The lightest and heaviest crystals the range admits, and a mixed one.
fn density_vectors(exp: &Experiment) -> Vec<Vec<f64>> {
    let (lo, hi) = exp.density_range;
    let mixed = [1.6, 0.4, 1.0, 0.4, 1.6, 1.3, 0.55, 0.9];
    vec![vec![lo; 8], vec![hi; 8], mixed.to_vec()]
}

#[test]
fn reduced_cell_matches_the_full_column_for_p_waves() {
    let exp = Experiment::default();
    for (i, d) in density_vectors(&exp).iter().enumerate() {
        check(&format!("P densities #{i}"), &exp, d);
    }
    // The Hann taper reads bands far below the strongest (Gamma_5 of an alternating crystal
    // is ~7 orders below Gamma_1), where round-off noise would show first.
    let hann = Experiment {
        taper: Taper::Hann,
        ..Experiment::default()
    };
    check("P hann", &hann, &[1.6, 0.4, 1.6, 0.4, 1.6, 0.4, 1.6, 0.4]);
}

#[test]
fn reduced_cell_matches_the_full_column_for_s_waves() {
    let exp = Experiment {
        wave: Wave::S,
        ..Experiment::default()
    };
    for (i, d) in density_vectors(&exp).iter().enumerate() {
        check(&format!("S densities #{i}"), &exp, d);
    }
}

#[test]
fn reduced_cell_matches_with_rolling_resistance() {
    let mut exp = Experiment {
        wave: Wave::S,
        ..Experiment::default()
    };
    exp.material.rolling_stiffness = 2e-3;
    exp.material.rolling_friction = 0.05;
    check("S rolling", &exp, &density_vectors(&exp)[2]);
}

/// Contacts whose tangential force reached the Coulomb cap at some step of the pulse.
fn sliding_contacts(prep: &PreparedExperiment, densities: &[f64]) -> usize {
    let exp = &prep.experiment;
    let plan: &Plan = &prep.plan;
    let column: &PreparedColumn = &prep.column;
    let mut asm = column.pulse_assembly(&exp.cell_layer_densities(densities));
    asm.set_dt(plan.dt);
    asm.set_drive(Some(plan.drive(exp.wave)));
    let mu = exp.material.friction_coefficient();
    let mut slid = vec![false; asm.contacts().len()];
    for _ in 0..plan.steps {
        asm.step();
        for (s, state) in slid.iter_mut().zip(asm.contact_states()) {
            *s |= state.normal_force > 0.0
                && state.shear.norm() >= (1.0 - 1e-9) * mu * state.normal_force;
        }
    }
    slid.iter().filter(|&&s| s).count()
}

/// With a friction angle of 10 degrees an S pulse of 0.5 u_eq makes contacts slide (the
/// Coulomb cap reached; with the default 30 degrees even 0.9 u_eq stays at 0.93 of it), the
/// non-smooth part of the law: the two cells must still agree, and slide alike.
#[test]
fn reduced_cell_matches_when_contacts_slide() {
    let mut exp = Experiment {
        wave: Wave::S,
        ..Experiment::default()
    };
    exp.pulse.amplitude_ratio = 0.5;
    exp.material.friction_angle_deg = 10.0;
    let densities = density_vectors(&exp)[2].clone();
    let reduced = PreparedExperiment::new(&with_lateral(&exp, Lateral::Reduced)).expect("reduced");
    let full = PreparedExperiment::new(&with_lateral(&exp, Lateral::Full)).expect("full");
    let slid_reduced = sliding_contacts(&reduced, &densities);
    let slid_full = sliding_contacts(&full, &densities);
    println!(
        "sliding contacts: reduced {slid_reduced} of {}, full {slid_full} of {}",
        reduced.column.assembly.contacts().len(),
        full.column.assembly.contacts().len()
    );
    assert!(slid_reduced > 0, "no contact slid: raise the amplitude");
    // Every reduced contact stands for 2 K^2 full ones, which slide alike.
    let per_cell = 2 * exp.column.k * exp.column.k;
    assert_eq!(slid_full, per_cell * slid_reduced);
    check("S sliding", &exp, &densities);
}

/// The reduced cell does not depend on `K`: K = 2, 3 and 5 give the same bits.
#[test]
fn reduced_runs_do_not_depend_on_k() {
    let densities = [1.6, 0.4, 1.0, 0.4, 1.6, 1.3, 0.55, 0.9];
    let bands = stripes();
    let mut runs = Vec::new();
    for wave in [Wave::P, Wave::S] {
        for k in [2, 3, 5] {
            let mut exp = Experiment {
                wave,
                ..Experiment::default()
            };
            exp.column.k = k;
            let prep = PreparedExperiment::new(&exp).expect("prepare");
            let ev = evaluation::evaluate(&prep, &densities, &bands).expect("run");
            runs.push((wave, k, prep.plan, ev.band_energy, ev.recording.velocity));
        }
    }
    for w in runs.chunks(3) {
        for (wave, k, plan, energy, velocity) in &w[1..] {
            assert_eq!(plan, &w[0].2, "{wave:?} K = {k}: plan");
            let same = energy
                .iter()
                .zip(&w[0].3)
                .all(|(a, b)| a.to_bits() == b.to_bits());
            assert!(same, "{wave:?} K = {k}: band energies");
            let same = velocity
                .iter()
                .zip(&w[0].4)
                .all(|(a, b)| a.to_bits() == b.to_bits());
            assert!(same, "{wave:?} K = {k}: velocities");
        }
    }
}

/// The time step is the full lattice's (SPEC sections 1-2): the reduced cell's probe (two
/// cells side by side) has the same stiffest mode as full columns of several widths, and so
/// the same step. Checked on the default, a frictionless, a rolling and a wide-range
/// experiment. Without friction the stiffest mode has neighbours within a layer moving
/// against each other, which the reduced cell alone cannot hold (measured: 6.6e-5 lower).
#[test]
fn time_step_is_the_full_lattices() {
    let mut experiments = vec![Experiment::default()];
    let mut e = Experiment::default();
    e.material.friction_angle_deg = 0.0;
    experiments.push(e);
    let mut e = Experiment::default();
    e.material.rolling_stiffness = 2e-3;
    e.density_range = (0.1, 4.0);
    experiments.push(e);
    for exp in &experiments {
        let reduced = PreparedExperiment::new(exp).expect("reduced");
        let w = reduced.plan.omega_max;
        let lightest = vec![exp.density_range.0; exp.column.n];
        for k in [2, 3, 4] {
            let mut full = with_lateral(exp, Lateral::Full);
            full.column.k = k;
            let full = PreparedExperiment::new(&full).expect("full");
            // The plan's Lanczos estimate is within ~1e-4 from below on either cell.
            let rel = (w / full.plan.omega_max - 1.0).abs();
            println!(
                "K = {k}: w_max reduced {w:.9e}, full {:.9e}",
                full.plan.omega_max
            );
            assert!(rel < 3e-4, "K = {k}: w_max differs by {rel:e}");
            assert_eq!(reduced.plan.steps_per_sample, full.plan.steps_per_sample);
            if k == 2 {
                // Converged, the two are the same mode, to round-off.
                let probe = stiffest_mode_with(&reduced.column.stiffness_probe(&lightest), 400);
                let wide = stiffest_mode_with(&full.column.stiffness_probe(&lightest), 400);
                let alone = stiffest_mode_with(&reduced.column.pulse_assembly(&lightest), 400);
                println!("converged: probe {probe:.12e}, K = 2 {wide:.12e}, alone {alone:.12e}");
                assert!((probe / wide - 1.0).abs() < 1e-9, "{probe} vs {wide}");
                assert!(alone <= probe * (1.0 + 1e-12), "{alone} vs {probe}");
                if exp.material.friction_angle_deg == 0.0 {
                    assert!(alone < probe * (1.0 - 1e-5), "{alone} vs {probe}");
                }
            }
        }
    }
}
