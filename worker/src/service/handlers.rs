//! The route handlers: `POST /v1/evaluate`, `GET /v1/info`, `GET /healthz`, `GET /metrics`
//! and the fallbacks.

use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::extract::State;
use axum::http::{header, HeaderMap, HeaderValue};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::Serialize;
use tracing::{field, Instrument};

use super::cache::{Lookup, Lru};
use super::error::ApiError;
use super::json::ApiJson;
use super::metrics::{Metrics, Reply};
use super::AppState;
use crate::wire::{self, EvaluationInput};
use physics::cost::{self, Cost};
use physics::dem::PreparedColumn;
use physics::evaluation::{self, PreparedExperiment};
use physics::{Cancel, Error};

/// Plans kept per cached column (one per experiment sharing the column; a plan is a few
/// hundred bytes, so they are counted, not weighed).
const PLANS_PER_COLUMN: usize = 16;

/// A cached prepared column and the plans of the experiments run on it. Evicting the column
/// evicts its plans.
pub(crate) struct ColumnEntry {
    column: Arc<PreparedColumn>,
    plans: Lru<PreparedExperiment>,
}

/// The request id of an evaluation: the caller's `x-request-id` when it is short and
/// printable, else a fresh UUID.
fn request_id(headers: &HeaderMap) -> String {
    headers
        .get("x-request-id")
        .and_then(|v| v.to_str().ok())
        .filter(|v| !v.is_empty() && v.len() <= 128 && v.bytes().all(|b| b.is_ascii_graphic()))
        .map(str::to_owned)
        .unwrap_or_else(|| uuid::Uuid::new_v4().to_string())
}

fn outcome(e: &ApiError) -> Reply {
    match e {
        ApiError::Worker(Error::TooLarge { .. }) => Reply::TooLarge,
        ApiError::Worker(Error::Simulation(_)) => Reply::SimulationFailed,
        ApiError::Worker(Error::Cancelled(_)) => Reply::Cancelled,
        ApiError::Deadline { .. } => Reply::DeadlineExceeded,
        ApiError::Busy { .. } => Reply::Busy,
        ApiError::Internal(_) => Reply::Internal,
        ApiError::Worker(Error::Invalid { .. })
        | ApiError::Json { .. }
        | ApiError::UnsupportedMediaType(_)
        | ApiError::Unauthorized
        | ApiError::NotFound
        | ApiError::MethodNotAllowed => Reply::Invalid,
    }
}

/// How long the handler waits, after cancelling an evaluation at its deadline, for it to
/// stop (it checks its token every 64 steps: milliseconds), so that the 504 leaves with the
/// slot already free.
const STOP_GRACE: Duration = Duration::from_secs(5);

/// Cancels an evaluation's token when dropped while armed. The handler's future is dropped
/// when the client goes away (axum drops a request's future with its connection), and with
/// it this guard: the simulation on the blocking thread then stops within a fraction of a
/// second and frees its slot.
struct CancelOnDrop {
    cancel: Cancel,
    metrics: Arc<Metrics>,
    span: tracing::Span,
    armed: bool,
}

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        if self.armed {
            self.cancel.cancel();
            // No answer will be sent: count and log it here.
            self.metrics.outcome(Reply::Cancelled);
            let _entered = self.span.enter();
            tracing::info!("client went away: evaluation cancelled");
        }
    }
}

