//! Conversions between the wire types of `proto` (API.md) and the worker's validated domain
//! types.
//!
//! - `proto::Experiment` -> [`Experiment`] with [`experiment_from_wire`], which runs
//!   [`Experiment::validate`]:
//!   an `Experiment` obtained here is always valid, and an error names the offending field
//!   the way API.md spells it (`column.k`, `material.poisson`, `density_range`).
//! - `proto::Band` -> [`Band`] with [`band_unchecked`] or [`band_from_wire`] /
//!   [`bands_from_wire`] (checked by [`validate_band`]).
//! - `proto::EvaluationRequest` -> [`EvaluationInput`], everything a `POST /v1/evaluate`
//!   needs, checked as a whole.
//! - [`Experiment`] -> `proto::Experiment` with [`experiment_to_wire`] (counts must fit the
//!   wire's `u32`).
//! - [`Error`] -> `proto::ErrorBody` and an HTTP status with [`error_body`] / [`http_status`].

use physics::experiment::{
    ColumnShape, Direction, Experiment, Lateral, Material, Pulse, Taper, Wave, Window,
};
use physics::spectrum::Band;
use physics::{Error, Result};

fn count_from_wire(field: &str, v: u32) -> Result<usize> {
    usize::try_from(v)
        .map_err(|_| Error::invalid(field, format!("must fit this platform's usize, got {v}")))
}

fn count_to_wire(field: &str, v: usize) -> Result<u32> {
    u32::try_from(v).map_err(|_| Error::invalid(field, format!("must fit a u32, got {v}")))
}

/// The conversions both ways between a wire enum and the physics enum of the same name,
/// variant for variant (a variant missing on either side does not compile).
macro_rules! same_enum {
    ($from:ident, $to:ident, $name:ident { $($variant:ident),+ $(,)? }) => {
        fn $from(v: proto::$name) -> $name {
            match v {
                $(proto::$name::$variant => $name::$variant,)+
            }
        }

        fn $to(v: $name) -> proto::$name {
            match v {
                $($name::$variant => proto::$name::$variant,)+
            }
        }
    };
}

/// The conversions both ways between a wire struct and the physics struct of the same
/// name whose fields are the same plain numbers (a field missing on either side does not
/// compile).
macro_rules! same_struct {
    ($from:ident, $to:ident, $name:ident { $($field:ident),+ $(,)? }) => {
        fn $from(v: &proto::$name) -> $name {
            $name { $($field: v.$field,)+ }
        }

        fn $to(v: &$name) -> proto::$name {
            proto::$name { $($field: v.$field,)+ }
        }
    };
}

/// The column's counts both ways: `u32` on the wire, `usize` here, each conversion checked
/// and naming its field (`column.k`, ...).
macro_rules! column_counts {
    ($($field:ident),+ $(,)?) => {
        fn column_from_wire(c: &proto::Column) -> Result<ColumnShape> {
            Ok(ColumnShape {
                $($field: count_from_wire(concat!("column.", stringify!($field)), c.$field)?,)+
            })
        }

        fn column_to_wire(c: &ColumnShape) -> Result<proto::Column> {
            Ok(proto::Column {
                $($field: count_to_wire(concat!("column.", stringify!($field)), c.$field)?,)+
            })
        }
    };
}

column_counts!(k, n, buffer, crystal, detector);

same_struct!(
    material_from_wire,
    material_to_wire,
    Material {
        radius,
        young,
        poisson,
        density,
        friction_angle_deg,
        rolling_stiffness,
        rolling_friction,
    }
);
same_enum!(wave_from_wire, wave_to_wire, Wave { P, S });
same_enum!(window_from_wire, window_to_wire, Window { Detector, Full });
same_enum!(
    direction_from_wire,
    direction_to_wire,
    Direction {
        Forward,
        Backward,
        Both
    }
);
same_enum!(taper_from_wire, taper_to_wire, Taper { None, Hann });
same_enum!(
    lateral_from_wire,
    lateral_to_wire,
    Lateral { Reduced, Full }
);

