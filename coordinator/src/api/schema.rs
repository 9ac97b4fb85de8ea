//! OpenAPI schemas of the wire types, for `/openapi.json`.
//!
//! The wire types live in `proto`, which does not depend on utoipa, so each is mirrored here
//! field for field with its documentation. The mirrors are never serialised: a test checks
//! that every mirror has exactly the fields its `proto` type serialises, so the document
//! cannot drift from the wire.

#![allow(dead_code)]

use utoipa::ToSchema;

/// Body of `POST /v1/jobs`.
#[derive(ToSchema)]
pub struct JobRequest {
    /// Human-readable name; omitted or null: the job id.
    name: Option<String>,
    /// The experiment searched over; omitted: the default experiment.
    experiment: Option<Experiment>,
    /// The band whose normalised energy is minimised.
    band: Band,
    /// Optimizer options; omitted: all defaults.
    optimizer: Option<OptimizerOptions>,
}

/// One simulated column and how it is read (API.md "Types"); every field may be omitted.
#[derive(ToSchema)]
pub struct Experiment {
    /// Column geometry in FCC cells.
    column: Option<Column>,
    /// Bead material (glass by default).
    material: Option<Material>,
    /// Isotropic confining stress, Pa (default 1e5).
    confining_stress: Option<f64>,
    /// `"P"` (default) or `"S"`.
    #[schema(example = "P")]
    wave: Option<String>,
    /// The one-period sine pulse.
    pulse: Option<Pulse>,
    /// `"detector"` (default) or `"full"`.
    #[schema(example = "detector")]
    window: Option<String>,
    /// `"forward"` (default), `"backward"` or `"both"`.
    #[schema(example = "forward")]
    direction: Option<String>,
    /// `"none"` (default) or `"hann"`.
    #[schema(example = "none")]
    taper: Option<String>,
    /// Admissible relative crystal densities `[dmin, dmax]` (default [0.4, 1.6]); must
    /// contain 1.0.
    density_range: Option<[f64; 2]>,
    /// Fraction of the critical time step (default 0.1).
    time_step_safety: Option<f64>,
    /// `"reduced"` (default: the smallest periodic cell) or `"full"` (all K x K cells).
    #[schema(example = "reduced")]
    lateral: Option<String>,
}

/// Column geometry (SPEC section 1).
#[derive(ToSchema)]
pub struct Column {
    /// Cells across x and y (default 3).
    k: Option<u32>,
    /// Cells along z, grips included (default 50).
    n: Option<u32>,
    /// Buffer cell layers (default 2).
    buffer: Option<u32>,
    /// Crystal cell layers: the search's unknowns (default 8).
    crystal: Option<u32>,
    /// Detector cell layers (default 38).
    detector: Option<u32>,
}

/// Bead material (SPEC sections 1-2).
#[derive(ToSchema)]
pub struct Material {
    /// Radius, m (default 1e-3).
    radius: Option<f64>,
    /// Young's modulus, Pa (default 7e10).
    young: Option<f64>,
    /// Poisson's ratio (default 0.2).
    poisson: Option<f64>,
    /// Reference density, kg/m^3 (default 2600).
    density: Option<f64>,
    /// Friction angle, degrees (default 30).
    friction_angle_deg: Option<f64>,
    /// Rolling stiffness, N m/rad (default 0).
    rolling_stiffness: Option<f64>,
    /// Rolling friction coefficient (default 0).
    rolling_friction: Option<f64>,
}

/// The pulse (SPEC section 4).
#[derive(ToSchema)]
pub struct Pulse {
    /// `w_p / w0` (default 0.2).
    frequency_ratio: Option<f64>,
    /// `A / u_eq` (default 0.01).
    amplitude_ratio: Option<f64>,
}

/// A half-open rectangle of the (mu, Omega) plane.
#[derive(ToSchema)]
pub struct Band {
    /// `[Omega_min, Omega_max)`.
    omega: [f64; 2],
    /// `[mu_min, mu_max)` in units of pi.
    mu_over_pi: [f64; 2],
}

/// Search options: Powell's named and defaulted as SciPy's, and those of multi-start and
/// global searches.
#[derive(ToSchema)]
pub struct OptimizerOptions {
    /// `"powell"` (default) or `"global"`.
    #[schema(example = "powell")]
    method: Option<String>,
    /// Line-search tolerance (default 1e-4).
    xtol: Option<f64>,
    /// Relative objective tolerance (default 1e-4).
    ftol: Option<f64>,
    /// Iteration cap (SciPy's default).
    maxiter: Option<u64>,
    /// Evaluation cap (SciPy's default).
    maxfev: Option<u64>,
    /// Start, one value per crystal layer (default all pi/2).
    x0: Option<Vec<f64>>,
    /// Initial directions, Nc rows of Nc (default identity).
    direc: Option<Vec<Vec<f64>>>,
    /// `"powell"` only: a list of starting points, or a count M (x0 and M - 1 seeded).
    #[schema(value_type = Option<Object>)]
    starts: Option<serde_json::Value>,
    /// `"global"` only: most binary layouts screened (default 4096).
    screen_budget: Option<u64>,
    /// `"global"` only: Powell polishes from the best layouts (default 4).
    polish: Option<u64>,
    /// Seed of the seeded screen and seeded starts (default 0).
    seed: Option<u64>,
}

