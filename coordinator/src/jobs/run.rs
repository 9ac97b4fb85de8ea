//! One running job: its searches (the screen, Powell and L-BFGS-B searches), their shared
//! state ([`Run`]), the replay of stored rows by search ([`Replays`]) and the objectives a
//! Powell search ([`Objective`], over `X`) and an L-BFGS-B search ([`GradObjective`], over
//! the densities, with the gradient) call.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use proto::{EvaluationSource, JobProgress, JobResult, Phase, Phases, ScreenSummary, StartSummary};
use tokio::runtime::Handle;
use tokio::sync::watch;

use super::point::{Check, Point};
use super::{check_baseline, lock, stopped, Inner, Progress, Stop, SCREEN_WINDOW};
use crate::bits;
use crate::error::{Error, Result};
use crate::lbfgsb::{try_minimize_lbfgsb, LbfgsbResult, TryGradObjective, TryLbfgsbError};
use crate::metrics::Served;
use crate::powell::{try_minimize_powell, PowellResult, TryObjective, TryPowellError};
use crate::search::screen::{self, Screen};
use crate::search::{Local, Method};
use crate::spec::JobSpec;
use crate::store::{NewEvaluation, Replayed};

/// A job's stored rows, by the search that asked for them.
pub(super) struct Replays {
    total: usize,
    by_search: HashMap<(Phase, u64), Vec<Replayed>>,
}

impl Replays {
    /// Groups rows (in `seq` order) by `(phase, start)`, each group in `step` order; a
    /// local search's steps must run from 0 without gaps (it asks one point at a time).
    pub(super) fn new(rows: Vec<Replayed>) -> Result<Replays> {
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

    pub(super) fn len(&self) -> usize {
        self.total
    }

    /// The rows of one local search, in step order.
    pub(super) fn take(&mut self, phase: Phase, start: u64) -> Vec<Replayed> {
        self.by_search.remove(&(phase, start)).unwrap_or_default()
    }

    /// The screen's rows by step.
    pub(super) fn take_screen(&mut self) -> HashMap<u64, Replayed> {
        self.take(Phase::Screen, 0)
            .into_iter()
            .map(|r| (r.step, r))
            .collect()
    }
}

/// How one local search ended, in SciPy's fields, whichever search it was: a Powell
/// search's `direc`, or an L-BFGS-B search's `jac` and `njev`.
pub(super) struct LocalResult {
    /// The final unknowns (an L-BFGS-B search's densities mapped back to `X`).
    pub(super) x: Vec<f64>,
    /// The final densities, as evaluated.
    pub(super) densities: Vec<f64>,
    pub(super) fun: f64,
    pub(super) nfev: u64,
    pub(super) nit: u64,
    pub(super) status: i32,
    pub(super) message: String,
    pub(super) direc: Option<Vec<Vec<f64>>>,
    pub(super) jac: Option<Vec<f64>>,
    pub(super) njev: Option<u64>,
}

impl LocalResult {
    fn of_powell(r: PowellResult, spec: &JobSpec) -> LocalResult {
        LocalResult {
            densities: spec.map.densities(&r.x),
            x: r.x,
            fun: r.fun,
            nfev: r.nfev as u64,
            nit: r.nit as u64,
            status: r.status.code(),
            message: r.message,
            direc: Some(r.direc),
            jac: None,
            njev: None,
        }
    }

    fn of_lbfgsb(r: LbfgsbResult, spec: &JobSpec) -> LocalResult {
        LocalResult {
            x: spec.map.unknowns(&r.x),
            densities: r.x,
            fun: r.fun,
            nfev: r.nfev,
            nit: r.nit,
            // SciPy's codes are 0, 1 and 2.
            status: i32::try_from(r.status.code()).unwrap_or(i32::MAX),
            message: r.message,
            direc: None,
            jac: Some(r.jac),
            njev: Some(r.njev),
        }
    }

