//! The worker's `POST /v1/evaluate`: [`EvaluationRequest`] in, [`EvaluationResponse`] out,
//! and the [`Band`] an objective integrates over (API.md "Worker", SPEC.md sections 5-6).

use crate::map_only::map_only;
use serde::{Deserialize, Serialize, Serializer};

use crate::experiment::Experiment;

/// A rectangle of the (mu, Omega) plane, half-open on both axes (SPEC section 6):
/// `Omega in [omega[0], omega[1])`, `mu / pi in [mu_over_pi[0], mu_over_pi[1])`.
///
/// Both fields are required. Both lie inside the spectrum, `omega` within `[0, 4]` (up to
/// Nyquist, SPEC section 4) and `mu_over_pi` within `[0, 1]`, with `min < max`: checked by
/// the worker (`worker::wire::validate_band`), not here; the schema states the bounds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[cfg_attr(
    feature = "openapi",
    derive(utoipa::ToSchema),
    serde(deny_unknown_fields)
)]
pub struct Band {
    /// `[Omega_min, Omega_max)`, frequency in units of `w_ref`, within `[0, 4]`.
    #[cfg_attr(feature = "openapi", schema(schema_with = omega_schema))]
    pub omega: [f64; 2],
    /// `[mu_min, mu_max)`, wavenumber `mu = kappa h` in units of pi, within `[0, 1]`.
    #[cfg_attr(feature = "openapi", schema(schema_with = mu_over_pi_schema))]
    pub mu_over_pi: [f64; 2],
}

/// A band interval's schema: two numbers within `[min, max]`.
#[cfg(feature = "openapi")]
fn interval_schema(min: f64, max: f64, description: &str) -> utoipa::openapi::schema::Array {
    use utoipa::openapi::schema::{ArrayBuilder, ObjectBuilder, Type};
    let end = ObjectBuilder::new()
        .schema_type(Type::Number)
        .format(Some(utoipa::openapi::SchemaFormat::KnownFormat(
            utoipa::openapi::KnownFormat::Double,
        )))
        .minimum(Some(min))
        .maximum(Some(max));
    ArrayBuilder::new()
        .items(end)
        .min_items(Some(2))
        .max_items(Some(2))
        .description(Some(description))
        .build()
}

#[cfg(feature = "openapi")]
fn omega_schema() -> utoipa::openapi::schema::Array {
    interval_schema(
        0.0,
        4.0,
        "`[Omega_min, Omega_max)`, frequency in units of `w_ref`, within `[0, 4]` (Nyquist), \
         min < max.",
    )
}

#[cfg(feature = "openapi")]
fn mu_over_pi_schema() -> utoipa::openapi::schema::Array {
    interval_schema(
        0.0,
        1.0,
        "`[mu_min, mu_max)`, wavenumber `mu = kappa h` in units of pi, within `[0, 1]`, \
         min < max.",
    )
}

#[derive(Deserialize)]
#[serde(remote = "Band", deny_unknown_fields)]
struct BandDe {
    omega: [f64; 2],
    mu_over_pi: [f64; 2],
}

map_only!(Band, BandDe);

/// Body of `POST /v1/evaluate`.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(
    feature = "openapi",
    derive(utoipa::ToSchema),
    serde(deny_unknown_fields)
)]
pub struct EvaluationRequest {
    /// The experiment; omitted means the default experiment.
    #[cfg_attr(feature = "openapi", schema(required = false))]
    pub experiment: Experiment,
    /// Relative crystal densities, one per crystal cell layer (length `column.crystal`), each
    /// inside `experiment.density_range`. Required.
    pub densities: Vec<f64>,
    /// Bands to integrate; `band_energy[i]` answers `bands[i]`. Omitted means none (useful
    /// with `spectrum: true`).
    #[cfg_attr(feature = "openapi", schema(required = false))]
    pub bands: Vec<Band>,
    /// Whether the response carries the spectrum grid (default `false`).
    #[cfg_attr(feature = "openapi", schema(required = false))]
    pub spectrum: bool,
    /// Whether the response carries `band_gradient` and `smooth`, the exact gradient of
    /// every band energy in the crystal densities (default `false`; SPEC section 6,
    /// "Gradient": it costs a backward pass after the pulse). Not written when `false`, so
    /// a request without it serialises as before the field existed.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    #[cfg_attr(feature = "openapi", schema(required = false))]
    pub gradient: bool,
}

