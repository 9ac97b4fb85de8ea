//! The coordinator's jobs (API.md "Coordinator"): a [`JobRequest`] creates a [`Job`], a Powell
//! search over the crystal densities (SPEC section 7) whose every evaluated point is an
//! [`EvaluationRow`] and whose end is a [`JobResult`].
//!
//! Request types ([`JobRequest`], [`OptimizerOptions`], [`EvaluationsQuery`]) reject unknown
//! fields; views accept them. Timestamps are RFC 3339 UTC strings ([`crate::timestamp`]).

use crate::map_only::map_only;
use serde::{Deserialize, Serialize};

use crate::evaluation::Band;
use crate::experiment::Experiment;

/// Body of `POST /v1/jobs` (also the content of `JOB.json` / `JOB.toml` for
/// `coordinator run`).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(
    feature = "openapi",
    derive(utoipa::ToSchema),
    serde(deny_unknown_fields)
)]
pub struct JobRequest {
    /// Human-readable name, e.g. `run-04`; omitted or `null` lets the coordinator choose one
    /// (the job id).
    pub name: Option<String>,
    /// The experiment searched over; omitted means the default experiment.
    #[cfg_attr(feature = "openapi", schema(required = false))]
    pub experiment: Experiment,
    /// The band whose normalised energy `L^` is minimised. Exactly one of `band` and
    /// `objective`.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[cfg_attr(feature = "openapi", schema(required = false))]
    pub band: Option<Band>,
    /// A filter (SPEC section 6): bands to stop and bands to keep passing, minimising `F`.
    /// Exactly one of `band` and `objective`.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[cfg_attr(feature = "openapi", schema(required = false))]
    pub objective: Option<Objective>,
    /// Optimizer options; omitted means all defaults.
    #[cfg_attr(feature = "openapi", schema(required = false))]
    pub optimizer: OptimizerOptions,
}

#[derive(Deserialize)]
#[serde(remote = "JobRequest", deny_unknown_fields)]
struct JobRequestDe {
    #[serde(default)]
    name: Option<String>,
    #[serde(default)]
    experiment: Experiment,
    #[serde(default)]
    band: Option<Band>,
    #[serde(default)]
    objective: Option<Objective>,
    #[serde(default)]
    optimizer: OptimizerOptions,
}

map_only!(JobRequest, JobRequestDe);

/// The floor of a filter's pass bands when `pass_at_least` is omitted (SPEC section 6).
pub const DEFAULT_PASS_AT_LEAST: f64 = 0.5;

/// A filter (SPEC section 6, "Filters"): the job minimises
/// `F = mean over stop bands of log10 Theta_s
///    + 100 * sum over pass bands of max(0, log10 pass_at_least - log10 Theta_p)^2`,
/// `Theta_b = L(X, b) / L(X0, b)`. At least one stop band, no band twice,
/// `pass_at_least` in `(0, 1]` (checked by the coordinator, naming the field).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(
    feature = "openapi",
    derive(utoipa::ToSchema),
    serde(deny_unknown_fields)
)]
pub struct Objective {
    /// The bands to suppress (at least one): their mean `log10 Theta` is minimised.
    pub stop: Vec<Band>,
    /// The bands to keep: each pays a penalty once its `Theta` falls under the floor.
    /// Omitted: none.
    #[cfg_attr(feature = "openapi", schema(required = false))]
    pub pass: Vec<Band>,
    /// The floor `tau` of every pass band's `Theta`, in `(0, 1]`; omitted: 0.5.
    #[cfg_attr(feature = "openapi", schema(required = false, default = 0.5))]
    pub pass_at_least: f64,
}

#[derive(Deserialize)]
#[serde(remote = "Objective", deny_unknown_fields)]
struct ObjectiveDe {
    stop: Vec<Band>,
    #[serde(default)]
    pass: Vec<Band>,
    #[serde(default = "default_pass_at_least")]
    pass_at_least: f64,
}

fn default_pass_at_least() -> f64 {
    DEFAULT_PASS_AT_LEAST
}

map_only!(Objective, ObjectiveDe);

/// What a filter asks of a band.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum Goal {
    /// Suppress it.
    Stop,
    /// Keep it at or above the floor.
    Pass,
}

/// One band of a filter at a point: its `Theta` against the homogeneous column and, for a
/// pass band, whether `Theta >= pass_at_least` holds there.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Term {
    /// The band.
    pub band: Band,
    /// `"stop"` or `"pass"`.
    pub goal: Goal,
    /// `Theta_b = L(X, b) / L(X0, b)`; `null` when not finite.
    #[serde(default)]
    #[cfg_attr(feature = "openapi", schema(required = true))]
    pub theta: Option<f64>,
    /// A pass band: `Theta_p >= pass_at_least` (strictly, no tolerance); `null` for a stop
    /// band.
    #[serde(default)]
    #[cfg_attr(feature = "openapi", schema(required = true))]
    pub floor_holds: Option<bool>,
}

/// The search method (SPEC section 7): `"powell"` (`"Powell"`, SciPy's spelling, is
/// accepted too), `"lbfgsb"` (`"L-BFGS-B"` too) or `"global"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum OptimizerMethod {
    /// Powell's conjugate-direction method with Brent line searches, as SciPy's.
    #[default]
    #[serde(rename = "powell", alias = "Powell")]
    Powell,
    /// A screen of binary layouts, then Powell (or L-BFGS-B) polishes from the best of them.
    #[serde(rename = "global")]
    Global,
    /// SciPy's L-BFGS-B over the crystal densities themselves, bounded by `density_range`,
    /// with the exact gradient the workers compute (SPEC sections 6-7).
    #[serde(rename = "lbfgsb", alias = "L-BFGS-B")]
    Lbfgsb,
}

