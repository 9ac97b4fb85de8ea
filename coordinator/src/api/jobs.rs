//! The job routes that read as a job runs (issue 15): lists filtered and paged, live events,
//! the rows as CSV, the best point with its stripes and Θ, and its spectrum.
//!
//! Events (`GET /v1/jobs/{id}/events`, `text/event-stream`): on connect one `status` event
//! (the job as `GET /v1/jobs/{id}` shows it), then an `evaluation` event for every stored row
//! after `Last-Event-ID` (every row without the header), its `id` the row's `seq`; then,
//! live, each row as its commit lands and a `status` event whenever the status changes.
//! Status events carry no id, so a reconnect's `Last-Event-ID` is always the last row seen.
//! The stream follows the store's commit notifications ([`crate::store::Store::changes`]):
//! a row is sent as soon as it is committed, never before. It ends when the client goes
//! away or the server stops.

use std::convert::Infallible;
use std::sync::Arc;

use axum::body::{Body, Bytes};
use axum::extract::{Path, State};
use axum::http::{header, HeaderMap, HeaderValue};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::Json;
use futures_util::stream::{self, Stream};
use futures_util::StreamExt;
use proto::JobStatus;
use tokio::sync::{broadcast, mpsc};

use super::ApiQuery;
use crate::app::App;
use crate::error::{Error, Result};
use crate::report::csv;
use crate::spec::{stripes, JobSpec};
use crate::store::{JobFilter, Store, MAX_PAGE};

/// Default page of `GET /v1/jobs` and `GET /v1/campaigns`.
pub const DEFAULT_LIST: u32 = 100;

/// Largest page of `GET /v1/jobs` and `GET /v1/campaigns`.
pub const MAX_LIST: u32 = 1000;

/// The header carrying the next page's cursor.
pub const NEXT_CURSOR: &str = "x-next-cursor";

/// Rows per page while an events stream or a CSV catches up.
const CATCH_UP: u32 = 1000;

/// The `limit` of a list query, checked.
pub(super) fn list_limit(q: &proto::ListQuery) -> Result<u32> {
    let limit = q.limit.unwrap_or(DEFAULT_LIST);
    if limit == 0 || limit > MAX_LIST {
        return Err(Error::InvalidRequest(format!(
            "limit: must be 1 to {MAX_LIST}, got {limit}"
        )));
    }
    Ok(limit)
}

/// A page read with one item more than `limit` (whether a next page exists), cut to
/// `limit`, and the next page's cursor: the id of its last item.
pub(super) fn page_of<T>(
    mut items: Vec<T>,
    limit: u32,
    id: impl Fn(&T) -> String,
) -> (Vec<T>, Option<String>) {
    let more = items.len() > limit as usize;
    items.truncate(limit as usize);
    let next = if more { items.last().map(id) } else { None };
    (items, next)
}

/// The `status` of a list query, one of `names`, parsed by `parse`.
pub(super) fn list_status<T>(
    q: &proto::ListQuery,
    names: &[&str],
    parse: impl Fn(&str) -> Option<T>,
) -> Result<Option<T>> {
    q.status
        .as_deref()
        .filter(|s| !s.is_empty())
        .map(|s| {
            parse(s).ok_or_else(|| {
                Error::InvalidRequest(format!(
                    "status: must be one of {}, got {s:?}",
                    names.join(", ")
                ))
            })
        })
        .transpose()
}

/// The cursor of a list query; an empty one (`cursor=`) is none: the first page.
pub(super) fn cursor(q: &proto::ListQuery) -> Option<&str> {
    q.cursor.as_deref().filter(|c| !c.is_empty())
}

/// A cursor naming no `what` of this store.
pub(super) fn bad_cursor(what: &str, cursor: &str) -> Error {
    Error::InvalidRequest(format!(
        "cursor: no {what} {cursor:?} (a cursor is the {NEXT_CURSOR} of a previous page)"
    ))
}

/// `body` with the next page's cursor, if there is a next page.
pub(super) fn with_cursor(body: Response, next: Option<&str>) -> Response {
    let mut resp = body;
    if let Some(value) = next.and_then(|n| HeaderValue::from_str(n).ok()) {
        resp.headers_mut().insert(NEXT_CURSOR, value);
    }
    resp
}