/// `POST /v1/evaluate`.
#[utoipa::path(post, path = "/v1/evaluate", tag = "evaluate",
    request_body = proto::EvaluationRequest,
    responses(
        (status = 200, description = "One energy per band, in request order (and the spectrum grid when asked)", body = proto::EvaluationResponse),
        (status = 400, description = "Malformed JSON, unknown field, invalid experiment (invalid_experiment), densities or bands (invalid_request); the message names the field and the rule", body = proto::ErrorBody),
        (status = 408, description = "The body did not arrive within the body deadline (timeout)", body = proto::ErrorBody),
        (status = 413, description = "Body over --max-body-bytes, or the evaluation's cost over a cap (--max-particles, --max-steps, --max-work, --max-memory-mb): too_large naming the field that made it large", body = proto::ErrorBody),
        (status = 415, description = "Not sent as application/json", body = proto::ErrorBody),
        (status = 500, description = "The simulation went unstable (simulation_failed)", body = proto::ErrorBody),
        (status = 503, description = "Every slot busy (unavailable, Retry-After), or stopped at shutdown (cancelled)", body = proto::ErrorBody),
        (status = 504, description = "Stopped at the worker's deadline --max-eval-s (deadline_exceeded)", body = proto::ErrorBody),
    ))]
pub(crate) async fn evaluate(
    State(state): State<AppState>,
    headers: HeaderMap,
    body: Result<ApiJson<proto::EvaluationRequest>, ApiError>,
) -> Response {
    let started = Instant::now();
    let id = request_id(&headers);
    let span = tracing::info_span!(
        "evaluate",
        request_id = %id,
        fingerprint = field::Empty,
        elapsed_s = field::Empty,
    );
    let result = run_evaluation(state.clone(), body, started)
        .instrument(span.clone())
        .await;
    let elapsed = started.elapsed();
    span.record("elapsed_s", elapsed.as_secs_f64());
    let _entered = span.enter();
    let mut response = match result {
        Ok(r) => {
            state.metrics().outcome(Reply::Ok);
            tracing::info!(steps = r.steps, particles = r.particles, "evaluated");
            Json(r).into_response()
        }
        Err(e) => {
            let o = outcome(&e);
            state.metrics().outcome(o);
            if e.status().is_server_error() && o != Reply::Busy {
                tracing::error!(status = e.status().as_u16(), error = %e, "evaluation failed");
            } else {
                tracing::info!(status = e.status().as_u16(), error = %e, "rejected");
            }
            e.into_response()
        }
    };
    if let Ok(v) = HeaderValue::from_str(&id) {
        response.headers_mut().insert("x-request-id", v);
    }
    response
}

async fn run_evaluation(
    state: AppState,
    body: Result<ApiJson<proto::EvaluationRequest>, ApiError>,
    started: Instant,
) -> Result<proto::EvaluationResponse, ApiError> {
    let ApiJson(request) = body?;
    let input = EvaluationInput::try_from(&request)?;
    tracing::Span::current().record("fingerprint", input.fingerprint.as_str());
    // The cost before any work, against the caps: microseconds, no slot needed. With the
    // gradient, its re-run and reverse passes (one per band) count too.
    let caps = state.config().caps();
    let cost = if input.gradient {
        cost::check_gradient(&input.experiment, &caps, input.bands.len())?
    } else {
        cost::check(&input.experiment, &caps)?
    };
    tracing::debug!(
        work = cost.work,
        steps = cost.steps,
        memory_bytes = cost.memory_bytes,
        "cost bound"
    );
    let slot = state.slots().try_acquire().ok_or(ApiError::Busy {
        slots: state.config().slots,
    })?;
    let in_flight = state.metrics().in_flight();
    let span = tracing::Span::current();
    let cancel = state.evaluation_token();
    // Dropped with this future when the client goes away: cancels the evaluation.
    let mut guard = CancelOnDrop {
        cancel: cancel.clone(),
        metrics: state.metrics().clone(),
        span: span.clone(),
        armed: true,
    };
    let max_eval = state.config().max_eval;
    // The permit, the pool and the in-flight count move into the blocking task, and are
    // released when it returns: when it is done, or within a fraction of a second of its
    // token being cancelled (deadline, client gone, shutdown).
    let mut job = tokio::task::spawn_blocking({
        let cancel = cancel.clone();
        move || {
            let _in_flight = in_flight;
            // The pool's thread is not this one: enter the span there.
            let result = slot.install(|| {
                span.in_scope(|| compute(&state, &request.experiment, &input, started, &cancel))
            });
            state.metrics().duration(started.elapsed());
            result
        }
    });
    let joined = match tokio::time::timeout(max_eval, &mut job).await {
        Ok(joined) => joined,
        Err(_) => {
            cancel.cancel();
            let seconds = max_eval.as_secs_f64();
            tracing::warn!(
                max_eval_s = seconds,
                "deadline passed: evaluation cancelled"
            );
            match tokio::time::timeout(STOP_GRACE, &mut job).await {
                Ok(Ok(Err(ApiError::Worker(Error::Cancelled(stopped))))) => {
                    guard.armed = false;
                    return Err(ApiError::Deadline { seconds, stopped });
                }
                // It finished (or failed otherwise) as the deadline passed.
                Ok(joined) => joined,
                Err(_) => {
                    guard.armed = false;
                    return Err(ApiError::Deadline {
                        seconds,
                        stopped: format!(
                            "it had not stopped {} s later; its slot stays busy until it does",
                            STOP_GRACE.as_secs()
                        ),
                    });
                }
            }
        }
    };
    guard.armed = false;
    joined.map_err(|e| ApiError::Internal(format!("evaluation task: {e}")))?
}

