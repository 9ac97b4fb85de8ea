//! The worker service (API.md "Worker", issue 4): stateless evaluations over HTTP.
//!
//! [`router`] builds the axum app from an [`AppState`]; [`run`] serves it on a listener the
//! caller bound, until the caller's shutdown future resolves. `worker serve` (the command
//! line) and the coordinator's in-process workers both go through [`run`]; tests bind
//! `127.0.0.1:0`.
//!
//! # Endpoints and statuses
//!
//! | route | status | code | when |
//! |---|---|---|---|
//! | `POST /v1/evaluate` | 200 | | the evaluation response |
//! | | 400 | `invalid_request` | malformed JSON, a wrong type, an unknown or missing field (the message starts with the field's path, e.g. `experiment.column.K`); densities (count, range, finiteness) or bands invalid |
//! | | 400 | `invalid_experiment` | the experiment breaks a rule (`column: buffer + crystal + detector must be n - 2 ...`) |
//! | | 401 | `unauthorized` | a token is configured and the request lacks `Authorization: Bearer <token>` |
//! | | 408 | `invalid_request` | the body took longer than 30 s to arrive |
//! | | 413 | `too_large` | body over `max_body_bytes` (field `body`); the evaluation's cost (below) over a cap: `4 K^2 N` over `max_particles`, time steps over `max_steps`, contacts x steps over `max_work`, peak bytes over `max_memory_bytes`, naming the field that made it large (`column.k`, `column.n`, `pulse.frequency_ratio`, `time_step_safety`, ...) and the cap |
//! | | 500 | `simulation_failed` | the simulation went unstable or did not converge |
//! | | 500 | `internal` | our fault; the body says nothing more, the log has the cause |
//! | | 503 | `unavailable` | every slot busy; `Retry-After: 1` |
//! | | 503 | `cancelled` | the evaluation was stopped because the worker shut down (or, never seen by anyone, because its client went away) |
//! | | 504 | `deadline_exceeded` | the evaluation ran past `max_eval_s` and was stopped; its slot is free when the answer leaves |
//! | `GET /v1/info` | 200 | | `proto::WorkerInfo` (`version`, `slots`, `cores`) plus `fingerprint_version`, `column_fingerprint_version`, `threads_per_slot`, the caps and `auth` |
//! | | 401 | `unauthorized` | as above |
//! | `GET /healthz` | 200 | | `{"status": "ok"}`; never needs a token (probes) |
//! | `GET /metrics` | 200 | | Prometheus text; never needs a token (scrapers; counts only) |
//! | `GET /openapi.json` | 200 | | this API as OpenAPI 3.1 (`openapi`); never needs a token |
//! | anything else | 404 / 405 | `not_found` / `invalid_request` | |
//!
//! Invalid values get 400, not 422: `proto::codes::INVALID_REQUEST` says 422 is not used, and
//! [`crate::wire::http_status`] stays the one mapping of library errors to statuses. A
//! failed simulation is 500 although the densities caused it: they were inside the admissible
//! range, so a valid request met a limitation of ours.
//!
//! # Slots and back-pressure
//!
//! The worker runs at most `slots` evaluations at once, each inside its own rayon pool of
//! `threads_per_slot` threads, entered from `spawn_blocking`: no simulation, preparation or
//! plan runs on an async thread. A request beyond the slots is **not queued**: it gets 503
//! `unavailable` with `Retry-After: 1` at once, so the caller (the coordinator) decides
//! whether to wait or go elsewhere, and a flood cannot pile up unbounded blocking work.
//! The check comes after parsing and validation (a bad request gets its 4xx even when the
//! worker is busy) and before any preparation. Results are bit-identical whatever
//! `threads_per_slot` is (the library's reductions have a fixed order).
//!
//! # Bounded work
//!
//! Before a request takes a slot its cost is worked out from the experiment alone
//! (`physics::cost`: simulated contacts x time steps, from above, and peak memory) and
//! checked against the caps ([`ServiceConfig::caps`]), so a request that would run for hours
//! gets its 413 in microseconds; once the column is prepared and the run planned the plan's
//! exact counts are checked again before the pulse. The validation before that refuses
//! physics outside the model's range (400, e.g. an equilibrium overlap per radius outside
//! `physics::experiment::OVERLAP_PER_RADIUS`) and sizes that overflow.
//!
//! Each evaluation carries a `physics::Cancel` token that preparation, the time-step
//! estimate and the pulse check as they go (every 64 steps at most). The handler cancels it
//! when the evaluation passes `max_eval` (504) and when its own future is dropped, which is
//! what axum does when the client disconnects; a worker shutting down cancels whatever is
//! still running when its shutdown timeout ends. Either way the simulation stops within a
//! fraction of a second and the slot is free again. A request waiting for another's
//! preparation of the same column (single flight) waits under its own token, and takes
//! over the preparation if the one preparing is cancelled.
//!
//! # Prepared cache
//!
//! Prepared columns are cached in memory, keyed by `proto::Experiment::column_fingerprint`
//! (column, material, confining stress), in an LRU bounded by `cache_bytes` as charged by
//! `PreparedExperiment::size_bytes`; each column keeps the plans (time step, scales) of the
//! last 16 experiments run on it, keyed by `proto::Experiment::fingerprint`. So a search
//! prepares and plans once, and each further point costs one simulation. Concurrent
//! requests for a column being prepared wait for that preparation instead of repeating it
//! (single flight); they count as cache hits. A failed preparation is not cached. There is
//! no durable state: a restarted worker is as good as new.
//!
//! # Access
//!
//! With [`ServiceConfig::token`] set, `/v1/*` needs `Authorization: Bearer B` where `B` is
//! the bearer derived from the token for a URL this worker serves
//! (`net::credential::derived_bearer`: what the coordinator presents to that URL), or the
//! token itself (operator tools; the coordinator never sends it). The URLs served are
//! `advertise_url`, every `public_urls` entry and `scheme://ADDR` of the bound address when
//! it is not unspecified ([`served_urls`]). The command line takes the token from
//! `--token-file` or `PCO_WORKER_TOKEN` and refuses a non-loopback listen address without
//! one unless `--insecure`. `/healthz` and `/metrics` stay open.
//!
//! # Shutdown and logs
//!
//! When the shutdown future resolves, the server stops accepting connections, closes idle
//! ones, and waits for in-flight evaluations up to `shutdown_timeout`; then it cancels those
//! still running (they stop within a fraction of a second) and [`run`] returns `Ok`. Each evaluation logs inside a `tracing` span `evaluate` with `request_id` (the
//! caller's `x-request-id` or a fresh UUID, echoed in the response header), `fingerprint`
//! and `elapsed_s`.
//!
//! Invariant: the service holds no durable state and touches no file.

