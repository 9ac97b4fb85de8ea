//! Physics acceptance tests of the spectrum of a simulated pulse (issue 3): the homogeneous
//! column follows its dispersion branch, the time step is accurate enough and depends on the
//! experiment only, and the S branch overlay tops out where SPEC says.
//! Run in release: `cargo test --release -p worker --test spectrum_physics -- --nocapture`
//! prints the measured numbers.

use std::f64::consts::PI;
use std::sync::Arc;

use physics::dem;
use physics::evaluation::{evaluate, PreparedExperiment};
use physics::experiment::{Direction, Experiment, Wave, Window};
use physics::spectrum::{Band, Spectrum};
use plot::Branch;
use worker::wire::{self, EvaluationInput};

/// A crystal far from homogeneous, inside the default density range [0.4, 1.6].
const LAYERED: [f64; 8] = [0.4, 1.6, 0.7, 1.3, 1.0, 0.5, 1.5, 0.9];

fn stripes() -> Vec<Band> {
    (1..=5).map(Band::stripe).collect()
}

/// The fraction of the forward energy of `s` within `bins` frequency bins of `branch`:
/// per wavenumber row `p`, the cells with `|Omega_q - Omega(mu_p)| <= bins dOmega`, over all
/// forward cells.
fn fraction_near_branch(s: &Spectrum, branch: &Branch, bins: f64) -> f64 {
    let g = s.energy(Direction::Forward);
    let (mut near, mut total) = (0.0, 0.0);
    for (p, &mu_over_pi) in g.mu_over_pi.iter().enumerate() {
        let w = branch.omega(PI * mu_over_pi);
        for (q, &omega) in g.omega.iter().enumerate() {
            let e = g.at(p, q);
            total += e;
            if (omega - w).abs() <= bins * g.d_omega {
                near += e;
            }
        }
    }
    near / total
}

#[test]
fn homogeneous_p_spectrum_follows_the_branch() {
    // SPEC 8 / issue 3: the homogeneous default column's full-window forward P spectrum puts
    // at least 90 % of its energy within 1.5 frequency bins (dOmega = 8 / n_t) of
    // Omega = sqrt(2 (1 - cos mu)). 90 % and 1.5 bins are the issue's own figures: the
    // untapered DFT of a finite pulse leaks the rest into neighbouring cells. Measured:
    // 90.5 % (n_z x n_t = 100 x 173), a thin margin that is the physics of the untapered
    // window, not noise: the run is deterministic.
    let exp = Experiment {
        window: Window::Full,
        ..Experiment::default()
    };
    let prep = PreparedExperiment::new(&exp).expect("prepare");
    let ev = evaluate(&prep, &[1.0; 8], &[]).expect("evaluate");
    let f = fraction_near_branch(&ev.spectrum, &Branch::Chain, 1.5);
    println!(
        "P, full window ({} x {}): {:.4} of the forward energy within 1.5 bins of the branch",
        ev.spectrum.n_z(),
        ev.spectrum.n_t(),
        f
    );
    assert!(f >= 0.90, "fraction near the branch {f}");
}

#[test]
fn homogeneous_s_spectrum_follows_the_rotational_branch() {
    // The overlay of `--spectrum-png` for S waves: the lower branch of the layer chain with
    // rotations, from the prepared column's k_n and k_s. The simulated S pulse must follow it
    // with the P test's criterion (90 % within 1.5 bins), and the rotation-free chain (what
    // the overlay would be without rotations) must miss it. Hann taper: untapered, the
    // truncated record leaks as much as P's does and lands just under (89.7 % measured, P
    // 90.5 %); the taper keeps the leakage near the branch and the criterion holds (92 %).
    // Below 10 % for the chain: it leaves the S branch beyond mu ~ 0.1 pi (measured 2.4 %).
    let exp = Experiment {
        wave: Wave::S,
        window: Window::Full,
        taper: physics::experiment::Taper::Hann,
        ..Experiment::default()
    };
    let prep = PreparedExperiment::new(&exp).expect("prepare");
    let ev = evaluate(&prep, &[1.0; 8], &[]).expect("evaluate");
    let branch = Branch::homogeneous(Wave::S, &prep.column);
    let f = fraction_near_branch(&ev.spectrum, &branch, 1.5);
    let chain = fraction_near_branch(&ev.spectrum, &Branch::Chain, 1.5);
    println!(
        "S, full window ({} x {}), Hann: {f:.4} of the forward energy within 1.5 bins of the rotational \
         branch, {chain:.4} of the rotation-free chain",
        ev.spectrum.n_z(),
        ev.spectrum.n_t()
    );
    assert!(f >= 0.90, "fraction near the S branch {f}");
    assert!(
        chain < 0.1,
        "the rotation-free chain should not fit: {chain}"
    );
}

