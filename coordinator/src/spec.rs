//! A job request made ready to search: validated once, at the door ([`JobSpec::new`]), so
//! the runner never sees an invalid experiment, band or option; and the objective's
//! mapping from unknowns to densities (SPEC section 7).
//!
//! The stored form of a job is its canonical request ([`JobSpec::canonical_json`]): the
//! request with every default written out (`x0` included). It parses back to the same
//! bits (serde_json's `float_roundtrip`), so a resumed search starts from the same point.

use std::f64::consts::FRAC_PI_2;

use crate::error::{Error, Result};
use crate::powell::{PowellError, PowellOptions};
use crate::search::{
    screen, seeds, Method, DEFAULT_POLISH, DEFAULT_SCREEN_BUDGET, MAX_SCREEN_BUDGET, MAX_STARTS,
};

/// Longest accepted job name, in bytes.
pub const MAX_NAME_LEN: usize = 200;

/// The paper's five stripes `Gamma_i: Omega in [0, 2), mu / pi in [0.2 (i - 1), 0.2 i)`
/// (SPEC section 6), with the edges written as decimal literals (`0.6`, not `3 * 0.2`), so a
/// job band typed as `[0.6, 0.8]` is the same band bit for bit.
pub fn stripes() -> [proto::Band; 5] {
    const EDGES: [f64; 6] = [0.0, 0.2, 0.4, 0.6, 0.8, 1.0];
    std::array::from_fn(|i| proto::Band {
        omega: [0.0, 2.0],
        mu_over_pi: [EDGES[i], EDGES[i + 1]],
    })
}

/// Whether two bands are equal bit for bit.
pub fn same_band(a: &proto::Band, b: &proto::Band) -> bool {
    crate::bits::same_bits(&band_values(a), &band_values(b))
}

/// A band's four edges: `omega[0], omega[1], mu_over_pi[0], mu_over_pi[1]`.
pub fn band_values(b: &proto::Band) -> [f64; 4] {
    [b.omega[0], b.omega[1], b.mu_over_pi[0], b.mu_over_pi[1]]
}

/// The bands every evaluation asks for: the job's band first, then the five stripes,
/// without exact duplicates. Asking for them all costs the worker nothing (one simulation
/// yields the whole spectrum) and lets the store serve the other stripes' searches.
pub fn evaluation_bands(job_band: &proto::Band) -> Vec<proto::Band> {
    let mut out = vec![*job_band];
    for s in stripes() {
        if !out.iter().any(|b| same_band(b, &s)) {
            out.push(s);
        }
    }
    out
}

/// Maps unknowns to relative densities: `d(X) = (dmax + dmin)/2 - (dmax - dmin)/2 cos X`
/// over `[dmin, dmax]` (SPEC section 7), clamped into the range against rounding (the
/// formula can land one ulp outside it). A non-finite `X` gives NaN.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DensityMap {
    /// `dmin`.
    pub lo: f64,
    /// `dmax`.
    pub hi: f64,
}

impl DensityMap {
    /// The map over `density_range`.
    pub fn new(density_range: [f64; 2]) -> Self {
        DensityMap {
            lo: density_range[0],
            hi: density_range[1],
        }
    }

    /// `d(X)` for every coordinate.
    pub fn densities(&self, x: &[f64]) -> Vec<f64> {
        let mid = (self.hi + self.lo) / 2.0;
        let half = (self.hi - self.lo) / 2.0;
        x.iter()
            .map(|&xi| {
                let d = mid - half * xi.cos();
                if d.is_nan() {
                    d
                } else {
                    d.clamp(self.lo, self.hi)
                }
            })
            .collect()
    }
}

/// Validates an experiment by the worker's own rules (400 `invalid_experiment` naming the
/// field) and against the column size a worker accepts by default (413), and returns its
/// domain form.
pub fn validate_experiment(experiment: &proto::Experiment) -> Result<physics::Experiment> {
    let domain = worker::wire::experiment_from_wire(experiment).map_err(|e| {
        let body = worker::wire::error_body(&e);
        if body.error.code == proto::codes::INVALID_EXPERIMENT {
            Error::InvalidExperiment(body.error.message)
        } else {
            Error::InvalidRequest(body.error.message)
        }
    })?;
    // The cost a worker with the default caps would compute before it starts (spheres,
    // steps, contact-steps, memory; checked arithmetic): a job no default worker would
    // take is refused at the door, naming the field that made it large.
    let caps = worker::service::ServiceConfig::default().caps();
    physics::cost::check(&domain, &caps).map_err(|e| match e {
        physics::Error::TooLarge { .. } => Error::TooLarge(e.to_string()),
        other => Error::InvalidExperiment(other.to_string()),
    })?;
    Ok(domain)
}

