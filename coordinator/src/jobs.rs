//! Running jobs: each job's searches (SPEC section 7), their objective backed by the store
//! and the pool, and the job life cycle around them.
//!
//! A job runs one of three [`Method`]s: a single Powell search; several Powell searches at
//! once (`starts`); or the global search, a screen of binary layouts (every batch of
//! [`Screen`] sent to the pool at once) and then Powell polishes from the best distinct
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
//!    those its own would have (a [`Flight`] is held until the leader's row is stored, so no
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
//! Normalisation: `value = L(d(X), band) / baseline` with `baseline = L(d = 1, band)`, the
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

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use proto::{
    EvaluationSource, JobProgress, JobResult, JobStatus, Phase, Phases, ScreenSummary, StartSummary,
};
use tokio::runtime::Handle;
use tokio::sync::{broadcast, watch, Semaphore};

use crate::bits;
use crate::error::{Error, Result};
use crate::metrics::{Metrics, Served};
use crate::pool::{DispatchError, Outcome, Pool};
use crate::powell::{try_minimize_powell, PowellResult, TryObjective, TryPowellError};
use crate::search::screen::{self, Screen};
use crate::search::Method;
use crate::spec::JobSpec;
use crate::store::{NewEvaluation, Replayed, Simulation, Store};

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
}

impl Stop {
    fn error(self) -> Option<Error> {
        match self {
            Stop::Run => None,
            Stop::Cancel => Some(Error::Cancelled),
            Stop::Shutdown => Some(Error::ShuttingDown),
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
    /// Simulations in flight ([`Flight`]), by experiment fingerprint and density bits.
    in_flight: FlightTable,
}

/// A point's identity for in-flight de-duplication: the experiment's fingerprint and the
/// exact bits of its densities (as the simulation cache keys it).
type FlightKey = (String, Vec<u8>);

/// The points in flight, each with the receiver its waiters clone.
type FlightTable = Mutex<HashMap<FlightKey, watch::Receiver<Option<Simulation>>>>;

/// A simulation one job leads while others asking for the same point wait for it. Dropped
/// (answered, failed or cancelled), it leaves the table; waiters that got no simulation
/// from it look the point up again.
struct Flight<'a> {
    table: &'a FlightTable,
    key: FlightKey,
    answer: watch::Sender<Option<Simulation>>,
}

impl Flight<'_> {
    /// Hands the simulation to every waiter.
    fn land(&self, sim: &Simulation) {
        self.answer.send_replace(Some(sim.clone()));
    }
}

impl Drop for Flight<'_> {
    fn drop(&mut self) {
        lock(self.table).remove(&self.key);
    }
}

/// What [`Inner::join_or_lead`] found for a point.
enum Seat<'a> {
    /// Another job is simulating it: wait for its answer.
    Wait(watch::Receiver<Option<Simulation>>),
    /// Nobody is: simulate it, and answer the jobs that come asking meanwhile.
    Lead(Flight<'a>),
}

