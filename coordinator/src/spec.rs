//! A job request made ready to search: validated once, at the door ([`JobSpec::new`]), so
//! the runner never sees an invalid experiment, band or option; and the objective's
//! mapping from unknowns to densities (SPEC section 7).
//!
//! The stored form of a job is its canonical request ([`JobSpec::canonical_json`]): the
//! request with every default written out (`x0` included). It parses back to the same
//! bits (serde_json's `float_roundtrip`), so a resumed search starts from the same point.

use std::f64::consts::FRAC_PI_2;

use crate::error::{Error, Result};
use crate::lbfgsb::LbfgsbOptions;
use crate::objective::{same_band, Objective};
use crate::powell::{PowellError, PowellOptions};
use crate::search::{
    screen, seeds, Local, Method, DEFAULT_POLISH, DEFAULT_SCREEN_BUDGET, MAX_SCREEN_BUDGET,
    MAX_STARTS,
};

/// Longest accepted job name, in bytes.
pub const MAX_NAME_LEN: usize = 200;

/// Largest `optimizer.maxcor`: L-BFGS-B keeps `2 maxcor` vectors of `Nc` values and a
/// `2 maxcor` square matrix, so a job's memory is bounded.
pub const MAX_MAXCOR: u64 = 1000;
/// Largest `optimizer.maxls`.
pub const MAX_MAXLS: u64 = 1000;

/// Powell's default `xtol` and `ftol` (SciPy's).
const POWELL_TOL: f64 = 1e-4;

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