/// `optimizer.polish_method` of a global job: the local search each polish runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum PolishMethod {
    /// Powell from the layout's `X` (the default: the global search as it always was).
    #[default]
    #[serde(rename = "powell", alias = "Powell")]
    Powell,
    /// L-BFGS-B from the layout's densities.
    #[serde(rename = "lbfgsb", alias = "L-BFGS-B")]
    Lbfgsb,
}

/// `optimizer.starts` of a Powell or L-BFGS-B job: the starting points themselves (in `X`),
/// or how many (`x0` and `M - 1` points seeded by `seed`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum Starts {
    /// `M`: `x0` and `M - 1` seeded points.
    Count(u64),
    /// The starting points, each of length `column.crystal`.
    Points(Vec<Vec<f64>>),
}

/// Options of the search, named and defaulted as SciPy's
/// `minimize(method="Powell", options=...)` and `minimize(method="L-BFGS-B", options=...)`
/// (SPEC section 7). An option of the other method is refused, naming it; `null` (or
/// omitted) takes the method's default, which the stored request then spells out.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(
    feature = "openapi",
    derive(utoipa::ToSchema),
    serde(default, deny_unknown_fields)
)]
pub struct OptimizerOptions {
    /// `"powell"` (default), `"lbfgsb"` or `"global"`.
    pub method: OptimizerMethod,
    /// Powell only: tolerance on `X` of the line searches (default `1e-4`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub xtol: Option<f64>,
    /// Relative tolerance on the objective for convergence: Powell's (default `1e-4`), or
    /// L-BFGS-B's `(f_k - f_{k+1}) / max(|f_k|, |f_{k+1}|, 1) <= ftol` (default
    /// `2.220446049250313e-09`, SciPy's).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ftol: Option<f64>,
    /// Maximum number of iterations; `null` means SciPy's default (Powell: `1000 Nc` when
    /// `maxfev` is also `null`; L-BFGS-B: `15000`).
    pub maxiter: Option<u64>,
    /// Powell only: maximum number of objective evaluations; `null` means SciPy's default
    /// (`1000 Nc` when `maxiter` is also `null`). L-BFGS-B's is `maxfun`.
    pub maxfev: Option<u64>,
    /// Starting point, length `column.crystal`; `null` means all `pi / 2` (the homogeneous
    /// column).
    pub x0: Option<Vec<f64>>,
    /// Powell only: initial set of direction vectors, `Nc` rows of length `Nc`; `null`
    /// means the identity.
    pub direc: Option<Vec<Vec<f64>>>,
    /// `"powell"` and `"lbfgsb"`: several concurrent searches, the best wins. Omitted: one
    /// search from `x0`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub starts: Option<Starts>,
    /// `"global"` only: most binary layouts screened (default 4096); exhaustive when
    /// `2^Nc` is within it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub screen_budget: Option<u64>,
    /// `"global"` only: Powell polishes from the best distinct layouts (default 4).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub polish: Option<u64>,
    /// `"global"` only: the seeded screen ranks each walker's bit flips by the gradient at
    /// its layout (their first-order change) and asks this many a round (1 to 64); omitted:
    /// the plain descent, every neighbour a round.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub screen_flips: Option<u64>,
    /// Seed of the seeded screen (`"global"`) and of seeded starts (default 0).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// `"global"` only: the local search of each polish, `"powell"` (default) or
    /// `"lbfgsb"`. The stored request of a Powell-polished job omits it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub polish_method: Option<PolishMethod>,
    /// L-BFGS-B only: the number of corrections kept for the limited-memory Hessian
    /// (default 10).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub maxcor: Option<u64>,
    /// L-BFGS-B only: stop when the largest component of the projected gradient is at most
    /// this (default `1e-5`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gtol: Option<f64>,
    /// L-BFGS-B only: most evaluations of one line search (default 20).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub maxls: Option<u64>,
    /// L-BFGS-B only: maximum number of objective evaluations (default 15000).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub maxfun: Option<u64>,
}

#[derive(Deserialize)]
#[serde(
    remote = "OptimizerOptions",
    default = "OptimizerOptions::default",
    deny_unknown_fields
)]
struct OptimizerOptionsDe {
    method: OptimizerMethod,
    xtol: Option<f64>,
    ftol: Option<f64>,
    maxiter: Option<u64>,
    maxfev: Option<u64>,
    x0: Option<Vec<f64>>,
    direc: Option<Vec<Vec<f64>>>,
    starts: Option<Starts>,
    screen_budget: Option<u64>,
    polish: Option<u64>,
    screen_flips: Option<u64>,
    seed: Option<u64>,
    polish_method: Option<PolishMethod>,
    maxcor: Option<u64>,
    gtol: Option<f64>,
    maxls: Option<u64>,
    maxfun: Option<u64>,
}

map_only!(OptimizerOptions, OptimizerOptionsDe);

