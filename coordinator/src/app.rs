//! The assembled service: [`App`] (store, pool, job runner, fixed-evaluation runner,
//! reports, counters, configuration). It knows nothing of HTTP: [`crate::api`] serves it.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, SystemTime};

use tokio::sync::watch;

use crate::campaign::Campaigns;
use crate::error::{Error, Result};
use crate::fixed::FixedRunner;
use crate::jobs::Jobs;
use crate::metrics::{self, Metrics};
use crate::pool::admission::{default_register_allow, Admission, Cidr};
use crate::pool::{normalise_url, Pool, PoolConfig};
use crate::report::Reports;
use crate::store::Store;

/// A registered worker unseen for this long is removed from the `workers` table at start.
pub const FORGET_WORKERS_AFTER: Duration = Duration::from_secs(7 * 24 * 3600);

/// Everything the service is configured with.
#[derive(Debug, Clone)]
pub struct Config {
    /// SQLite database file (created if missing).
    pub db: PathBuf,
    /// Static workers (`--worker URL`).
    pub workers: Vec<String>,
    /// Slots assumed for a static worker.
    pub static_slots: u32,
    /// Bearer token of the API (`PCO_TOKEN`); `None`: open.
    pub token: Option<String>,
    /// The registration credential (`PCO_REGISTER_TOKEN`): with tokens configured, the one
    /// token `POST /v1/workers` takes, granting nothing else.
    pub register_token: Option<String>,
    /// The pool's settings (timeouts, attempts, expiry, `PCO_WORKER_TOKEN`).
    pub pool: PoolConfig,
    /// Searches running at once; more jobs wait `queued`.
    pub max_running: usize,
    /// Request body cap, bytes.
    pub max_body_bytes: usize,
    /// fsync every commit (`synchronous = FULL`, the default: every stored evaluation
    /// survives a power loss), else WAL's `NORMAL` (durable against a killed process; a
    /// power loss may drop the last commits, whose points a resume simulates again, to
    /// the same bits).
    pub synchronous_full: bool,
    /// TLS certificate chain and key, PEM (`--tls-cert`, `--tls-key`): serve `https`.
    pub tls: Option<(PathBuf, PathBuf)>,
    /// The ranges a registered worker's addresses must fall in (`--register-allow`;
    /// default loopback and the private ranges). Link-local, multicast, unspecified and
    /// broadcast addresses are refused whatever it says (`pool::admission`).
    pub register_allow: Vec<Cidr>,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            db: PathBuf::from("coordinator.db"),
            workers: Vec::new(),
            static_slots: 1,
            token: None,
            register_token: None,
            pool: PoolConfig::default(),
            max_running: 64,
            max_body_bytes: 1 << 20,
            synchronous_full: true,
            tls: None,
            register_allow: default_register_allow(),
        }
    }
}

struct Inner {
    config: Config,
    /// Who may register, and as what.
    admission: Admission,
    store: Store,
    pool: Pool,
    jobs: Jobs,
    fixed: FixedRunner,
    /// Campaign submission and runs.
    campaigns: Campaigns,
    /// Report archives, a few at a time.
    reports: Reports,
    metrics: Arc<Metrics>,
    stop_maintenance: watch::Sender<bool>,
    /// Turns true when the service stops: long-lived responses (event streams) end.
    stopping: watch::Sender<bool>,
}

/// The running coordinator; cheap to clone (the axum state).
#[derive(Clone)]
pub struct App {
    inner: Arc<Inner>,
}