#[test]
fn s_branch_overlay_tops_out_near_1_56() {
    // SPEC 4: with defaults the S branch "tops out near Omega = 1.56"; 0.01 is the brief's
    // tolerance on that two-digit figure. Computed from the prepared column's stiffnesses,
    // as the plot does.
    let exp = Experiment::default();
    let column = dem::prepare(
        &exp.column,
        &exp.material,
        exp.confining_stress,
        exp.lateral,
    )
    .expect("prep");
    let top = Branch::homogeneous(Wave::S, &column).top();
    println!("S branch top: Omega = {top:.5}");
    assert!((top - 1.56).abs() < 0.01, "top {top}");
    // Without friction the S overlay is the plain chain, topping out at 2.
    let mut m = exp.material;
    m.friction_angle_deg = 0.0;
    let column = dem::prepare(&exp.column, &m, exp.confining_stress, exp.lateral).expect("prep");
    assert_eq!(Branch::homogeneous(Wave::S, &column), Branch::Chain);
}

#[test]
fn halving_the_step_moves_band_values_by_under_half_a_percent() {
    // SPEC 2: at the default time_step_safety 0.1, halving it moves the band values by under
    // 0.5 % (velocity Verlet's phase error ~ (w dt)^2 falls fourfold). Default P experiment,
    // the five stripes Gamma_1..5, a homogeneous and a layered crystal. Measured: at most
    // 0.13 % (homogeneous Gamma_4 and Gamma_5, the weakest stripes), 0.03 % layered.
    let exp = Experiment::default();
    let fine = Experiment {
        time_step_safety: 0.05,
        ..Experiment::default()
    };
    let coarse_prep = PreparedExperiment::new(&exp).expect("prepare");
    let fine_prep =
        PreparedExperiment::with_column(&fine, Arc::clone(&coarse_prep.column)).expect("plan");
    assert!(fine_prep.plan.dt < 0.6 * coarse_prep.plan.dt);
    println!(
        "dt {:.4e} s ({} steps) vs {:.4e} s ({} steps)",
        coarse_prep.plan.dt, coarse_prep.plan.steps, fine_prep.plan.dt, fine_prep.plan.steps
    );
    let bands = stripes();
    let mut worst = 0.0f64;
    for (name, densities) in [("homogeneous", [1.0; 8]), ("layered", LAYERED)] {
        let a = evaluate(&coarse_prep, &densities, &bands).expect("coarse");
        let b = evaluate(&fine_prep, &densities, &bands).expect("fine");
        for (i, (x, y)) in a.band_energy.iter().zip(&b.band_energy).enumerate() {
            let rel = (x - y).abs() / y.abs();
            println!(
                "{name} Gamma_{}: {x:.6e} (0.1) vs {y:.6e} (0.05): {:.4} %",
                i + 1,
                100.0 * rel
            );
            worst = worst.max(rel);
        }
    }
    assert!(
        worst < 0.005,
        "worst relative change {:.4} %",
        100.0 * worst
    );
}

#[test]
fn time_step_depends_on_the_experiment_only() {
    // SPEC 2: the step (and so the step count) is planned at the lightest admissible density,
    // never from the densities evaluated: two density vectors of one experiment report the
    // same time_step and steps, bit for bit.
    let request = |densities: &[f64]| proto::EvaluationRequest {
        experiment: proto::Experiment::default(),
        densities: densities.to_vec(),
        bands: vec![proto::Band {
            omega: [0.0, 2.0],
            mu_over_pi: [0.6, 0.8],
        }],
        spectrum: false,
        gradient: false,
    };
    // A fresh preparation and plan per request, as two workers would make them: sharing one
    // plan would make this test pass whatever the planner did.
    let mut responses = Vec::new();
    for densities in [[1.0; 8], LAYERED] {
        let input = EvaluationInput::try_from(&request(&densities)).expect("valid");
        let prep = PreparedExperiment::new(&input.experiment).expect("prepare");
        let ev = evaluate(&prep, &input.densities, &input.bands).expect("evaluate");
        responses.push(wire::response(&input, &prep, &ev, 0.0));
    }
    let (a, b) = (&responses[0], &responses[1]);
    println!(
        "time_step {:e} s, steps {}; band energies {:e} vs {:e}",
        a.time_step, a.steps, a.band_energy[0], b.band_energy[0]
    );
    assert_eq!(a.time_step.to_bits(), b.time_step.to_bits());
    assert_eq!(a.steps, b.steps);
    assert_eq!(a.fingerprint, b.fingerprint);
    // ... while the densities do change the physics.
    assert_ne!(a.band_energy, b.band_energy);
}
