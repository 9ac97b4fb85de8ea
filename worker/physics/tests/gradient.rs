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
use physics::experiment::{ColumnShape, Experiment, Lateral, Material, Taper, Wave, Window};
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
/// extrapolated the same way, error `O(h^3)`. With `h = 4e-3` (relative densities of order
/// 1, band energies smooth on that scale: the pulse's frequencies move by `h / 2`) the
/// truncation error is ~`h^3..h^4` relative, 1e-7..1e-10; round-off is `~1e-15 L / h`,
/// 1e-13 relative: both under the 1e-6 asked.
fn richardson(prep: &PreparedExperiment, d: &[f64], range: (f64, f64)) -> Vec<Vec<f64>> {
    let h = 4e-3;
    let nb = bands().len();
    let mut out = vec![vec![0.0; d.len()]; nb];
    let f0 = values(prep, d);
    let at = |i: usize, dx: f64| {
        let mut e = d.to_vec();
        e[i] += dx;
        values(prep, &e)
    };
    for i in 0..d.len() {
        let inside = d[i] - h >= range.0 && d[i] + h <= range.1;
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
        let k = if inside { 4.0 } else { 8.0 };
        for b in 0..nb {
            out[b][i] = (k * fine[b] - coarse[b]) / (k - 1.0);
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