impl App {
    /// Opens the store (migrating it), builds the pool from the static workers and the
    /// recently registered ones, starts its maintenance, and resumes every job that was
    /// queued or running and every pending fixed evaluation of a campaign.
    pub async fn start(config: Config) -> Result<App> {
        let store = Store::open(&config.db, config.synchronous_full).await?;
        let metrics = Arc::new(Metrics::default());
        let pool = Pool::new(config.pool.clone(), Arc::clone(&metrics))
            .map_err(|e| Error::Internal(format!("http client: {e}")))?;
        for w in &config.workers {
            let url =
                normalise_url(w).map_err(|e| Error::InvalidRequest(format!("--worker: {e}")))?;
            store
                .upsert_worker(&url, config.static_slots, true, proto::Trust::Trusted)
                .await?;
            pool.add(&url, config.static_slots, true);
        }
        // Registered workers seen recently get the benefit of the doubt: they are in the
        // pool at once and leave it if they neither answer nor send a heartbeat.
        let recent = proto::timestamp::rfc3339(
            SystemTime::now()
                .checked_sub(config.pool.worker_expiry)
                .unwrap_or(SystemTime::UNIX_EPOCH),
        );
        // Registered workers unseen for a long time leave the table for good.
        let forgotten = proto::timestamp::rfc3339(
            SystemTime::now()
                .checked_sub(FORGET_WORKERS_AFTER)
                .unwrap_or(SystemTime::UNIX_EPOCH),
        );
        let n = store.forget_workers_unseen_since(&forgotten).await?;
        if n > 0 {
            tracing::info!(workers = n, "forgot registered workers unseen for a week");
        }
        for w in store.workers().await? {
            if !w.is_static && w.last_seen >= recent && !config.workers.contains(&w.url) {
                pool.add(&w.url, w.slots, false);
                pool.restore(&w);
            }
        }
        pool.health_check().await;
        let (stop_maintenance, stop_rx) = watch::channel(false);
        tokio::spawn(pool.clone().maintain(stop_rx));
        let jobs = Jobs::new(
            store.clone(),
            pool.clone(),
            Arc::clone(&metrics),
            config.max_running,
        );
        let fixed = FixedRunner::new(store.clone(), pool.clone());
        let reports = Reports::new(store.clone(), pool.clone());
        let campaigns = Campaigns::new(store.clone(), jobs.clone(), fixed.clone());
        let app = App {
            inner: Arc::new(Inner {
                admission: Admission::new(config.register_allow.clone()),
                config,
                store,
                pool,
                jobs,
                fixed,
                campaigns,
                reports,
                metrics,
                stop_maintenance,
                stopping: watch::channel(false).0,
            }),
        };
        app.inner.jobs.resume_all().await?;
        app.inner.fixed.resume_all().await?;
        // A quarantine (a worker's value not reproduced) undoes what the worker produced.
        let mut quarantines = app.inner.pool.quarantines();
        let mut stop = app.inner.stop_maintenance.subscribe();
        let undoer = app.clone();
        tokio::spawn(async move {
            loop {
                let url = tokio::select! {
                    u = quarantines.recv() => match u {
                        Ok(u) => u,
                        Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => continue,
                        Err(_) => return,
                    },
                    _ = stop.wait_for(|s| *s) => return,
                };
                if let Err(e) = undoer.undo_worker(&url).await {
                    tracing::error!(worker = %url, error = %e, "cannot undo a quarantined worker's results");
                }
            }
        });
        Ok(app)
    }

    /// Undoes everything worker `url` produced ([`Jobs::undo_worker`]) and evaluates again
    /// the campaigns' fixed evaluations it had answered. Returns the simulations dropped
    /// and the jobs touched.
    pub async fn undo_worker(&self, url: &str) -> Result<(u64, Vec<String>)> {
        let done = self.inner.jobs.undo_worker(url).await?;
        self.inner.fixed.resume_all().await?;
        Ok(done)
    }

    /// The configuration.
    pub fn config(&self) -> &Config {
        &self.inner.config
    }

    /// The store.
    pub fn store(&self) -> &Store {
        &self.inner.store
    }

    /// The worker pool.
    pub fn pool(&self) -> &Pool {
        &self.inner.pool
    }

    /// The registration rules (`pool::admission`).
    pub fn admission(&self) -> &Admission {
        &self.inner.admission
    }

    /// The job runner.
    pub fn jobs(&self) -> &Jobs {
        &self.inner.jobs
    }

    /// The runner of campaigns' fixed evaluations.
    pub fn fixed(&self) -> &FixedRunner {
        &self.inner.fixed
    }

    /// Campaign submission and runs.
    pub fn campaigns(&self) -> &Campaigns {
        &self.inner.campaigns
    }

    /// Changes to `true` when the service begins to stop ([`App::stop_streams`]).
    pub fn stopping(&self) -> watch::Receiver<bool> {
        self.inner.stopping.subscribe()
    }

    /// Ends every long-lived response (event streams), so a graceful shutdown is not held
    /// open by clients that never hang up.
    pub fn stop_streams(&self) {
        self.inner.stopping.send_replace(true);
    }

    /// The report archives.
    pub fn reports(&self) -> &Reports {
        &self.inner.reports
    }

    /// The `/metrics` page.
    pub async fn metrics_text(&self) -> Result<String> {
        let jobs = self.inner.store.job_counts().await?;
        let evaluations = self.inner.store.evaluation_counts().await?;
        let workers = self.inner.pool.views();
        Ok(metrics::render(
            &self.inner.metrics,
            &metrics::Snapshot {
                jobs: &jobs,
                evaluations: &evaluations,
                workers: &workers,
                queued: self.inner.pool.queued(),
            },
        ))
    }

    /// Stops every search (their jobs stay `running` and resume at the next start) and
    /// fixed evaluation (they stay pending, likewise), the pool's maintenance, and closes
    /// the store.
    pub async fn shutdown(&self) {
        self.stop_streams();
        self.inner.jobs.shutdown(Duration::from_secs(10)).await;
        self.inner.fixed.shutdown(Duration::from_secs(5)).await;
        let _ = self.inner.stop_maintenance.send(true);
        self.inner.store.close().await;
    }
}