impl Default for OptimizerOptions {
    fn default() -> Self {
        OptimizerOptions {
            method: OptimizerMethod::Powell,
            xtol: None,
            ftol: None,
            maxiter: None,
            maxfev: None,
            x0: None,
            direc: None,
            starts: None,
            screen_budget: None,
            polish: None,
            screen_flips: None,
            seed: None,
            polish_method: None,
            maxcor: None,
            gtol: None,
            maxls: None,
            maxfun: None,
        }
    }
}

/// Life cycle of a job: `queued` -> `running` -> `succeeded` | `failed` | `cancelled`
/// (`resume` moves a failed or cancelled job back to `queued`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum JobStatus {
    /// Accepted, waiting for capacity.
    Queued,
    /// Being searched.
    Running,
    /// Finished; `result` is set.
    Succeeded,
    /// Stopped by an error.
    Failed,
    /// Stopped by `POST /v1/jobs/{id}/cancel`.
    Cancelled,
}

impl JobStatus {
    /// Every status, in life-cycle order.
    pub const ALL: [JobStatus; 5] = [
        JobStatus::Queued,
        JobStatus::Running,
        JobStatus::Succeeded,
        JobStatus::Failed,
        JobStatus::Cancelled,
    ];

    /// The wire name, e.g. `"running"` (also for storage).
    pub fn as_str(self) -> &'static str {
        match self {
            JobStatus::Queued => "queued",
            JobStatus::Running => "running",
            JobStatus::Succeeded => "succeeded",
            JobStatus::Failed => "failed",
            JobStatus::Cancelled => "cancelled",
        }
    }

    /// Whether the job has stopped (succeeded, failed or cancelled).
    pub fn is_terminal(self) -> bool {
        matches!(
            self,
            JobStatus::Succeeded | JobStatus::Failed | JobStatus::Cancelled
        )
    }
}

crate::names::wire_names!(JobStatus, "job status");

/// The best point found so far.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Best {
    /// Normalised objective `L^` at `x` (a filter's `F`).
    pub fun: f64,
    /// Unknowns `X`.
    pub x: Vec<f64>,
    /// Relative densities `d(X)`.
    pub densities: Vec<f64>,
    /// A filter job: each band's `Theta` at this point and whether each pass floor holds;
    /// absent for a `band` job.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[cfg_attr(feature = "openapi", schema(value_type = Vec<Term>))]
    pub terms: Option<Vec<Term>>,
}

/// The outcome of a finished search, as SciPy's `OptimizeResult` names it; `fun` is `delta`.
/// A Powell result has `direc`; an L-BFGS-B one `jac` and `njev` instead.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct JobResult {
    /// Final unknowns `X_f` (of an L-BFGS-B search: its densities mapped back,
    /// `X = arccos(((dmax + dmin)/2 - d) / ((dmax - dmin)/2))`).
    pub x: Vec<f64>,
    /// The relative densities of the result, `d(X_f)` (of an L-BFGS-B search: the point
    /// it ended on, exactly). Always written; read as empty from a server that predates it.
    #[serde(default)]
    #[cfg_attr(feature = "openapi", schema(required = true))]
    pub densities: Vec<f64>,
    /// `delta = L^(X_f)`; `null` when the search ended on NaN (status 3: JSON has no NaN).
    #[cfg_attr(feature = "openapi", schema(nullable))]
    pub fun: f64,
    /// Objective evaluations (cache hits included, as SciPy counts calls).
    pub nfev: u64,
    /// Iterations of the search.
    pub nit: u64,
    /// SciPy's status. Powell: 0 converged, 1 `maxfev` reached, 2 `maxiter` reached, 3 NaN
    /// met; L-BFGS-B: 0 converged, 1 a limit reached, 2 abnormal (e.g. the line search
    /// failed).
    pub status: i32,
    /// SciPy's message, e.g. `Optimization terminated successfully.`
    pub message: String,
    /// Powell: the final direction set, `Nc` rows of length `Nc`. Absent for L-BFGS-B.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[cfg_attr(feature = "openapi", schema(value_type = Vec<Vec<f64>>))]
    pub direc: Option<Vec<Vec<f64>>>,
    /// L-BFGS-B: the gradient of `fun` in the densities at the result, `d fun / d d_i`.
    /// Absent for Powell.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[cfg_attr(feature = "openapi", schema(value_type = Vec<f64>))]
    pub jac: Option<Vec<f64>>,
    /// L-BFGS-B: gradient evaluations (every evaluation carries one). Absent for Powell.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[cfg_attr(feature = "openapi", schema(value_type = u64))]
    pub njev: Option<u64>,
    /// A global or multi-start job's phases; absent for a single Powell search.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    // Absent, never `null`: not required, and not nullable either.
    #[cfg_attr(feature = "openapi", schema(value_type = Phases))]
    pub phases: Option<Phases>,
    /// A filter job: each band's `Theta` at the result (stop bands first, then pass bands,
    /// as the objective lists them) and whether each pass floor holds; `fun` is then `F`.
    /// Absent for a `band` job.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[cfg_attr(feature = "openapi", schema(value_type = Vec<Term>))]
    pub terms: Option<Vec<Term>>,
}

/// Which part of a search an evaluation belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum Phase {
    /// A single Powell search, or one of a multi-start job's.
    #[default]
    Powell,
    /// The global search's screen of binary layouts.
    Screen,
    /// A polish of the global search (Powell or L-BFGS-B) from one of the best layouts.
    Polish,
    /// A single L-BFGS-B search, or one of a multi-start L-BFGS-B job's.
    Lbfgsb,
}