/// The blocking part, inside a slot's pool: prepared column and plan from the cache (or
/// made), then the simulation.
fn compute(
    state: &AppState,
    wire_experiment: &proto::Experiment,
    input: &EvaluationInput,
    started: Instant,
    cancel: &Cancel,
) -> Result<proto::EvaluationResponse, ApiError> {
    let exp = &input.experiment;
    let metrics = state.metrics();
    let mut planned_with_column = false;
    let (entry, column_lookup) =
        state
            .columns()
            .get_or_try_insert(&wire_experiment.column_fingerprint(), cancel, || {
                let t = Instant::now();
                let column = Arc::new(evaluation::prepare_column_cancellable(exp, cancel)?);
                let prep =
                    PreparedExperiment::with_column_cancellable(exp, column.clone(), cancel)?;
                let cost = prep.size_bytes();
                let plans = Lru::new(PLANS_PER_COLUMN);
                plans.insert(&input.fingerprint, Arc::new(prep), 1);
                planned_with_column = true;
                tracing::info!(
                    prepare_s = t.elapsed().as_secs_f64(),
                    bytes = cost,
                    "prepared column"
                );
                Ok((ColumnEntry { column, plans }, cost))
            })?;
    metrics.column_lookup(column_lookup.reused());
    let (prep, plan_lookup) = entry
        .plans
        .get_or_try_insert(&input.fingerprint, cancel, || {
            Ok((
                PreparedExperiment::with_column_cancellable(exp, entry.column.clone(), cancel)?,
                1,
            ))
        })?;
    metrics.plan_lookup(plan_lookup.reused() && !planned_with_column);
    tracing::debug!(
        column_cache = ?column_lookup,
        plan_cache = ?if planned_with_column { Lookup::Miss } else { plan_lookup },
        "prepared"
    );
    // The plan's exact counts against the caps (the bound checked before was larger).
    Cost::of_prepared(&prep).check(exp, &state.config().caps())?;
    metrics.simulation();
    let ev = wire::evaluate_input(&prep, input, cancel)?;
    wire::check_finite(&ev, input)?;
    Ok(wire::response(
        input,
        &prep,
        &ev,
        started.elapsed().as_secs_f64(),
    ))
}