mod auth;
mod cache;
mod error;
mod handlers;
mod json;
mod metrics;
pub mod openapi;
mod register;
mod signal;
mod slots;

pub use auth::bearer_matches;
pub use signal::shutdown_signal;

use std::future::Future;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use axum::extract::DefaultBodyLimit;
use axum::routing::{get, post};
use axum::{Extension, Router};

pub use error::ApiError;
pub use json::{ApiJson, BodyCap};

use cache::Lru;
use handlers::ColumnEntry;
use metrics::{Gauges, Metrics};
use physics::cost::Caps;
use physics::Cancel;
use slots::Slots;

/// Default cap on the spheres of one evaluation, `4 K^2 N` (about 190 MB prepared). The
/// coordinator refuses jobs above it at submission, so they fail early with a 413.
pub const DEFAULT_MAX_PARTICLES: usize = 100_000;

/// Default cap on the planned time steps of one pulse (the default experiment plans 3,440,
/// the paper's longest column, fig6's N = 200, 12,620).
pub const DEFAULT_MAX_STEPS: u64 = 5_000_000;

/// Default cap on the work of one pulse, simulated contacts x time steps: 1e10, some 4 to 13
/// minutes at the 25-80 ns a contact-step takes on one core of the development machine, so
/// about what [`DEFAULT_MAX_EVAL`] lets run. The paper's largest campaign (fig6, N = 200 on
/// the reduced cell) costs 3.0e7 (estimate 5.5e7), the default column on the full cell 3.7e7.
pub const DEFAULT_MAX_WORK: u64 = 10_000_000_000;

/// Default cap on the peak memory of one evaluation, 2 GiB (on top of the prepared cache):
/// the recording and its spectrum grow as `N^2` (fig6: about 20 MB).
pub const DEFAULT_MAX_MEMORY_BYTES: u64 = 2 << 30;

/// Default deadline of one evaluation, 600 s: 30 s under the coordinator's `eval_timeout`,
/// so that the caller hears `deadline_exceeded` rather than timing out itself.
pub const DEFAULT_MAX_EVAL: Duration = Duration::from_secs(600);