/// Where a running search is.
#[derive(ToSchema)]
pub struct JobProgress {
    /// `screen`, `polish` or `powell`.
    phase: String,
    /// Screen layouts evaluated.
    screen_done: u64,
    /// Screen layouts at most.
    screen_total: u64,
    /// Powell searches running.
    starts_running: u64,
    /// Powell searches finished.
    starts_done: u64,
    /// Powell searches in all.
    starts_total: u64,
}

/// The phases of a global or multi-start job.
#[derive(ToSchema)]
pub struct Phases {
    /// The screen (global only).
    screen: Option<ScreenSummary>,
    /// Every Powell search, in start order.
    starts: Vec<StartSummary>,
}

/// The screen of binary layouts.
#[derive(ToSchema)]
pub struct ScreenSummary {
    /// Layouts evaluated.
    evaluations: u64,
    /// Every layout was.
    exhaustive: bool,
    /// Best layout (each X 0 or pi).
    x: Vec<f64>,
    /// Its value.
    fun: f64,
}

/// One Powell search of a global or multi-start job.
#[derive(ToSchema)]
pub struct StartSummary {
    /// `polish` or `powell`.
    phase: String,
    /// Its index.
    start: u64,
    /// Start point.
    x0: Vec<f64>,
    /// End point.
    x: Vec<f64>,
    /// Its fun (null if it failed).
    fun: Option<f64>,
    /// Its evaluations.
    nfev: u64,
    /// Its iterations.
    nit: u64,
    /// SciPy status, -1 if it failed.
    status: i32,
    /// SciPy message or the failure.
    message: String,
}

/// A job.
#[derive(ToSchema)]
pub struct Job {
    /// Job id.
    id: String,
    /// Name.
    name: String,
    /// `queued`, `running`, `succeeded`, `failed` or `cancelled`.
    #[schema(example = "running")]
    status: String,
    /// RFC 3339 UTC.
    created_at: String,
    /// RFC 3339 UTC.
    updated_at: String,
    /// Evaluations so far.
    nfev: u64,
    /// Iterations (0 until the search finished).
    nit: u64,
    /// `L(d = 1, band)`, null until measured.
    baseline: Option<f64>,
    /// Best point so far.
    best: Option<Best>,
    /// Result once succeeded.
    result: Option<JobResult>,
    /// Why the job failed, else null.
    error: Option<String>,
    /// Where the search is while it runs, else null.
    progress: Option<JobProgress>,
}

/// The best point so far.
#[derive(ToSchema)]
pub struct Best {
    /// Normalised objective.
    fun: f64,
    /// Unknowns.
    x: Vec<f64>,
    /// Densities.
    densities: Vec<f64>,
}

/// SciPy's result fields; `fun` is delta.
#[derive(ToSchema)]
pub struct JobResult {
    /// Final unknowns.
    x: Vec<f64>,
    /// Final normalised objective.
    fun: f64,
    /// Evaluations.
    nfev: u64,
    /// Iterations.
    nit: u64,
    /// 0 success, 1 maxfev, 2 maxiter, 3 NaN.
    status: i32,
    /// SciPy's message.
    message: String,
    /// Final directions.
    direc: Vec<Vec<f64>>,
    /// Global and multi-start jobs only.
    phases: Option<Phases>,
}

/// One evaluated point.
#[derive(ToSchema)]
pub struct EvaluationRow {
    /// Position in the job, from 0.
    seq: u64,
    /// Unknowns.
    x: Vec<f64>,
    /// Densities.
    densities: Vec<f64>,
    /// `L` for the job's band (null when the simulation failed).
    band_energy: Option<f64>,
    /// Normalised objective (null when not finite).
    value: Option<f64>,
    /// `worker` or `cache`.
    #[schema(example = "worker")]
    source: String,
    /// Worker URL, null for a cache hit.
    worker: Option<String>,
    /// The worker's elapsed time, s.
    elapsed_s: f64,
    /// RFC 3339 UTC.
    created_at: String,
    /// `screen`, `polish` or `powell`.
    phase: String,
    /// Which search of the phase (0 for the screen).
    start: u64,
    /// Position in that search's own sequence.
    step: u64,
}

