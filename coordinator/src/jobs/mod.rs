//! Running jobs: each job's searches (SPEC section 7), their objective backed by the store
//! and the pool, and the job life cycle around them.
//!
//! A job runs one of three [`Method`]s: a single Powell search; several Powell searches at
//! once (`starts`); or the global search, a screen of binary layouts (every batch of
//! [`Screen`](crate::search::screen::Screen) sent to the pool at once) and then Powell polishes from the best distinct
//! layouts, all at once. Each Powell search runs on a blocking thread of its own. Every
//! evaluation row carries the search that asked for it, `(phase, start)`, and its `step` in
//! that search's own sequence; the row's `seq` is only the order rows were committed.
//!
//! A new evaluation of a point:
//! 1. if the search has a stored row at this step (a resumed or replayed search), its `x`
//!    must equal the requested point bit for bit (else the job fails: "replay diverged"),
//!    and its stored value is returned: no network, no simulation;
//! 2. else, if the simulation cache holds the point's densities (exact bits) for the
//!    experiment with the job's band, a row with source `cache` is stored;
//! 3. else, if another search (of this job or another) is simulating the same point right
//!    now (same fingerprint, same density bits), it waits for that simulation and stores it
//!    as `cache` too: one simulation serves every band it was asked for, and the bits are
//!    those its own would have (a `Flight` is held until the leader's row is stored, so no
//!    third search asks the pool in between);
//! 4. else the point is evaluated by the pool (in the job's lane of the fair queue), and
//!    the row (with the simulation, merged into the cache) is stored.
//!
//! Rows are committed before the value is returned to the search. Every search's sequence
//! of points is a pure function of the job and the values it was given (Powell's, and the
//! screen's, which takes a batch's values in any order), so re-running the job from its
//! start against its stored rows reproduces it bit for bit, whatever the pool and the
//! order replies arrived in, and then continues it: that is the whole of resume, after a
//! crash as after a cancel.
//!
//! A multi-start or global job's result is the best point evaluated (ties: the screen
//! first, then the lower start and step), with the SciPy fields of the Powell search that
//! ended lowest, `nfev` counting every evaluation, and `phases`. A Powell search whose
//! evaluations fail (a worker error after retries, a 4xx) or that Powell gives up ends on
//! its own; the job fails only when none ends with a finite value, or when the screen
//! cannot be completed.
//!
//! Normalisation: `value = L(d(X), band) / baseline` with `baseline = L(d = 1, band)` (a
//! filter: `F` of every objective band's `Theta = L / L(d = 1)`, [`crate::objective`]), the
//! homogeneous column. A single Powell search whose `d(x0)` is exactly the homogeneous
//! column (the default `x0 = pi/2` over a range centred on 1) measures it as its first
//! evaluation, whose value is 1; every other job measures it first (through the same cache
//! and pool) and keeps it with the job only (it is not one of the search's evaluations, so
//! `nfev == rows`). A baseline that is 0 or not finite fails the job.
//!
//! Unstable simulations: a worker's 500 `simulation_failed` is recorded as a row with value
//! NaN (band energy NULL, the message in `failure`) and NaN goes to the search, which
//! handles it as SciPy does (the screen ranks it last). Such failures are not put into the
//! shared cache. A non-finite `X` (which Powell can only reach through NaN values) is not
//! simulated: its value is NaN.

mod point;
mod run;
mod submit;
pub mod view;

pub use submit::{resumes, Found, NewJob, Submission};

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use proto::{EvaluationSource, JobProgress, JobResult, JobStatus, Phase, ScreenSummary};
use tokio::sync::{broadcast, watch, Semaphore};

use crate::bits;
use crate::error::{Error, Result};
use crate::metrics::{Metrics, Served};
use crate::pool::Pool;
use crate::search::screen;
use crate::search::Method;
use crate::spec::JobSpec;
use crate::store::Store;
use point::{Check, FlightTable, Point};
use run::{Replays, Run};

/// Screen evaluations a job keeps out at once, at least (twice the pool's slots if more).
const SCREEN_WINDOW: usize = 1024;

/// How long `cancel` and `resume` wait for a stopping search to let go of its job.
pub const STOP_WAIT: Duration = Duration::from_secs(30);

/// Why a running search should stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stop {
    Run,
    Cancel,
    Shutdown,
    /// A worker's results are undone: stop, the undo rolls the job back and starts it.
    Undo,
}