/// The job runner; cheap to clone.
#[derive(Clone)]
pub struct Jobs {
    inner: Arc<Inner>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// What the point lookup found.
enum Point {
    Cached(Simulation),
    Simulated(Simulation),
    Unstable { message: String, worker: String },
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

fn check_baseline(b: f64) -> Result<f64> {
    if b.is_finite() && b > 0.0 {
        Ok(b)
    } else {
        Err(Error::Baseline(format!(
            "L(d = 1, band) = {b}: the homogeneous column has no finite, positive energy in \
             the band, so the objective cannot be normalised"
        )))
    }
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
        // A single Powell search from the homogeneous column measures the baseline as its
        // first evaluation; every other search needs it before its first value.
        let first_is_baseline = spec.method == Method::Powell
            && bits::same_bits(&spec.map.densities(&spec.x0), &spec.homogeneous());
        if baseline.is_none() && !first_is_baseline {
            let b = tokio::select! {
                b = self.measure_baseline(id, &spec) => b?,
                e = stopped(&mut stop) => return Err(e),
            };
            baseline = Some(b);
        }
        tracing::info!(job = %id, replay = replay.len(), method = ?spec.method, "search starts");
        let run = Arc::new(Run {
            inner: Arc::clone(self),
            job_id: id.to_owned(),
            spec: Arc::clone(&spec),
            baseline: Mutex::new(baseline),
            stop,
            progress,
        });
        let result = match &spec.method {
            Method::Powell => {
                run.set_progress(|p| {
                    p.phase = Phase::Powell;
                    p.starts_total = 1;
                    p.starts_running = 1;
                });
                let r = run
                    .powell(
                        Phase::Powell,
                        0,
                        spec.x0.clone(),
                        replay.take(Phase::Powell, 0),
                    )
                    .await?;
                Ok(JobResult {
                    x: r.x,
                    fun: r.fun,
                    nfev: r.nfev as u64,
                    nit: r.nit as u64,
                    status: r.status.code(),
                    message: r.message,
                    direc: r.direc,
                    phases: None,
                })
            }
            Method::MultiStart(points) => {
                run.set_progress(|p| p.phase = Phase::Powell);
                let starts = run
                    .starts(Phase::Powell, points.clone(), &mut replay)
                    .await?;
                run.conclude(None, starts).await
            }
            Method::Global {
                budget,
                polish,
                seed,
            } => {
                let screen = run.screen(*budget, *seed, replay.take_screen()).await?;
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
                let starts = run.starts(Phase::Polish, points, &mut replay).await?;
                run.conclude(Some(summary), starts).await
            }
        };
        result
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
    /// homogeneous column.
    async fn measure_baseline(&self, id: &str, spec: &JobSpec) -> Result<f64> {
        let what = "baseline (d = 1)";
        let densities = spec.homogeneous();
        let (point, _flight) = self.point(id, spec, &densities, what).await?;
        let (b, source, sim) = match point {
            Point::Cached(s) => (s.energy(spec.band()), EvaluationSource::Cache, None),
            Point::Simulated(s) => (s.energy(spec.band()), EvaluationSource::Worker, Some(s)),
            Point::Unstable { message, worker } => {
                return Err(Error::Baseline(format!(
                    "the homogeneous column's simulation failed on {worker}: {message}"
                )))
            }
        };
        let b = check_baseline(b.unwrap_or(f64::NAN))?;
        self.store
            .record_baseline(
                id,
                b,
                source,
                sim.as_ref()
                    .map(|s| (spec.fingerprint.as_str(), &densities[..], s)),
            )
            .await?;
        Ok(b)
    }

    /// The seat of a job asking for `key`: wait for the job already simulating it, or lead.
    fn join_or_lead(&self, key: FlightKey) -> Seat<'_> {
        let mut table = lock(&self.in_flight);
        if let Some(waiting) = table.get(&key) {
            return Seat::Wait(waiting.clone());
        }
        let (answer, waiting) = watch::channel(None);
        table.insert(key.clone(), waiting);
        Seat::Lead(Flight {
            table: &self.in_flight,
            key,
            answer,
        })
    }