/// How a worker serves: slots, threads, access, caps, cache, shutdown and registration.
/// Its `Debug` form hides the token.
#[derive(Clone, PartialEq)]
pub struct ServiceConfig {
    /// Evaluations run at once (default 1); beyond them, 503.
    pub slots: usize,
    /// Threads of each slot's rayon pool (default: all cores / `slots`, at least 1).
    pub threads_per_slot: Option<usize>,
    /// Bearer token required on `/v1/*` (default none: open).
    pub token: Option<String>,
    /// Request body cap, bytes (default 1 MiB); 413 beyond.
    pub max_body_bytes: usize,
    /// Particle cap `4 K^2 N` (default 100 000, about 190 MB prepared); 413 beyond.
    pub max_particles: usize,
    /// Cap on planned time steps (default 5 000 000; the default experiment plans 3 440);
    /// 413 beyond.
    pub max_steps: usize,
    /// Cap on simulated contacts x time steps of one pulse (default 1e10,
    /// [`DEFAULT_MAX_WORK`]); 413 beyond.
    pub max_work: u64,
    /// Cap on the peak bytes of one evaluation (default 2 GiB); 413 beyond.
    pub max_memory_bytes: u64,
    /// Deadline of one evaluation from the moment it takes its slot (default 600 s); past it
    /// the evaluation is stopped and answered 504.
    pub max_eval: Duration,
    /// Byte bound of the prepared-column cache (default 512 MiB).
    pub cache_bytes: usize,
    /// How long shutdown waits for in-flight evaluations (default 60 s).
    pub shutdown_timeout: Duration,
    /// Coordinator base URL to register with (`POST {url}/v1/workers`), default none.
    pub coordinator: Option<String>,
    /// URL to register as (default `http://` + the bound address); the bearer derived for
    /// it opens `/v1/*`.
    pub advertise_url: Option<String>,
    /// Further URLs this worker is reached at (a proxy, NAT, a name the operator gives the
    /// coordinator with `--worker`): the bearer derived for each opens `/v1/*`.
    pub public_urls: Vec<String>,
    /// Registration heartbeat period (default 5 s).
    pub heartbeat: Duration,
    /// TLS certificate chain and key, PEM (`--tls-cert`, `--tls-key`): serve `https`.
    pub tls: Option<(PathBuf, PathBuf)>,
    /// Extra CA the registration client trusts (`--ca-cert`), for a coordinator on `https`
    /// with a private certificate.
    pub ca_cert: Option<PathBuf>,
}

impl Default for ServiceConfig {
    fn default() -> Self {
        ServiceConfig {
            slots: 1,
            threads_per_slot: None,
            token: None,
            max_body_bytes: 1 << 20,
            max_particles: DEFAULT_MAX_PARTICLES,
            max_steps: DEFAULT_MAX_STEPS as usize,
            max_work: DEFAULT_MAX_WORK,
            max_memory_bytes: DEFAULT_MAX_MEMORY_BYTES,
            max_eval: DEFAULT_MAX_EVAL,
            cache_bytes: 512 << 20,
            shutdown_timeout: Duration::from_secs(60),
            coordinator: None,
            advertise_url: None,
            public_urls: Vec::new(),
            heartbeat: Duration::from_secs(5),
            tls: None,
            ca_cert: None,
        }
    }
}

impl ServiceConfig {
    /// The caps an evaluation's cost is checked against (`physics::cost`). A coordinator can
    /// check jobs at submission against `ServiceConfig::default().caps()`.
    pub fn caps(&self) -> Caps {
        let u = |v: usize| u64::try_from(v).unwrap_or(u64::MAX);
        Caps {
            particles: u(self.max_particles),
            steps: u(self.max_steps),
            work: self.max_work,
            memory_bytes: self.max_memory_bytes,
        }
    }
}

impl std::fmt::Debug for ServiceConfig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ServiceConfig")
            .field("slots", &self.slots)
            .field("threads_per_slot", &self.threads_per_slot)
            .field("token", &self.token.as_ref().map(|_| "<redacted>"))
            .field("max_body_bytes", &self.max_body_bytes)
            .field("max_particles", &self.max_particles)
            .field("max_steps", &self.max_steps)
            .field("max_work", &self.max_work)
            .field("max_memory_bytes", &self.max_memory_bytes)
            .field("max_eval", &self.max_eval)
            .field("cache_bytes", &self.cache_bytes)
            .field("shutdown_timeout", &self.shutdown_timeout)
            .field("coordinator", &self.coordinator)
            .field("advertise_url", &self.advertise_url)
            .field("public_urls", &self.public_urls)
            .field("heartbeat", &self.heartbeat)
            .field("tls", &self.tls)
            .field("ca_cert", &self.ca_cert)
            .finish()
    }
}