impl Phase {
    /// Every phase.
    pub const ALL: [Phase; 4] = [Phase::Powell, Phase::Screen, Phase::Polish, Phase::Lbfgsb];

    /// The wire name, e.g. `"screen"` (also for storage).
    pub fn as_str(self) -> &'static str {
        match self {
            Phase::Powell => "powell",
            Phase::Screen => "screen",
            Phase::Polish => "polish",
            Phase::Lbfgsb => "lbfgsb",
        }
    }
}

crate::names::wire_names!(Phase, "evaluation phase");

/// `result.phases` of a global or multi-start job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Phases {
    /// The global search's screen; absent for a multi-start Powell job.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[cfg_attr(feature = "openapi", schema(value_type = ScreenSummary))]
    pub screen: Option<ScreenSummary>,
    /// Every local search (the polishes of a global job, the starts of a multi-start one),
    /// in start order.
    pub starts: Vec<StartSummary>,
}

/// What the screen of binary layouts did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ScreenSummary {
    /// Layouts evaluated.
    pub evaluations: u64,
    /// Whether that was every layout (`2^Nc <= screen_budget`).
    pub exhaustive: bool,
    /// The best layout's unknowns (each `0` or `pi`).
    pub x: Vec<f64>,
    /// Its value.
    pub fun: f64,
}

/// One local search (Powell or L-BFGS-B) of a global or multi-start job: its start and
/// SciPy's fields.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct StartSummary {
    /// `"polish"`, `"powell"` or `"lbfgsb"`.
    pub phase: Phase,
    /// Its index (the `start` of its evaluations).
    pub start: u64,
    /// Where it started.
    pub x0: Vec<f64>,
    /// Where it ended.
    pub x: Vec<f64>,
    /// Its `fun`; `null` when it failed or ended on NaN.
    #[serde(default)]
    #[cfg_attr(feature = "openapi", schema(required = true))]
    pub fun: Option<f64>,
    /// Its evaluations.
    pub nfev: u64,
    /// Its iterations.
    pub nit: u64,
    /// SciPy's status; `-1` when the search failed (see `message`).
    pub status: i32,
    /// SciPy's message, or why the search failed.
    pub message: String,
}

/// Where a running search is: `GET /v1/jobs/{id}`'s `progress`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct JobProgress {
    /// The phase running now: `"screen"`, `"polish"`, `"powell"` or `"lbfgsb"`.
    pub phase: Phase,
    /// Screen layouts evaluated so far (0 without a screen).
    pub screen_done: u64,
    /// Layouts the screen will evaluate at most (0 without a screen).
    pub screen_total: u64,
    /// Local searches (Powell or L-BFGS-B) running now.
    pub starts_running: u64,
    /// Local searches finished.
    pub starts_done: u64,
    /// Local searches in all.
    pub starts_total: u64,
}

/// A job as `GET /v1/jobs` and `GET /v1/jobs/{id}` show it (`POST /v1/jobs` answers 201 with
/// it). `GET /v1/jobs` answers a bare JSON array of these, newest first.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Job {
    /// Opaque job id.
    pub id: String,
    /// The request's name, or the id when it had none.
    pub name: String,
    /// Where the job is in its life cycle.
    pub status: JobStatus,
    /// RFC 3339 UTC creation time.
    #[cfg_attr(feature = "openapi", schema(format = DateTime))]
    pub created_at: String,
    /// RFC 3339 UTC time of the last change.
    #[cfg_attr(feature = "openapi", schema(format = DateTime))]
    pub updated_at: String,
    /// Objective evaluations so far.
    pub nfev: u64,
    /// Powell iterations so far.
    pub nit: u64,
    /// `L(X0, band)`, the homogeneous column's band energy that normalises the objective;
    /// `null` until measured.
    #[serde(default)]
    #[cfg_attr(feature = "openapi", schema(required = true))]
    pub baseline: Option<f64>,
    /// A filter job: `L(X0, b)` of each objective band (stop bands, then pass bands), the
    /// normalisers of its `Theta`s; `baseline` is the first. Absent for a `band` job.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[cfg_attr(feature = "openapi", schema(value_type = Vec<f64>))]
    pub baselines: Option<Vec<f64>>,
    /// Best point so far; `null` before the first evaluation.
    #[serde(default)]
    #[cfg_attr(feature = "openapi", schema(required = true))]
    pub best: Option<Best>,
    /// The result once the search has finished, else `null`.
    #[serde(default)]
    #[cfg_attr(feature = "openapi", schema(required = true))]
    pub result: Option<JobResult>,
    /// Why the job failed (which evaluation and what went wrong), else `null`. Added to
    /// API.md's fields so a failed job explains itself without the coordinator's log.
    #[serde(default)]
    #[cfg_attr(feature = "openapi", schema(required = true))]
    pub error: Option<String>,
    /// Where the search is, while it runs here; else `null`.
    #[serde(default)]
    #[cfg_attr(feature = "openapi", schema(required = true))]
    pub progress: Option<JobProgress>,
    /// What the job was asked: the request as stored, every default filled in (the whole
    /// experiment with derived column counts, the band, every option of its method), so a
    /// stored job says what it searched a week later. `null` only for a job whose stored
    /// request no longer parses.
    #[serde(default)]
    #[cfg_attr(feature = "openapi", schema(required = true))]
    pub request: Option<JobRequest>,
}