impl Stop {
    fn error(self) -> Option<Error> {
        match self {
            Stop::Run => None,
            Stop::Cancel => Some(Error::Cancelled),
            Stop::Shutdown => Some(Error::ShuttingDown),
            Stop::Undo => Some(Error::Undoing),
        }
    }
}

/// One objective value handed to a search, as broadcast by [`Jobs::subscribe`].
#[derive(Debug, Clone, PartialEq)]
pub struct Progress {
    /// The job.
    pub job_id: String,
    /// The evaluation's row (`seq`).
    pub seq: u64,
    /// The search that asked for it.
    pub phase: Phase,
    /// The value given to the search.
    pub value: f64,
    /// Where it came from.
    pub served: Served,
    /// Wall time of the objective call, from the search asking to the value returned.
    pub wall: Duration,
    /// The worker's own `elapsed_s` for a worker evaluation, else 0.
    pub worker_elapsed: f64,
}

struct Active {
    stop: watch::Sender<Stop>,
    done: watch::Receiver<bool>,
    progress: Arc<Mutex<JobProgress>>,
}

struct Inner {
    store: Store,
    pool: Pool,
    metrics: Arc<Metrics>,
    active: Mutex<HashMap<String, Active>>,
    permits: Arc<Semaphore>,
    progress: broadcast::Sender<Progress>,
    closing: AtomicBool,
    /// Simulations in flight (`point::Flight`), by experiment fingerprint and density bits.
    in_flight: FlightTable,
    /// Held while jobs are submitted ([`Jobs::submission_lock`]).
    submissions: tokio::sync::Mutex<()>,
    /// Held by an undo ([`Jobs::undo_worker`]): one at a time.
    undo: tokio::sync::Mutex<()>,
    /// While an undo runs, the jobs asked to start meanwhile (started when it ends); `None`
    /// otherwise.
    deferred: Mutex<Option<Vec<String>>>,
}