struct Shared {
    config: ServiceConfig,
    /// What opens `/v1/*` (none without a token: open).
    doors: Option<net::credential::Doors>,
    cores: usize,
    threads_per_slot: usize,
    slots: Slots,
    columns: Lru<ColumnEntry>,
    metrics: Arc<Metrics>,
    /// The parent of every evaluation's token: cancelled when the shutdown timeout ends.
    stopping: Cancel,
}

/// Everything the handlers share: configuration, slots, the prepared cache and the metrics.
/// Cheap to clone.
#[derive(Clone)]
pub struct AppState(Arc<Shared>);

fn invalid_config(msg: String) -> std::io::Error {
    std::io::Error::new(std::io::ErrorKind::InvalidInput, msg)
}

impl AppState {
    /// Builds the slots' thread pools and an empty cache. Fails on zero slots or threads, or
    /// if a pool cannot be built. The doors are those of `advertise_url` and `public_urls`
    /// (and the raw token); [`run`] adds the bound address.
    pub fn new(config: ServiceConfig) -> std::io::Result<AppState> {
        let urls = served_urls(&config, None);
        AppState::serving(config, &urls)
    }

    /// As [`AppState::new`], with the doors of `urls` (and of the raw token).
    fn serving(config: ServiceConfig, urls: &[String]) -> std::io::Result<AppState> {
        let doors = match &config.token {
            None => None,
            Some(t) => Some(
                net::credential::Doors::new(t, urls, true)
                    .map_err(|e| invalid_config(format!("worker URL {e}")))?,
            ),
        };
        if config.slots == 0 {
            return Err(invalid_config("slots must be at least 1".into()));
        }
        if config.threads_per_slot == Some(0) {
            return Err(invalid_config("threads_per_slot must be at least 1".into()));
        }
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let threads_per_slot = config
            .threads_per_slot
            .unwrap_or((cores / config.slots).max(1));
        let slots = Slots::new(config.slots, threads_per_slot)?;
        Ok(AppState(Arc::new(Shared {
            columns: Lru::new(config.cache_bytes),
            config,
            doors,
            cores,
            threads_per_slot,
            slots,
            metrics: Arc::new(Metrics::default()),
            stopping: Cancel::new(),
        })))
    }

    /// A token for one evaluation, cancelled also when the worker gives up on in-flight work
    /// at shutdown.
    fn evaluation_token(&self) -> Cancel {
        self.0.stopping.child()
    }

    /// The configuration served.
    pub fn config(&self) -> &ServiceConfig {
        &self.0.config
    }

    /// CPU cores available to the process.
    pub fn cores(&self) -> usize {
        self.0.cores
    }

    /// Threads of each slot's pool.
    pub fn threads_per_slot(&self) -> usize {
        self.0.threads_per_slot
    }

    /// The `GET /metrics` text.
    pub fn render_metrics(&self) -> String {
        self.0.metrics.render(&Gauges {
            slots: self.0.config.slots,
            threads_per_slot: self.0.threads_per_slot,
            cache_bytes: self.0.columns.used(),
            cache_capacity_bytes: self.0.config.cache_bytes,
            cache_columns: self.0.columns.len(),
        })
    }

    fn doors(&self) -> Option<&net::credential::Doors> {
        self.0.doors.as_ref()
    }

    fn slots(&self) -> &Slots {
        &self.0.slots
    }

    fn columns(&self) -> &Lru<ColumnEntry> {
        &self.0.columns
    }

    fn metrics(&self) -> &Arc<Metrics> {
        &self.0.metrics
    }
}

/// The URLs a worker with `config` serves, whose derived bearer opens it: `advertise_url`,
/// each of `public_urls`, and `scheme://ADDR` of `bound` (scheme, address) when that
/// address is not unspecified (`0.0.0.0:P` names no URL a client can use).
pub fn served_urls(
    config: &ServiceConfig,
    bound: Option<(&str, std::net::SocketAddr)>,
) -> Vec<String> {
    let mut urls: Vec<String> = config.advertise_url.iter().cloned().collect();
    urls.extend(config.public_urls.iter().cloned());
    if let Some((scheme, addr)) = bound {
        if !addr.ip().is_unspecified() {
            urls.push(format!("{scheme}://{addr}"));
        }
    }
    urls
}