/// A worker's registration (and heartbeat).
#[derive(ToSchema)]
pub struct WorkerRegistration {
    /// Base URL, `http://host:port`.
    url: String,
    /// Evaluations it runs at once (at least 1).
    slots: u32,
}

/// A worker as the pool sees it.
#[derive(ToSchema)]
pub struct WorkerView {
    /// Base URL.
    url: String,
    /// Slots.
    slots: u32,
    /// Evaluations in flight on it.
    in_flight: u32,
    /// Whether it gets work.
    healthy: bool,
    /// Last heartbeat, RFC 3339 UTC.
    last_seen: String,
    /// Evaluations answered.
    evaluations: u64,
    /// Failed attempts.
    failures: u64,
}

/// A campaign (`/v1/campaigns`).
#[derive(ToSchema)]
pub struct CampaignView {
    /// Campaign id.
    id: String,
    /// The file's `name`, unique: submitting it again updates this campaign.
    name: String,
    /// The file's `figure`: `table1`, `fig2`, `fig3`, `fig6` or `other`.
    #[schema(example = "table1")]
    figure: String,
    /// The file's `description`.
    description: String,
    /// `running` (a job queued or running, a fixed evaluation pending), `succeeded` (every
    /// job succeeded, every fixed evaluation done) or `failed`.
    #[schema(example = "running")]
    status: String,
    /// RFC 3339 UTC, first submission.
    created_at: String,
    /// RFC 3339 UTC, last submission.
    updated_at: String,
    /// `[[job]]` entries in file order.
    jobs: Vec<CampaignJobView>,
    /// `[[fixed]]` entries in file order.
    fixed: Vec<FixedView>,
}

/// A `[[job]]` entry and its job.
#[derive(ToSchema)]
pub struct CampaignJobView {
    /// The entry's id (the job's name).
    entry: String,
    /// The job's id.
    job_id: String,
    /// The job's status.
    #[schema(example = "running")]
    status: String,
    /// Its evaluations so far.
    nfev: u64,
    /// delta once succeeded, else null.
    fun: Option<f64>,
}

/// A `[[fixed]]` entry.
#[derive(ToSchema)]
pub struct FixedView {
    /// The entry's id.
    entry: String,
    /// `pending`, `done` or `failed`.
    #[schema(example = "done")]
    status: String,
    /// Why it failed, else null.
    error: Option<String>,
}

/// The error body.
#[derive(ToSchema)]
pub struct ErrorBody {
    /// Code and message.
    error: ErrorDetail,
}

/// Code and message of an error.
#[derive(ToSchema)]
pub struct ErrorDetail {
    /// Machine-readable code, e.g. `invalid_experiment`.
    code: String,
    /// Human-readable message, starting with the field for invalid input.
    message: String,
}

#[cfg(test)]
mod tests {
    use super::super::ApiDoc;
    use std::collections::BTreeSet;
    use utoipa::OpenApi;

    fn keys(v: &serde_json::Value) -> BTreeSet<String> {
        v.as_object()
            .map(|o| o.keys().cloned().collect())
            .unwrap_or_default()
    }

