//! What a job minimises (SPEC section 6): one band's normalised energy `L^ = L / L0`, or a
//! filter's `F`, each computed from the band energies of one simulation and the job's
//! baselines (the homogeneous column's energies of the same bands); the value's gradient in
//! the densities by the chain rule from the bands' gradients; and a filter's terms.
//!
//! A `band` job's value and gradient are the same floating-point operations as before
//! filters existed (`L / L0`, `g / L0`), so its searches are unchanged bit for bit.

use std::f64::consts::LN_10;

use proto::{Band, Goal, Term};

use crate::error::{Error, Result};

/// The weight of a pass band's squared shortfall in decades (SPEC section 6: a shortfall
/// of 0.1 decade costs one decade of stop suppression).
pub const PASS_PENALTY: f64 = 100.0;

/// Most bands a filter may name (stop and pass together): every band's gradient is one
/// more reverse pass of the workers' adjoint, so the count bounds what a job can cost.
pub const MAX_FILTER_BANDS: usize = 16;

/// Whether two bands are equal bit for bit (how a job's bands are found among those a
/// simulation answered, and what "no band twice" means).
pub fn same_band(a: &Band, b: &Band) -> bool {
    crate::bits::same_bits(&band_values(a), &band_values(b))
}

/// A band's four edges: `omega[0], omega[1], mu_over_pi[0], mu_over_pi[1]`.
pub fn band_values(b: &Band) -> [f64; 4] {
    [b.omega[0], b.omega[1], b.mu_over_pi[0], b.mu_over_pi[1]]
}

/// A job's objective over the bands it reads.
#[derive(Debug, Clone, PartialEq)]
pub struct Objective {
    /// The bands it reads: a band job's band; a filter's stop bands, then its pass bands.
    bands: Vec<Band>,
    kind: Kind,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    /// `L^ = L / L0` of `bands[0]`.
    Band,
    /// `F` with `bands[..stops]` stopped and the rest passing above `floor`.
    Filter { stops: usize, floor: f64 },
}

impl Objective {
    /// The objective of a request's `band` or `objective` (exactly one given), validated;
    /// errors name the field as the request spells it.
    pub fn new(band: Option<&Band>, filter: Option<&proto::Objective>) -> Result<Objective> {
        let bad = |m: String| Error::InvalidRequest(m);
        let check = |field: &str, b: &Band| {
            worker::wire::validate_band(field, b).map_err(|e| bad(e.to_string()))
        };
        match (band, filter) {
            (Some(_), Some(_)) => Err(bad(
                "band, objective: give exactly one (a band to suppress, or a filter), not both"
                    .to_owned(),
            )),
            (None, None) => Err(bad(
                "band: required (or `objective`, a filter of stop and pass bands)".to_owned(),
            )),
            (Some(b), None) => {
                check("band", b)?;
                Ok(Objective {
                    bands: vec![*b],
                    kind: Kind::Band,
                })
            }
            (None, Some(f)) => {
                if f.stop.is_empty() {
                    return Err(bad(
                        "objective.stop: at least one stop band is required".to_owned()
                    ));
                }
                let total = f.stop.len() + f.pass.len();
                if total > MAX_FILTER_BANDS {
                    return Err(bad(format!(
                        "objective: at most {MAX_FILTER_BANDS} stop and pass bands together \
                         (each costs a reverse pass with the gradient), got {total}"
                    )));
                }
                let named: Vec<(String, &Band)> = f
                    .stop
                    .iter()
                    .enumerate()
                    .map(|(i, b)| (format!("objective.stop[{i}]"), b))
                    .chain(
                        f.pass
                            .iter()
                            .enumerate()
                            .map(|(i, b)| (format!("objective.pass[{i}]"), b)),
                    )
                    .collect();
                for (k, (field, b)) in named.iter().enumerate() {
                    check(field, b)?;
                    if let Some((first, _)) = named[..k].iter().find(|(_, o)| same_band(o, b)) {
                        return Err(bad(format!(
                            "{field}: the same band as {first} (no band twice)"
                        )));
                    }
                }
                let tau = f.pass_at_least;
                // Also false for NaN.
                if !(tau > 0.0 && tau <= 1.0) {
                    return Err(bad(format!(
                        "objective.pass_at_least: must be in (0, 1], got {tau}"
                    )));
                }
                Ok(Objective {
                    bands: named.iter().map(|(_, b)| **b).collect(),
                    kind: Kind::Filter {
                        stops: f.stop.len(),
                        floor: tau,
                    },
                })
            }
        }
    }