#[derive(Deserialize)]
#[serde(remote = "EvaluationRequest", deny_unknown_fields)]
struct EvaluationRequestDe {
    #[serde(default)]
    experiment: Experiment,
    densities: Vec<f64>,
    #[serde(default)]
    bands: Vec<Band>,
    #[serde(default)]
    spectrum: bool,
    #[serde(default)]
    gradient: bool,
}

map_only!(EvaluationRequest, EvaluationRequestDe);

/// The spectrum `S(mu_p, Omega_q)` on its grid, for plotting (SPEC section 5), on the
/// quadrant(s), window and taper the experiment selects.
///
/// `energy` is row-major with one row per `mu` value: the cell `(mu[p], omega[q])` is
/// `energy[p * omega.len() + q]`, so `energy.len() == mu.len() * omega.len()`. Values are
/// `S = |V|^2` (not multiplied by the cell area `dOmega dmu`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct SpectrumGrid {
    /// Wavenumbers in units of pi (as in every API, SPEC section 6): `mu_p / pi = 2 p / n_z`,
    /// `p = 0 ..= n_z / 2`.
    pub mu: Vec<f64>,
    /// Normalised frequencies `Omega_q = 8 q / n_t`, `q = 0 .. ceil(n_t / 2)` (`q < n_t / 2`).
    pub omega: Vec<f64>,
    /// `S(mu[p], omega[q])` at index `p * omega.len() + q`.
    pub energy: Vec<f64>,
}

impl SpectrumGrid {
    /// `S(mu[p], omega[q])`, `None` outside the grid.
    pub fn at(&self, p: usize, q: usize) -> Option<f64> {
        if p < self.mu.len() && q < self.omega.len() {
            self.energy.get(p * self.omega.len() + q).copied()
        } else {
            None
        }
    }

    /// Whether `energy` has exactly `mu.len() * omega.len()` values.
    pub fn is_consistent(&self) -> bool {
        self.mu
            .len()
            .checked_mul(self.omega.len())
            .is_some_and(|n| n == self.energy.len())
    }
}

/// Response 200 of `POST /v1/evaluate`.
///
/// Every `f64` except `group_velocity` is finite: JSON has no NaN or infinity (serde_json would
/// write `null`, which does not parse back into an `f64`), so a worker whose run went unstable
/// answers with an error body instead of non-finite energies.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct EvaluationResponse {
    /// `L` (SPEC section 6, not normalised) for each requested band, in request order.
    pub band_energy: Vec<f64>,
    /// Speed of long waves from the arrival-time fit (SPEC section 4), m/s; `null` when it
    /// could not be measured or came out non-finite (serialised as `null` whatever the
    /// value, see [`finite`]). Meaningful for a homogeneous column.
    #[serde(default, serialize_with = "finite_or_null")]
    pub group_velocity: Option<f64>,
    /// Integration time step, s.
    pub time_step: f64,
    /// Number of time steps integrated.
    pub steps: u64,
    /// Number of spheres of the column the experiment names, `4 K^2 N`.
    pub particles: u64,
    /// Number of spheres integrated: `2 N` on the reduced cell, `particles` on the full one
    /// (SPEC section 1). 0 when read from a worker that predates the field.
    #[serde(default)]
    pub simulated_particles: u64,
    /// Reference frequency `w_ref`, rad/s.
    pub w_ref: f64,
    /// Equilibrium contact overlap `u_eq` after preparation, m.
    pub equilibrium_overlap: f64,
    /// [`Experiment::fingerprint`] of the experiment evaluated.
    pub fingerprint: String,
    /// Wall-clock time of the evaluation on the worker, s.
    pub elapsed_s: f64,
    /// The spectrum grid when the request asked for it, else `null`.
    #[serde(default)]
    pub spectrum: Option<SpectrumGrid>,
    /// With `"gradient": true`: `dL_b / dd_i`, one row per requested band (request order),
    /// one entry per crystal layer (`d_i` the relative density), every entry finite.
    /// Absent (never `null`) otherwise, so an answer without it is the JSON it always was.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[cfg_attr(feature = "openapi", schema(value_type = Vec<Vec<f64>>))]
    pub band_gradient: Option<Vec<Vec<f64>>>,
    /// With `"gradient": true`: `false` when a contact reached its tangential cap or opened
    /// or closed during the pulse, so the gradient is that of the branch taken (SPEC
    /// section 6). Absent otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[cfg_attr(feature = "openapi", schema(value_type = bool))]
    pub smooth: Option<bool>,
}