/// The bands every evaluation asks for: the objective's bands first (a band job's band; a
/// filter's stop, then pass bands), then the five stripes, without exact duplicates. Asking
/// for them all costs the worker nothing (one simulation yields the whole spectrum) and
/// lets the store serve the other stripes' searches.
pub fn evaluation_bands(objective_bands: &[proto::Band]) -> Vec<proto::Band> {
    let mut out = objective_bands.to_vec();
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

    /// The unknowns of densities, `X = arccos(((dmax + dmin)/2 - d) / ((dmax - dmin)/2))`,
    /// the argument clamped into `[-1, 1]` against rounding, and a density at a bound
    /// mapped to its bound's `X` exactly (`0` for `dmin`, `pi` for `dmax`, as the screen's
    /// layouts; the formula would give `~1e-8` off there, where `arccos` is steep): how an
    /// L-BFGS-B search's points (densities) are shown in the job's `X`. `d(X(d))` is `d`
    /// up to rounding; a row keeps the densities evaluated exactly beside it.
    pub fn unknowns(&self, densities: &[f64]) -> Vec<f64> {
        let mid = (self.hi + self.lo) / 2.0;
        let half = (self.hi - self.lo) / 2.0;
        densities
            .iter()
            .map(|&d| {
                if d <= self.lo {
                    0.0
                } else if d >= self.hi {
                    std::f64::consts::PI
                } else {
                    ((mid - d) / half).clamp(-1.0, 1.0).acos()
                }
            })
            .collect()
    }

    /// The bounds of every density, `[dmin, dmax]`: L-BFGS-B's box.
    pub fn bounds(&self, dimension: usize) -> Vec<(f64, f64)> {
        vec![(self.lo, self.hi); dimension]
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

/// The local search of a request: `method` itself, or a global job's `polish_method`
/// (refused on any other method). An explicit `"powell"` polish is written as omitted, the
/// form global jobs were stored in before L-BFGS-B polishes existed.
fn resolve_local(opt: &mut proto::OptimizerOptions) -> Result<Local> {
    match opt.method {
        proto::OptimizerMethod::Powell | proto::OptimizerMethod::Lbfgsb
            if opt.polish_method.is_some() =>
        {
            Err(Error::InvalidRequest(
                "optimizer.polish_method: only for method \"global\"; omit it".to_owned(),
            ))
        }
        proto::OptimizerMethod::Powell => Ok(Local::Powell),
        proto::OptimizerMethod::Lbfgsb => Ok(Local::Lbfgsb),
        proto::OptimizerMethod::Global => match opt.polish_method {
            None | Some(proto::PolishMethod::Powell) => {
                opt.polish_method = None;
                Ok(Local::Powell)
            }
            Some(proto::PolishMethod::Lbfgsb) => Ok(Local::Lbfgsb),
        },
    }
}

/// Refuses the options of the other local search, naming the first one set, and writes
/// `local`'s defaults into the request (so the stored request says what ran).
fn fill_local_options(opt: &mut proto::OptimizerOptions, local: Local) -> Result<()> {
    let only = |field: &str, what: &str| {
        Error::InvalidRequest(format!(
            "optimizer.{field}: only for {what}; omit it (this job's local search is {})",
            local.name()
        ))
    };
    match local {
        Local::Powell => {
            let lbfgsb = "L-BFGS-B (method \"lbfgsb\", or polish_method \"lbfgsb\")";
            for (field, set) in [
                ("maxcor", opt.maxcor.is_some()),
                ("gtol", opt.gtol.is_some()),
                ("maxls", opt.maxls.is_some()),
                ("maxfun", opt.maxfun.is_some()),
            ] {
                if set {
                    return Err(only(field, lbfgsb));
                }
            }
            opt.xtol.get_or_insert(POWELL_TOL);
            opt.ftol.get_or_insert(POWELL_TOL);
        }
        Local::Lbfgsb => {
            let powell = "Powell";
            if opt.xtol.is_some() {
                return Err(only("xtol", powell));
            }
            if opt.maxfev.is_some() {
                return Err(only("maxfev", "Powell (L-BFGS-B's limit is maxfun)"));
            }
            if opt.direc.is_some() {
                return Err(only("direc", powell));
            }
            let d = LbfgsbOptions::default();
            opt.maxcor.get_or_insert(d.maxcor as u64);
            opt.ftol.get_or_insert(d.ftol);
            opt.gtol.get_or_insert(d.gtol);
            opt.maxls.get_or_insert(d.maxls as u64);
            opt.maxiter.get_or_insert(d.maxiter);
            opt.maxfun.get_or_insert(d.maxfun);
        }
    }
    Ok(())
}

/// L-BFGS-B's options from a request whose defaults [`fill_local_options`] wrote, each
/// checked against its rule (400 naming it).
fn lbfgsb_options(opt: &proto::OptimizerOptions) -> Result<LbfgsbOptions> {
    let bad =
        |field: &str, rule: String| Error::InvalidRequest(format!("optimizer.{field}: {rule}"));
    let count = |field: &str, v: Option<u64>, most: u64| -> Result<u64> {
        let v = v.unwrap_or(0);
        if !(1..=most).contains(&v) {
            return Err(bad(field, format!("must be between 1 and {most}, got {v}")));
        }
        Ok(v)
    };
    let tolerance = |field: &str, v: Option<f64>| -> Result<f64> {
        match v {
            Some(v) if v.is_finite() && v >= 0.0 => Ok(v),
            other => Err(bad(
                field,
                format!(
                    "must be finite and at least 0, got {}",
                    other.unwrap_or(f64::NAN)
                ),
            )),
        }
    };
    let to_usize = |field: &str, v: u64| {
        usize::try_from(v).map_err(|_| bad(field, format!("too large, got {v}")))
    };
    let options = LbfgsbOptions {
        maxcor: to_usize("maxcor", count("maxcor", opt.maxcor, MAX_MAXCOR)?)?,
        ftol: tolerance("ftol", opt.ftol)?,
        gtol: tolerance("gtol", opt.gtol)?,
        maxls: to_usize("maxls", count("maxls", opt.maxls, MAX_MAXLS)?)?,
        maxiter: count("maxiter", opt.maxiter, u64::MAX)?,
        maxfun: count("maxfun", opt.maxfun, u64::MAX)?,
    };
    // The port's own rules, should they be stricter than the ones above.
    options
        .validate()
        .map_err(|e| Error::InvalidRequest(format!("optimizer: {e}")))?;
    Ok(options)
}

/// Checks the options of multi-start and global searches, fills their defaults in (so the
/// stored request says what ran) and resolves them. A single search without `starts`
/// leaves the request as it was, so jobs stored before these options existed keep their
/// canonical form.
fn resolve_method(
    opt: &mut proto::OptimizerOptions,
    local: Local,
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
        proto::OptimizerMethod::Powell | proto::OptimizerMethod::Lbfgsb => {
            if opt.screen_budget.is_some() {
                return Err(only_global("screen_budget"));
            }
            if opt.polish.is_some() {
                return Err(only_global("polish"));
            }
            if opt.screen_flips.is_some() {
                return Err(only_global("screen_flips"));
            }
            let Some(starts) = &opt.starts else {
                if opt.seed.is_some() {
                    return Err(bad(
                        "seed",
                        "only seeds `starts` (a count) or the global screen; omit it".to_owned(),
                    ));
                }
                return Ok(Method::Single(local));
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
            Ok(Method::MultiStart(local, points))
        }
        proto::OptimizerMethod::Global => {
            if opt.starts.is_some() {
                return Err(bad(
                    "starts",
                    "only for methods \"powell\" and \"lbfgsb\" (a global search's \
                     polishes start from the best screened layouts)"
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
            let flips = match opt.screen_flips {
                None => None,
                Some(f) if (1..=screen::MAX_LAYERS as u64).contains(&f) => Some(f as usize),
                Some(f) => {
                    return Err(bad(
                        "screen_flips",
                        format!("must be between 1 and {}, got {f}", screen::MAX_LAYERS),
                    ))
                }
            };
            let seed = *opt.seed.get_or_insert(0);
            Ok(Method::Global {
                budget,
                polish: polish as usize,
                seed,
                local,
                flips,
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
    /// What the job minimises: its band's `L^`, or a filter's `F`.
    pub objective: Objective,
    /// Bands asked for in every evaluation ([`evaluation_bands`]): the objective's first.
    pub bands: Vec<proto::Band>,
    /// The mapping from unknowns to densities.
    pub map: DensityMap,
    /// Powell's options (of every Powell search of the job; the defaults when it runs
    /// none).
    pub powell: PowellOptions,
    /// L-BFGS-B's options (of every L-BFGS-B search of the job; the defaults when it runs
    /// none).
    pub lbfgsb: LbfgsbOptions,
    /// L-BFGS-B's box: `density_range` for every crystal density.
    pub bounds: Vec<(f64, f64)>,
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
        let objective = Objective::new(request.band.as_ref(), request.objective.as_ref())?;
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
        let local = resolve_local(&mut request.optimizer)?;
        fill_local_options(&mut request.optimizer, local)?;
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
        if dimension == 0 {
            return Err(Error::InvalidExperiment(
                "column.crystal: a search needs at least one crystal cell layer".to_owned(),
            ));
        }
        let (powell, lbfgsb) = match local {
            Local::Powell => (
                PowellOptions {
                    xtol: opt.xtol.unwrap_or(POWELL_TOL),
                    ftol: opt.ftol.unwrap_or(POWELL_TOL),
                    maxiter: to_usize("maxiter", opt.maxiter)?,
                    maxfev: to_usize("maxfev", opt.maxfev)?,
                    direc: opt.direc.clone(),
                },
                LbfgsbOptions::default(),
            ),
            Local::Lbfgsb => (PowellOptions::default(), lbfgsb_options(opt)?),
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

        let method = resolve_method(&mut request.optimizer, local, dimension, &x0)?;
        if !global {
            request.optimizer.x0 = Some(x0.clone());
        }
        let fingerprint = request.experiment.fingerprint();
        let bands = evaluation_bands(objective.bands());
        let map = DensityMap::new(request.experiment.density_range);
        Ok(JobSpec {
            request,
            fingerprint,
            dimension,
            x0,
            objective,
            bands,
            bounds: map.bounds(dimension),
            map,
            powell,
            lbfgsb,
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

    /// Bad options of multi-start, global and L-BFGS-B searches, each with the field it
    /// must name.
    fn search_cases() -> Vec<(serde_json::Value, &'static str, bool)> {
        let job =
            |o: serde_json::Value| json!({"experiment": tiny(), "band": band(), "optimizer": o});
        let lbfgsb = |extra: serde_json::Value| {
            let mut o = json!({"method": "lbfgsb"});
            if let (Some(o), Some(e)) = (o.as_object_mut(), extra.as_object()) {
                o.extend(e.clone());
            }
            job(o)
        };
        vec![
            (lbfgsb(json!({"maxcor": 0})), "optimizer.maxcor", false),
            (lbfgsb(json!({"maxcor": 1001})), "optimizer.maxcor", false),
            (lbfgsb(json!({"ftol": -1e-9})), "optimizer.ftol", false),
            (lbfgsb(json!({"gtol": -1.0})), "optimizer.gtol", false),
            (lbfgsb(json!({"maxls": 0})), "optimizer.maxls", false),
            (lbfgsb(json!({"maxiter": 0})), "optimizer.maxiter", false),
            (lbfgsb(json!({"maxfun": 0})), "optimizer.maxfun", false),
            (lbfgsb(json!({"xtol": 1e-3})), "optimizer.xtol", false),
            (lbfgsb(json!({"maxfev": 10})), "optimizer.maxfev", false),
            (
                lbfgsb(json!({"direc": [[1.0, 0.0], [0.0, 1.0]]})),
                "optimizer.direc",
                false,
            ),
            (lbfgsb(json!({"polish": 2})), "optimizer.polish", false),
            (
                lbfgsb(json!({"polish_method": "lbfgsb"})),
                "optimizer.polish_method",
                false,
            ),
            (lbfgsb(json!({"seed": 1})), "optimizer.seed", false),
            (lbfgsb(json!({"starts": 0})), "optimizer.starts", false),
            (job(json!({"maxcor": 5})), "optimizer.maxcor", false),
            (job(json!({"gtol": 1e-6})), "optimizer.gtol", false),
            (job(json!({"maxls": 5})), "optimizer.maxls", false),
            (job(json!({"maxfun": 5})), "optimizer.maxfun", false),
            (
                job(json!({"polish_method": "powell"})),
                "optimizer.polish_method",
                false,
            ),
            (
                job(json!({"method": "global", "maxfun": 5})),
                "optimizer.maxfun",
                false,
            ),
            (
                job(json!({"method": "global", "polish_method": "lbfgsb", "xtol": 1e-3})),
                "optimizer.xtol",
                false,
            ),
            (
                job(json!({"method": "global", "polish_method": "lbfgsb", "gtol": -1.0})),
                "optimizer.gtol",
                false,
            ),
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
                job(json!({"method": "global", "screen_flips": 0})),
                "optimizer.screen_flips",
                false,
            ),
            (
                job(json!({"method": "global", "screen_flips": 65})),
                "optimizer.screen_flips",
                false,
            ),
            (
                job(json!({"screen_flips": 8})),
                "optimizer.screen_flips",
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
                seed: 0,
                local: Local::Powell,
                flips: None,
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
        let Method::MultiStart(Local::Powell, points) = &multi.method else {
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
        assert_eq!(plain.method, Method::Single(Local::Powell));
        let text = plain.canonical_json().expect("json");
        let v: serde_json::Value = serde_json::from_str(&text).expect("json");
        assert!(v["optimizer"].get("seed").is_none(), "{v}");
        // A Powell job's stored request is what it was before L-BFGS-B existed, byte for
        // byte (campaigns find their jobs by it).
        assert!(
            text.contains(
                r#""optimizer":{"method":"powell","xtol":0.0001,"ftol":0.0001,"maxiter":null,"maxfev":null,"x0":[1.5707963267948966,1.5707963267948966],"direc":null}"#
            ),
            "{text}"
        );
        // So is a Powell-polished global job's, whether or not it says so.
        for o in [
            json!({"method": "global"}),
            json!({"method": "global", "polish_method": "powell"}),
        ] {
            let g = JobSpec::new(request(
                json!({"experiment": tiny(), "band": band(), "optimizer": o}),
            ))
            .expect("global");
            assert_eq!(g.canonical_json().ok(), global.canonical_json().ok());
        }
    }

    #[test]
    fn lbfgsb_jobs_resolve_and_fill_scipys_defaults() {
        let one = JobSpec::new(request(json!({
            "experiment": tiny(), "band": band(), "optimizer": {"method": "lbfgsb"}
        })))
        .expect("lbfgsb");
        assert_eq!(one.method, Method::Single(Local::Lbfgsb));
        assert_eq!(one.lbfgsb, LbfgsbOptions::default());
        assert_eq!(one.bounds, vec![(0.4, 1.6); 2]);
        let o = &one.request.optimizer;
        assert_eq!(
            (o.maxcor, o.ftol, o.gtol, o.maxls, o.maxiter, o.maxfun),
            (
                Some(10),
                Some(2.220446049250313e-09),
                Some(1e-5),
                Some(20),
                Some(15000),
                Some(15000)
            )
        );
        assert_eq!((o.xtol, &o.x0), (None, &Some(vec![FRAC_PI_2; 2])));
        let back = JobSpec::from_stored(&one.canonical_json().expect("json")).expect("back");
        assert_eq!(back, one);
        // Given options are kept, and an explicit default is the same job.
        let tuned = JobSpec::new(request(json!({
            "experiment": tiny(), "band": band(),
            "optimizer": {"method": "lbfgsb", "maxcor": 5, "ftol": 1e-12, "gtol": 0.0,
                          "maxls": 7, "maxiter": 30, "maxfun": 40, "starts": 2}
        })))
        .expect("tuned");
        assert_eq!(
            tuned.lbfgsb,
            LbfgsbOptions {
                maxcor: 5,
                ftol: 1e-12,
                gtol: 0.0,
                maxls: 7,
                maxiter: 30,
                maxfun: 40,
            }
        );
        let Method::MultiStart(Local::Lbfgsb, points) = &tuned.method else {
            panic!("{:?}", tuned.method)
        };
        assert_eq!(points.len(), 2);
        let explicit = JobSpec::new(request(json!({
            "experiment": tiny(), "band": band(),
            "optimizer": {"method": "L-BFGS-B", "maxcor": 10, "gtol": 1e-5}
        })))
        .expect("explicit");
        assert_eq!(explicit.canonical_json().ok(), one.canonical_json().ok());

        let polished = JobSpec::new(request(json!({
            "experiment": tiny(), "band": band(),
            "optimizer": {"method": "global", "polish_method": "lbfgsb", "polish": 2}
        })))
        .expect("global");
        assert_eq!(
            polished.method,
            Method::Global {
                budget: DEFAULT_SCREEN_BUDGET,
                polish: 2,
                seed: 0,
                local: Local::Lbfgsb,
                flips: None,
            }
        );
        assert_eq!(
            polished.request.optimizer.polish_method,
            Some(proto::PolishMethod::Lbfgsb)
        );
        assert_eq!(polished.request.optimizer.maxfun, Some(15000));
    }

    #[test]
    fn unknowns_of_densities_invert_the_map() {
        let m = DensityMap::new([0.4, 1.6]);
        assert_eq!(m.unknowns(&[1.0]), vec![FRAC_PI_2]);
        assert_eq!(m.unknowns(&[0.4, 1.6]), vec![0.0, std::f64::consts::PI]);
        for d in [0.4, 0.41, 0.7, 1.0, 1.3, 1.599, 1.6] {
            let back = m.densities(&m.unknowns(&[d]))[0];
            assert!((back - d).abs() < 1e-12, "{d} -> {back}");
        }
        // Rounding past a bound is clamped, not NaN.
        let past = f64::from_bits(1.6f64.to_bits() + 1);
        assert_eq!(m.unknowns(&[past]), vec![std::f64::consts::PI]);
        assert!(m.unknowns(&[f64::NAN])[0].is_nan());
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