    /// The simulation of `densities`: from the cache when it has the job's band, else from
    /// a job simulating the same point right now (SPEC 6: one simulation serves every band
    /// it was asked for), else from the pool. With the point comes the [`Flight`] this job
    /// leads, if any: keep it until the simulation is stored, so that no job asks the pool
    /// for the point between the answer and the cache.
    async fn point(
        &self,
        job_id: &str,
        spec: &JobSpec,
        densities: &[f64],
        what: &str,
    ) -> Result<(Point, Option<Flight<'_>>)> {
        let key: FlightKey = (spec.fingerprint.clone(), bits::encode(densities));
        let flight = loop {
            if let Some(sim) = self.store.simulation(&spec.fingerprint, densities).await? {
                if sim.energy(spec.band()).is_some() {
                    return Ok((Point::Cached(sim), None));
                }
            }
            match self.join_or_lead(key.clone()) {
                Seat::Lead(flight) => break Some(flight),
                Seat::Wait(mut answer) => {
                    let sim = answer
                        .wait_for(Option::is_some)
                        .await
                        .ok()
                        .and_then(|s| s.clone());
                    match sim {
                        // The same bits a simulation of our own would give (workers are
                        // deterministic); served like a cache hit.
                        Some(sim) if sim.energy(spec.band()).is_some() => {
                            return Ok((Point::Cached(sim), None))
                        }
                        // It lacked our band: simulate with ours.
                        Some(_) => break None,
                        // It failed or was cancelled: look again (cache, or lead).
                        None => continue,
                    }
                }
            }
        };
        let request = proto::EvaluationRequest {
            experiment: spec.request.experiment.clone(),
            densities: densities.to_vec(),
            bands: spec.bands.clone(),
            spectrum: false,
        };
        match self.pool.evaluate(job_id, &request).await {
            Ok(Outcome::Simulated { response, worker }) => {
                let sim = Simulation {
                    bands: spec
                        .bands
                        .iter()
                        .copied()
                        .zip(response.band_energy.iter().copied())
                        .collect(),
                    time_step: response.time_step,
                    steps: response.steps,
                    elapsed_s: response.elapsed_s,
                    worker,
                };
                if let Some(flight) = &flight {
                    flight.land(&sim);
                }
                Ok((Point::Simulated(sim), flight))
            }
            Ok(Outcome::Unstable { message, worker }) => {
                Ok((Point::Unstable { message, worker }, None))
            }
            Err(DispatchError::Exhausted { attempts, cause }) => Err(Error::EvaluationFailed {
                what: what.to_owned(),
                attempts,
                cause,
            }),
            Err(DispatchError::Rejected {
                worker,
                status,
                message,
            }) => Err(Error::WorkerRejected {
                what: what.to_owned(),
                worker,
                status,
                message,
            }),
            Err(DispatchError::Closed) => Err(Error::ShuttingDown),
        }
    }
}

/// A job's stored rows, by the search that asked for them.
struct Replays {
    total: usize,
    by_search: HashMap<(Phase, u64), Vec<Replayed>>,
}

impl Replays {
    /// Groups rows (in `seq` order) by `(phase, start)`, each group in `step` order; a
    /// Powell search's steps must run from 0 without gaps (it asks one point at a time).
    fn new(rows: Vec<Replayed>) -> Result<Replays> {
        let total = rows.len();
        let mut by_search: HashMap<(Phase, u64), Vec<Replayed>> = HashMap::new();
        for r in rows {
            by_search.entry((r.phase, r.start)).or_default().push(r);
        }
        for ((phase, start), rows) in &mut by_search {
            rows.sort_by_key(|r| r.step);
            if *phase != Phase::Screen {
                if let Some((i, r)) = rows.iter().enumerate().find(|(i, r)| r.step != *i as u64) {
                    return Err(Error::Corrupt(format!(
                        "evaluations: {phase} search {start} has no step {i} before step {}",
                        r.step
                    )));
                }
            }
        }
        Ok(Replays { total, by_search })
    }

    fn len(&self) -> usize {
        self.total
    }

    /// The rows of one Powell search, in step order.
    fn take(&mut self, phase: Phase, start: u64) -> Vec<Replayed> {
        self.by_search.remove(&(phase, start)).unwrap_or_default()
    }

    /// The screen's rows by step.
    fn take_screen(&mut self) -> HashMap<u64, Replayed> {
        self.take(Phase::Screen, 0)
            .into_iter()
            .map(|r| (r.step, r))
            .collect()
    }
}

/// How one Powell search of a multi-start or global job ended.
struct StartOutcome {
    phase: Phase,
    start: u64,
    x0: Vec<f64>,
    result: Result<PowellResult>,
}

/// Whether a Powell search's error ends only that search (the job goes on with the others)
/// rather than the job: its evaluations could not be made, or Powell itself gave up.
fn ends_only_the_search(e: &Error) -> bool {
    matches!(
        e,
        Error::EvaluationFailed { .. } | Error::WorkerRejected { .. } | Error::Search(_)
    )
}

/// One running job: what its searches share.
struct Run {
    inner: Arc<Inner>,
    job_id: String,
    spec: Arc<JobSpec>,
    /// `None` only before a single Powell search's first evaluation (see `drive`).
    baseline: Mutex<Option<f64>>,
    stop: watch::Receiver<Stop>,
    progress: Arc<Mutex<JobProgress>>,
}

impl Run {
    fn set_progress(&self, f: impl FnOnce(&mut JobProgress)) {
        f(&mut lock(&self.progress));
    }

    fn emit(&self, ev: Progress) {
        self.inner.metrics.served(ev.served);
        let _ = self.inner.progress.send(ev);
    }