/// Body of `GET /v1/info`: `proto::WorkerInfo` and more (clients ignore fields they do not
/// know).
#[derive(Serialize, utoipa::ToSchema)]
pub(crate) struct Info {
    #[serde(flatten)]
    info: proto::WorkerInfo,
    /// `proto::FINGERPRINT_VERSION`: fingerprints from this worker mean the same experiments
    /// as a coordinator's with the same tag.
    fingerprint_version: &'static str,
    /// `proto::fingerprint::COLUMN_FINGERPRINT_VERSION`, the prepared-column cache key.
    column_fingerprint_version: &'static str,
    threads_per_slot: usize,
    max_particles: usize,
    max_steps: usize,
    max_work: u64,
    max_memory_bytes: u64,
    max_eval_s: f64,
    max_body_bytes: usize,
    cache_bytes: usize,
    /// Whether `/v1/*` needs a bearer token.
    auth: bool,
}

/// `GET /v1/info`.
#[utoipa::path(get, path = "/v1/info", tag = "evaluate",
    responses((status = 200, description = "Version, slots, cores and caps", body = Info)))]
pub(crate) async fn info(State(state): State<AppState>) -> Json<Info> {
    let c = state.config();
    let to_u32 = |v: usize| u32::try_from(v).unwrap_or(u32::MAX);
    Json(Info {
        info: proto::WorkerInfo {
            version: env!("CARGO_PKG_VERSION").to_owned(),
            slots: to_u32(c.slots),
            cores: to_u32(state.cores()),
        },
        fingerprint_version: proto::FINGERPRINT_VERSION,
        column_fingerprint_version: proto::fingerprint::COLUMN_FINGERPRINT_VERSION,
        threads_per_slot: state.threads_per_slot(),
        max_particles: c.max_particles,
        max_steps: c.max_steps,
        max_work: c.max_work,
        max_memory_bytes: c.max_memory_bytes,
        max_eval_s: c.max_eval.as_secs_f64(),
        max_body_bytes: c.max_body_bytes,
        cache_bytes: c.cache_bytes,
        auth: c.token.is_some(),
    })
}

/// `GET /healthz`: 200 whenever the server answers (a worker has no dependency that could
/// make it unable to evaluate).
#[utoipa::path(get, path = "/healthz", tag = "service",
    responses((status = 200, description = "Up")))]
pub(crate) async fn healthz() -> Json<serde_json::Value> {
    Json(serde_json::json!({"status": "ok"}))
}

/// `GET /metrics`: Prometheus text.
#[utoipa::path(get, path = "/metrics", tag = "service",
    responses((status = 200, description = "Prometheus text", content_type = "text/plain")))]
pub(crate) async fn metrics(State(state): State<AppState>) -> impl IntoResponse {
    (
        [(
            header::CONTENT_TYPE,
            HeaderValue::from_static("text/plain; version=0.0.4; charset=utf-8"),
        )],
        state.render_metrics(),
    )
}

/// Unknown routes.
pub(crate) async fn not_found() -> ApiError {
    ApiError::NotFound
}

/// Known routes, wrong method.
pub(crate) async fn method_not_allowed() -> ApiError {
    ApiError::MethodNotAllowed
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outcomes_of_stopped_evaluations() {
        assert_eq!(
            outcome(&ApiError::Deadline {
                seconds: 1.0,
                stopped: String::new()
            }),
            Reply::DeadlineExceeded
        );
        assert_eq!(
            outcome(&ApiError::Worker(Error::Cancelled(String::new()))),
            Reply::Cancelled
        );
        let e = ApiError::Deadline {
            seconds: 1.5,
            stopped: "cancelled: pulse stopped at sample 9".into(),
        };
        assert_eq!(e.status().as_u16(), 504);
        assert_eq!(e.body().error.code, "deadline_exceeded");
        assert_eq!(
            e.body().error.message,
            "evaluation: stopped at this worker's limit of 1.5 s per evaluation (max_eval_s); \
             cancelled: pulse stopped at sample 9"
        );
        let e = ApiError::Worker(Error::Cancelled("x".into()));
        assert_eq!(e.status().as_u16(), 503);
        assert_eq!(e.body().error.code, "cancelled");
    }
}