/// `Some(v)` when `v` is finite, else `None`: how a worker fills `group_velocity`.
pub fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

fn finite_or_null<S: Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
    match v {
        Some(x) if x.is_finite() => s.serialize_some(x),
        _ => s.serialize_none(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn response() -> EvaluationResponse {
        EvaluationResponse {
            band_energy: vec![1.23e-9, 4.5e-12],
            group_velocity: Some(312.5),
            time_step: 2.8e-7,
            steps: 912,
            particles: 1800,
            simulated_particles: 100,
            w_ref: 5.3e5,
            equilibrium_overlap: 2.6e-7,
            fingerprint: Experiment::default().fingerprint(),
            elapsed_s: 0.08,
            spectrum: None,
            band_gradient: None,
            smooth: None,
        }
    }

    #[test]
    fn request_defaults_and_required_fields() {
        let r: EvaluationRequest =
            serde_json::from_value(json!({"densities": [1.0, 0.4]})).expect("parse");
        assert_eq!(r.experiment, Experiment::default());
        assert_eq!(r.densities, vec![1.0, 0.4]);
        assert!(r.bands.is_empty());
        assert!(!r.spectrum);
        assert!(!r.gradient);

        let err = serde_json::from_value::<EvaluationRequest>(json!({"bands": []}))
            .expect_err("densities required")
            .to_string();
        assert!(err.contains("missing field `densities`"), "{err}");

        let err = serde_json::from_value::<EvaluationRequest>(
            json!({"densities": [], "bands": [{"omega": [0, 2]}]}),
        )
        .expect_err("mu_over_pi required")
        .to_string();
        assert!(err.contains("missing field `mu_over_pi`"), "{err}");
    }

    #[test]
    fn request_rejects_unknown_fields_at_every_level() {
        for (v, name) in [
            (json!({"densities": [], "spectra": true}), "spectra"),
            (json!({"densities": [], "experiment": {"wav": "P"}}), "wav"),
            (
                json!({"densities": [], "experiment": {"column": {"K": 3}}}),
                "K",
            ),
            (
                json!({"densities": [], "bands": [{"omega": [0, 2], "mu_over_pi": [0, 1], "mu": [0, 1]}]}),
                "mu",
            ),
        ] {
            let err = serde_json::from_value::<EvaluationRequest>(v)
                .expect_err("unknown")
                .to_string();
            assert!(err.contains(&format!("unknown field `{name}`")), "{err}");
        }
    }

    #[test]
    fn request_rejects_wrong_types() {
        for v in [
            json!({"densities": 1.0}),
            json!({"densities": ["1.0"]}),
            json!({"densities": [], "spectrum": "yes"}),
            json!({"densities": [], "spectrum": 1}),
            json!({"densities": [], "gradient": "yes"}),
            json!({"densities": [], "gradient": null}),
            json!({"densities": [], "bands": {"omega": [0, 2], "mu_over_pi": [0, 1]}}),
            json!({"densities": [], "bands": [{"omega": [0, 1, 2], "mu_over_pi": [0, 1]}]}),
        ] {
            assert!(
                serde_json::from_value::<EvaluationRequest>(v.clone()).is_err(),
                "{v}"
            );
        }
    }

    #[test]
    fn request_and_band_must_be_objects() {
        assert!(
            serde_json::from_value::<EvaluationRequest>(json!([{}, [1.0], [], false])).is_err()
        );
        let err = serde_json::from_value::<Band>(json!([[0, 2], [0, 1]]))
            .expect_err("array")
            .to_string();
        assert!(err.contains("expected an object (struct Band)"), "{err}");
    }

    #[test]
    fn request_round_trip() {
        let r = EvaluationRequest {
            experiment: Experiment::default(),
            densities: vec![1.0, 0.4, 1.6, 0.7],
            bands: vec![Band {
                omega: [0.0, 2.0],
                mu_over_pi: [0.6, 0.8],
            }],
            spectrum: true,
            gradient: false,
        };
        let s = serde_json::to_string(&r).expect("serialize");
        assert_eq!(
            serde_json::from_str::<EvaluationRequest>(&s).expect("parse"),
            r
        );
        // Without a gradient the request is written as before the field existed (stored
        // requests compare byte for byte); with one it says so and reads back.
        assert!(!s.contains("gradient"), "{s}");
        let asked = EvaluationRequest {
            gradient: true,
            ..r
        };
        let s = serde_json::to_string(&asked).expect("serialize");
        assert!(s.contains("\"gradient\":true"), "{s}");
        assert_eq!(
            serde_json::from_str::<EvaluationRequest>(&s).expect("parse"),
            asked
        );
    }

    #[test]
    fn response_without_gradient_is_written_as_before_and_with_it_round_trips() {
        // The exact text of an answer to a request without gradient: no new key.
        let s = serde_json::to_string(&response()).expect("serialize");
        assert!(!s.contains("band_gradient") && !s.contains("smooth"), "{s}");
        let back: EvaluationResponse = serde_json::from_str(&s).expect("parse");
        assert_eq!(back.band_gradient, None);
        assert_eq!(back.smooth, None);

        let mut r = response();
        r.band_gradient = Some(vec![
            vec![1.5e-9, -0.0, 3.0e-12],
            vec![0.1 + 0.2, 0.0, -1e-300],
        ]);
        r.smooth = Some(false);
        let v = serde_json::to_value(&r).expect("serialize");
        assert_eq!(v["smooth"], json!(false));
        assert_eq!(v["band_gradient"].as_array().map(Vec::len), Some(2));
        let s = serde_json::to_string(&r).expect("serialize");
        let back: EvaluationResponse = serde_json::from_str(&s).expect("parse");
        assert_eq!(back, r);
        // Bit for bit, -0.0 included.
        let bits = |g: &Option<Vec<Vec<f64>>>| -> Vec<u64> {
            g.iter().flatten().flatten().map(|v| v.to_bits()).collect()
        };
        assert_eq!(bits(&back.band_gradient), bits(&r.band_gradient));
    }

    #[test]
    fn response_shape_and_round_trip() {
        let r = response();
        let v = serde_json::to_value(&r).expect("serialize");
        let keys: Vec<&str> = v
            .as_object()
            .expect("object")
            .keys()
            .map(String::as_str)
            .collect();
        let mut want = vec![
            "band_energy",
            "group_velocity",
            "time_step",
            "steps",
            "particles",
            "simulated_particles",
            "w_ref",
            "equilibrium_overlap",
            "fingerprint",
            "elapsed_s",
            "spectrum",
        ];
        let mut got = keys.clone();
        got.sort_unstable();
        want.sort_unstable();
        assert_eq!(got, want);
        assert_eq!(v["spectrum"], serde_json::Value::Null);
        let back: EvaluationResponse = serde_json::from_value(v).expect("parse");
        assert_eq!(back, r);

        let mut r = response();
        r.spectrum = Some(SpectrumGrid {
            mu: vec![0.0, 1.0],
            omega: vec![0.0, 0.5, 1.0],
            energy: vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
        });
        let s = serde_json::to_string(&r).expect("serialize");
        assert_eq!(
            serde_json::from_str::<EvaluationResponse>(&s).expect("parse"),
            r
        );
    }

    #[test]
    fn non_finite_group_velocity_is_null() {
        for g in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut r = response();
            r.group_velocity = Some(g);
            let v = serde_json::to_value(&r).expect("serialize");
            assert_eq!(v["group_velocity"], serde_json::Value::Null);
            let back: EvaluationResponse = serde_json::from_value(v).expect("parse");
            assert_eq!(back.group_velocity, None);
        }
        assert_eq!(finite(f64::NAN), None);
        assert_eq!(finite(2.0), Some(2.0));
    }

    #[test]
    fn response_tolerates_added_and_omitted_optional_fields() {
        let mut v = serde_json::to_value(response()).expect("serialize");
        let o = v.as_object_mut().expect("object");
        o.remove("spectrum");
        o.remove("group_velocity");
        o.insert("some_future_field".into(), json!(1));
        let r: EvaluationResponse = serde_json::from_value(v).expect("parse");
        assert_eq!(r.spectrum, None);
        assert_eq!(r.group_velocity, None);
    }

    #[test]
    fn spectrum_grid_is_row_major_in_mu() {
        let g = SpectrumGrid {
            mu: vec![0.0, 1.0],
            omega: vec![0.0, 0.5, 1.0],
            energy: vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
        };
        assert!(g.is_consistent());
        assert_eq!(g.at(0, 2), Some(3.0));
        assert_eq!(g.at(1, 0), Some(4.0));
        assert_eq!(g.at(2, 0), None);
        assert_eq!(g.at(0, 3), None);
        let bad = SpectrumGrid {
            energy: vec![1.0],
            ..g
        };
        assert!(!bad.is_consistent());
    }
}