    /// One Powell search from `x0` on a blocking thread, replaying `replay` first.
    async fn powell(
        self: &Arc<Self>,
        phase: Phase,
        start: u64,
        x0: Vec<f64>,
        replay: Vec<Replayed>,
    ) -> Result<PowellResult> {
        let mut objective = Objective {
            run: Arc::clone(self),
            handle: Handle::current(),
            phase,
            start,
            replay,
            step: 0,
        };
        let options = self.spec.powell.clone();
        let result =
            tokio::task::spawn_blocking(move || try_minimize_powell(&mut objective, &x0, &options))
                .await
                .map_err(|e| Error::Internal(format!("search thread: {e}")))?;
        match result {
            Ok(r) => Ok(r),
            Err(TryPowellError::Objective { error, .. }) => Err(error),
            Err(TryPowellError::Powell(e)) => Err(Error::Search(e.to_string())),
        }
    }

    /// Powell searches from every point at once (`start` = the point's index). An error
    /// that ends only its search is kept in its outcome; any other ends the job.
    async fn starts(
        self: &Arc<Self>,
        phase: Phase,
        points: Vec<Vec<f64>>,
        replay: &mut Replays,
    ) -> Result<Vec<StartOutcome>> {
        let total = points.len() as u64;
        self.set_progress(|p| {
            p.starts_total = total;
            p.starts_running = total;
            p.starts_done = 0;
        });
        let mut set = tokio::task::JoinSet::new();
        for (k, x0) in points.into_iter().enumerate() {
            let start = k as u64;
            let rows = replay.take(phase, start);
            let run = Arc::clone(self);
            set.spawn(async move {
                let result = run.powell(phase, start, x0.clone(), rows).await;
                run.set_progress(|p| {
                    p.starts_running -= 1;
                    p.starts_done += 1;
                });
                StartOutcome {
                    phase,
                    start,
                    x0,
                    result,
                }
            });
        }
        let mut outcomes = Vec::new();
        while let Some(done) = set.join_next().await {
            outcomes.push(done.map_err(|e| Error::Internal(format!("search task: {e}")))?);
        }
        outcomes.sort_by_key(|o| o.start);
        // The first error (in start order) that is not one search's own ends the job; a
        // cancel or shutdown reaches every search, so any of them reports it.
        if let Some(i) = outcomes
            .iter()
            .position(|o| o.result.as_ref().is_err_and(|e| !ends_only_the_search(e)))
        {
            outcomes.swap_remove(i).result?;
        }
        Ok(outcomes)
    }

    /// The screen of binary layouts: each batch goes to the pool at once, its values come
    /// back in any order, and the next batch is chosen from them.
    async fn screen(
        self: &Arc<Self>,
        budget: u64,
        seed: u64,
        replay: HashMap<u64, Replayed>,
    ) -> Result<Screen> {
        let nc = self.spec.dimension;
        let mut screen = Screen::new(nc, budget, seed);
        self.set_progress(|p| {
            p.phase = Phase::Screen;
            p.screen_total = screen.total();
            p.screen_done = 0;
        });
        loop {
            let batch = screen.next_batch();
            if batch.is_empty() {
                return Ok(screen);
            }
            // New layouts go out at most `window` at a time (enough to fill the pool; a
            // bounded memory whatever the budget); which ones are out never changes the
            // screen, which takes the batch's values in any order.
            let window = SCREEN_WINDOW.max(2 * self.inner.pool.capacity());
            let mut fresh = Vec::new();
            for (step, layout) in batch {
                let x = screen::layout_x(layout, nc);
                let Some(r) = replay.get(&step) else {
                    fresh.push((step, layout, x));
                    continue;
                };
                if !bits::same_bits(&r.x, &x) {
                    return Err(Error::ReplayDiverged {
                        seq: r.seq,
                        detail: format!(
                            "screen step {step}: stored x = {:?}, the screen asked for \
                             x = {x:?}",
                            r.x
                        ),
                    });
                }
                self.emit(Progress {
                    job_id: self.job_id.clone(),
                    seq: r.seq,
                    phase: Phase::Screen,
                    value: r.value,
                    served: Served::Replay,
                    wall: Duration::ZERO,
                    worker_elapsed: 0.0,
                });
                screen.record(layout, r.value);
                self.set_progress(|p| p.screen_done += 1);
            }
            // Dropping the set (an error, a stop) aborts the evaluations still out; the
            // rows already stored are replayed at the next start.
            let mut set = tokio::task::JoinSet::new();
            let mut fresh = fresh.into_iter();
            loop {
                while set.len() < window {
                    let Some((step, layout, x)) = fresh.next() else {
                        break;
                    };
                    let run = Arc::clone(self);
                    set.spawn(async move {
                        let v = run.evaluate(Phase::Screen, 0, step, &x).await;
                        (layout, v)
                    });
                }
                let Some(done) = set.join_next().await else {
                    break;
                };
                let (layout, value) =
                    done.map_err(|e| Error::Internal(format!("screen task: {e}")))?;
                screen.record(layout, value?);
                self.set_progress(|p| p.screen_done += 1);
            }
        }
    }

