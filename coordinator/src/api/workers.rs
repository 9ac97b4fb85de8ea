//! The worker routes: the pool, registration (with its own credential) and removal.

use axum::extract::{Path, State};
use axum::Json;

use super::{ApiJson, ApiQuery};
use crate::app::App;
use crate::error::{Error, Result};
use crate::pool::admission::Refusal;
use crate::pool::normalise_url;

/// The worker pool.
#[utoipa::path(get, path = "/v1/workers", tag = "workers",
    responses((status = 200, description = "Workers", body = Vec<proto::WorkerView>)))]
pub(super) async fn list_workers(State(app): State<App>) -> Json<Vec<proto::WorkerView>> {
    Json(app.pool().views())
}

/// Register a worker, or renew its registration (the heartbeat).
///
/// The rules (`pool::admission`), in order:
/// - `url` normalises (400 naming `url`), `slots` is 1 to `MAX_SLOTS` (400 naming `slots`);
/// - a static worker (`--worker`) is never changed by a registration (409 naming `url`);
/// - the host is resolved and every address checked: link-local, multicast, unspecified
///   and broadcast are refused always, others must fall in `--register-allow` (400 naming
///   `url`);
/// - the coordinator asks the URL `GET /v1/info` with the bearer derived for it: a URL that
///   does not answer as a worker is not registered (400 naming `url`: the caller named an
///   address that is no worker we can reach); a claim above the worker's own `slots` is 409
///   naming `slots`, and the pool takes the worker's own number, never the claim;
/// - identity: a registered worker is its URL with the worker's own `version`, `slots` and
///   `cores` as it answered when it joined; while it is in the pool, a registration whose
///   `/v1/info` answers otherwise is 409 naming `url` (another worker at that address)
///   until the entry expires or is removed.
///
/// So re-registering a real worker's URL with 64 slots neither takes it over nor inflates
/// it: the pool never sends a worker more than it says it serves.
#[utoipa::path(post, path = "/v1/workers", tag = "workers",
    request_body = proto::WorkerRegistration,
    responses(
        (status = 200, description = "The worker as the pool sees it", body = proto::WorkerView),
        (status = 400, description = "Bad url or slots, an address outside the allowed ranges, or a URL that does not answer GET /v1/info", body = proto::ErrorBody),
        (status = 409, description = "A static worker, a claim above the worker's own slots, or another worker registered at that URL", body = proto::ErrorBody),
    ))]
pub(super) async fn register_worker(
    State(app): State<App>,
    ApiJson(reg): ApiJson<proto::WorkerRegistration>,
) -> Result<Json<proto::WorkerView>> {
    let url = normalise_url(&reg.url).map_err(|e| Error::InvalidRequest(format!("url: {e}")))?;
    if reg.slots == 0 || reg.slots > crate::pool::MAX_SLOTS {
        return Err(Error::InvalidRequest(format!(
            "slots: must be 1 to {}, got {}",
            crate::pool::MAX_SLOTS,
            reg.slots
        )));
    }
    if app.pool().is_static(&url) {
        return Err(Error::Conflict(format!(
            "url: {url} is a static worker (--worker); a registration does not change it"
        )));
    }
    let refused = |r: Refusal| match r {
        Refusal::Invalid(m) => Error::InvalidRequest(m),
        Refusal::Conflict(m) => Error::Conflict(m),
    };
    app.admission().check_address(&url).await.map_err(refused)?;
    let in_pool = app.pool().is_registered(&url);
    let identity = app
        .admission()
        .identify(app.pool(), &url, reg.slots, in_pool)
        .await
        .map_err(refused)?;
    let initial = if app.config().pool.trust_registered {
        proto::Trust::Trusted
    } else {
        proto::Trust::Untrusted
    };
    let stored = app
        .store()
        .upsert_worker(&url, identity.slots, false, initial)
        .await?;
    app.pool().add(&url, identity.slots, false);
    // A worker the store knows keeps its trust: a quarantined one stays quarantined.
    app.pool().restore(&stored);
    app.pool()
        .views()
        .into_iter()
        .find(|w| w.url == url)
        .map(Json)
        .ok_or_else(|| Error::Internal("registered worker vanished".to_owned()))
}

/// Query of `DELETE /v1/workers/{url}`.
#[derive(Debug, Default, serde::Deserialize, utoipa::IntoParams)]
#[serde(default, deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct RemoveQuery {
    /// Also undo everything the worker produced: drop every cached simulation it
    /// contributed to (and its spectra), send its fixed evaluations back to pending, and
    /// roll every job that used any of them back to before its first such row, to resume
    /// by itself.
    pub purge: bool,
}

/// Remove a worker (its URL percent-encoded as the path segment): out of the pool at once
/// (evaluations in flight finish) and out of the store; a static worker comes back at the
/// next start, a registered one at its next heartbeat unless it stops.
#[utoipa::path(delete, path = "/v1/workers/{url}", tag = "workers",
    params(("url" = String, Path, description = "The worker's URL, percent-encoded"), RemoveQuery),
    responses(
        (status = 200, description = "Removed", body = proto::WorkerRemoval),
        (status = 400, description = "Bad query", body = proto::ErrorBody),
        (status = 404, description = "No such worker", body = proto::ErrorBody),
    ))]
pub(super) async fn remove_worker(
    State(app): State<App>,
    Path(url): Path<String>,
    ApiQuery(q): ApiQuery<RemoveQuery>,
) -> Result<Json<proto::WorkerRemoval>> {
    let url = url.trim_end_matches('/').to_owned();
    let in_pool = if q.purge {
        app.pool().purge(&url)
    } else {
        app.pool().remove(&url)
    };
    let (stored, with_rows) = app.store().remove_worker(&url).await?;
    if !in_pool && !stored {
        return Err(Error::NotFound(format!("no worker {url}")));
    }
    let (purged, jobs) = if q.purge {
        app.undo_worker(&url).await?
    } else {
        (0, with_rows)
    };
    tracing::info!(%url, purge = q.purge, purged, "worker removed");
    Ok(Json(proto::WorkerRemoval {
        url,
        purged_simulations: purged,
        jobs,
    }))
}