/// Checks the options of multi-start and global searches, fills their defaults in (so the
/// stored request says what ran) and resolves them. `"powell"` without `starts` leaves the
/// request as it was, so jobs stored before these options existed keep their canonical form.
fn resolve_method(
    opt: &mut proto::OptimizerOptions,
    dimension: usize,
    x0: &[f64],
) -> Result<Method> {
    let bad =
        |field: &str, rule: String| Error::InvalidRequest(format!("optimizer.{field}: {rule}"));
    let only_global = |field: &str| {
        bad(
            field,
            "only for method \"global\"; omit it or set method = \"global\"".to_owned(),
        )
    };
    match opt.method {
        proto::OptimizerMethod::Powell => {
            if opt.screen_budget.is_some() {
                return Err(only_global("screen_budget"));
            }
            if opt.polish.is_some() {
                return Err(only_global("polish"));
            }
            let Some(starts) = &opt.starts else {
                if opt.seed.is_some() {
                    return Err(bad(
                        "seed",
                        "only seeds `starts` (a count) or the global screen; omit it".to_owned(),
                    ));
                }
                return Ok(Method::Powell);
            };
            let points = match starts {
                proto::Starts::Count(m) => {
                    if !(1..=MAX_STARTS).contains(m) {
                        return Err(bad(
                            "starts",
                            format!("a count must be between 1 and {MAX_STARTS}, got {m}"),
                        ));
                    }
                    let seed = *opt.seed.get_or_insert(0);
                    let mut points = vec![x0.to_vec()];
                    points.extend(seeds::seeded_points(seed, (*m - 1) as usize, dimension));
                    points
                }
                proto::Starts::Points(points) => {
                    if opt.x0.is_some() {
                        return Err(bad(
                            "x0",
                            "cannot be given with a list of starts (the list is every start)"
                                .to_owned(),
                        ));
                    }
                    if opt.seed.is_some() {
                        return Err(bad(
                            "seed",
                            "a list of starts has nothing to seed".to_owned(),
                        ));
                    }
                    if points.is_empty() || points.len() as u64 > MAX_STARTS {
                        return Err(bad(
                            "starts",
                            format!(
                                "a list must hold 1 to {MAX_STARTS} points, got {}",
                                points.len()
                            ),
                        ));
                    }
                    for (k, p) in points.iter().enumerate() {
                        if p.len() != dimension {
                            return Err(bad(
                                &format!("starts[{k}]"),
                                format!(
                                    "must have one value per crystal cell layer ({dimension}), \
                                     got {}",
                                    p.len()
                                ),
                            ));
                        }
                        if let Some(i) = p.iter().position(|v| !v.is_finite()) {
                            return Err(bad(
                                &format!("starts[{k}][{i}]"),
                                "must be finite".to_owned(),
                            ));
                        }
                    }
                    points.clone()
                }
            };
            Ok(Method::MultiStart(points))
        }
        proto::OptimizerMethod::Global => {
            if opt.starts.is_some() {
                return Err(bad(
                    "starts",
                    "only for method \"powell\" (a global search's polishes start from the \
                     best screened layouts)"
                        .to_owned(),
                ));
            }
            if dimension > screen::MAX_LAYERS {
                return Err(bad(
                    "method",
                    format!(
                        "\"global\" screens at most {} crystal layers, column.crystal is \
                         {dimension}",
                        screen::MAX_LAYERS
                    ),
                ));
            }
            let budget = *opt.screen_budget.get_or_insert(DEFAULT_SCREEN_BUDGET);
            if !(2..=MAX_SCREEN_BUDGET).contains(&budget) {
                return Err(bad(
                    "screen_budget",
                    format!("must be between 2 and {MAX_SCREEN_BUDGET}, got {budget}"),
                ));
            }
            let polish = *opt.polish.get_or_insert(DEFAULT_POLISH);
            if !(1..=MAX_STARTS).contains(&polish) {
                return Err(bad(
                    "polish",
                    format!("must be between 1 and {MAX_STARTS}, got {polish}"),
                ));
            }
            let seed = *opt.seed.get_or_insert(0);
            Ok(Method::Global {
                budget,
                polish: polish as usize,
                seed,
            })
        }
    }
}