/// Jobs, newest first, filtered and paged.
#[utoipa::path(get, path = "/v1/jobs", tag = "jobs",
    params(proto::ListQuery),
    responses(
        (status = 200, description = "One page of jobs, newest first", body = Vec<proto::Job>,
            headers(("x-next-cursor" = String, description = "The next page's cursor; absent on the last page"))),
        (status = 400, description = "Unknown status, bad limit or cursor, unknown parameter", body = proto::ErrorBody),
    ))]
pub(super) async fn list_jobs(
    State(app): State<App>,
    ApiQuery(q): ApiQuery<proto::ListQuery>,
) -> Result<Response> {
    let names: Vec<&str> = JobStatus::ALL.iter().map(|s| s.as_str()).collect();
    let status = list_status(&q, &names, |s| s.parse::<JobStatus>().ok())?;
    let limit = list_limit(&q)?;
    if let Some(c) = cursor(&q) {
        if app.store().job(c).await?.is_none() {
            return Err(bad_cursor("job", c));
        }
    }
    let page = app
        .jobs()
        .page(&JobFilter {
            status,
            name: q.name.as_deref(),
            after: cursor(&q),
            limit: limit + 1,
        })
        .await?;
    let (page, next) = page_of(page, limit, |j| j.id.clone());
    Ok(with_cursor(Json(page).into_response(), next.as_deref()))
}

/// One frame of the event stream as OpenAPI describes it: its `event` name, its `data`
/// (the JSON text of a `Job` for `status`, of an `EvaluationRow` for `evaluation`) and, on
/// an evaluation, its `id` (the row's `seq`, what `Last-Event-ID` takes back). Documentation
/// only: the stream is written by `job_events`.
#[derive(utoipa::ToSchema)]
#[allow(dead_code)]
pub(crate) struct EventFrame {
    /// `status` or `evaluation`.
    #[schema(pattern = "^(status|evaluation)$")]
    event: String,
    /// The JSON text of the `Job` or the `EvaluationRow`.
    data: String,
    /// The evaluation's `seq` (evaluation events only).
    id: Option<String>,
}

/// The job's live events (module docs).
#[utoipa::path(get, path = "/v1/jobs/{id}/events", tag = "jobs",
    params(
        ("id" = String, Path, description = "Job id"),
        ("Last-Event-ID" = Option<u64>, Header, nullable = false, maximum = 9223372036854775807_u64, description = "The last evaluation event seen (its `id`, a seq): continue after it"),
    ),
    responses(
        (status = 200, description = "`text/event-stream`: `status` and `evaluation` events", content_type = "text/event-stream", body = EventFrame),
        (status = 400, description = "A Last-Event-ID that is not a row's seq", body = proto::ErrorBody),
        (status = 404, description = "No such job", body = proto::ErrorBody),
    ))]
pub(super) async fn job_events(
    State(app): State<App>,
    Path(id): Path<String>,
    headers: HeaderMap,
) -> Result<Sse<impl Stream<Item = std::result::Result<Event, Infallible>>>> {
    app.store().existing_job(&id).await?;
    let after = match headers.get("last-event-id") {
        None => None,
        Some(v) => Some(
            v.to_str()
                .ok()
                .and_then(|s| s.trim().parse::<u64>().ok())
                // A seq is an SQLite integer: at most i64::MAX, as `after` of the JSON pages.
                .filter(|&seq| i64::try_from(seq).is_ok())
                .ok_or_else(|| {
                    Error::InvalidRequest(format!(
                        "Last-Event-ID: must be an evaluation event's id (a seq, 0 to {}), \
                         got {v:?}",
                        i64::MAX
                    ))
                })?,
        ),
    };
    // Subscribed before the first read: a commit between the read and the wait is seen.
    let changes = app.store().changes();
    let (tx, rx) = mpsc::channel::<Event>(64);
    tokio::spawn(follow(app, id, after, changes, tx));
    let events = stream::unfold(rx, |mut rx| async move {
        rx.recv().await.map(|e| (Ok::<_, Infallible>(e), rx))
    });
    Ok(Sse::new(events).keep_alive(KeepAlive::default()))
}

/// Sends job `id`'s events into `tx` until the client or the server goes away.
async fn follow(
    app: App,
    id: String,
    mut after: Option<u64>,
    mut changes: broadcast::Receiver<Arc<str>>,
    tx: mpsc::Sender<Event>,
) {
    let mut stopping = app.stopping();
    let mut status = None;
    let mut first = true;
    loop {
        if first && send_status(&app, &id, &mut status, &tx).await.is_err() {
            return;
        }
        if send_rows(app.store(), &id, &mut after, &tx).await.is_err() {
            return;
        }
        if !first && send_status(&app, &id, &mut status, &tx).await.is_err() {
            return;
        }
        first = false;
        // This job's next change, or the end.
        loop {
            tokio::select! {
                _ = tx.closed() => return,
                _ = stopping.changed() => return,
                change = changes.recv() => match change {
                    Ok(job) if *job == *id => break,
                    Ok(_) => {}
                    Err(broadcast::error::RecvError::Lagged(_)) => break,
                    Err(broadcast::error::RecvError::Closed) => return,
                },
            }
        }
    }
}