/// Where an evaluated value came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum EvaluationSource {
    /// Simulated by a worker for this request.
    Worker,
    /// Found in the coordinator's cache of earlier evaluations (same
    /// [`Experiment::evaluation_key`]).
    Cache,
}

/// One evaluated point of a job, as `GET /v1/jobs/{id}/evaluations` lists them (a bare JSON
/// array, in `seq` order).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct EvaluationRow {
    /// Position in the job's evaluation sequence, increasing from 0 without gaps.
    pub seq: u64,
    /// Unknowns `X`.
    pub x: Vec<f64>,
    /// Relative densities `d(X)`.
    pub densities: Vec<f64>,
    /// `L(X, band)` for the job's band (not normalised; a filter's first stop band);
    /// `null` when the simulation failed (a NaN: JSON has none).
    #[cfg_attr(feature = "openapi", schema(nullable))]
    pub band_energy: f64,
    /// A filter job: `L(X, b)` of every objective band (stop bands, then pass bands), from
    /// which `value` is computed with the job's `baselines`; absent for a `band` job.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[cfg_attr(feature = "openapi", schema(value_type = Vec<f64>))]
    pub band_energies: Option<Vec<f64>>,
    /// Normalised objective `L^ = band_energy / baseline`; `null` when not finite.
    #[cfg_attr(feature = "openapi", schema(nullable))]
    pub value: f64,
    /// `d value / d densities` (the band's `dL / dd_i` over the baseline), one entry per
    /// crystal layer; `null` when none was computed (a search that needs no gradient, a
    /// failed simulation, a row stored before gradients existed).
    #[serde(default)]
    #[cfg_attr(feature = "openapi", schema(required = true))]
    pub gradient: Option<Vec<f64>>,
    /// `"worker"` or `"cache"`.
    pub source: EvaluationSource,
    /// URL of the worker that simulated it; `null` for a cache hit.
    #[serde(default)]
    #[cfg_attr(feature = "openapi", schema(required = true))]
    pub worker: Option<String>,
    /// The worker's `elapsed_s` for a worker evaluation; 0 for a cache hit.
    pub elapsed_s: f64,
    /// RFC 3339 UTC time the value was recorded.
    #[cfg_attr(feature = "openapi", schema(format = DateTime))]
    pub created_at: String,
    /// The part of the search that asked for it.
    #[serde(default)]
    #[cfg_attr(feature = "openapi", schema(required = true))]
    pub phase: Phase,
    /// Which of the phase's searches asked (0 for the screen and a single search).
    #[serde(default)]
    #[cfg_attr(feature = "openapi", schema(required = true))]
    pub start: u64,
    /// Its position in that search's own sequence (in the screen: the layout's rank in
    /// the screen's deterministic order). `seq` is the order rows were stored, which
    /// concurrent searches interleave by timing; `(phase, start, step)` does not depend on
    /// it.
    #[serde(default)]
    #[cfg_attr(feature = "openapi", schema(required = true))]
    pub step: u64,
}

/// Query of `GET /v1/jobs/{id}/evaluations?after=SEQ&limit=N`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
#[cfg_attr(
    feature = "openapi",
    derive(utoipa::IntoParams),
    into_params(parameter_in = Query)
)]
pub struct EvaluationsQuery {
    /// Only rows with `seq > after`; omitted means from the first row.
    pub after: Option<u64>,
    /// At most this many rows (at most 10 000); omitted means the server's default page
    /// size.
    #[cfg_attr(feature = "openapi", param(maximum = 10000))]
    pub limit: Option<u32>,
}

/// Query of `GET /v1/jobs?status=&name=&limit=&cursor=` and `GET /v1/campaigns?...`:
/// newest first, one page; the next page's cursor comes in the response header
/// `x-next-cursor` (absent on the last page).
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
#[cfg_attr(
    feature = "openapi",
    derive(utoipa::IntoParams),
    into_params(parameter_in = Query)
)]
pub struct ListQuery {
    /// Only this status (a job's: `queued`, `running`, `succeeded`, `failed`,
    /// `cancelled`; a campaign's: `running`, `succeeded`, `failed`).
    pub status: Option<String>,
    /// Only names containing this text (case-sensitive).
    pub name: Option<String>,
    /// At most this many (default 100, at most 1000).
    #[cfg_attr(feature = "openapi", param(minimum = 1, maximum = 1000))]
    pub limit: Option<u32>,
    /// The `x-next-cursor` of the previous page (empty: the first page).
    pub cursor: Option<String>,
}

