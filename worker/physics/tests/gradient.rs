//! The exact gradient (SPEC section 6, "Gradient") against the code's own values.
//!
//! `dL_b / dd_i` from the adjoint is compared with Richardson-extrapolated finite differences
//! of `evaluate` itself, on a short column (N = 14, Nc = 4: every evaluation is milliseconds)
//! in every combination that changes the reverse pass: P and S, reduced and full lateral
//! cells, taper none and hann, friction on and off, rolling resistance, densities inside the
//! range and at both bounds (one-sided differences there).
//!
//! The tolerance, 1e-6 relative on every component above 1e-3 of the largest, is argued in
//! [`richardson`]: the difference quotient's own error is far below it, so a gradient that
//! misses a term (a sign, a factor of the frame rotation, the taper) fails by orders of
//! magnitude while a correct one passes with room.

use physics::evaluation::{self, PreparedExperiment};
use physics::experiment::{ColumnShape, Direction, Experiment, Lateral, Taper, Wave, Window};
use physics::spectrum::Band;
use physics::Cancel;

fn bands() -> Vec<Band> {
    vec![
        Band::stripe(1),
        Band::stripe(3),
        Band {
            omega: (0.5, 1.6),
            mu_over_pi: (0.1, 0.7),
        },
    ]
}

fn short(wave: Wave, lateral: Lateral, taper: Taper, friction: bool) -> Experiment {
    let mut e = Experiment {
        column: ColumnShape {
            k: 2,
            n: 14,
            buffer: 2,
            crystal: 4,
            detector: 6,
        },
        wave,
        lateral,
        taper,
        ..Experiment::default()
    };
    if !friction {
        e.material.friction_angle_deg = 0.0;
    }
    e
}

fn values(prep: &PreparedExperiment, d: &[f64]) -> Vec<f64> {
    evaluation::evaluate(prep, d, &bands())
        .expect("evaluate")
        .band_energy
}

fn gradient(prep: &PreparedExperiment, d: &[f64]) -> (Vec<f64>, Vec<Vec<f64>>, bool) {
    let ev = evaluation::evaluate_with_gradient_cancellable(prep, d, &bands(), &Cancel::new())
        .expect("gradient");
    let g = ev.gradient.expect("asked for");
    (ev.band_energy, g.band_gradient, g.smooth)
}

/// `dL_b / dd_i` by Richardson-extrapolated differences of the code's own values: central
/// `(4 D(h/2) - D(h)) / 3` with error `O(h^4)` inside the range; at a bound the one-sided
/// second-order formula `(-3 f0 + 4 f(s h) - f(2 s h)) / (2 s h)` (`s` pointing inward),
/// extrapolated the same way (its leading error is `O(h^2)` too), error `O(h^3)`. Inside,
/// `h = 4e-3` (relative densities of order 1; band energies vary on that scale as the
/// pulse's frequencies move by `h / 2`): truncation `~h^4` relative, below 1e-8 measured.
/// At a bound `h = 1e-3`, since `O(h^3)` at `4e-3` measured 3e-6: now ~5e-8. Round-off is
/// `~1e-15 L / h`, 1e-12 relative: both well under the 1e-6 asked.
fn richardson(prep: &PreparedExperiment, d: &[f64], range: (f64, f64)) -> Vec<Vec<f64>> {
    let nb = bands().len();
    let mut out = vec![vec![0.0; d.len()]; nb];
    let f0 = values(prep, d);
    let at = |i: usize, dx: f64| {
        let mut e = d.to_vec();
        e[i] += dx;
        values(prep, &e)
    };
    for i in 0..d.len() {
        let inside = d[i] - 4e-3 >= range.0 && d[i] + 4e-3 <= range.1;
        let h = if inside { 4e-3 } else { 1e-3 };
        let est = |h: f64| -> Vec<f64> {
            if inside {
                let (u, w) = (at(i, h), at(i, -h));
                (0..nb).map(|b| (u[b] - w[b]) / (2.0 * h)).collect()
            } else {
                let s = if d[i] - h < range.0 { 1.0 } else { -1.0 };
                let (u1, u2) = (at(i, s * h), at(i, 2.0 * s * h));
                (0..nb)
                    .map(|b| (-3.0 * f0[b] + 4.0 * u1[b] - u2[b]) / (2.0 * s * h))
                    .collect()
            }
        };
        let (coarse, fine) = (est(h), est(h / 2.0));
        // Both formulas' leading error is O(h^2): halving h quarters it.
        for b in 0..nb {
            out[b][i] = (4.0 * fine[b] - coarse[b]) / 3.0;
        }
    }
    out
}