/// Converts and validates: the result always passes [`Experiment::validate`].
pub fn experiment_from_wire(w: &proto::Experiment) -> Result<Experiment> {
    let c = &w.column;
    let m = &w.material;
    let e = Experiment {
        column: column_from_wire(c)?,
        material: material_from_wire(m),
        confining_stress: w.confining_stress,
        wave: wave_from_wire(w.wave),
        pulse: Pulse {
            frequency_ratio: w.pulse.frequency_ratio,
            amplitude_ratio: w.pulse.amplitude_ratio,
        },
        window: window_from_wire(w.window),
        direction: direction_from_wire(w.direction),
        taper: taper_from_wire(w.taper),
        density_range: (w.density_range[0], w.density_range[1]),
        time_step_safety: w.time_step_safety,
        lateral: lateral_from_wire(w.lateral),
    };
    e.validate()?;
    Ok(e)
}

/// The wire form, e.g. to compute a fingerprint; fails only if a count exceeds `u32`.
/// Does not validate: an invalid domain experiment gives the same invalid wire form.
pub fn experiment_to_wire(e: &Experiment) -> Result<proto::Experiment> {
    let c = &e.column;
    let m = &e.material;
    Ok(proto::Experiment {
        column: column_to_wire(c)?,
        material: material_to_wire(m),
        confining_stress: e.confining_stress,
        wave: wave_to_wire(e.wave),
        pulse: proto::Pulse {
            frequency_ratio: e.pulse.frequency_ratio,
            amplitude_ratio: e.pulse.amplitude_ratio,
        },
        window: window_to_wire(e.window),
        direction: direction_to_wire(e.direction),
        taper: taper_to_wire(e.taper),
        density_range: [e.density_range.0, e.density_range.1],
        time_step_safety: e.time_step_safety,
        lateral: lateral_to_wire(e.lateral),
    })
}

/// Field-for-field, unchecked; see [`band_from_wire`] for the checked form.
pub fn band_unchecked(b: &proto::Band) -> Band {
    Band {
        omega: (b.omega[0], b.omega[1]),
        mu_over_pi: (b.mu_over_pi[0], b.mu_over_pi[1]),
    }
}

/// Where a band's `omega` may lie: `[0, 4]`, the normalised frequencies up to Nyquist
/// (SPEC section 4: `Omega = 8 q / n_t`, `q < n_t / 2`).
pub const OMEGA_RANGE: [f64; 2] = [0.0, 4.0];

/// Where a band's `mu_over_pi` may lie: `[0, 1]`, the wavenumbers of the grid
/// (`mu_p / pi = 2 p / n_z`, `p <= n_z / 2`).
pub const MU_OVER_PI_RANGE: [f64; 2] = [0.0, 1.0];

/// Checks a band: both intervals inside the spectrum (`omega` within [`OMEGA_RANGE`],
/// `mu_over_pi` within [`MU_OVER_PI_RANGE`], so finite) with `min < max`. `field` names
/// the band in the request (`bands[3]` in an evaluation, `band` in a job); errors name the
/// interval or its end, e.g. `bands[3].omega[1]: must be within [0, 4], got 9`.
pub fn validate_band(field: &str, band: &proto::Band) -> Result<()> {
    for (name, [lo, hi], [min, max]) in [
        ("omega", band.omega, OMEGA_RANGE),
        ("mu_over_pi", band.mu_over_pi, MU_OVER_PI_RANGE),
    ] {
        for (i, v) in [lo, hi].into_iter().enumerate() {
            // Also false for NaN.
            if !(min <= v && v <= max) {
                return Err(Error::invalid(
                    format!("{field}.{name}[{i}]"),
                    format!("must be within [{min}, {max}], got {v}"),
                ));
            }
        }
        if lo >= hi {
            return Err(Error::invalid(
                format!("{field}.{name}"),
                format!("must be [min, max) with min < max, got [{lo}, {hi}]"),
            ));
        }
    }
    Ok(())
}