/// A validated job.
#[derive(Debug, Clone, PartialEq)]
pub struct JobSpec {
    /// The request with every default filled in (`optimizer.x0` included).
    pub request: proto::JobRequest,
    /// `request.experiment.fingerprint()`.
    pub fingerprint: String,
    /// Number of unknowns, `column.crystal`.
    pub dimension: usize,
    /// The starting point.
    pub x0: Vec<f64>,
    /// Bands asked for in every evaluation ([`evaluation_bands`]); `bands[0]` is the job's.
    pub bands: Vec<proto::Band>,
    /// The mapping from unknowns to densities.
    pub map: DensityMap,
    /// Powell's options (of every Powell search of the job).
    pub powell: PowellOptions,
    /// How the job searches.
    pub method: Method,
}

impl JobSpec {
    /// Validates a request: the experiment (by the worker's own rules, so a job that is
    /// accepted here is never rejected by a worker), `1.0` inside `density_range`, the band,
    /// the name and every optimizer option. Errors name the field as the request spells it.
    pub fn new(request: proto::JobRequest) -> Result<Self> {
        let mut request = request;
        validate_experiment(&request.experiment)?;
        let [lo, hi] = request.experiment.density_range;
        if !(lo <= 1.0 && 1.0 <= hi) {
            return Err(Error::InvalidExperiment(format!(
                "density_range: must contain 1.0 (the reference density d0: the objective is \
                 normalised by the homogeneous column), got [{lo}, {hi}]"
            )));
        }
        worker::wire::validate_band("band", &request.band)
            .map_err(|e| Error::InvalidRequest(e.to_string()))?;
        if let Some(name) = &request.name {
            if name.len() > MAX_NAME_LEN || name.chars().any(char::is_control) {
                return Err(Error::InvalidRequest(format!(
                    "name: must be at most {MAX_NAME_LEN} bytes without control characters"
                )));
            }
        }

        let dimension = request.experiment.column.crystal as usize;
        let global = request.optimizer.method == proto::OptimizerMethod::Global;
        if global && request.optimizer.x0.is_some() {
            return Err(Error::InvalidRequest(
                "optimizer.x0: not used by method \"global\" (its polishes start from the \
                 best screened layouts); omit it"
                    .to_owned(),
            ));
        }
        let opt = &request.optimizer;
        let x0 = match &opt.x0 {
            None => vec![FRAC_PI_2; dimension],
            Some(x0) => {
                if x0.len() != dimension {
                    return Err(Error::InvalidRequest(format!(
                        "optimizer.x0: must have one value per crystal cell layer ({dimension}), \
                         got {}",
                        x0.len()
                    )));
                }
                if let Some(i) = x0.iter().position(|v| !v.is_finite()) {
                    return Err(Error::InvalidRequest(format!(
                        "optimizer.x0[{i}]: must be finite"
                    )));
                }
                x0.clone()
            }
        };
        let to_usize = |field: &str, v: Option<u64>| -> Result<Option<usize>> {
            v.map(|v| {
                usize::try_from(v).map_err(|_| {
                    Error::InvalidRequest(format!("optimizer.{field}: too large, got {v}"))
                })
            })
            .transpose()
        };
        let powell = PowellOptions {
            xtol: opt.xtol,
            ftol: opt.ftol,
            maxiter: to_usize("maxiter", opt.maxiter)?,
            maxfev: to_usize("maxfev", opt.maxfev)?,
            direc: opt.direc.clone(),
        };
        powell.validate(dimension).map_err(|e| match e {
            PowellError::InvalidOption { field, reason } => {
                Error::InvalidRequest(format!("optimizer.{field}: {reason}"))
            }
            PowellError::EmptyX0 => Error::InvalidExperiment(
                "column.crystal: a search needs at least one crystal cell layer".to_owned(),
            ),
            other => Error::InvalidRequest(format!("optimizer: {other}")),
        })?;

        let method = resolve_method(&mut request.optimizer, dimension, &x0)?;
        if !global {
            request.optimizer.x0 = Some(x0.clone());
        }
        let fingerprint = request.experiment.fingerprint();
        let bands = evaluation_bands(&request.band);
        let map = DensityMap::new(request.experiment.density_range);
        Ok(JobSpec {
            request,
            fingerprint,
            dimension,
            x0,
            bands,
            map,
            powell,
            method,
        })
    }