    /// The bands it reads, in order: a band job's band; a filter's stop bands, then its
    /// pass bands. Every evaluation asks for them first.
    pub fn bands(&self) -> &[Band] {
        &self.bands
    }

    /// The first band: a band job's band, a filter's first stop band (the row's
    /// `band_energy`, and the band a one-band summary draws).
    pub fn primary(&self) -> &Band {
        &self.bands[0]
    }

    /// Whether this is a filter (its views carry terms and every band's baseline).
    pub fn is_filter(&self) -> bool {
        matches!(self.kind, Kind::Filter { .. })
    }

    /// What the objective asks of `bands()[i]`.
    pub fn goal(&self, i: usize) -> Goal {
        match self.kind {
            Kind::Filter { stops, .. } if i >= stops => Goal::Pass,
            _ => Goal::Stop,
        }
    }

    /// A filter's floor `tau` (`pass_at_least`).
    pub fn floor(&self) -> Option<f64> {
        match self.kind {
            Kind::Band => None,
            Kind::Filter { floor, .. } => Some(floor),
        }
    }

    /// The value the search minimises from the bands' energies `l` and baselines `l0`
    /// (SPEC section 6): `l[0] / l0[0]` for a band job; for a filter
    /// `F = mean_s log10 Theta_s + 100 sum_p max(0, log10 tau - log10 Theta_p)^2`.
    /// NaN when an energy is NaN (a failed simulation).
    pub fn value(&self, l: &[f64], l0: &[f64]) -> f64 {
        match self.kind {
            Kind::Band => l[0] / l0[0],
            Kind::Filter { stops, floor } => {
                let log_theta = |i: usize| (l[i] / l0[i]).log10();
                let stop: f64 = (0..stops).map(log_theta).sum::<f64>() / stops as f64;
                let penalty: f64 = (stops..self.bands.len())
                    .map(|i| shortfall(floor, log_theta(i)).powi(2))
                    .sum();
                stop + PASS_PENALTY * penalty
            }
        }
    }

    /// `d value / d d_i` from the bands' energies `l`, their gradients `g` (`dL_b / dd_i`)
    /// and baselines `l0`, by the chain rule: `g[0] / l0[0]` for a band job; for a filter
    /// `sum_s g_s / (l_s ln 10) / |S| - 200 sum_p shortfall_p g_p / (l_p ln 10)`.
    pub fn gradient(&self, l: &[f64], g: &[&[f64]], l0: &[f64]) -> Vec<f64> {
        match self.kind {
            // value = L / L0 with a constant L0: its gradient is dL/dd / L0.
            Kind::Band => g[0].iter().map(|v| v / l0[0]).collect(),
            Kind::Filter { stops, floor } => {
                let n = g.first().map_or(0, |r| r.len());
                // d value / d L_b for every band.
                let weight: Vec<f64> = (0..self.bands.len())
                    .map(|b| {
                        let dlog = 1.0 / (l[b] * LN_10);
                        if b < stops {
                            dlog / stops as f64
                        } else {
                            let s = shortfall(floor, (l[b] / l0[b]).log10());
                            -2.0 * PASS_PENALTY * s * dlog
                        }
                    })
                    .collect();
                (0..n)
                    .map(|i| (0..self.bands.len()).map(|b| weight[b] * g[b][i]).sum())
                    .collect()
            }
        }
    }

    /// A filter's terms at a point from its energies `l` (`None`: not stored) and the
    /// baselines `l0`; `None` for a band job.
    pub fn terms(&self, l: &[Option<f64>], l0: &[f64]) -> Option<Vec<Term>> {
        let floor = self.floor()?;
        Some(
            self.bands
                .iter()
                .enumerate()
                .map(|(i, band)| {
                    let theta = l
                        .get(i)
                        .copied()
                        .flatten()
                        .zip(l0.get(i))
                        .map(|(a, b)| a / b)
                        .filter(|t| t.is_finite());
                    let goal = self.goal(i);
                    Term {
                        band: *band,
                        goal,
                        theta,
                        floor_holds: match goal {
                            Goal::Stop => None,
                            Goal::Pass => Some(theta.is_some_and(|t| t >= floor)),
                        },
                    }
                })
                .collect(),
        )
    }
}