/// [`validate_band`], then the conversion.
pub fn band_from_wire(field: &str, band: &proto::Band) -> Result<Band> {
    validate_band(field, band)?;
    Ok(band_unchecked(band))
}

/// Checks and converts the `bands` of an evaluation request; errors name `bands[i]`.
pub fn bands_from_wire(bands: &[proto::Band]) -> Result<Vec<Band>> {
    bands
        .iter()
        .enumerate()
        .map(|(i, b)| band_from_wire(&format!("bands[{i}]"), b))
        .collect()
}

/// A checked `POST /v1/evaluate` request: a valid experiment, densities that fit it, valid
/// bands.
#[derive(Debug, Clone, PartialEq)]
pub struct EvaluationInput {
    /// The validated experiment.
    pub experiment: Experiment,
    /// Relative crystal densities, checked by [`Experiment::validate_densities`].
    pub densities: Vec<f64>,
    /// Checked bands, in request order.
    pub bands: Vec<Band>,
    /// Whether the response carries the spectrum grid.
    pub spectrum: bool,
    /// Whether the evaluation computes, and the response carries, the gradient of every
    /// band energy in the densities.
    pub gradient: bool,
    /// `proto::Experiment::fingerprint` of the request's experiment.
    pub fingerprint: String,
}

impl TryFrom<&proto::EvaluationRequest> for EvaluationInput {
    type Error = Error;

    /// Checks the experiment, then the densities against it, then the bands.
    fn try_from(r: &proto::EvaluationRequest) -> Result<Self> {
        let experiment = experiment_from_wire(&r.experiment)?;
        experiment.validate_densities(&r.densities)?;
        let bands = bands_from_wire(&r.bands)?;
        Ok(EvaluationInput {
            experiment,
            densities: r.densities.clone(),
            bands,
            spectrum: r.spectrum,
            gradient: r.gradient,
            fingerprint: r.experiment.fingerprint(),
        })
    }
}

/// Whether an [`Error::Invalid`] is about the request around the experiment (densities,
/// bands, the job's band) rather than the experiment itself.
fn is_request_field(field: &str) -> bool {
    ["densities", "bands", "band"].iter().any(|p| {
        field == *p || field.starts_with(&format!("{p}[")) || field.starts_with(&format!("{p}."))
    })
}

/// The API.md error body for a worker error: code `invalid_experiment` for an experiment
/// field, `invalid_request` for densities and bands, `too_large`, `simulation_failed`, or
/// `cancelled`; the message is the error's display (`field: rule`).
pub fn error_body(err: &Error) -> proto::ErrorBody {
    let code = match err {
        Error::Invalid { field, .. } if is_request_field(field) => proto::codes::INVALID_REQUEST,
        Error::Invalid { .. } => proto::codes::INVALID_EXPERIMENT,
        Error::TooLarge { .. } => proto::codes::TOO_LARGE,
        Error::Simulation(_) => proto::codes::SIMULATION_FAILED,
        Error::Cancelled(_) => proto::codes::CANCELLED,
    };
    proto::ErrorBody::new(code, err.to_string())
}

/// The HTTP status for a worker error: 400 invalid input, 413 over a cap, 500 a failed
/// simulation, 503 a cancelled one (the worker stopped it: not the caller's fault, and
/// worth retrying; a deadline is the service's 504, `service::ApiError::Deadline`).
pub fn http_status(err: &Error) -> u16 {
    match err {
        Error::Invalid { .. } => 400,
        Error::TooLarge { .. } => 413,
        Error::Simulation(_) => 500,
        Error::Cancelled(_) => 503,
    }
}