/// `GET /v1/jobs/{id}/best`: the job's best point so far with its five stripe energies and
/// its row of Θ (`L(X, Γk) / L(X0, Γk)`, `X0` the homogeneous column), from the stored
/// simulations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct BestView {
    /// Its normalised value δ.
    pub fun: f64,
    /// Its unknowns.
    pub x: Vec<f64>,
    /// Its densities.
    pub densities: Vec<f64>,
    /// `L(X, Γ1..Γ5)`; `null` where not stored or not finite.
    pub stripes: Vec<Option<f64>>,
    /// `Θ_k = L(X, Γk) / L(X0, Γk)`; `null` where either is missing.
    pub theta: Vec<Option<f64>>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn band() -> serde_json::Value {
        json!({"omega": [0.0, 2.0], "mu_over_pi": [0.6, 0.8]})
    }

    #[test]
    fn api_md_job_request_parses() {
        let r: JobRequest = serde_json::from_value(json!({
            "name": "run-04", "experiment": {}, "band": band(),
            "optimizer": {"method": "powell", "xtol": 1e-4, "ftol": 1e-4, "maxiter": null,
                          "maxfev": null, "x0": null}
        }))
        .expect("parse");
        assert_eq!(r.name.as_deref(), Some("run-04"));
        assert_eq!(r.experiment, Experiment::default());
        assert_eq!(r.band.map(|b| b.mu_over_pi), Some([0.6, 0.8]));
        assert_eq!(r.objective, None);
        assert_eq!(
            r.optimizer,
            OptimizerOptions {
                xtol: Some(1e-4),
                ftol: Some(1e-4),
                ..OptimizerOptions::default()
            }
        );
    }

    #[test]
    fn job_request_defaults() {
        let r: JobRequest = serde_json::from_value(json!({"band": band()})).expect("parse");
        assert_eq!(r.name, None);
        assert_eq!(r.experiment, Experiment::default());
        let o = r.optimizer;
        assert_eq!(o.method, OptimizerMethod::Powell);
        // Unset: the method's defaults, which the coordinator writes into the stored request.
        assert_eq!((o.xtol, o.ftol), (None, None));
        assert_eq!((o.maxiter, o.maxfev), (None, None));
        assert_eq!((o.x0, o.direc), (None, None));

        // Neither `band` nor `objective` parses (the coordinator then refuses it, naming
        // both); a filter's omitted fields take SPEC's defaults.
        let r: JobRequest = serde_json::from_value(json!({"name": "x"})).expect("parse");
        assert_eq!((r.band, r.objective), (None, None));
        let r: JobRequest =
            serde_json::from_value(json!({"objective": {"stop": [band()]}})).expect("parse");
        let o = r.objective.expect("objective");
        assert_eq!(o.stop.len(), 1);
        assert!(o.pass.is_empty());
        assert_eq!(o.pass_at_least.to_bits(), DEFAULT_PASS_AT_LEAST.to_bits());
        for (v, what) in [
            (
                json!({"objective": {"pass": [band()]}}),
                "missing field `stop`",
            ),
            (
                json!({"objective": {"stop": [band()], "floor": 0.5}}),
                "unknown field `floor`",
            ),
            (json!({"objective": [[band()]]}), "an object"),
        ] {
            let err = serde_json::from_value::<JobRequest>(v)
                .expect_err("refused")
                .to_string();
            assert!(err.contains(what), "{err}");
        }
    }

    #[test]
    fn band_request_serialises_without_objective() {
        // A `band` job's stored form is what it was before filters existed.
        let r: JobRequest = serde_json::from_value(json!({"band": band()})).expect("parse");
        let v = serde_json::to_value(&r).expect("serialize");
        assert!(v.get("objective").is_none(), "{v}");
        let t = Term {
            band: r.band.expect("band"),
            goal: Goal::Pass,
            theta: Some(0.4),
            floor_holds: Some(false),
        };
        assert_eq!(
            serde_json::to_value(&t).expect("serialize"),
            json!({"band": band(), "goal": "pass", "theta": 0.4, "floor_holds": false})
        );
    }

    #[test]
    fn optimizer_options_parse() {
        let o: OptimizerOptions = serde_json::from_value(json!({
            "method": "Powell", "maxiter": 3, "maxfev": 100, "x0": [1.0, 2.0],
            "direc": [[1.0, 0.0], [0.0, 1.0]]
        }))
        .expect("parse");
        assert_eq!(o.maxiter, Some(3));
        assert_eq!(o.maxfev, Some(100));
        assert_eq!(o.x0, Some(vec![1.0, 2.0]));
        assert_eq!(o.direc, Some(vec![vec![1.0, 0.0], vec![0.0, 1.0]]));
        assert_eq!(
            serde_json::to_value(OptimizerMethod::Powell).expect("serialize"),
            json!("powell")
        );
    }

    #[test]
    fn job_request_rejects_unknown_and_wrong_fields() {
        for (v, name) in [
            (json!({"band": band(), "nmae": "x"}), "nmae"),
            (json!({"band": band(), "optimizer": {"tol": 1e-3}}), "tol"),
            (
                json!({"band": band(), "experiment": {"pulse": {"amp": 1}}}),
                "amp",
            ),
            (
                json!({"band": {"omega": [0, 2], "mu_over_pi": [0, 1], "x": 1}}),
                "x",
            ),
        ] {
            let err = serde_json::from_value::<JobRequest>(v)
                .expect_err("unknown")
                .to_string();
            assert!(err.contains(&format!("unknown field `{name}`")), "{err}");
        }
        for v in [
            json!({"band": band(), "optimizer": {"method": "nelder-mead"}}),
            json!({"band": band(), "optimizer": {"maxiter": -1}}),
            json!({"band": band(), "optimizer": {"maxfev": 1.5}}),
            json!({"band": band(), "optimizer": {"x0": [[1.0]]}}),
            json!({"band": band(), "name": 4}),
        ] {
            assert!(
                serde_json::from_value::<JobRequest>(v.clone()).is_err(),
                "{v}"
            );
        }
    }

    #[test]
    fn job_request_round_trip() {
        let r = JobRequest {
            name: Some("run-04".into()),
            experiment: Experiment::default(),
            band: Some(Band {
                omega: [0.0, 2.0],
                mu_over_pi: [0.2, 0.4],
            }),
            objective: None,
            optimizer: OptimizerOptions {
                maxfev: Some(500),
                x0: Some(vec![1.5; 8]),
                ..OptimizerOptions::default()
            },
        };
        let s = serde_json::to_string(&r).expect("serialize");
        assert_eq!(serde_json::from_str::<JobRequest>(&s).expect("parse"), r);
    }

    #[test]
    fn job_view_shape_and_round_trip() {
        let j: Job = serde_json::from_value(json!({
            "id": "j1", "name": "run-04", "status": "running",
            "created_at": "2024-05-01T12:00:00Z", "updated_at": "2024-05-01T12:03:00Z",
            "nfev": 143, "nit": 3, "baseline": 1.23e-9,
            "best": {"fun": 0.21, "x": [1.0], "densities": [1.0]},
            "result": null
        }))
        .expect("parse");
        assert_eq!(j.status, JobStatus::Running);
        assert_eq!(j.best.as_ref().map(|b| b.fun), Some(0.21));
        let back: Job =
            serde_json::from_str(&serde_json::to_string(&j).expect("serialize")).expect("parse");
        assert_eq!(back, j);

        let finished = Job {
            status: JobStatus::Succeeded,
            result: Some(JobResult {
                x: vec![0.1, 0.2],
                densities: vec![0.41, 0.42],
                fun: 0.039,
                nfev: 300,
                nit: 4,
                status: 0,
                message: "Optimization terminated successfully.".into(),
                direc: Some(vec![vec![1.0, 0.0], vec![0.0, 1.0]]),
                jac: None,
                njev: None,
                phases: None,
                terms: None,
            }),
            ..j
        };
        let v = serde_json::to_value(&finished).expect("serialize");
        assert_eq!(v["status"], "succeeded");
        for k in [
            "x",
            "densities",
            "fun",
            "nfev",
            "nit",
            "status",
            "message",
            "direc",
        ] {
            assert!(v["result"].get(k).is_some(), "result.{k}");
        }
        for k in ["jac", "njev", "phases", "terms"] {
            assert!(v["result"].get(k).is_none(), "result.{k}");
        }
        assert_eq!(
            serde_json::from_value::<Job>(v).expect("parse"),
            finished.clone()
        );

        // An L-BFGS-B result: jac and njev instead of direc.
        let lbfgsb = JobResult {
            direc: None,
            jac: Some(vec![-1.5e-3, 0.0]),
            njev: Some(300),
            message: "CONVERGENCE: RELATIVE REDUCTION OF F <= FACTR*EPSMCH".into(),
            ..finished.result.clone().expect("result")
        };
        let v = serde_json::to_value(&lbfgsb).expect("serialize");
        assert!(v.get("direc").is_none(), "{v}");
        assert_eq!(v["njev"], 300);
        assert_eq!(v["jac"], json!([-1.5e-3, 0.0]));
        assert_eq!(
            serde_json::from_value::<JobResult>(v).expect("parse"),
            lbfgsb
        );
        // A result stored before `densities` existed still reads.
        let mut old = serde_json::to_value(&finished.result).expect("serialize");
        old.as_object_mut().expect("object").remove("densities");
        let old: JobResult = serde_json::from_value(old).expect("parse");
        assert!(old.densities.is_empty());
    }

    #[test]
    fn lbfgsb_options_parse_and_round_trip() {
        let o: OptimizerOptions = serde_json::from_value(json!({
            "method": "lbfgsb", "maxcor": 5, "ftol": 1e-12, "gtol": 1e-7, "maxls": 30,
            "maxiter": 100, "maxfun": 200, "starts": 2, "seed": 4
        }))
        .expect("parse");
        assert_eq!(o.method, OptimizerMethod::Lbfgsb);
        assert_eq!(
            (o.maxcor, o.ftol, o.gtol, o.maxls, o.maxiter, o.maxfun),
            (
                Some(5),
                Some(1e-12),
                Some(1e-7),
                Some(30),
                Some(100),
                Some(200)
            )
        );
        let s = serde_json::to_string(&o).expect("serialize");
        assert_eq!(
            serde_json::from_str::<OptimizerOptions>(&s).expect("parse"),
            o
        );
        // SciPy's spelling of the method, and a global job's polish method.
        let scipy: OptimizerOptions =
            serde_json::from_value(json!({"method": "L-BFGS-B"})).expect("scipy");
        assert_eq!(scipy.method, OptimizerMethod::Lbfgsb);
        assert_eq!(
            serde_json::to_value(OptimizerMethod::Lbfgsb).expect("json"),
            json!("lbfgsb")
        );
        let g: OptimizerOptions =
            serde_json::from_value(json!({"method": "global", "polish_method": "lbfgsb"}))
                .expect("global");
        assert_eq!(g.polish_method, Some(PolishMethod::Lbfgsb));
        for bad in [
            json!({"polish_method": "nelder-mead"}),
            json!({"maxcor": -1}),
            json!({"maxls": 1.5}),
            json!({"gtol": "small"}),
            json!({"maxfun": []}),
        ] {
            assert!(
                serde_json::from_value::<OptimizerOptions>(bad.clone()).is_err(),
                "{bad}"
            );
        }
        // Options a request does not set are not written.
        let v = serde_json::to_value(OptimizerOptions::default()).expect("json");
        for k in [
            "polish_method",
            "maxcor",
            "gtol",
            "maxls",
            "maxfun",
            "xtol",
            "ftol",
        ] {
            assert!(v.get(k).is_none(), "{k}");
        }
    }

    #[test]
    fn global_and_multi_start_options() {
        let o: OptimizerOptions = serde_json::from_value(json!({
            "method": "global", "screen_budget": 512, "polish": 2, "seed": 9
        }))
        .expect("parse");
        assert_eq!(o.method, OptimizerMethod::Global);
        assert_eq!(
            (o.screen_budget, o.polish, o.seed),
            (Some(512), Some(2), Some(9))
        );
        let count: OptimizerOptions = serde_json::from_value(json!({"starts": 3})).expect("count");
        assert_eq!(count.starts, Some(Starts::Count(3)));
        let list: OptimizerOptions =
            serde_json::from_value(json!({"starts": [[0.0, 1.0], [2.0, 3.0]]})).expect("list");
        assert_eq!(
            list.starts,
            Some(Starts::Points(vec![vec![0.0, 1.0], vec![2.0, 3.0]]))
        );
        for bad in [
            json!({"starts": -1}),
            json!({"starts": "many"}),
            json!({"starts": [1.0, 2.0]}),
            json!({"method": "cma-es"}),
            json!({"polish": -2}),
            json!({"screen": 4}),
        ] {
            assert!(
                serde_json::from_value::<OptimizerOptions>(bad.clone()).is_err(),
                "{bad}"
            );
        }
        // A plain Powell request serialises as before these options existed (stored
        // canonical requests keep matching).
        let v = serde_json::to_value(OptimizerOptions::default()).expect("json");
        for k in ["starts", "screen_budget", "polish", "seed"] {
            assert!(v.get(k).is_none(), "{k}");
        }
        assert_eq!(
            serde_json::to_value(OptimizerMethod::Global).expect("json"),
            json!("global")
        );
        for p in Phase::ALL {
            assert_eq!(p.as_str().parse::<Phase>().expect("parse"), p);
            assert_eq!(serde_json::to_value(p).expect("json"), json!(p.as_str()));
        }
        assert_eq!("lbfgsb".parse::<Phase>().ok(), Some(Phase::Lbfgsb));
    }

    #[test]
    fn statuses() {
        for s in JobStatus::ALL {
            let v = serde_json::to_value(s).expect("serialize");
            assert_eq!(v, json!(s.as_str()));
            assert_eq!(s.as_str().parse::<JobStatus>().expect("parse"), s);
            assert_eq!(s.to_string(), s.as_str());
        }
        assert!("Running".parse::<JobStatus>().is_err());
        assert!(!JobStatus::Queued.is_terminal());
        assert!(!JobStatus::Running.is_terminal());
        assert!(JobStatus::Succeeded.is_terminal());
        assert!(JobStatus::Failed.is_terminal());
        assert!(JobStatus::Cancelled.is_terminal());
    }

    #[test]
    fn evaluation_row_round_trip() {
        let rows = vec![
            EvaluationRow {
                seq: 0,
                x: vec![std::f64::consts::FRAC_PI_2; 2],
                densities: vec![1.0; 2],
                band_energy: 1.23e-9,
                band_energies: None,
                value: 1.0,
                gradient: Some(vec![-2.5e-3, 0.0]),
                source: EvaluationSource::Worker,
                worker: Some("http://127.0.0.1:7001".into()),
                elapsed_s: 0.08,
                created_at: "2024-05-01T12:00:00Z".into(),
                phase: Phase::Powell,
                start: 0,
                step: 0,
            },
            EvaluationRow {
                seq: 1,
                x: vec![0.0; 2],
                densities: vec![0.4; 2],
                band_energy: 2.0e-10,
                band_energies: Some(vec![2.0e-10, 3.0e-10]),
                value: 0.16,
                gradient: None,
                source: EvaluationSource::Cache,
                worker: None,
                elapsed_s: 0.0,
                created_at: "2024-05-01T12:00:01.250Z".into(),
                phase: Phase::Screen,
                start: 0,
                step: 5,
            },
        ];
        let v = serde_json::to_value(&rows).expect("serialize");
        assert_eq!(v[0]["source"], "worker");
        assert_eq!(v[1]["source"], "cache");
        assert_eq!(v[1]["worker"], serde_json::Value::Null);
        // No gradient is written as null, never left out.
        assert_eq!(v[1]["gradient"], serde_json::Value::Null);
        assert_eq!(v[0]["gradient"], json!([-2.5e-3, 0.0]));
        assert_eq!(
            serde_json::from_value::<Vec<EvaluationRow>>(v).expect("parse"),
            rows
        );
    }

    #[test]
    fn evaluations_query() {
        let q: EvaluationsQuery =
            serde_json::from_value(json!({"after": 10, "limit": 50})).expect("parse");
        assert_eq!((q.after, q.limit), (Some(10), Some(50)));
        let q: EvaluationsQuery = serde_json::from_value(json!({})).expect("parse");
        assert_eq!(q, EvaluationsQuery::default());
        assert!(serde_json::from_value::<EvaluationsQuery>(json!({"offset": 1})).is_err());
    }
}