/// Why a stream stopped sending: the client left, or the store failed (logged).
struct Stop;

async fn send_rows(
    store: &Store,
    id: &str,
    after: &mut Option<u64>,
    tx: &mpsc::Sender<Event>,
) -> std::result::Result<(), Stop> {
    loop {
        let page = store.evaluations(id, *after, CATCH_UP).await.map_err(|e| {
            tracing::warn!(job = id, error = %e, "events: cannot read rows");
            Stop
        })?;
        let n = page.len();
        for row in page {
            let data = serde_json::to_string(&row).map_err(|_| Stop)?;
            let event = Event::default()
                .event("evaluation")
                .id(row.seq.to_string())
                .data(data);
            tx.send(event).await.map_err(|_| Stop)?;
            *after = Some(row.seq);
        }
        if n < CATCH_UP as usize {
            return Ok(());
        }
    }
}

async fn send_status(
    app: &App,
    id: &str,
    last: &mut Option<JobStatus>,
    tx: &mpsc::Sender<Event>,
) -> std::result::Result<(), Stop> {
    let job = match app.store().job(id).await {
        Ok(Some(job)) => job,
        Ok(None) => return Err(Stop),
        Err(e) => {
            tracing::warn!(job = id, error = %e, "events: cannot read the job");
            return Err(Stop);
        }
    };
    if *last == Some(job.status) {
        return Ok(());
    }
    let view = app.jobs().view(&job).await.map_err(|_| Stop)?;
    let data = serde_json::to_string(&view).map_err(|_| Stop)?;
    tx.send(Event::default().event("status").data(data))
        .await
        .map_err(|_| Stop)?;
    *last = Some(job.status);
    Ok(())
}

/// Every evaluation of the job as CSV, streamed page by page (never all in memory).
#[utoipa::path(get, path = "/v1/jobs/{id}/evaluations.csv", tag = "jobs",
    params(("id" = String, Path, description = "Job id")),
    responses(
        (status = 200, description = "`text/csv`: a header, then one line per row in seq order: `seq,source,worker,elapsed_s,band_energy,value,x0..,d0..,created_at,phase,start,step,L_Gamma_1..L_Gamma_5,g0..` (`g_i`: the row's gradient, d value / d d_i, empty when none was computed), and for a filter job `L_stop0..,L_pass0..` (the row's `band_energies`, stop bands then pass bands, exact)", content_type = "text/csv", body = String),
        (status = 404, description = "No such job", body = proto::ErrorBody),
    ))]
pub(super) async fn evaluations_csv(
    State(app): State<App>,
    Path(id): Path<String>,
) -> Result<Response> {
    let job = app.store().existing_job(&id).await?;
    let spec = JobSpec::from_stored(&job.spec)?;
    let columns = csv::Columns::of(&spec, true);
    let store = app.store().clone();
    let head = Bytes::from(columns.header());
    let rows = stream::unfold(Some(None), move |after: Option<Option<u64>>| {
        let store = store.clone();
        let id = id.clone();
        async move {
            let after = after?;
            match store.evaluations_with_bands(&id, after, CATCH_UP).await {
                Ok(page) if page.is_empty() => None,
                Ok(page) => {
                    let last = page.last().map(|(r, _)| r.seq);
                    let more = page.len() == CATCH_UP as usize;
                    let mut text = String::new();
                    for (row, bands) in &page {
                        columns.write_row(&mut text, row, bands);
                    }
                    Some((
                        Ok::<_, std::io::Error>(Bytes::from(text)),
                        more.then_some(last),
                    ))
                }
                Err(e) => {
                    tracing::warn!(job = %id, error = %e, "evaluations.csv cut short");
                    Some((Err(std::io::Error::other(e.to_string())), None))
                }
            }
        }
    });
    let body = stream::once(async move { Ok::<_, std::io::Error>(head) }).chain(rows);
    Ok((
        [
            (header::CONTENT_TYPE, "text/csv; charset=utf-8"),
            (
                header::CONTENT_DISPOSITION,
                "attachment; filename=\"evaluations.csv\"",
            ),
        ],
        Body::from_stream(body),
    )
        .into_response())
}