    /// The result of a multi-start or global job: the best point evaluated (SPEC 7; ties
    /// go to the earlier search and step, never to timing), the SciPy fields of the
    /// best-ending search, every search's summary, and `nfev` = every evaluation of the job.
    async fn conclude(
        &self,
        screen: Option<ScreenSummary>,
        outcomes: Vec<StartOutcome>,
    ) -> Result<JobResult> {
        let summaries: Vec<StartSummary> = outcomes
            .iter()
            .map(|o| match &o.result {
                Ok(r) => StartSummary {
                    phase: o.phase,
                    start: o.start,
                    x0: o.x0.clone(),
                    x: r.x.clone(),
                    fun: r.fun.is_finite().then_some(r.fun),
                    nfev: r.nfev as u64,
                    nit: r.nit as u64,
                    status: r.status.code(),
                    message: r.message.clone(),
                },
                Err(e) => StartSummary {
                    phase: o.phase,
                    start: o.start,
                    x0: o.x0.clone(),
                    x: o.x0.clone(),
                    fun: None,
                    nfev: 0,
                    nit: 0,
                    status: -1,
                    message: format!("failed: {e}"),
                },
            })
            .collect();
        let winner = outcomes
            .iter()
            .filter_map(|o| o.result.as_ref().ok().map(|r| (o, r)))
            .filter(|(_, r)| !r.fun.is_nan())
            .min_by(|a, b| a.1.fun.total_cmp(&b.1.fun).then(a.0.start.cmp(&b.0.start)));
        let Some((_, won)) = winner else {
            let why = outcomes
                .iter()
                .find_map(|o| o.result.as_ref().err())
                .map_or_else(
                    || "every search ended on NaN".to_owned(),
                    ToString::to_string,
                );
            return Err(Error::Search(format!(
                "none of the {} Powell searches found a finite value; first failure: {why}",
                outcomes.len()
            )));
        };
        let rows = self.inner.store.replay(&self.job_id).await?;
        let rank = |p: Phase| match p {
            Phase::Screen => 0,
            Phase::Polish | Phase::Powell => 1,
        };
        let best = rows.iter().filter(|r| !r.value.is_nan()).min_by(|a, b| {
            a.value
                .total_cmp(&b.value)
                .then(rank(a.phase).cmp(&rank(b.phase)))
                .then(a.start.cmp(&b.start))
                .then(a.step.cmp(&b.step))
        });
        let (x, fun) = match best {
            Some(r) if r.value <= won.fun => (r.x.clone(), r.value),
            _ => (won.x.clone(), won.fun),
        };
        Ok(JobResult {
            x,
            fun,
            nfev: rows.len() as u64,
            nit: won.nit as u64,
            status: won.status.code(),
            message: won.message.clone(),
            direc: won.direc.clone(),
            phases: Some(Phases {
                screen,
                starts: summaries,
            }),
        })
    }

    /// A new evaluation of `x` for search `(phase, start)` at `step`: looked up or
    /// simulated (module docs, steps 2 to 4), stored, then returned.
    async fn evaluate(&self, phase: Phase, start: u64, step: u64, x: &[f64]) -> Result<f64> {
        let started = Instant::now();
        let mut stop = self.stop.clone();
        let (value, seq, served, elapsed) = tokio::select! {
            r = self.evaluate_new(phase, start, step, x) => r?,
            e = stopped(&mut stop) => return Err(e),
        };
        self.emit(Progress {
            job_id: self.job_id.clone(),
            seq,
            phase,
            value,
            served,
            wall: started.elapsed(),
            worker_elapsed: elapsed,
        });
        Ok(value)
    }

