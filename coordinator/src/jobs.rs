//! Running jobs: one Powell search per job on a blocking thread, its objective backed by
//! the store and the pool, and the job life cycle around it.
//!
//! The objective's `k`-th call of a job (`seq = k`):
//! 1. if the job has a stored evaluation `k` (a resumed or replayed search), its `x` must
//!    equal the requested point bit for bit (else the job fails: "replay diverged at seq
//!    k"), and its stored value is returned: no network, no simulation;
//! 2. else, if the simulation cache holds the point's densities (exact bits) for the
//!    experiment with the job's band, a row with source `cache` is stored;
//! 3. else, if another job is simulating the same point right now (same fingerprint, same
//!    density bits), the job waits for that simulation and stores it as `cache` too: one
//!    simulation serves every band it was asked for, and the bits are those the job's own
//!    would have (a [`Flight`] is held until the leader's row is stored, so no third job
//!    asks the pool in between);
//! 4. else the point is evaluated by the pool (the blocking thread waits on the async side),
//!    and the row (with the simulation, merged into the cache) is stored.
//!
//! Rows are committed before the value is returned to the search. Powell's sequence of
//! points is a pure function of the values it was given, so re-running a search from its
//! start against its stored rows reproduces it bit for bit, and then continues it: that is
//! the whole of resume, after a crash as after a cancel.
//!
//! Normalisation: `value = L(d(X), band) / baseline` with `baseline = L(d = 1, band)`, the
//! homogeneous column. When `d(x0)` is exactly the homogeneous column (the default
//! `x0 = pi/2` over a range centred on 1), the first evaluation is the baseline and its
//! value is 1; otherwise the baseline is measured first (through the same cache and pool)
//! and kept with the job only (it is not one of the search's evaluations, so
//! `nfev == rows`). A baseline that is 0 or not finite fails the job.
//!
//! Unstable simulations: a worker's 500 `simulation_failed` is recorded as a row with value
//! NaN (band energy NULL, the message in `failure`) and NaN goes to Powell, which handles
//! it as SciPy does. Such failures are not put into the shared cache. A non-finite `X`
//! (which Powell can only reach through NaN values) is not simulated: its value is NaN.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use proto::{EvaluationSource, JobResult, JobStatus};
use tokio::runtime::Handle;
use tokio::sync::{broadcast, watch, Semaphore};

use crate::bits;
use crate::error::{Error, Result};
use crate::metrics::{Metrics, Served};
use crate::pool::{DispatchError, Outcome, Pool};
use crate::powell::{try_minimize_powell, TryObjective, TryPowellError};
use crate::spec::JobSpec;
use crate::store::{NewEvaluation, Replayed, Simulation, Store};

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
    /// The evaluation's position.
    pub seq: u64,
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
        active.insert(
            id.to_owned(),
            Active {
                stop: stop_tx,
                done: done_rx,
            },
        );
        let inner = Arc::clone(&self.inner);
        let id = id.to_owned();
        tokio::spawn(async move {
            let outcome = Inner::drive(&inner, &id, stop_rx).await;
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
    ) -> Result<JobResult> {
        let permit = tokio::select! {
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
        let replay = self.store.replay(id).await?;
        let mut baseline = job.baseline;
        let homogeneous = spec.homogeneous();
        let starts_homogeneous = bits::same_bits(&spec.map.densities(&spec.x0), &homogeneous);
        if baseline.is_none() && !starts_homogeneous {
            let b = tokio::select! {
                b = self.measure_baseline(id, &spec) => b?,
                e = stopped(&mut stop) => return Err(e),
            };
            baseline = Some(b);
        }
        tracing::info!(job = %id, replay = replay.len(), "search starts");
        let mut objective = Objective {
            inner: Arc::clone(self),
            handle: Handle::current(),
            job_id: id.to_owned(),
            spec: Arc::clone(&spec),
            replay,
            seq: 0,
            baseline,
            stop,
        };
        let result = tokio::task::spawn_blocking(move || {
            let r = try_minimize_powell(&mut objective, &spec.x0, &spec.powell);
            drop(permit);
            r
        })
        .await
        .map_err(|e| Error::Internal(format!("search thread: {e}")))?;
        match result {
            Ok(r) => Ok(JobResult {
                x: r.x,
                fun: r.fun,
                nfev: r.nfev as u64,
                nit: r.nit as u64,
                status: r.status.code(),
                message: r.message,
                direc: r.direc,
            }),
            Err(TryPowellError::Objective { error, .. }) => Err(error),
            Err(TryPowellError::Powell(e)) => Err(Error::Search(e.to_string())),
        }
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
        let (point, _flight) = self.point(spec, &densities, what).await?;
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
        match self.pool.evaluate(&request).await {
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

/// The objective of one job's search (runs on the search's blocking thread).
struct Objective {
    inner: Arc<Inner>,
    handle: Handle,
    job_id: String,
    spec: Arc<JobSpec>,
    replay: Vec<Replayed>,
    seq: u64,
    baseline: Option<f64>,
    stop: watch::Receiver<Stop>,
}

impl Objective {
    fn emit(&self, seq: u64, value: f64, served: Served, started: Instant, worker_elapsed: f64) {
        self.inner.metrics.served(served);
        let _ = self.inner.progress.send(Progress {
            job_id: self.job_id.clone(),
            seq,
            value,
            served,
            wall: started.elapsed(),
            worker_elapsed,
        });
    }

    /// Steps 2 and 3 of the module docs: a new evaluation, stored before it is returned.
    async fn evaluate_new(&mut self, seq: u64, x: &[f64]) -> Result<(f64, Served, f64)> {
        let spec = Arc::clone(&self.spec);
        let densities = spec.map.densities(x);
        let what = format!("seq {seq}");
        let mut row = NewEvaluation {
            job_id: self.job_id.clone(),
            seq,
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
            let mut stop = self.stop.clone();
            let (point, flight) = tokio::select! {
                p = self.inner.point(&spec, &densities, &what) => p?,
                e = stopped(&mut stop) => return Err(e),
            };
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
        let mut new_baseline = None;
        let baseline = match self.baseline {
            Some(b) => b,
            None => {
                // Only reached for seq 0 at the homogeneous column (see `drive`).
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
        self.inner
            .store
            .record(
                &row,
                to_cache.as_ref().map(|s| (spec.fingerprint.as_str(), s)),
                new_baseline,
            )
            .await?;
        if new_baseline.is_some() {
            self.baseline = new_baseline;
        }
        Ok((row.value, Served::from(row.source), row.elapsed_s))
    }
}

impl TryObjective for Objective {
    type Error = Error;

    fn try_evaluate(&mut self, x: &[f64]) -> Result<f64> {
        let started = Instant::now();
        if let Some(e) = self.stop.borrow().error() {
            return Err(e);
        }
        let seq = self.seq;
        if let Some(r) = usize::try_from(seq).ok().and_then(|i| self.replay.get(i)) {
            if !bits::same_bits(&r.x, x) {
                return Err(Error::ReplayDiverged {
                    seq,
                    detail: format!("stored x = {:?}, the search asked for x = {x:?}", r.x),
                });
            }
            let value = r.value;
            self.seq += 1;
            self.emit(seq, value, Served::Replay, started, 0.0);
            return Ok(value);
        }
        let handle = self.handle.clone();
        let (value, served, elapsed) = handle.block_on(self.evaluate_new(seq, x))?;
        self.seq += 1;
        self.emit(seq, value, served, started, elapsed);
        Ok(value)
    }
}