/// The job's best point so far with its five stripe energies and its row of Θ.
#[utoipa::path(get, path = "/v1/jobs/{id}/best", tag = "jobs",
    params(("id" = String, Path, description = "Job id")),
    responses(
        (status = 200, description = "The best point", body = proto::BestView),
        (status = 404, description = "No such job, or no finite value yet", body = proto::ErrorBody),
    ))]
pub(super) async fn job_best(
    State(app): State<App>,
    Path(id): Path<String>,
) -> Result<Json<proto::BestView>> {
    let (spec, best) = best_of(&app, &id).await?;
    let store = app.store();
    let point = store.simulation(&spec.fingerprint, &best.densities).await?;
    let homogeneous = vec![1.0; spec.dimension];
    let base = store.simulation(&spec.fingerprint, &homogeneous).await?;
    let mut view = proto::BestView {
        fun: best.fun,
        x: best.x,
        densities: best.densities,
        stripes: Vec::with_capacity(5),
        theta: Vec::with_capacity(5),
    };
    for band in &stripes() {
        let l = point.as_ref().and_then(|s| s.energy(band));
        let l0 = base.as_ref().and_then(|s| s.energy(band));
        view.stripes.push(l.filter(|v| v.is_finite()));
        view.theta.push(match (l, l0) {
            (Some(a), Some(b)) if (a / b).is_finite() => Some(a / b),
            _ => None,
        });
    }
    Ok(Json(view))
}

/// Which point `GET /v1/jobs/{id}/spectrum` draws.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, serde::Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum SpectrumPoint {
    /// The job's best point.
    #[default]
    Best,
    /// The homogeneous column (every relative density 1.0), the reference of the job's
    /// `delta`.
    Homogeneous,
}

/// Query of `GET /v1/jobs/{id}/spectrum`.
#[derive(Debug, Default, serde::Deserialize, utoipa::IntoParams)]
#[serde(default, deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct SpectrumQuery {
    /// `best` (default): the best point's spectrum; `homogeneous`: the homogeneous
    /// column's (all relative densities 1.0), the reference the job's `delta` divides by.
    #[param(inline)]
    pub point: SpectrumPoint,
}

/// The forward spectrum of the job's best point, or of the homogeneous column
/// (`?point=homogeneous`), asked of the pool the first time and kept (the report's
/// `spectrum.png` reads the same stored answers).
#[utoipa::path(get, path = "/v1/jobs/{id}/spectrum", tag = "jobs",
    params(("id" = String, Path, description = "Job id"), SpectrumQuery),
    responses(
        (status = 200, description = "The forward spectrum of the point asked", body = proto::SpectrumGrid),
        (status = 400, description = "Bad query", body = proto::ErrorBody),
        (status = 404, description = "No such job, or no finite value yet", body = proto::ErrorBody),
        (status = 503, description = "No worker answered", body = proto::ErrorBody),
    ))]
pub(super) async fn job_spectrum(
    State(app): State<App>,
    Path(id): Path<String>,
    ApiQuery(q): ApiQuery<SpectrumQuery>,
) -> Result<Json<proto::SpectrumGrid>> {
    let (spec, best) = best_of(&app, &id).await?;
    let (densities, what) = match q.point {
        SpectrumPoint::Best => (best.densities, "best point"),
        SpectrumPoint::Homogeneous => (spec.homogeneous(), "homogeneous column"),
    };
    let answer =
        crate::report::best_spectrum(app.store(), Some(app.pool()), &id, &spec, &densities)
            .await?
            .and_then(|a| a.spectrum)
            .ok_or_else(|| {
                Error::Unavailable(format!(
                    "no worker answered for the spectrum of job {id}'s {what}"
                ))
            })?;
    Ok(Json(answer))
}

async fn best_of(app: &App, id: &str) -> Result<(JobSpec, proto::Best)> {
    let job = app.store().existing_job(id).await?;
    let spec = JobSpec::from_stored(&job.spec)?;
    let best = app
        .store()
        .evaluation_summary(id)
        .await?
        .best
        .ok_or_else(|| Error::NotFound(format!("job {id} has no finite value yet")))?;
    Ok((spec, best))
}

/// The largest page [`MAX_PAGE`] is what the catch-up reads at most at once.
const _: () = assert!(CATCH_UP <= MAX_PAGE);