/// The wire response of an evaluation (API.md "Worker"); the spectrum grid, when asked for,
/// is the forward spectrum with `mu` in units of pi.
pub fn response(
    input: &EvaluationInput,
    prep: &physics::evaluation::PreparedExperiment,
    ev: &physics::evaluation::Evaluation,
    elapsed_s: f64,
) -> proto::EvaluationResponse {
    let spectrum = input.spectrum.then(|| {
        let g = ev.spectrum.energy(physics::experiment::Direction::Forward);
        proto::SpectrumGrid {
            mu: g.mu_over_pi,
            omega: g.omega,
            energy: g.energy,
        }
    });
    // Only when asked: an answer to a request without gradient is what it always was.
    let gradient = ev.gradient.as_ref().filter(|_| input.gradient);
    proto::EvaluationResponse {
        band_energy: ev.band_energy.clone(),
        group_velocity: ev.group_velocity.and_then(proto::evaluation::finite),
        time_step: prep.plan.dt,
        steps: prep.plan.steps as u64,
        particles: prep.experiment.column.particles() as u64,
        simulated_particles: prep.column.assembly.len() as u64,
        w_ref: prep.plan.w_ref,
        equilibrium_overlap: prep.column.overlap,
        fingerprint: input.fingerprint.clone(),
        elapsed_s,
        spectrum,
        band_gradient: gradient.map(|g| g.band_gradient.clone()),
        smooth: gradient.map(|g| g.smooth),
    }
}

/// Evaluates `input` on its prepared experiment: with the gradient when the request asked
/// for it (the same values, bit for bit), else without. The one place both the service and
/// `worker evaluate` choose between the two; the service then refuses a non-finite answer
/// ([`check_finite`]).
pub fn evaluate_input(
    prep: &physics::evaluation::PreparedExperiment,
    input: &EvaluationInput,
    cancel: &physics::Cancel,
) -> Result<physics::evaluation::Evaluation> {
    use physics::evaluation::{evaluate_cancellable, evaluate_with_gradient_cancellable};
    if input.gradient {
        evaluate_with_gradient_cancellable(prep, &input.densities, &input.bands, cancel)
    } else {
        evaluate_cancellable(prep, &input.densities, &input.bands, cancel)
    }
}