    /// The job's result when this search is the job's only one.
    pub(super) fn into_result(self) -> JobResult {
        JobResult {
            x: self.x,
            densities: self.densities,
            fun: self.fun,
            nfev: self.nfev,
            nit: self.nit,
            status: self.status,
            message: self.message,
            direc: self.direc,
            jac: self.jac,
            njev: self.njev,
            phases: None,
            terms: None,
        }
    }
}

/// How one local search of a multi-start or global job ended.
pub(super) struct StartOutcome {
    phase: Phase,
    start: u64,
    x0: Vec<f64>,
    result: Result<LocalResult>,
}

/// Whether a local search's error ends only that search (the job goes on with the others)
/// rather than the job: its evaluations could not be made, or the search itself gave up.
fn ends_only_the_search(e: &Error) -> bool {
    matches!(
        e,
        Error::EvaluationFailed { .. } | Error::WorkerRejected { .. } | Error::Search(_)
    )
}

/// One running job: what its searches share.
pub(super) struct Run {
    pub(super) inner: Arc<Inner>,
    pub(super) job_id: String,
    pub(super) spec: Arc<JobSpec>,
    /// `None` only before a single Powell search's first evaluation (see `drive`).
    pub(super) baseline: Mutex<Option<Vec<f64>>>,
    /// The lowest value stored for the job so far: an untrusted worker's value below it is
    /// checked before the search sees it (`point::Check`).
    pub(super) best: Mutex<f64>,
    pub(super) stop: watch::Receiver<Stop>,
    pub(super) progress: Arc<Mutex<JobProgress>>,
}

impl Run {
    pub(super) fn set_progress(&self, f: impl FnOnce(&mut JobProgress)) {
        f(&mut lock(&self.progress));
    }

    fn emit(&self, ev: Progress) {
        self.inner.metrics.served(ev.served);
        let _ = self.inner.progress.send(ev);
    }

    /// One local search from `x0` (in `X`), replaying `replay` first.
    pub(super) async fn local(
        self: &Arc<Self>,
        local: Local,
        phase: Phase,
        start: u64,
        x0: Vec<f64>,
        replay: Vec<Replayed>,
    ) -> Result<LocalResult> {
        match local {
            Local::Powell => Ok(LocalResult::of_powell(
                self.powell(phase, start, x0, replay).await?,
                &self.spec,
            )),
            Local::Lbfgsb => Ok(LocalResult::of_lbfgsb(
                self.lbfgsb(phase, start, x0, replay).await?,
                &self.spec,
            )),
        }
    }

