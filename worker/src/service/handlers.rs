//! The route handlers: `POST /v1/evaluate`, `GET /v1/info`, `GET /healthz`, `GET /metrics`
//! and the fallbacks.

use std::sync::Arc;
use std::time::Instant;

use axum::extract::State;
use axum::http::{header, HeaderMap, HeaderValue};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::Serialize;
use tracing::{field, Instrument};

use super::cache::{Lookup, Lru};
use super::error::ApiError;
use super::json::ApiJson;
use super::metrics::Reply;
use super::AppState;
use crate::wire::{self, EvaluationInput};
use physics::dem::PreparedColumn;
use physics::evaluation::{self, PreparedExperiment};
use physics::experiment::ColumnShape;
use physics::Error;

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
        ApiError::Busy { .. } => Reply::Busy,
        ApiError::Internal(_) => Reply::Internal,
        ApiError::Worker(Error::Invalid { .. })
        | ApiError::Json { .. }
        | ApiError::BodyTimeout { .. }
        | ApiError::Unauthorized
        | ApiError::NotFound
        | ApiError::MethodNotAllowed => Reply::Invalid,
    }
}

/// `POST /v1/evaluate`.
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
    check_particles(&input.experiment.column, state.config().max_particles)?;
    let slot = state.slots().try_acquire().ok_or(ApiError::Busy {
        slots: state.config().slots,
    })?;
    let in_flight = state.metrics().in_flight();
    let span = tracing::Span::current();
    // The permit, the pool and the in-flight count move into the blocking task: if the
    // client goes away and this future is dropped, the slot stays taken until the simulation
    // (which cannot be cancelled) ends.
    let job = tokio::task::spawn_blocking(move || {
        let _in_flight = in_flight;
        // The pool's thread is not this one: enter the span there.
        let result = slot
            .install(|| span.in_scope(|| compute(&state, &request.experiment, &input, started)));
        state.metrics().duration(started.elapsed());
        result
    });
    job.await
        .map_err(|e| ApiError::Internal(format!("evaluation task: {e}")))?
}

/// The particle cap, checked before any work: `4 K^2 N` in exact arithmetic.
fn check_particles(c: &ColumnShape, max: usize) -> Result<(), Error> {
    let particles = 4u128 * (c.k as u128) * (c.k as u128) * (c.n as u128);
    if particles > max as u128 {
        return Err(Error::TooLarge {
            field: "column".into(),
            rule: format!(
                "4 K^2 N = {particles} particles, over this worker's cap of {max} (max_particles)"
            ),
        });
    }
    Ok(())
}

/// The step cap, checked on the plan before simulating.
fn check_steps(steps: usize, max: usize) -> Result<(), Error> {
    if steps > max {
        return Err(Error::TooLarge {
            field: "steps".into(),
            rule: format!(
                "the experiment needs {steps} time steps, over this worker's cap of {max} \
                 (max_steps); a shorter column (column.n), a narrower density_range or a \
                 larger time_step_safety needs fewer"
            ),
        });
    }
    Ok(())
}

/// The blocking part, inside a slot's pool: prepared column and plan from the cache (or
/// made), then the simulation.
fn compute(
    state: &AppState,
    wire_experiment: &proto::Experiment,
    input: &EvaluationInput,
    started: Instant,
) -> Result<proto::EvaluationResponse, ApiError> {
    let exp = &input.experiment;
    let metrics = state.metrics();
    let mut planned_with_column = false;
    let (entry, column_lookup) =
        state
            .columns()
            .get_or_try_insert(&wire_experiment.column_fingerprint(), || {
                let t = Instant::now();
                let column = Arc::new(evaluation::prepare_column(exp)?);
                let prep = PreparedExperiment::with_column(exp, column.clone())?;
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
    let (prep, plan_lookup) = entry.plans.get_or_try_insert(&input.fingerprint, || {
        Ok((
            PreparedExperiment::with_column(exp, entry.column.clone())?,
            1,
        ))
    })?;
    metrics.plan_lookup(plan_lookup.reused() && !planned_with_column);
    tracing::debug!(
        column_cache = ?column_lookup,
        plan_cache = ?if planned_with_column { Lookup::Miss } else { plan_lookup },
        "prepared"
    );
    check_steps(prep.plan.steps, state.config().max_steps)?;
    metrics.simulation();
    let ev = evaluation::evaluate(&prep, &input.densities, &input.bands)?;
    if let Some((i, e)) = ev
        .band_energy
        .iter()
        .enumerate()
        .find(|(_, e)| !e.is_finite())
    {
        return Err(Error::Simulation(format!("band_energy[{i}] is {e}")).into());
    }
    Ok(wire::response(
        input,
        &prep,
        &ev,
        started.elapsed().as_secs_f64(),
    ))
}

/// Body of `GET /v1/info`: `proto::WorkerInfo` and more (clients ignore fields they do not
/// know).
#[derive(Serialize)]
struct Info {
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
    max_body_bytes: usize,
    cache_bytes: usize,
    /// Whether `/v1/*` needs a bearer token.
    auth: bool,
}

/// `GET /v1/info`.
pub(crate) async fn info(State(state): State<AppState>) -> Json<impl Serialize> {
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
        max_body_bytes: c.max_body_bytes,
        cache_bytes: c.cache_bytes,
        auth: c.token.is_some(),
    })
}

/// `GET /healthz`: 200 whenever the server answers (a worker has no dependency that could
/// make it unable to evaluate).
pub(crate) async fn healthz() -> Json<serde_json::Value> {
    Json(serde_json::json!({"status": "ok"}))
}

/// `GET /metrics`.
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
    fn caps() {
        let c = ColumnShape {
            k: 2,
            n: 8,
            buffer: 1,
            crystal: 2,
            detector: 3,
        };
        assert!(check_particles(&c, 128).is_ok());
        let e = check_particles(&c, 127).expect_err("over");
        assert_eq!(e.field(), Some("column"));
        assert!(e.to_string().contains("cap of 127"), "{e}");
        // No overflow for the largest wire values.
        let huge = ColumnShape {
            k: u32::MAX as usize,
            n: u32::MAX as usize,
            ..c
        };
        assert!(check_particles(&huge, usize::MAX).is_err());
        assert!(check_steps(10, 10).is_ok());
        assert_eq!(
            check_steps(11, 10).expect_err("over").field(),
            Some("steps")
        );
    }
}