    async fn evaluate_new(
        &self,
        phase: Phase,
        start: u64,
        step: u64,
        x: &[f64],
    ) -> Result<(f64, u64, Served, f64)> {
        let spec = &self.spec;
        let densities = spec.map.densities(x);
        // A single search's steps are its rows' seq: name them as before.
        let what = if spec.method == Method::Powell {
            format!("seq {step}")
        } else {
            format!("{phase} search {start} step {step}")
        };
        let mut row = NewEvaluation {
            job_id: self.job_id.clone(),
            phase,
            start,
            step,
            x: x.to_vec(),
            densities: densities.clone(),
            bands: Vec::new(),
            band_energy: f64::NAN,
            value: f64::NAN,
            source: EvaluationSource::Worker,
            worker: None,
            elapsed_s: 0.0,
            time_step: None,
            steps: None,
            failure: None,
        };
        let mut to_cache = None;
        // Held until the row (and its simulation) is stored.
        let mut _flight = None;
        if densities.iter().any(|d| !d.is_finite()) {
            row.failure = Some("x is not finite: nothing was simulated".to_owned());
        } else {
            let (point, flight) = self
                .inner
                .point(&self.job_id, spec, &densities, &what)
                .await?;
            _flight = flight;
            match point {
                Point::Cached(sim) => {
                    row.source = EvaluationSource::Cache;
                    row.band_energy = sim.energy(spec.band()).unwrap_or(f64::NAN);
                    row.bands = sim.bands;
                    row.time_step = Some(sim.time_step);
                    row.steps = Some(sim.steps);
                }
                Point::Simulated(sim) => {
                    row.band_energy = sim.energy(spec.band()).unwrap_or(f64::NAN);
                    row.bands = sim.bands.clone();
                    row.worker = Some(sim.worker.clone());
                    row.elapsed_s = sim.elapsed_s;
                    row.time_step = Some(sim.time_step);
                    row.steps = Some(sim.steps);
                    to_cache = Some(sim);
                }
                Point::Unstable { message, worker } => {
                    row.worker = Some(worker);
                    row.failure = Some(message);
                }
            }
        }
        let known = *lock(&self.baseline);
        let mut new_baseline = None;
        let baseline = match known {
            Some(b) => b,
            None => {
                // Only reached for a single Powell search's step 0 at the homogeneous
                // column (see `drive`).
                if let Some(f) = &row.failure {
                    return Err(Error::Baseline(format!(
                        "the homogeneous column's simulation failed: {f}"
                    )));
                }
                let b = check_baseline(row.band_energy)?;
                new_baseline = Some(b);
                b
            }
        };
        row.value = row.band_energy / baseline;
        let seq = self
            .inner
            .store
            .record(
                &row,
                to_cache.as_ref().map(|s| (spec.fingerprint.as_str(), s)),
                new_baseline,
            )
            .await?;
        if new_baseline.is_some() {
            *lock(&self.baseline) = new_baseline;
        }
        Ok((row.value, seq, Served::from(row.source), row.elapsed_s))
    }
}

/// The objective of one Powell search (runs on the search's blocking thread): stored rows
/// first (checked bit for bit), then new evaluations.
struct Objective {
    run: Arc<Run>,
    handle: Handle,
    phase: Phase,
    start: u64,
    replay: Vec<Replayed>,
    step: u64,
}

impl TryObjective for Objective {
    type Error = Error;

    fn try_evaluate(&mut self, x: &[f64]) -> Result<f64> {
        if let Some(e) = self.run.stop.borrow().error() {
            return Err(e);
        }
        let step = self.step;
        if let Some(r) = usize::try_from(step).ok().and_then(|i| self.replay.get(i)) {
            if !bits::same_bits(&r.x, x) {
                return Err(Error::ReplayDiverged {
                    seq: r.seq,
                    detail: format!(
                        "{} search {} step {step}: stored x = {:?}, the search asked for \
                         x = {x:?}",
                        self.phase, self.start, r.x
                    ),
                });
            }
            let value = r.value;
            self.run.emit(Progress {
                job_id: self.run.job_id.clone(),
                seq: r.seq,
                phase: self.phase,
                value,
                served: Served::Replay,
                wall: Duration::ZERO,
                worker_elapsed: 0.0,
            });
            self.step += 1;
            return Ok(value);
        }
        let run = Arc::clone(&self.run);
        let value = self
            .handle
            .block_on(run.evaluate(self.phase, self.start, step, x))?;
        self.step += 1;
        Ok(value)
    }
}