    /// One L-BFGS-B search from `d(x0)` over the densities, within `density_range`, on a
    /// blocking thread, replaying `replay` first.
    ///
    /// Its `fun` is the value at its `x`, `delta` (SPEC section 7), like every other
    /// search's: after an abnormal stop SciPy reports the restored `x` and `jac` with the
    /// last trial point's value, which the job would otherwise show beside the wrong
    /// densities. The status and message still say how it stopped.
    async fn lbfgsb(
        self: &Arc<Self>,
        phase: Phase,
        start: u64,
        x0: Vec<f64>,
        replay: Vec<Replayed>,
    ) -> Result<LbfgsbResult> {
        let mut objective = GradObjective {
            run: Arc::clone(self),
            handle: Handle::current(),
            phase,
            start,
            replay,
            step: 0,
            given: Vec::new(),
        };
        let d0 = self.spec.map.densities(&x0);
        let bounds = self.spec.bounds.clone();
        let options = self.spec.lbfgsb.clone();
        let (result, objective) = tokio::task::spawn_blocking(move || {
            let r = try_minimize_lbfgsb(&mut objective, &d0, &bounds, &options);
            (r, objective)
        })
        .await
        .map_err(|e| Error::Internal(format!("search thread: {e}")))?;
        match result {
            Ok(mut r) => {
                if let Some((_, value)) = objective
                    .given
                    .iter()
                    .rev()
                    .find(|(d, _)| bits::same_bits(d, &r.x))
                {
                    r.fun = *value;
                }
                Ok(r)
            }
            Err(TryLbfgsbError::Objective { error, .. }) => Err(error),
            Err(e) => Err(Error::Search(e.to_string())),
        }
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

    /// Local searches from every point at once (`start` = the point's index). An error
    /// that ends only its search is kept in its outcome; any other ends the job.
    pub(super) async fn starts(
        self: &Arc<Self>,
        local: Local,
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
                let result = run.local(local, phase, start, x0.clone(), rows).await;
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
    /// With `flips`, the ranked screen: the layouts it names are asked with the gradient.
    pub(super) async fn screen(
        self: &Arc<Self>,
        budget: u64,
        seed: u64,
        flips: Option<usize>,
        replay: HashMap<u64, Replayed>,
    ) -> Result<Screen> {
        let nc = self.spec.dimension;
        let mut screen = match flips {
            Some(f) => Screen::ranked(nc, budget, seed, f),
            None => Screen::new(nc, budget, seed),
        };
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
                let want = screen.wants_gradient(layout);
                let Some(r) = replay.get(&step) else {
                    fresh.push((step, layout, x, want));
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
                screen.record_with_gradient(
                    layout,
                    r.value,
                    want.then(|| r.gradient.clone()).flatten(),
                );
                self.set_progress(|p| p.screen_done += 1);
            }
            // Dropping the set (an error, a stop) aborts the evaluations still out; the
            // rows already stored are replayed at the next start.
            let mut set = tokio::task::JoinSet::new();
            let mut fresh = fresh.into_iter();
            loop {
                while set.len() < window {
                    let Some((step, layout, x, want)) = fresh.next() else {
                        break;
                    };
                    let run = Arc::clone(self);
                    set.spawn(async move {
                        let d = run.spec.map.densities(&x);
                        let v = run.evaluate(Phase::Screen, 0, step, &x, &d, want).await;
                        (layout, v)
                    });
                }
                let Some(done) = set.join_next().await else {
                    break;
                };
                let (layout, answer) =
                    done.map_err(|e| Error::Internal(format!("screen task: {e}")))?;
                let (value, gradient) = answer?;
                screen.record_with_gradient(layout, value, gradient);
                self.set_progress(|p| p.screen_done += 1);
            }
        }
    }

    /// The result of a multi-start or global job: the best point evaluated (SPEC 7; ties
    /// go to the earlier search and step, never to timing), the SciPy fields of the
    /// best-ending search, every search's summary, and `nfev` = every evaluation of the job.
    /// An L-BFGS-B job's `jac` is the gradient stored for the best point.
    pub(super) async fn conclude(
        &self,
        local: Local,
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
                    nfev: r.nfev,
                    nit: r.nit,
                    status: r.status,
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
                "none of the {} {} searches found a finite value; first failure: {why}",
                outcomes.len(),
                local.name()
            )));
        };
        let rows = self.inner.store.replay(&self.job_id).await?;
        let rank = |p: Phase| match p {
            Phase::Screen => 0,
            Phase::Polish | Phase::Powell | Phase::Lbfgsb => 1,
        };
        let best = rows.iter().filter(|r| !r.value.is_nan()).min_by(|a, b| {
            a.value
                .total_cmp(&b.value)
                .then(rank(a.phase).cmp(&rank(b.phase)))
                .then(a.start.cmp(&b.start))
                .then(a.step.cmp(&b.step))
        });
        let (x, densities, fun, jac) = match best {
            Some(r) if r.value <= won.fun => {
                // A screened layout has no gradient of its own; the polish that started
                // on it evaluated the same densities with one.
                let jac = won.jac.as_ref().and_then(|_| {
                    rows.iter()
                        .filter(|o| bits::same_bits(&o.densities, &r.densities))
                        .find_map(|o| o.gradient.clone())
                });
                (r.x.clone(), r.densities.clone(), r.value, jac)
            }
            _ => (
                won.x.clone(),
                won.densities.clone(),
                won.fun,
                won.jac.clone(),
            ),
        };
        Ok(JobResult {
            x,
            densities,
            fun,
            nfev: rows.len() as u64,
            nit: won.nit,
            status: won.status,
            message: won.message.clone(),
            direc: won.direc.clone(),
            jac,
            njev: won.njev.map(|_| {
                rows.iter()
                    .filter(|r| r.phase != Phase::Screen && r.gradient.is_some())
                    .count() as u64
            }),
            phases: Some(Phases {
                screen,
                starts: summaries,
            }),
            terms: None,
        })
    }

    /// A new evaluation of the point `x` (whose densities are `densities`) for search
    /// `(phase, start)` at `step`: looked up or simulated (module docs, steps 2 to 4), with
    /// the gradient when `gradient`, stored, then returned: the value and its gradient in
    /// the densities (`None` when none was computed).
    async fn evaluate(
        &self,
        phase: Phase,
        start: u64,
        step: u64,
        x: &[f64],
        densities: &[f64],
        gradient: bool,
    ) -> Result<(f64, Option<Vec<f64>>)> {
        let started = Instant::now();
        let mut stop = self.stop.clone();
        let (value, grad, seq, served, elapsed) = tokio::select! {
            r = self.evaluate_new(phase, start, step, x, densities, gradient) => r?,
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
        Ok((value, grad))
    }

    async fn evaluate_new(
        &self,
        phase: Phase,
        start: u64,
        step: u64,
        x: &[f64],
        densities: &[f64],
        gradient: bool,
    ) -> Result<(f64, Option<Vec<f64>>, u64, Served, f64)> {
        let spec = &self.spec;
        let densities = densities.to_vec();
        // A single Powell search's steps are its rows' seq: name them as before.
        let what = if spec.method == Method::Single(Local::Powell) {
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
            objective_energies: None,
            value: f64::NAN,
            gradient: None,
            source: EvaluationSource::Worker,
            worker: None,
            elapsed_s: 0.0,
            time_step: None,
            steps: None,
            failure: None,
        };
        let mut to_cache = None;
        // `L` of every objective band, and their `dL / dd` when the simulation has them.
        let mut energies: Option<Vec<f64>> = None;
        let mut gradients: Option<Vec<Vec<f64>>> = None;
        // Held until the row (and its simulation) is stored.
        let mut _flight = None;
        if densities.iter().any(|d| !d.is_finite()) {
            row.failure = Some("x is not finite: nothing was simulated".to_owned());
        } else {
            let check = Check {
                baseline: lock(&self.baseline).clone(),
                best: *lock(&self.best),
            };
            let (point, flight) = self
                .inner
                .point(&self.job_id, spec, &densities, gradient, &what, check)
                .await?;
            _flight = flight;
            match point {
                Point::Cached(sim) => {
                    row.source = EvaluationSource::Cache;
                    (energies, gradients) = objective_of(spec, &sim);
                    row.bands = sim.bands;
                    row.time_step = Some(sim.time_step);
                    row.steps = Some(sim.steps);
                }
                Point::Simulated(sim) => {
                    (energies, gradients) = objective_of(spec, &sim);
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
        let energies = energies.unwrap_or_else(|| vec![f64::NAN; spec.objective.bands().len()]);
        row.band_energy = energies[0];
        // JSON has no NaN: a row's energies are all finite or not shown.
        if spec.objective.is_filter() && energies.iter().all(|e| e.is_finite()) {
            row.objective_energies = Some(energies.clone());
        }
        let known = lock(&self.baseline).clone();
        let mut new_baseline = None;
        let baseline = match known {
            Some(b) => b,
            None => {
                // Only reached for a single search's step 0 at the homogeneous column (see
                // `drive`).
                if !bits::same_bits(&densities, &spec.homogeneous()) {
                    return Err(Error::Internal(format!(
                        "{what}: no baseline yet, and the point is not the homogeneous column"
                    )));
                }
                if let Some(f) = &row.failure {
                    return Err(Error::Baseline(format!(
                        "the homogeneous column's simulation failed: {f}"
                    )));
                }
                let b = check_baseline(spec, Some(energies.clone()))?;
                new_baseline = Some(b.clone());
                b
            }
        };
        row.value = spec.objective.value(&energies, &baseline);
        row.gradient = gradients.map(|g| {
            let rows: Vec<&[f64]> = g.iter().map(Vec::as_slice).collect();
            spec.objective.gradient(&energies, &rows, &baseline)
        });
        let seq = self
            .inner
            .store
            .record(
                &row,
                to_cache.as_ref().map(|s| (spec.fingerprint.as_str(), s)),
                new_baseline.clone(),
            )
            .await?;
        if new_baseline.is_some() {
            *lock(&self.baseline) = new_baseline;
        }
        {
            let mut best = lock(&self.best);
            if row.value < *best {
                *best = row.value;
            }
        }
        Ok((
            row.value,
            row.gradient,
            seq,
            Served::from(row.source),
            row.elapsed_s,
        ))
    }
}

/// `L` of every objective band of a simulation, and their gradients when it has all of them
/// (`None` where a band is missing, which the point lookup never lets through).
fn objective_of(
    spec: &JobSpec,
    sim: &crate::store::Simulation,
) -> (Option<Vec<f64>>, Option<Vec<Vec<f64>>>) {
    let bands = spec.objective.bands();
    let energies = sim.energies(bands);
    let gradients = sim
        .gradients(bands)
        .map(|rows| rows.into_iter().map(<[f64]>::to_vec).collect());
    (energies, gradients)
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
        let densities = run.spec.map.densities(x);
        let (value, _) = self
            .handle
            .block_on(run.evaluate(self.phase, self.start, step, x, &densities, false))?;
        self.step += 1;
        Ok(value)
    }
}

/// The objective of one L-BFGS-B search (runs on the search's blocking thread): its points
/// are densities, its answers the value and `d value / d densities`. Stored rows first
/// (their densities checked bit for bit, their stored gradient returned), then new
/// evaluations, each asked with the gradient. A point whose simulation failed gives NaN
/// and a NaN gradient, stored or new alike.
struct GradObjective {
    run: Arc<Run>,
    handle: Handle,
    phase: Phase,
    start: u64,
    replay: Vec<Replayed>,
    step: u64,
    /// Every point answered and its value, in order (for the result's `fun`).
    given: Vec<(Vec<f64>, f64)>,
}

impl GradObjective {
    /// What the search is given with a value: its gradient, or NaN everywhere for a failed
    /// simulation (a NaN value); `None` for a value without gradient, which a search that
    /// needs one never stores.
    fn gradient_of(&self, value: f64, gradient: Option<Vec<f64>>) -> Option<Vec<f64>> {
        match gradient {
            Some(g) => Some(g),
            None if value.is_nan() => Some(vec![f64::NAN; self.run.spec.dimension]),
            None => None,
        }
    }
}

impl TryGradObjective for GradObjective {
    type Error = Error;

    fn try_evaluate(&mut self, d: &[f64]) -> Result<(f64, Vec<f64>)> {
        if let Some(e) = self.run.stop.borrow().error() {
            return Err(e);
        }
        let step = self.step;
        if let Some(r) = usize::try_from(step).ok().and_then(|i| self.replay.get(i)) {
            if !bits::same_bits(&r.densities, d) {
                return Err(Error::ReplayDiverged {
                    seq: r.seq,
                    detail: format!(
                        "{} search {} step {step}: stored densities = {:?}, the search asked \
                         for densities = {d:?}",
                        self.phase, self.start, r.densities
                    ),
                });
            }
            let (value, seq) = (r.value, r.seq);
            let Some(gradient) = self.gradient_of(value, r.gradient.clone()) else {
                return Err(Error::ReplayDiverged {
                    seq,
                    detail: format!(
                        "{} search {} step {step}: a stored value ({value}) without the \
                         gradient an L-BFGS-B search was given",
                        self.phase, self.start
                    ),
                });
            };
            self.run.emit(Progress {
                job_id: self.run.job_id.clone(),
                seq,
                phase: self.phase,
                value,
                served: Served::Replay,
                wall: Duration::ZERO,
                worker_elapsed: 0.0,
            });
            self.step += 1;
            self.given.push((d.to_vec(), value));
            return Ok((value, gradient));
        }
        let run = Arc::clone(&self.run);
        let x = run.spec.map.unknowns(d);
        let (value, gradient) = self
            .handle
            .block_on(run.evaluate(self.phase, self.start, step, &x, d, true))?;
        let gradient = self.gradient_of(value, gradient).ok_or_else(|| {
            Error::Internal(format!(
                "{} search {} step {step}: the evaluation came without its gradient",
                self.phase, self.start
            ))
        })?;
        self.step += 1;
        self.given.push((d.to_vec(), value));
        Ok((value, gradient))
    }
}