/// The job runner; cheap to clone.
#[derive(Clone)]
pub struct Jobs {
    inner: Arc<Inner>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl Jobs {
    /// A runner that runs at most `max_running` searches at once (more stay `queued`).
    pub fn new(store: Store, pool: Pool, metrics: Arc<Metrics>, max_running: usize) -> Jobs {
        let (progress, _) = broadcast::channel(1024);
        Jobs {
            inner: Arc::new(Inner {
                store,
                pool,
                metrics,
                active: Mutex::new(HashMap::new()),
                permits: Arc::new(Semaphore::new(max_running.max(1))),
                progress,
                closing: AtomicBool::new(false),
                in_flight: Mutex::new(HashMap::new()),
                submissions: tokio::sync::Mutex::new(()),
                undo: tokio::sync::Mutex::new(()),
                deferred: Mutex::new(None),
            }),
        }
    }

    /// Every objective value handed to any search from now on.
    pub fn subscribe(&self) -> broadcast::Receiver<Progress> {
        self.inner.progress.subscribe()
    }

    /// Whether [`Jobs::shutdown`] has begun (no new searches start).
    pub fn is_closing(&self) -> bool {
        self.inner.closing.load(Ordering::SeqCst)
    }

    /// Where the search of job `id` is, if it runs in this process.
    pub fn progress(&self, id: &str) -> Option<JobProgress> {
        lock(&self.inner.active)
            .get(id)
            .map(|a| lock(&a.progress).clone())
    }

    /// Whether a search of job `id` is running in this process.
    pub fn is_active(&self, id: &str) -> bool {
        lock(&self.inner.active).contains_key(id)
    }

    /// Starts the search of a `queued` or `running` job.
    pub fn start(&self, id: &str) -> Result<()> {
        if self.inner.closing.load(Ordering::SeqCst) {
            return Err(Error::ShuttingDown);
        }
        if let Some(later) = lock(&self.inner.deferred).as_mut() {
            // An undo is rolling jobs back: this one starts when it is done.
            if !later.iter().any(|j| j == id) {
                later.push(id.to_owned());
            }
            return Ok(());
        }
        self.spawn(id)
    }

    fn spawn(&self, id: &str) -> Result<()> {
        let mut active = lock(&self.inner.active);
        if active.contains_key(id) {
            return Err(Error::Conflict(format!("job {id} is already running")));
        }
        let (stop_tx, stop_rx) = watch::channel(Stop::Run);
        let (done_tx, done_rx) = watch::channel(false);
        let progress = Arc::new(Mutex::new(JobProgress::default()));
        active.insert(
            id.to_owned(),
            Active {
                stop: stop_tx,
                done: done_rx,
                progress: Arc::clone(&progress),
            },
        );
        let inner = Arc::clone(&self.inner);
        let id = id.to_owned();
        tokio::spawn(async move {
            let outcome = Inner::drive(&inner, &id, stop_rx, progress).await;
            if let Err(e) = inner.conclude(&id, outcome).await {
                tracing::error!(job = %id, error = %e, "cannot record the job's end");
            }
            lock(&inner.active).remove(&id);
            let _ = done_tx.send(true);
        });
        Ok(())
    }

    /// Starts every job left `queued` or `running` (after a restart). Returns their ids.
    pub async fn resume_all(&self) -> Result<Vec<String>> {
        let ids = self
            .inner
            .store
            .job_ids_with_status(&[JobStatus::Queued, JobStatus::Running])
            .await?;
        for id in &ids {
            tracing::info!(job = %id, "resuming");
            self.start(id)?;
        }
        Ok(ids)
    }

    /// Signals the search of `id` (if any) and waits up to `wait` for it to stop.
    async fn stop(&self, id: &str, why: Stop, wait: Duration) -> bool {
        let done = {
            let active = lock(&self.inner.active);
            match active.get(id) {
                None => return true,
                Some(a) => {
                    let _ = a.stop.send(why);
                    a.done.clone()
                }
            }
        };
        wait_done(done, wait).await
    }

    /// Cancels a queued or running job and waits (up to [`STOP_WAIT`]) for its search to
    /// stop. The in-flight evaluation, if any, is abandoned (not stored).
    pub async fn cancel(&self, id: &str) -> Result<()> {
        let job = self.inner.store.existing_job(id).await?;
        if job.status.is_terminal() {
            return Err(Error::Conflict(format!(
                "job {id} is {}; only queued or running jobs can be cancelled",
                job.status
            )));
        }
        if !self.stop(id, Stop::Cancel, STOP_WAIT).await {
            tracing::warn!(job = %id, "search still stopping after {STOP_WAIT:?}");
        }
        // No search (or it ended without seeing the signal): cancel in the store.
        if !self.is_active(id) {
            self.inner
                .store
                .transition(
                    id,
                    &[JobStatus::Queued, JobStatus::Running],
                    JobStatus::Cancelled,
                    None,
                )
                .await?;
        }
        Ok(())
    }

    /// Resumes a failed or cancelled job: back to `queued`, then searched again from its
    /// start against its stored evaluations.
    pub async fn resume(&self, id: &str) -> Result<()> {
        let job = self.inner.store.existing_job(id).await?;
        if !matches!(job.status, JobStatus::Failed | JobStatus::Cancelled) {
            return Err(Error::Conflict(format!(
                "job {id} is {}; only failed or cancelled jobs can be resumed",
                job.status
            )));
        }
        let stopping = lock(&self.inner.active).get(id).map(|a| a.done.clone());
        if let Some(done) = stopping {
            if !wait_done(done, STOP_WAIT).await {
                return Err(Error::Conflict(format!(
                    "job {id} is still stopping; try again"
                )));
            }
        }
        if !self
            .inner
            .store
            .transition(
                id,
                &[JobStatus::Failed, JobStatus::Cancelled],
                JobStatus::Queued,
                None,
            )
            .await?
        {
            return Err(Error::Conflict(format!(
                "job {id} changed state; try again"
            )));
        }
        self.start(id)
    }

    /// Undoes everything worker `url` produced (it was quarantined, or purged): every
    /// cached simulation it contributed to, its spectra and fixed evaluations, and in every
    /// job the rows from the first one that used any of them (the baseline too, when it
    /// came from one), and starts again each job it touched and each that was running.
    /// A rolled-back job replays its remaining rows and continues as a run that never saw
    /// the worker would (resume is exact), so it ends with the same bits. Returns the
    /// simulations dropped and the jobs touched.
    ///
    /// Every running search is stopped first (and started again after): a search may hold
    /// an answer of the worker's not yet stored, and no rows may be written while they are
    /// rolled back. Jobs asked to start meanwhile start at the end.
    pub async fn undo_worker(&self, url: &str) -> Result<(u64, Vec<String>)> {
        let _one = self.inner.undo.lock().await;
        *lock(&self.inner.deferred) = Some(Vec::new());
        let outcome = self.roll_back_worker(url).await;
        let later = lock(&self.inner.deferred).take().unwrap_or_default();
        let (purged, touched, running) = outcome?;
        let mut restart: Vec<String> = running;
        for id in touched.iter().chain(later.iter()) {
            if !restart.contains(id) {
                restart.push(id.clone());
            }
        }
        for id in &restart {
            let job = self.inner.store.existing_job(id).await?;
            if matches!(job.status, JobStatus::Queued | JobStatus::Running) && !self.is_active(id) {
                self.spawn(id)?;
            }
        }
        tracing::warn!(worker = %url, purged, jobs = ?touched, "undid the worker's results");
        Ok((purged, touched))
    }

    /// The store side of [`Jobs::undo_worker`]: stops the running searches, purges, rolls
    /// back; returns the simulations dropped, the jobs rolled back and those that ran.
    async fn roll_back_worker(&self, url: &str) -> Result<(u64, Vec<String>, Vec<String>)> {
        let running: Vec<String> = lock(&self.inner.active).keys().cloned().collect();
        for id in &running {
            if !self.stop(id, Stop::Undo, STOP_WAIT).await {
                return Err(Error::Internal(format!(
                    "job {id} did not stop within {STOP_WAIT:?} for the undo of {url}"
                )));
            }
        }
        let (keys, fixed) = self.inner.store.purge_worker_simulations(url).await?;
        let purged = keys.values().map(|k| k.len() as u64).sum();
        if fixed > 0 {
            tracing::info!(worker = %url, fixed, "fixed evaluations sent back to pending");
        }
        let fingerprints: Vec<&str> = keys.keys().map(String::as_str).collect();
        let mut touched = Vec::new();
        for job in self.inner.store.undo_candidates(url, &fingerprints).await? {
            let spec = JobSpec::from_stored(&job.spec)?;
            let dropped = keys.get(&job.fingerprint);
            let baseline = dropped.is_some_and(|k| k.contains(&bits::encode(&spec.homogeneous())));
            let from = if baseline {
                Some(0)
            } else {
                self.inner
                    .store
                    .first_invalid_row(&job.id, url, dropped)
                    .await?
            };
            if let Some(from) = from {
                tracing::info!(job = %job.id, from, baseline, "rolled back");
                self.inner.store.roll_back(&job.id, from, baseline).await?;
                touched.push(job.id);
            }
        }
        Ok((purged, touched, running))
    }

    /// Stops every search without changing its job's status (they resume at the next
    /// start) and waits up to `wait` for them.
    pub async fn shutdown(&self, wait: Duration) {
        self.inner.closing.store(true, Ordering::SeqCst);
        let dones: Vec<watch::Receiver<bool>> = {
            let active = lock(&self.inner.active);
            active
                .values()
                .map(|a| {
                    let _ = a.stop.send(Stop::Shutdown);
                    a.done.clone()
                })
                .collect()
        };
        let deadline = Instant::now() + wait;
        for d in dones {
            let left = deadline.saturating_duration_since(Instant::now());
            wait_done(d, left).await;
        }
    }

    /// Waits until job `id` has no running search here (or `wait` passed).
    pub async fn wait_idle(&self, id: &str, wait: Duration) -> bool {
        let done = lock(&self.inner.active).get(id).map(|a| a.done.clone());
        match done {
            None => true,
            Some(d) => wait_done(d, wait).await,
        }
    }
}

async fn wait_done(mut done: watch::Receiver<bool>, wait: Duration) -> bool {
    matches!(
        tokio::time::timeout(wait, done.wait_for(|d| *d)).await,
        Ok(Ok(_)) | Ok(Err(_))
    )
}

/// Waits for a stop signal; never returns while the search should run.
async fn stopped(stop: &mut watch::Receiver<Stop>) -> Error {
    match stop.wait_for(|s| *s != Stop::Run).await {
        Ok(s) => s.error().unwrap_or(Error::Cancelled),
        // The job's entry is gone: nobody can signal any more; treat as shutdown.
        Err(_) => Error::ShuttingDown,
    }
}

/// The job's baselines from the homogeneous column's simulation: `L(d = 1, b)` of every
/// objective band, each finite and positive (else nothing can be normalised by it).
fn check_baseline(spec: &JobSpec, energies: Option<Vec<f64>>) -> Result<Vec<f64>> {
    let bands = spec.objective.bands();
    let energies = energies.unwrap_or_else(|| vec![f64::NAN; bands.len()]);
    for (band, &b) in bands.iter().zip(&energies) {
        if !(b.is_finite() && b > 0.0) {
            return Err(Error::Baseline(format!(
                "L(d = 1, band omega {:?} mu/pi {:?}) = {b}: the homogeneous column has no \
                 finite, positive energy in the band, so the objective cannot be normalised",
                band.omega, band.mu_over_pi
            )));
        }
    }
    Ok(energies)
}

impl Inner {
    /// The search of job `id`, from permit to result.
    async fn drive(
        self: &Arc<Self>,
        id: &str,
        mut stop: watch::Receiver<Stop>,
        progress: Arc<Mutex<JobProgress>>,
    ) -> Result<JobResult> {
        let _permit = tokio::select! {
            p = Arc::clone(&self.permits).acquire_owned() => {
                p.map_err(|_| Error::ShuttingDown)?
            }
            e = stopped(&mut stop) => return Err(e),
        };
        let job = self.store.existing_job(id).await?;
        let spec = Arc::new(JobSpec::from_stored(&job.spec)?);
        // The first view of a running job names the phase it starts with (the screen for
        // a global search), before its baseline is measured.
        lock(&progress).phase = match &spec.method {
            Method::Single(local) | Method::MultiStart(local, _) => local.phase(),
            Method::Global { .. } => Phase::Screen,
        };
        if !self
            .store
            .transition(
                id,
                &[JobStatus::Queued, JobStatus::Running],
                JobStatus::Running,
                None,
            )
            .await?
        {
            return Err(Error::Cancelled);
        }
        let mut replay = Replays::new(self.store.replay(id).await?)?;
        let mut baseline = job.baseline;
        if let Some(b) = &baseline {
            if b.len() != spec.objective.bands().len() {
                return Err(Error::Corrupt(format!(
                    "jobs.baseline_bits: {} values for the objective's {} bands",
                    b.len(),
                    spec.objective.bands().len()
                )));
            }
        }
        // A single search from the homogeneous column measures the baseline as its first
        // evaluation; every other search needs it before its first value.
        let first_is_baseline = matches!(spec.method, Method::Single(_))
            && bits::same_bits(&spec.map.densities(&spec.x0), &spec.homogeneous());
        if baseline.is_none() && !first_is_baseline {
            // With the gradient when a search needing one starts there: its first point is
            // then served by the baseline's simulation.
            let gradient = match &spec.method {
                Method::MultiStart(local, points) => {
                    local.needs_gradient()
                        && points
                            .iter()
                            .any(|p| bits::same_bits(&spec.map.densities(p), &spec.homogeneous()))
                }
                Method::Single(_) | Method::Global { .. } => false,
            };
            let b = tokio::select! {
                b = self.measure_baseline(id, &spec, gradient) => b?,
                e = stopped(&mut stop) => return Err(e),
            };
            baseline = Some(b);
        }
        tracing::info!(job = %id, replay = replay.len(), method = ?spec.method, "search starts");
        let best = self
            .store
            .evaluation_summary(id)
            .await?
            .best
            .map_or(f64::INFINITY, |b| b.fun);
        let run = Arc::new(Run {
            inner: Arc::clone(self),
            job_id: id.to_owned(),
            spec: Arc::clone(&spec),
            baseline: Mutex::new(baseline),
            best: Mutex::new(best),
            stop,
            progress,
        });
        let result = match &spec.method {
            Method::Single(local) => {
                let phase = local.phase();
                run.set_progress(|p| {
                    p.phase = phase;
                    p.starts_total = 1;
                    p.starts_running = 1;
                });
                let r = run
                    .local(*local, phase, 0, spec.x0.clone(), replay.take(phase, 0))
                    .await?;
                Ok(r.into_result())
            }
            Method::MultiStart(local, points) => {
                let phase = local.phase();
                run.set_progress(|p| p.phase = phase);
                let starts = run
                    .starts(*local, phase, points.clone(), &mut replay)
                    .await?;
                run.conclude(*local, None, starts).await
            }
            Method::Global {
                budget,
                polish,
                seed,
                local,
                flips,
            } => {
                let screen = run
                    .screen(*budget, *seed, *flips, replay.take_screen())
                    .await?;
                let best = screen.best(*polish);
                if best.is_empty() {
                    return Err(Error::Search(format!(
                        "every one of the screen's {} layouts failed to simulate: nothing to \
                         polish (see the evaluations' failures)",
                        screen.asked()
                    )));
                }
                let (x, fun) = (screen::layout_x(best[0].0, spec.dimension), best[0].1);
                let summary = ScreenSummary {
                    evaluations: screen.asked(),
                    exhaustive: screen.is_exhaustive(),
                    x,
                    fun,
                };
                let points = best
                    .iter()
                    .map(|&(l, _)| screen::layout_x(l, spec.dimension))
                    .collect();
                run.set_progress(|p| p.phase = Phase::Polish);
                let starts = run
                    .starts(*local, Phase::Polish, points, &mut replay)
                    .await?;
                run.conclude(*local, Some(summary), starts).await
            }
        };
        let mut result = result?;
        result.terms = self.terms_at(&spec, &run, &result.densities).await?;
        Ok(result)
    }