    #[test]
    fn mirrors_have_the_wire_fields() {
        let doc = serde_json::to_value(ApiDoc::openapi()).expect("doc");
        let schemas = &doc["components"]["schemas"];
        let band = proto::Band {
            omega: [0.0, 2.0],
            mu_over_pi: [0.0, 0.2],
        };
        let job = proto::Job {
            id: "a".into(),
            name: "a".into(),
            status: proto::JobStatus::Running,
            created_at: String::new(),
            updated_at: String::new(),
            nfev: 0,
            nit: 0,
            baseline: None,
            best: Some(proto::Best {
                fun: 1.0,
                x: vec![],
                densities: vec![],
            }),
            result: Some(proto::JobResult {
                x: vec![],
                fun: 0.0,
                nfev: 0,
                nit: 0,
                status: 0,
                message: String::new(),
                direc: vec![],
                phases: Some(proto::Phases {
                    screen: Some(proto::ScreenSummary {
                        evaluations: 0,
                        exhaustive: true,
                        x: vec![],
                        fun: 0.0,
                    }),
                    starts: vec![proto::StartSummary {
                        phase: proto::Phase::Polish,
                        start: 0,
                        x0: vec![],
                        x: vec![],
                        fun: Some(0.0),
                        nfev: 0,
                        nit: 0,
                        status: 0,
                        message: String::new(),
                    }],
                }),
            }),
            error: Some(String::new()),
            progress: Some(proto::JobProgress::default()),
        };
        let phases = job.result.as_ref().and_then(|r| r.phases.clone());
        // Every option set (as no valid request would: the schema lists them all).
        let options = proto::OptimizerOptions {
            starts: Some(proto::Starts::Count(2)),
            screen_budget: Some(1),
            polish: Some(1),
            seed: Some(1),
            ..proto::OptimizerOptions::default()
        };
        let experiment = serde_json::to_value(proto::Experiment::default()).expect("json");
        let cases: Vec<(&str, serde_json::Value)> = vec![
            (
                "JobRequest",
                serde_json::to_value(proto::JobRequest {
                    name: None,
                    experiment: proto::Experiment::default(),
                    band,
                    optimizer: proto::OptimizerOptions::default(),
                })
                .expect("json"),
            ),
            ("Experiment", experiment.clone()),
            ("Column", experiment["column"].clone()),
            ("Material", experiment["material"].clone()),
            ("Pulse", experiment["pulse"].clone()),
            ("Band", serde_json::to_value(band).expect("json")),
            (
                "OptimizerOptions",
                serde_json::to_value(&options).expect("json"),
            ),
            (
                "JobProgress",
                serde_json::to_value(proto::JobProgress::default()).expect("json"),
            ),
            ("Phases", serde_json::to_value(&phases).expect("json")),
            (
                "ScreenSummary",
                serde_json::to_value(phases.as_ref().and_then(|p| p.screen.clone())).expect("json"),
            ),
            (
                "StartSummary",
                serde_json::to_value(phases.as_ref().map(|p| p.starts[0].clone())).expect("json"),
            ),
            ("Job", serde_json::to_value(&job).expect("json")),
            (
                "Best",
                serde_json::to_value(job.best.as_ref()).expect("json"),
            ),
            (
                "JobResult",
                serde_json::to_value(job.result.as_ref()).expect("json"),
            ),
            (
                "EvaluationRow",
                serde_json::to_value(proto::EvaluationRow {
                    seq: 0,
                    x: vec![],
                    densities: vec![],
                    band_energy: 0.0,
                    value: 0.0,
                    source: proto::EvaluationSource::Worker,
                    worker: None,
                    elapsed_s: 0.0,
                    created_at: String::new(),
                    phase: proto::Phase::Screen,
                    start: 0,
                    step: 0,
                })
                .expect("json"),
            ),
            (
                "WorkerRegistration",
                serde_json::to_value(proto::WorkerRegistration {
                    url: String::new(),
                    slots: 1,
                })
                .expect("json"),
            ),
            (
                "WorkerView",
                serde_json::to_value(proto::WorkerView {
                    url: String::new(),
                    slots: 1,
                    in_flight: 0,
                    healthy: true,
                    last_seen: String::new(),
                    evaluations: 0,
                    failures: 0,
                })
                .expect("json"),
            ),
            (
                "ErrorBody",
                serde_json::to_value(proto::ErrorBody::new("a", "b")).expect("json"),
            ),
            (
                "ErrorDetail",
                serde_json::to_value(proto::ErrorBody::new("a", "b").error).expect("json"),
            ),
        ];
        for (name, wire) in cases {
            let doc_keys = keys(&schemas[name]["properties"]);
            assert_eq!(doc_keys, keys(&wire), "schema {name} vs proto");
        }
        let fixed = proto::FixedView {
            entry: String::new(),
            status: proto::FixedStatus::Failed,
            error: Some(String::new()),
        };
        let cjob = proto::CampaignJobView {
            entry: String::new(),
            job_id: String::new(),
            status: proto::JobStatus::Succeeded,
            nfev: 0,
            fun: Some(0.0),
        };
        let campaign = proto::CampaignView {
            id: String::new(),
            name: String::new(),
            figure: String::new(),
            description: String::new(),
            status: proto::CampaignStatus::Running,
            created_at: String::new(),
            updated_at: String::new(),
            jobs: vec![cjob.clone()],
            fixed: vec![fixed.clone()],
        };
        for (name, wire) in [
            (
                "CampaignView",
                serde_json::to_value(&campaign).expect("json"),
            ),
            (
                "CampaignJobView",
                serde_json::to_value(&cjob).expect("json"),
            ),
            ("FixedView", serde_json::to_value(&fixed).expect("json")),
        ] {
            assert_eq!(
                keys(&schemas[name]["properties"]),
                keys(&wire),
                "schema {name}"
            );
        }
        for path in [
            "/v1/jobs/{id}/report",
            "/v1/campaigns",
            "/v1/campaigns/{id}",
            "/v1/campaigns/{id}/report",
            "/v1/jobs",
            "/v1/jobs/{id}",
            "/v1/jobs/{id}/evaluations",
            "/v1/jobs/{id}/cancel",
            "/v1/jobs/{id}/resume",
            "/v1/workers",
            "/healthz",
            "/metrics",
            "/openapi.json",
        ] {
            assert!(doc["paths"].get(path).is_some(), "{path}");
        }
    }
}