/// JSON has no NaN or infinity: an evaluation whose band energies or gradient are not all
/// finite went unstable, and is answered as such (`simulation_failed`), naming the entry.
pub fn check_finite(ev: &physics::evaluation::Evaluation, input: &EvaluationInput) -> Result<()> {
    if let Some((i, e)) = ev
        .band_energy
        .iter()
        .enumerate()
        .find(|(_, e)| !e.is_finite())
    {
        return Err(Error::Simulation(format!("band_energy[{i}] is {e}")));
    }
    if !input.gradient {
        return Ok(());
    }
    let Some(g) = &ev.gradient else {
        return Err(Error::Simulation(
            "band_gradient: the evaluation computed no gradient".into(),
        ));
    };
    let layers = input.densities.len();
    if g.band_gradient.len() != input.bands.len() {
        return Err(Error::Simulation(format!(
            "band_gradient: {} rows for {} bands",
            g.band_gradient.len(),
            input.bands.len()
        )));
    }
    for (b, row) in g.band_gradient.iter().enumerate() {
        if row.len() != layers {
            return Err(Error::Simulation(format!(
                "band_gradient[{b}]: {} entries for {layers} crystal layers",
                row.len()
            )));
        }
        if let Some((i, v)) = row.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(Error::Simulation(format!("band_gradient[{b}][{i}] is {v}")));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn from_json(v: serde_json::Value) -> Result<Experiment> {
        let w: proto::Experiment = serde_json::from_value(v).expect("wire parse");
        experiment_from_wire(&w)
    }

    fn field_of(r: Result<impl std::fmt::Debug>) -> String {
        r.expect_err("invalid")
            .field()
            .expect("has field")
            .to_owned()
    }

    #[test]
    fn wire_defaults_are_worker_defaults() {
        let e = experiment_from_wire(&proto::Experiment::default()).expect("valid");
        assert_eq!(e, Experiment::default());
        assert_eq!(from_json(json!({})).expect("valid"), Experiment::default());
    }

    #[test]
    fn every_field_is_carried_both_ways() {
        let w: proto::Experiment = serde_json::from_value(json!({
            "column": {"k": 4, "n": 200, "buffer": 2, "crystal": 64, "detector": 132},
            "material": {"radius": 2e-3, "young": 1e11, "poisson": 0.3, "density": 7800,
                         "friction_angle_deg": 0, "rolling_stiffness": 1e-6,
                         "rolling_friction": 0.1},
            "confining_stress": 2e5, "wave": "S",
            "pulse": {"frequency_ratio": 0.15, "amplitude_ratio": 0.02},
            "window": "full", "direction": "both", "taper": "hann",
            "density_range": [0.5, 2.0], "time_step_safety": 0.2, "lateral": "full"
        }))
        .expect("parse");
        let e = experiment_from_wire(&w).expect("valid");
        assert_eq!(e.lateral, Lateral::Full);
        assert_eq!(
            e.column,
            ColumnShape {
                k: 4,
                n: 200,
                buffer: 2,
                crystal: 64,
                detector: 132
            }
        );
        assert_eq!(
            e.material,
            Material {
                radius: 2e-3,
                young: 1e11,
                poisson: 0.3,
                density: 7800.0,
                friction_angle_deg: 0.0,
                rolling_stiffness: 1e-6,
                rolling_friction: 0.1,
            }
        );
        assert_eq!(e.confining_stress, 2e5);
        assert_eq!(e.wave, Wave::S);
        assert_eq!(
            e.pulse,
            Pulse {
                frequency_ratio: 0.15,
                amplitude_ratio: 0.02
            }
        );
        assert_eq!(
            (e.window, e.direction, e.taper),
            (Window::Full, Direction::Both, Taper::Hann)
        );
        assert_eq!(e.density_range, (0.5, 2.0));
        assert_eq!(e.time_step_safety, 0.2);

        let back = experiment_to_wire(&e).expect("fits");
        assert_eq!(back, w);
        assert_eq!(back.fingerprint(), w.fingerprint());

        for (wave, window, direction, taper) in [
            (Wave::P, Window::Detector, Direction::Forward, Taper::None),
            (Wave::S, Window::Full, Direction::Backward, Taper::Hann),
        ] {
            let e = Experiment {
                wave,
                window,
                direction,
                taper,
                ..Experiment::default()
            };
            let w = experiment_to_wire(&e).expect("fits");
            assert_eq!(experiment_from_wire(&w).expect("valid"), e);
        }
    }

    #[test]
    fn partial_column_from_api_md() {
        let e = from_json(json!({"column": {"n": 60, "detector": 48}})).expect("valid");
        assert_eq!(e.column.n, 60);
        assert_eq!(e.column.detector, 48);
        assert_eq!(e.column.particles(), 4 * 9 * 60);
    }

    #[test]
    fn invalid_experiments_name_the_field() {
        let err = from_json(json!({"column": {"detector": 30}})).expect_err("sum");
        assert_eq!(err.field(), Some("column"));
        assert!(err.to_string().contains("2 + 8 + 30 vs 48"), "{err}");
        for (v, field) in [
            (json!({"column": {"k": 1}}), "column.k"),
            (
                json!({"column": {"crystal": 0, "detector": 46}}),
                "column.crystal",
            ),
            (
                json!({"column": {"n": 3, "buffer": 0, "crystal": 1, "detector": 0}}),
                "column.detector",
            ),
            (json!({"material": {"radius": 0}}), "material.radius"),
            (json!({"material": {"young": -1}}), "material.young"),
            (json!({"material": {"poisson": 0.5}}), "material.poisson"),
            (json!({"material": {"density": 0}}), "material.density"),
            (
                json!({"material": {"friction_angle_deg": 90}}),
                "material.friction_angle_deg",
            ),
            (
                json!({"material": {"rolling_stiffness": -1}}),
                "material.rolling_stiffness",
            ),
            (
                json!({"material": {"rolling_friction": -1}}),
                "material.rolling_friction",
            ),
            (json!({"confining_stress": 0}), "confining_stress"),
            (
                json!({"pulse": {"frequency_ratio": 1.0}}),
                "pulse.frequency_ratio",
            ),
            (
                json!({"pulse": {"amplitude_ratio": 0}}),
                "pulse.amplitude_ratio",
            ),
            (json!({"density_range": [0, 1]}), "density_range[0]"),
            (json!({"density_range": [1.6, 0.4]}), "density_range"),
            (json!({"time_step_safety": 1.5}), "time_step_safety"),
        ] {
            assert_eq!(field_of(from_json(v.clone())), field, "{v}");
        }
        // Non-finite values cannot come through JSON, but a Rust caller can build them.
        let mut w = proto::Experiment::default();
        w.material.young = f64::INFINITY;
        assert_eq!(field_of(experiment_from_wire(&w)), "material.young");
    }

    fn band(omega: [f64; 2], mu_over_pi: [f64; 2]) -> proto::Band {
        proto::Band { omega, mu_over_pi }
    }

    #[test]
    fn bands_convert_and_validate() {
        let b = band([0.0, 2.0], [0.6, 0.8]);
        assert_eq!(
            band_unchecked(&b),
            Band {
                omega: (0.0, 2.0),
                mu_over_pi: (0.6, 0.8)
            }
        );
        assert_eq!(
            band_from_wire("band", &b).expect("valid"),
            band_unchecked(&b)
        );
        // The whole spectrum is a band.
        assert!(validate_band("band", &band([0.0, 4.0], [0.0, 1.0])).is_ok());

        for (b, field) in [
            (band([f64::NAN, 2.0], [0.0, 1.0]), "band.omega[0]"),
            (band([0.0, f64::INFINITY], [0.0, 1.0]), "band.omega[1]"),
            (band([2.0, 2.0], [0.0, 1.0]), "band.omega"),
            (band([2.0, 1.0], [0.0, 1.0]), "band.omega"),
            (band([0.0, 2.0], [0.0, f64::NAN]), "band.mu_over_pi[1]"),
            (band([0.0, 2.0], [0.8, 0.6]), "band.mu_over_pi"),
            // Outside the spectrum: beyond Nyquist, negative, mu above pi.
            (band([0.0, 9.0], [0.0, 1.0]), "band.omega[1]"),
            (band([-1.0, 2.0], [0.0, 1.0]), "band.omega[0]"),
            (band([0.0, 2.0], [-0.2, 0.5]), "band.mu_over_pi[0]"),
            (band([0.0, 2.0], [0.5, 1.5]), "band.mu_over_pi[1]"),
        ] {
            assert_eq!(field_of(validate_band("band", &b)), field, "{b:?}");
        }
        let e = validate_band("band", &band([0.0, 9.0], [0.0, 1.0])).expect_err("9");
        assert_eq!(e.to_string(), "band.omega[1]: must be within [0, 4], got 9");

        let bands = [
            band([0.0, 2.0], [0.0, 0.2]),
            band([0.0, 2.0], [0.2, 0.4]),
            band([0.0, 2.0], [0.4, 0.4]),
        ];
        assert_eq!(bands_from_wire(&bands[..2]).expect("valid").len(), 2);
        assert_eq!(field_of(bands_from_wire(&bands)), "bands[2].mu_over_pi");
        assert_eq!(bands_from_wire(&[]).expect("valid"), vec![]);
    }

    fn request(v: serde_json::Value) -> proto::EvaluationRequest {
        serde_json::from_value(v).expect("wire parse")
    }

    #[test]
    fn evaluation_input_checks_everything() {
        let r = request(json!({
            "densities": [1.0, 0.4, 1.6, 1.0, 1.0, 1.0, 1.0, 0.7],
            "bands": [{"omega": [0, 2], "mu_over_pi": [0.6, 0.8]}],
            "spectrum": true
        }));
        let input = EvaluationInput::try_from(&r).expect("valid");
        assert_eq!(input.experiment, Experiment::default());
        assert_eq!(input.densities, r.densities);
        assert_eq!(input.bands, vec![band_unchecked(&r.bands[0])]);
        assert!(input.spectrum);
        assert_eq!(
            input.fingerprint,
            proto::Experiment::default().fingerprint()
        );

        for (v, field) in [
            (json!({"densities": vec![1.0; 7]}), "densities"),
            (
                json!({"densities": [1.0, 1.0, 1.0, 1.7, 1.0, 1.0, 1.0, 1.0]}),
                "densities[3]",
            ),
            (
                json!({"densities": vec![1.0; 8], "bands": [{"omega": [2, 0], "mu_over_pi": [0, 1]}]}),
                "bands[0].omega",
            ),
            (
                json!({"experiment": {"column": {"k": 1}}, "densities": vec![1.0; 8]}),
                "column.k",
            ),
            (
                json!({"experiment": {"column": {"crystal": 16, "detector": 30}}, "densities": vec![1.0; 8]}),
                "densities",
            ),
        ] {
            assert_eq!(
                field_of(EvaluationInput::try_from(&request(v.clone()))),
                field,
                "{v}"
            );
        }
    }

    #[test]
    fn errors_map_to_api_bodies() {
        let e = from_json(json!({"column": {"detector": 30}})).expect_err("sum");
        let body = error_body(&e);
        assert_eq!(body.error.code, "invalid_experiment");
        assert_eq!(
            body.error.message,
            "column: buffer + crystal + detector must be n - 2 (got 2 + 8 + 30 vs 48)"
        );
        assert_eq!(http_status(&e), 400);

        for field in [
            "densities",
            "densities[3]",
            "bands[0].omega",
            "band.mu_over_pi",
        ] {
            let e = Error::invalid(field, "x");
            assert_eq!(error_body(&e).error.code, "invalid_request", "{field}");
        }
        for field in ["column.k", "density_range", "density_range[0]", "bandwidth"] {
            let e = Error::invalid(field, "x");
            assert_eq!(error_body(&e).error.code, "invalid_experiment", "{field}");
        }
        let e = Error::TooLarge {
            field: "column.n".into(),
            rule: "at most 1000".into(),
        };
        assert_eq!(error_body(&e).error.code, "too_large");
        assert_eq!(http_status(&e), 413);
        let e = Error::Simulation("unstable".into());
        assert_eq!(error_body(&e).error.code, "simulation_failed");
        assert_eq!(http_status(&e), 500);
        let e = Error::Cancelled("pulse stopped at sample 3".into());
        assert_eq!(error_body(&e).error.code, "cancelled");
        assert_eq!(
            error_body(&e).error.message,
            "cancelled: pulse stopped at sample 3"
        );
        assert_eq!(http_status(&e), 503);
    }

    #[test]
    fn physics_outside_the_model_is_refused_at_conversion() {
        // What the coordinator calls at job submission: the same refusals.
        for (v, field) in [
            (json!({"confining_stress": 1e-300}), "confining_stress"),
            (json!({"confining_stress": 1e-20}), "confining_stress"),
            (json!({"confining_stress": 1e-5}), "confining_stress"),
            (json!({"confining_stress": 1e300}), "confining_stress"),
            (json!({"material": {"young": 1e300}}), "material.young"),
            (json!({"column": {"k": 2147483648u64}}), "column.k"),
            (json!({"column": {"k": 4294967295u64}}), "column.k"),
        ] {
            let e = from_json(v.clone()).expect_err("refused");
            assert_eq!(e.field(), Some(field), "{v}: {e}");
            assert_eq!(error_body(&e).error.code, "invalid_experiment", "{v}");
            assert_eq!(http_status(&e), 400, "{v}");
        }
    }
}