    /// Re-reads a stored canonical request; it was valid when stored, so an error here means
    /// the store or the validation rules changed.
    pub fn from_stored(json: &str) -> Result<Self> {
        let request: proto::JobRequest =
            serde_json::from_str(json).map_err(|e| Error::Corrupt(format!("jobs.spec: {e}")))?;
        JobSpec::new(request)
            .map_err(|e| Error::Corrupt(format!("jobs.spec: no longer valid: {e}")))
    }

    /// The canonical request as stored (`jobs.spec`).
    pub fn canonical_json(&self) -> Result<String> {
        serde_json::to_string(&self.request).map_err(|e| Error::Internal(format!("spec: {e}")))
    }

    /// The job's band.
    pub fn band(&self) -> &proto::Band {
        &self.request.band
    }

    /// The homogeneous column: every crystal density exactly `1.0` (= `d0`).
    pub fn homogeneous(&self) -> Vec<f64> {
        vec![1.0; self.dimension]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn tiny() -> serde_json::Value {
        json!({"column": {"k": 2, "n": 8, "buffer": 1, "crystal": 2, "detector": 3}})
    }

    fn request(v: serde_json::Value) -> proto::JobRequest {
        serde_json::from_value(v).expect("parse")
    }

    fn band() -> serde_json::Value {
        json!({"omega": [0.0, 2.0], "mu_over_pi": [0.6, 0.8]})
    }

    #[test]
    fn defaults_fill_x0_and_bands() {
        let s = JobSpec::new(request(json!({"experiment": tiny(), "band": band()}))).expect("ok");
        assert_eq!(s.dimension, 2);
        assert_eq!(s.x0, vec![FRAC_PI_2; 2]);
        // The job's band equals Gamma_4 bit for bit, so it is asked for once.
        assert_eq!(s.bands.len(), 5);
        assert!(same_band(&s.bands[0], &stripes()[3]));
        // Stored and read back: the same spec, bit for bit.
        let back = JobSpec::from_stored(&s.canonical_json().expect("json")).expect("back");
        assert_eq!(back, s);
        assert!(crate::bits::same_bits(&back.x0, &s.x0));
    }

    #[test]
    fn homogeneous_start_maps_to_exact_ones() {
        let m = DensityMap::new([0.4, 1.6]);
        assert_eq!(m.densities(&[FRAC_PI_2; 3]), vec![1.0; 3]);
        assert_eq!(m.densities(&[0.0, std::f64::consts::PI]), vec![0.4, 1.6]);
        for x in [-1e6, -3.0, 0.1, 7.5, 1e12] {
            let d = m.densities(&[x])[0];
            assert!((0.4..=1.6).contains(&d), "{x} -> {d}");
        }
        assert!(m.densities(&[f64::NAN])[0].is_nan());
        assert!(m.densities(&[f64::INFINITY])[0].is_nan());
    }

    /// Bad options of multi-start and global searches, each with the field it must name.
    fn search_cases() -> Vec<(serde_json::Value, &'static str, bool)> {
        let job =
            |o: serde_json::Value| json!({"experiment": tiny(), "band": band(), "optimizer": o});
        vec![
            (
                job(json!({"method": "global", "polish": 0})),
                "optimizer.polish",
                false,
            ),
            (
                job(json!({"method": "global", "screen_budget": 1})),
                "optimizer.screen_budget",
                false,
            ),
            (
                job(json!({"method": "global", "screen_budget": 1u64 << 40})),
                "optimizer.screen_budget",
                false,
            ),
            (
                job(json!({"method": "global", "starts": 2})),
                "optimizer.starts",
                false,
            ),
            (
                job(json!({"method": "global", "x0": [0.0, 0.0]})),
                "optimizer.x0",
                false,
            ),
            (job(json!({"polish": 2})), "optimizer.polish", false),
            (
                job(json!({"screen_budget": 64})),
                "optimizer.screen_budget",
                false,
            ),
            (job(json!({"seed": 3})), "optimizer.seed", false),
            (job(json!({"starts": 0})), "optimizer.starts", false),
            (job(json!({"starts": 65})), "optimizer.starts", false),
            (job(json!({"starts": []})), "optimizer.starts", false),
            (
                job(json!({"starts": [[0.0, 1.0], [1.0]]})),
                "optimizer.starts[1]",
                false,
            ),
            (
                job(json!({"starts": [[0.0, 1.0]], "x0": [1.0, 1.0]})),
                "optimizer.x0",
                false,
            ),
            (
                job(json!({"starts": [[0.0, 1.0]], "seed": 1})),
                "optimizer.seed",
                false,
            ),
        ]
    }

    #[test]
    fn search_methods_resolve_and_fill_their_defaults() {
        let global = JobSpec::new(request(json!({
            "experiment": tiny(), "band": band(), "optimizer": {"method": "global"}
        })))
        .expect("global");
        assert_eq!(
            global.method,
            Method::Global {
                budget: DEFAULT_SCREEN_BUDGET,
                polish: DEFAULT_POLISH as usize,
                seed: 0
            }
        );
        let o = &global.request.optimizer;
        assert_eq!(
            (o.screen_budget, o.polish, o.seed, &o.x0),
            (Some(4096), Some(4), Some(0), &None)
        );
        let back = JobSpec::from_stored(&global.canonical_json().expect("json")).expect("back");
        assert_eq!(back, global);

        let multi = JobSpec::new(request(json!({
            "experiment": tiny(), "band": band(), "optimizer": {"starts": 3, "seed": 5}
        })))
        .expect("multi");
        let Method::MultiStart(points) = &multi.method else {
            panic!("{:?}", multi.method)
        };
        assert_eq!(points.len(), 3);
        assert_eq!(points[0], vec![FRAC_PI_2; 2], "the first start is x0");
        assert_eq!(points[1..], seeds::seeded_points(5, 2, 2)[..]);
        let back = JobSpec::from_stored(&multi.canonical_json().expect("json")).expect("back");
        assert_eq!(back, multi);

        // A non-finite start (TOML can spell one) is refused, naming the coordinate.
        let mut r = request(json!({"experiment": tiny(), "band": band()}));
        r.optimizer.starts = Some(proto::Starts::Points(vec![vec![0.0, f64::NAN]]));
        let e = JobSpec::new(r).expect_err("nan");
        assert!(e.to_string().starts_with("optimizer.starts[0][1]"), "{e}");

        let plain =
            JobSpec::new(request(json!({"experiment": tiny(), "band": band()}))).expect("plain");
        assert_eq!(plain.method, Method::Powell);
        let v: serde_json::Value =
            serde_json::from_str(&plain.canonical_json().expect("json")).expect("json");
        assert!(v["optimizer"].get("seed").is_none(), "{v}");
    }

    #[test]
    fn rejections_name_their_field() {
        let cases = [
            (
                json!({"experiment": {"column": {"k": 1}}, "band": band()}),
                "column.k",
                true,
            ),
            (
                json!({"experiment": {"density_range": [1.1, 1.6]}, "band": band()}),
                "density_range",
                true,
            ),
            (
                json!({"band": {"omega": [2.0, 1.0], "mu_over_pi": [0, 1]}}),
                "band.omega",
                false,
            ),
            (
                json!({"experiment": tiny(), "band": band(), "optimizer": {"x0": [1.0]}}),
                "optimizer.x0",
                false,
            ),
            (
                json!({"experiment": tiny(), "band": band(), "optimizer": {"xtol": -1.0}}),
                "optimizer.xtol",
                false,
            ),
            (
                json!({"experiment": tiny(), "band": band(), "optimizer": {"maxfev": 0}}),
                "optimizer.maxfev",
                false,
            ),
            (
                json!({"experiment": tiny(), "band": band(),
                       "optimizer": {"direc": [[1.0, 2.0], [2.0, 4.0]]}}),
                "optimizer.direc",
                false,
            ),
        ];
        for (v, field, experiment) in cases.into_iter().chain(search_cases()) {
            let e = JobSpec::new(request(v.clone())).expect_err("invalid");
            let msg = e.to_string();
            assert!(msg.starts_with(field), "{v}: {msg}");
            assert_eq!(
                matches!(e, Error::InvalidExperiment(_)),
                experiment,
                "{v}: {e:?}"
            );
        }
    }
}