/// A pass band's shortfall under its floor, in decades: `max(0, log10 tau - log10 Theta)`.
fn shortfall(floor: f64, log_theta: f64) -> f64 {
    (floor.log10() - log_theta).max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// SPEC's stripes, written out (the coordinator's own are in `spec`, which depends on
    /// this module).
    fn stripes() -> [Band; 5] {
        let e = [0.0, 0.2, 0.4, 0.6, 0.8, 1.0];
        std::array::from_fn(|i| Band {
            omega: [0.0, 2.0],
            mu_over_pi: [e[i], e[i + 1]],
        })
    }

    fn filter(stop: &[usize], pass: &[usize], tau: f64) -> proto::Objective {
        let s = stripes();
        proto::Objective {
            stop: stop.iter().map(|&i| s[i - 1]).collect(),
            pass: pass.iter().map(|&i| s[i - 1]).collect(),
            pass_at_least: tau,
        }
    }

    fn err(band: Option<&Band>, f: Option<&proto::Objective>) -> String {
        Objective::new(band, f).expect_err("refused").to_string()
    }

    #[test]
    fn refuses_bad_objectives_naming_the_field() {
        let g4 = stripes()[3];
        assert!(err(Some(&g4), Some(&filter(&[4], &[], 0.5))).contains("band, objective"));
        assert!(err(None, None).contains("band: required"));
        assert!(err(None, Some(&filter(&[], &[1], 0.5))).contains("objective.stop: at least one"));
        let twice = err(None, Some(&filter(&[4], &[1, 4], 0.5)));
        assert!(
            twice.contains("objective.pass[1]: the same band as objective.stop[0]"),
            "{twice}"
        );
        let twice = err(None, Some(&filter(&[2, 2], &[], 0.5)));
        assert!(twice.contains("objective.stop[1]"), "{twice}");
        for tau in [0.0, -0.1, 1.0000001, f64::NAN, f64::INFINITY] {
            let e = err(None, Some(&filter(&[4], &[1], tau)));
            assert!(
                e.contains("objective.pass_at_least: must be in (0, 1]"),
                "{e}"
            );
        }
        let mut outside = filter(&[4], &[1], 0.5);
        outside.pass[0].omega = [0.0, 4.5];
        let e = err(None, Some(&outside));
        assert!(e.contains("objective.pass[0].omega[1]"), "{e}");
        let many = proto::Objective {
            stop: (0..17)
                .map(|i| Band {
                    omega: [0.0, 0.1 + 0.1 * f64::from(i)],
                    mu_over_pi: [0.0, 1.0],
                })
                .collect(),
            pass: Vec::new(),
            pass_at_least: 0.5,
        };
        assert!(err(None, Some(&many)).contains("at most 16"));
        // The edges: tau = 1 is allowed, a filter without pass bands too.
        assert!(Objective::new(None, Some(&filter(&[4], &[1, 2], 1.0))).is_ok());
        assert!(Objective::new(None, Some(&filter(&[4], &[], 0.5))).is_ok());
    }

    #[test]
    fn band_value_and_gradient_are_the_old_operations() {
        let o = Objective::new(Some(&stripes()[3]), None).expect("ok");
        let (l, l0) = (3.7e-10_f64, 1.3e-9_f64);
        assert_eq!(o.value(&[l], &[l0]).to_bits(), (l / l0).to_bits());
        let g = [1.5e-10, -2.0e-11];
        let got = o.gradient(&[l], &[&g], &[l0]);
        assert_eq!(got, vec![g[0] / l0, g[1] / l0]);
        assert_eq!(o.terms(&[Some(l)], &[l0]), None);
        assert!(!o.is_filter());
    }

    #[test]
    fn filter_value_is_spec_formula() {
        let o = Objective::new(None, Some(&filter(&[4, 5], &[1, 2], 0.5))).expect("ok");
        let l0 = [2.0, 4.0, 1.0, 8.0];
        // Theta: 0.01 and 0.1 (stop, mean log -1.5); 0.5 (at the floor: no penalty) and
        // 0.05 (one decade under it: 100 * 1^2).
        let l = [0.02, 0.4, 0.5, 0.4];
        let f = o.value(&l, &l0);
        assert!((f - (-1.5 + 100.0)).abs() < 1e-12, "{f}");
        // Above the floor costs nothing.
        let above = [0.02, 0.4, 0.9, 7.0];
        assert!((o.value(&above, &l0) + 1.5).abs() < 1e-12);
        let terms = o.terms(&l.map(Some), &l0).expect("a filter has terms");
        let theta: Vec<f64> = terms.iter().map(|t| t.theta.expect("finite")).collect();
        for (a, b) in theta.iter().zip([0.01, 0.1, 0.5, 0.05]) {
            assert!((a - b).abs() < 1e-15, "{theta:?}");
        }
        let goals: Vec<Goal> = terms.iter().map(|t| t.goal).collect();
        assert_eq!(goals, [Goal::Stop, Goal::Stop, Goal::Pass, Goal::Pass]);
        let holds: Vec<Option<bool>> = terms.iter().map(|t| t.floor_holds).collect();
        assert_eq!(holds, [None, None, Some(true), Some(false)]);
        // A band not stored: theta null, its floor not known to hold.
        let missing = o.terms(&[Some(0.02), Some(0.4), Some(0.5), None], &l0);
        let last = &missing.expect("terms")[3];
        assert_eq!((last.theta, last.floor_holds), (None, Some(false)));
        // A failed simulation gives NaN, never a number.
        assert!(o.value(&[f64::NAN, 0.4, 0.5, 0.4], &l0).is_nan());
    }

    /// The chain rule against central differences of `value` itself, with band energies
    /// that are smooth functions of two densities; at points where a pass band is under
    /// its floor (the penalty's gradient matters) and above it (it must vanish).
    #[test]
    fn filter_gradient_matches_differences() {
        let o = Objective::new(None, Some(&filter(&[4], &[1, 2], 0.5))).expect("ok");
        let l0 = [1.0e-9, 2.0e-9, 5.0e-10];
        // L_b(d) = l0_b * exp(sum_i a_bi d_i + c_b): Theta's log is linear in d.
        let a = [[-1.3, 0.4], [0.7, -2.1], [-0.2, 0.9]];
        let energies = |d: &[f64], c: &[f64; 3]| -> Vec<f64> {
            (0..3)
                .map(|b| l0[b] * (a[b][0] * d[0] + a[b][1] * d[1] + c[b]).exp())
                .collect()
        };
        let grads = |d: &[f64], c: &[f64; 3]| -> Vec<Vec<f64>> {
            let l = energies(d, c);
            (0..3)
                .map(|b| vec![a[b][0] * l[b], a[b][1] * l[b]])
                .collect()
        };
        // Pass band 1 under its floor (Theta ~ e^-2.5 < 0.5), pass band 2 above it; then
        // both above (the gradient is the stop band's alone).
        for c in [[-1.0, -2.5, 0.3], [-1.0, 1.5, 0.3]] {
            let d = [0.8, 1.1];
            let l = energies(&d, &c);
            let g = grads(&d, &c);
            let rows: Vec<&[f64]> = g.iter().map(Vec::as_slice).collect();
            let got = o.gradient(&l, &rows, &l0);
            for i in 0..2 {
                let h = 1e-6;
                let mut up = d;
                let mut down = d;
                up[i] += h;
                down[i] -= h;
                let fd = (o.value(&energies(&up, &c), &l0) - o.value(&energies(&down, &c), &l0))
                    / (2.0 * h);
                assert!(
                    (got[i] - fd).abs() <= 1e-7 * fd.abs().max(1.0),
                    "c {c:?} i {i}: chain rule {} against differences {fd}",
                    got[i]
                );
            }
            if c[1] > 0.0 {
                // Only the stop band: d log10 Theta_4 / dd_i = a_0i / ln 10.
                for (i, gi) in got.iter().enumerate() {
                    assert!((gi - a[0][i] / LN_10).abs() < 1e-12, "{got:?}");
                }
            }
        }
    }
}