/// The worker's axum app (module docs list the routes).
pub fn router(state: AppState) -> Router {
    let cap = state.config().max_body_bytes;
    let v1 = Router::new()
        .route("/v1/evaluate", post(handlers::evaluate))
        .route("/v1/info", get(handlers::info))
        .route_layer(axum::middleware::from_fn_with_state(
            state.clone(),
            auth::require_token,
        ));
    let router = Router::new()
        .merge(v1)
        .route("/healthz", get(handlers::healthz))
        .route("/metrics", get(handlers::metrics))
        .route("/openapi.json", get(openapi::document))
        .fallback(handlers::not_found)
        .method_not_allowed_fallback(handlers::method_not_allowed)
        .layer(DefaultBodyLimit::max(cap))
        .layer(Extension(BodyCap(cap)))
        .with_state(state);
    net::harden(router, net::Limits::default())
}

/// How connections are served: `config.tls` loaded, the `net` defaults otherwise.
fn serving(config: &ServiceConfig) -> std::io::Result<net::Serve> {
    let tls = match &config.tls {
        None => None,
        Some((cert, key)) => Some(
            net::tls::server_config(cert, key)
                .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidInput, e))?,
        ),
    };
    Ok(net::Serve {
        tls,
        ..net::Serve::default()
    })
}

/// Serves the worker on `listener` until `shutdown` resolves, then drains in-flight
/// evaluations for at most `config.shutdown_timeout` and returns `Ok`. With
/// `config.coordinator` set, registers with it at start and every `config.heartbeat` until
/// shutdown (failures are logged, never fatal). Errors: an invalid configuration, a thread
/// pool that cannot be built, or the listener failing.
pub async fn run(
    listener: tokio::net::TcpListener,
    config: ServiceConfig,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    let addr = listener.local_addr()?;
    let serving = serving(&config)?;
    let scheme = serving.scheme();
    let urls = served_urls(&config, Some((scheme, addr)));
    let state = AppState::serving(config, &urls)?;
    let config = state.config().clone();
    if config.token.is_some() && urls.is_empty() {
        tracing::warn!(
            %addr,
            "no URL names this worker (unspecified address, no --advertise-url or \
             --public-url): only the raw token opens /v1/*, and the coordinator never sends it"
        );
    }
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);

    let heartbeat = config.coordinator.clone().map(|coordinator| {
        let url = config
            .advertise_url
            .clone()
            .unwrap_or_else(|| format!("{scheme}://{addr}"));
        if config.advertise_url.is_none() && addr.ip().is_unspecified() {
            tracing::warn!(
                url = %url,
                "registering an unspecified address; pass --advertise-url with a reachable one"
            );
        }
        let registration = proto::WorkerRegistration {
            url,
            slots: u32::try_from(config.slots).unwrap_or(u32::MAX),
        };
        tokio::spawn(register::heartbeat(
            coordinator,
            registration,
            config.heartbeat,
            config.ca_cert.clone(),
            stop_rx.clone(),
        ))
    });

    tracing::info!(
        %addr,
        slots = config.slots,
        threads_per_slot = state.threads_per_slot(),
        auth = config.token.is_some(),
        urls = ?state.doors().map(|d| d.urls()),
        "worker serving"
    );
    let signal = async move {
        shutdown.await;
        tracing::info!("shutting down: no new connections, finishing in-flight evaluations");
        let _ = stop_tx.send(true);
    };
    let stopping = state.0.stopping.clone();
    let server = net::serve(listener, router(state), serving, signal);
    let mut stopped = stop_rx;
    let timeout = config.shutdown_timeout;
    let deadline = async move {
        if stopped.wait_for(|s| *s).await.is_ok() {
            tokio::time::sleep(timeout).await;
        } else {
            std::future::pending::<()>().await;
        }
    };
    let result = tokio::select! {
        r = server => r,
        () = deadline => {
            tracing::warn!(
                timeout_s = timeout.as_secs_f64(),
                "in-flight evaluations did not finish in time; cancelling them"
            );
            stopping.cancel();
            Ok(())
        }
    };
    if let Some(h) = heartbeat {
        h.abort();
    }
    tracing::info!("worker stopped");
    result
}