    /// A filter's terms at `densities` (the result), from the point's stored simulation and
    /// the job's baselines; `None` for a band job.
    async fn terms_at(
        &self,
        spec: &JobSpec,
        run: &Run,
        densities: &[f64],
    ) -> Result<Option<Vec<proto::Term>>> {
        if !spec.objective.is_filter() {
            return Ok(None);
        }
        let Some(baseline) = lock(&run.baseline).clone() else {
            return Ok(None);
        };
        let sim = self.store.simulation(&spec.fingerprint, densities).await?;
        let energies: Vec<Option<f64>> = spec
            .objective
            .bands()
            .iter()
            .map(|b| sim.as_ref().and_then(|s| s.energy(b)))
            .collect();
        Ok(spec.objective.terms(&energies, &baseline))
    }

    /// Records how the search ended.
    async fn conclude(&self, id: &str, outcome: Result<JobResult>) -> Result<()> {
        let live = [JobStatus::Queued, JobStatus::Running];
        match outcome {
            Ok(r) => {
                tracing::info!(job = %id, fun = r.fun, nfev = r.nfev, "search finished");
                self.store.finish(id, &r).await?;
            }
            Err(Error::Cancelled) => {
                tracing::info!(job = %id, "cancelled");
                self.store
                    .transition(id, &live, JobStatus::Cancelled, None)
                    .await?;
            }
            Err(Error::ShuttingDown) => {
                tracing::info!(job = %id, "stopped for shutdown; resumes at the next start");
            }
            Err(Error::Undoing) => {
                tracing::info!(job = %id, "stopped for an undo; starts again after it");
            }
            Err(e) => {
                tracing::warn!(job = %id, error = %e, "job failed");
                self.store
                    .transition(id, &live, JobStatus::Failed, Some(&e.to_string()))
                    .await?;
            }
        }
        Ok(())
    }

    /// Measures and stores `L(d = 1, band)` for a job whose search does not start at the
    /// homogeneous column (with the gradient when `gradient`, for a search that starts
    /// there).
    async fn measure_baseline(&self, id: &str, spec: &JobSpec, gradient: bool) -> Result<Vec<f64>> {
        let what = "baseline (d = 1)";
        let densities = spec.homogeneous();
        let (point, _flight) = self
            .point(id, spec, &densities, gradient, what, Check::BASELINE)
            .await?;
        let (b, source, sim) = match point {
            Point::Cached(s) => (
                s.energies(spec.objective.bands()),
                EvaluationSource::Cache,
                None,
            ),
            Point::Simulated(s) => (
                s.energies(spec.objective.bands()),
                EvaluationSource::Worker,
                Some(s),
            ),
            Point::Unstable { message, worker } => {
                return Err(Error::Baseline(format!(
                    "the homogeneous column's simulation failed on {worker}: {message}"
                )))
            }
        };
        let b = check_baseline(spec, b)?;
        self.store
            .record_baseline(
                id,
                &b,
                source,
                sim.as_ref()
                    .map(|s| (spec.fingerprint.as_str(), &densities[..], s)),
            )
            .await?;
        Ok(b)
    }
}