fn check(name: &str, exp: &Experiment, d: &[f64]) {
    let prep = PreparedExperiment::new(exp).expect("prepare");
    let (value, g, smooth) = gradient(&prep, d);
    assert!(smooth, "{name}: the pulse is small, nothing caps or opens");
    // The value returned with a gradient is the value without, bit for bit.
    let plain = values(&prep, d);
    assert_eq!(
        value.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        plain.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        "{name}: value with the gradient"
    );
    let fd = richardson(&prep, d, exp.density_range);
    for b in 0..g.len() {
        let largest = g[b].iter().fold(0.0f64, |m, x| m.max(x.abs()));
        assert!(largest > 0.0, "{name} band {b}: zero gradient");
        for i in 0..d.len() {
            if g[b][i].abs() < 1e-3 * largest {
                continue;
            }
            let rel = (g[b][i] - fd[b][i]).abs() / g[b][i].abs();
            eprintln!(
                "{name} band {b} layer {i}: adjoint {:.12e} differences {:.12e} rel {rel:.2e}",
                g[b][i], fd[b][i]
            );
            assert!(
                rel <= 1e-6,
                "{name} band {b} layer {i}: adjoint {} vs differences {} ({rel:.2e} relative)",
                g[b][i],
                fd[b][i]
            );
        }
    }
}

const INSIDE: [f64; 4] = [0.7, 1.3, 0.55, 1.1];
const BOUNDS: [f64; 4] = [0.4, 1.6, 1.6, 0.4];

#[test]
fn p_reduced_no_taper_matches_differences() {
    check(
        "P reduced none",
        &short(Wave::P, Lateral::Reduced, Taper::None, true),
        &INSIDE,
    );
}

#[test]
fn s_reduced_hann_matches_differences() {
    check(
        "S reduced hann",
        &short(Wave::S, Lateral::Reduced, Taper::Hann, true),
        &INSIDE,
    );
}

#[test]
fn p_full_hann_frictionless_at_the_bounds_matches_differences() {
    check(
        "P full hann frictionless bounds",
        &short(Wave::P, Lateral::Full, Taper::Hann, false),
        &BOUNDS,
    );
}

#[test]
fn s_full_no_taper_at_the_bounds_matches_differences() {
    check(
        "S full none bounds",
        &short(Wave::S, Lateral::Full, Taper::None, true),
        &BOUNDS,
    );
}

#[test]
fn s_with_rolling_resistance_full_window_both_directions_matches_differences() {
    let mut e = short(Wave::S, Lateral::Reduced, Taper::Hann, true);
    e.material.rolling_stiffness = 2e-3;
    e.material.rolling_friction = 0.05;
    e.window = Window::Full;
    e.direction = Direction::Both;
    check("S rolling full-window both", &e, &INSIDE);
}

#[test]
fn s_frictionless_backward_matches_differences() {
    let mut e = short(Wave::S, Lateral::Reduced, Taper::None, false);
    e.direction = Direction::Backward;
    check("S frictionless backward", &e, &INSIDE);
}

/// Reduced and full lateral cells integrate the same layer motion (SPEC section 1), so their
/// gradients agree as their values do.
#[test]
fn reduced_and_full_gradients_agree() {
    for (wave, taper) in [(Wave::P, Taper::None), (Wave::S, Taper::Hann)] {
        let r = PreparedExperiment::new(&short(wave, Lateral::Reduced, taper, true)).expect("r");
        let f = PreparedExperiment::new(&short(wave, Lateral::Full, taper, true)).expect("f");
        let (_, gr, _) = gradient(&r, &INSIDE);
        let (_, gf, _) = gradient(&f, &INSIDE);
        for b in 0..gr.len() {
            let largest = gr[b].iter().fold(0.0f64, |m, x| m.max(x.abs()));
            for i in 0..INSIDE.len() {
                let diff = (gr[b][i] - gf[b][i]).abs();
                assert!(
                    diff <= 1e-7 * largest,
                    "{wave:?} band {b} layer {i}: reduced {} full {} ({:.2e} of the largest)",
                    gr[b][i],
                    gf[b][i],
                    diff / largest
                );
            }
        }
    }
}

/// The same bits with one thread or two (each contact's reverse writes only its own bars;
/// spheres sum them in adjacency order).
#[test]
fn gradient_bits_do_not_depend_on_threads() {
    let exp = short(Wave::S, Lateral::Full, Taper::Hann, true);
    let prep = PreparedExperiment::new(&exp).expect("prepare");
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        pool.install(|| gradient(&prep, &INSIDE))
    };
    let bits = |g: &(Vec<f64>, Vec<Vec<f64>>, bool)| {
        (
            g.0.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            g.1.iter()
                .flatten()
                .map(|v| v.to_bits())
                .collect::<Vec<_>>(),
        )
    };
    assert_eq!(bits(&run(1)), bits(&run(2)));
}

/// A friction cap that the pulse reaches: the answer says the gradient is not smooth.
#[test]
fn a_contact_at_its_cap_is_reported_not_smooth() {
    let mut e = short(Wave::S, Lateral::Reduced, Taper::None, true);
    e.material.friction_angle_deg = 1e-4;
    e.pulse.amplitude_ratio = 0.05;
    let prep = PreparedExperiment::new(&e).expect("prepare");
    let (_, g, smooth) = gradient(&prep, &INSIDE);
    assert!(!smooth, "a shear at tan(phi) F_n must be reported");
    assert!(g.iter().flatten().all(|v| v.is_finite()));
    // And the default amplitude on the default friction is smooth (checked above too).
    let prep = PreparedExperiment::new(&short(Wave::S, Lateral::Reduced, Taper::None, true))
        .expect("prepare");
    assert!(gradient(&prep, &INSIDE).2);
}
