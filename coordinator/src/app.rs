//! The assembled service: [`App`] (store, pool, job runner, fixed-evaluation runner,
//! counters, configuration) and [`serve`], which runs the REST API on a listener until a
//! shutdown future resolves.

use std::future::Future;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, SystemTime};

use tokio::net::TcpListener;
use tokio::sync::{watch, Mutex, OwnedSemaphorePermit, Semaphore};

use crate::error::{Error, Result};
use crate::fixed::FixedRunner;
use crate::jobs::Jobs;
use crate::metrics::{self, Metrics};
use crate::pool::{normalise_url, Pool, PoolConfig};
use crate::spec::JobSpec;
use crate::store::Store;

/// What [`App::find_or_create_job`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Found {
    /// No job had the request: a new one was created.
    Created,
    /// The job had failed or been cancelled (its status then): it was resumed.
    Resumed(proto::JobStatus),
    /// The job exists, queued, running or succeeded: left as it is.
    Existing(proto::JobStatus),
}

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
}

impl Default for Config {
    fn default() -> Self {
        Config {
            db: PathBuf::from("coordinator.db"),
            workers: Vec::new(),
            static_slots: 1,
            token: None,
            pool: PoolConfig::default(),
            max_running: 64,
            max_body_bytes: 1 << 20,
            synchronous_full: true,
        }
    }
}

struct Inner {
    config: Config,
    store: Store,
    pool: Pool,
    jobs: Jobs,
    fixed: FixedRunner,
    /// Held while a campaign is submitted, so two submissions never both create a job.
    submissions: Mutex<()>,
    /// Reports generated at once (each draws and may simulate on blocking threads).
    reports: Arc<Semaphore>,
    metrics: Arc<Metrics>,
    stop_maintenance: watch::Sender<bool>,
}

/// Reports (`GET .../report`) generated at once; more wait for a turn.
pub const CONCURRENT_REPORTS: usize = 2;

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
            store.upsert_worker(&url, config.static_slots, true).await?;
            pool.add(&url, config.static_slots, true);
        }
        // Registered workers seen recently get the benefit of the doubt: they are in the
        // pool at once and leave it if they neither answer nor send a heartbeat.
        let recent = proto::timestamp::rfc3339(
            SystemTime::now()
                .checked_sub(config.pool.worker_expiry)
                .unwrap_or(SystemTime::UNIX_EPOCH),
        );
        for w in store.workers().await? {
            if !w.is_static && w.last_seen >= recent && !config.workers.contains(&w.url) {
                pool.add(&w.url, w.slots, false);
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
        let app = App {
            inner: Arc::new(Inner {
                config,
                store,
                pool,
                jobs,
                fixed,
                submissions: Mutex::new(()),
                reports: Arc::new(Semaphore::new(CONCURRENT_REPORTS)),
                metrics,
                stop_maintenance,
            }),
        };
        app.inner.jobs.resume_all().await?;
        app.inner.fixed.resume_all().await?;
        Ok(app)
    }

    /// The configuration.
    pub fn config(&self) -> &Config {
        &self.inner.config
    }

    /// The API view of a job: its stored state and, while its search runs here, where the
    /// search is.
    pub async fn job_view(
        &self,
        job: &crate::store::JobRecord,
    ) -> crate::error::Result<proto::Job> {
        let mut view = self.store().job_view(job).await?;
        view.progress = self.jobs().progress(&job.id);
        Ok(view)
    }

    /// The store.
    pub fn store(&self) -> &Store {
        &self.inner.store
    }

    /// The worker pool.
    pub fn pool(&self) -> &Pool {
        &self.inner.pool
    }

    /// The job runner.
    pub fn jobs(&self) -> &Jobs {
        &self.inner.jobs
    }

    /// The runner of campaigns' fixed evaluations.
    pub fn fixed(&self) -> &FixedRunner {
        &self.inner.fixed
    }

    /// The lock held while a campaign is submitted ([`crate::campaign::submit`]).
    pub async fn submission_lock(&self) -> tokio::sync::MutexGuard<'_, ()> {
        self.inner.submissions.lock().await
    }

    /// A turn to generate a report (at most [`CONCURRENT_REPORTS`] at once).
    pub async fn report_permit(&self) -> Result<OwnedSemaphorePermit> {
        Arc::clone(&self.inner.reports)
            .acquire_owned()
            .await
            .map_err(|_| Error::ShuttingDown)
    }

    /// The one rule for a job asked for again (campaigns, `coordinator run`): the job whose
    /// canonical request is `spec`'s, resumed if it failed or was cancelled, else a new one.
    /// Takes the submission lock, so two callers never both create it.
    pub async fn find_or_create_job(&self, spec: &JobSpec) -> Result<(String, Found)> {
        let held = self.submission_lock().await;
        self.find_or_create_job_locked(spec, &held).await
    }

    /// [`App::find_or_create_job`] for a caller that holds the submission lock (`_held`).
    pub async fn find_or_create_job_locked(
        &self,
        spec: &JobSpec,
        _held: &tokio::sync::MutexGuard<'_, ()>,
    ) -> Result<(String, Found)> {
        match self
            .inner
            .store
            .job_by_spec(&spec.canonical_json()?)
            .await?
        {
            Some(rec) => {
                if matches!(
                    rec.status,
                    proto::JobStatus::Failed | proto::JobStatus::Cancelled
                ) {
                    self.inner.jobs.resume(&rec.id).await?;
                    Ok((rec.id, Found::Resumed(rec.status)))
                } else {
                    Ok((rec.id, Found::Existing(rec.status)))
                }
            }
            None => Ok((self.create_job(spec.request.clone()).await?, Found::Created)),
        }
    }

    /// Validates, stores and starts a job; returns its id. Nothing is stored for an
    /// invalid request.
    pub async fn create_job(&self, request: proto::JobRequest) -> Result<String> {
        let spec = JobSpec::new(request)?;
        if self.inner.jobs.is_closing() {
            return Err(Error::ShuttingDown);
        }
        let id = uuid::Uuid::new_v4().simple().to_string();
        let name = spec.request.name.clone().unwrap_or_else(|| id.clone());
        self.inner
            .store
            .insert_job(&id, &name, &spec.canonical_json()?, &spec.fingerprint)
            .await?;
        self.inner.jobs.start(&id)?;
        Ok(id)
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
        self.inner.jobs.shutdown(Duration::from_secs(10)).await;
        self.inner.fixed.shutdown(Duration::from_secs(5)).await;
        let _ = self.inner.stop_maintenance.send(true);
        self.inner.store.close().await;
    }
}

/// Serves the API of `app` on `listener` until `shutdown` resolves, then stops the
/// searches (they resume at the next start) and lets in-flight requests finish.
pub async fn serve(
    listener: TcpListener,
    app: App,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    let router = crate::api::router(app.clone());
    let stopping = app.clone();
    axum::serve(listener, router)
        .with_graceful_shutdown(async move {
            shutdown.await;
            tracing::info!("shutting down");
            stopping.inner.jobs.shutdown(Duration::from_secs(10)).await;
            stopping.inner.fixed.shutdown(Duration::from_secs(5)).await;
        })
        .await?;
    app.shutdown().await;
    Ok(())
}
