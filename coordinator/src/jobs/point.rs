//! Where a new evaluation's simulation comes from (steps 2 to 4 of the module docs of
//! [`super`]): the simulation cache, else a search simulating the same point right now (its
//! [`Flight`]), else the pool; and whether it is checked first.
//!
//! Verification: a value an untrusted (registered) worker produced is evaluated again on
//! another worker, and the bits compared, before it becomes the job's baseline or a new
//! best value, before it answers another evaluation (an unverified cache entry or another
//! job's flight), and for a seeded fraction of the rest ([`crate::pool::Pool::sampled`]).
//! The check goes to a trusted worker when the pool has one (its answer decides); else to
//! other untrusted workers until two agree. A worker whose answer differs from the deciding
//! one is quarantined, and the job runner undoes everything it produced.

use std::collections::HashMap;
use std::sync::Mutex;

use tokio::sync::watch;

use super::{lock, Inner};
use crate::bits;
use crate::error::{Error, Result};
use crate::pool::{DispatchError, Outcome};
use crate::spec::JobSpec;
use crate::store::Simulation;

/// A point's identity for in-flight de-duplication: the experiment's fingerprint and the
/// exact bits of its densities (as the simulation cache keys it).
type FlightKey = (String, Vec<u8>);

/// The points in flight, each with the receiver its waiters clone.
pub(super) type FlightTable = Mutex<HashMap<FlightKey, watch::Receiver<Option<Simulation>>>>;

/// A simulation one job leads while others asking for the same point wait for it. Dropped
/// (answered, failed or cancelled), it leaves the table; waiters that got no simulation
/// from it look the point up again.
pub(super) struct Flight<'a> {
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

/// What the caller knows that decides whether an untrusted worker's value is checked now.
#[derive(Debug, Clone)]
pub(super) struct Check {
    /// The job's baselines, once known (without them the value is the baseline: checked).
    pub(super) baseline: Option<Vec<f64>>,
    /// The lowest value the job's searches have been given so far (a lower one is checked).
    pub(super) best: f64,
}

impl Check {
    /// For the baseline itself: always checked.
    pub(super) const BASELINE: Check = Check {
        baseline: None,
        best: f64::NEG_INFINITY,
    };
}

/// One worker's answer for a point, as verification compares them.
enum Answer {
    Sim(Simulation),
    Unstable { message: String, worker: String },
}

impl Answer {
    fn worker(&self) -> &str {
        match self {
            Answer::Sim(s) => &s.worker,
            Answer::Unstable { worker, .. } => worker,
        }
    }

    fn agrees_with(&self, other: &Answer) -> std::result::Result<(), String> {
        match (self, other) {
            (Answer::Sim(a), Answer::Sim(b)) => a.agrees_with(b),
            (Answer::Unstable { .. }, Answer::Unstable { .. }) => Ok(()),
            (Answer::Sim(_), Answer::Unstable { worker, .. }) => Err(format!(
                "a value where {worker} found the simulation unstable"
            )),
            (Answer::Unstable { .. }, Answer::Sim(s)) => Err(format!(
                "an unstable simulation where {} simulated it",
                s.worker
            )),
        }
    }
}

/// Most workers asked for one point before verification gives up (no two agreed).
const MAX_OPINIONS: usize = 4;

/// What the point lookup found.
pub(super) enum Point {
    Cached(Simulation),
    Simulated(Simulation),
    Unstable { message: String, worker: String },
}

impl Inner {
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

    /// The simulation of `densities`: from the cache when it has the job's band (and its
    /// gradient, when `gradient`), else from a job simulating the same point right now
    /// (SPEC 6: one simulation serves every band it was asked for), else from the pool
    /// (asked for the gradient when `gradient`: the richer answer then replaces the cached
    /// one, which keeps answering searches without gradient too). With the point comes
    /// the [`Flight`] this job leads, if any: keep it until the simulation is stored, so
    /// that no job asks the pool for the point between the answer and the cache.
    pub(super) async fn point(
        &self,
        job_id: &str,
        spec: &JobSpec,
        densities: &[f64],
        gradient: bool,
        what: &str,
        check: Check,
    ) -> Result<(Point, Option<Flight<'_>>)> {
        let key: FlightKey = (spec.fingerprint.clone(), bits::encode(densities));
        let flight = loop {
            if let Some(sim) = self.store.simulation(&spec.fingerprint, densities).await? {
                if sim.answers_all(spec.objective.bands(), gradient) {
                    let sim = self
                        .checked_cache(job_id, spec, densities, gradient, what, sim)
                        .await?;
                    return Ok((sim, None));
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
                        Some(sim) if sim.answers_all(spec.objective.bands(), gradient) => {
                            let sim = self
                                .checked_cache(job_id, spec, densities, gradient, what, sim)
                                .await?;
                            return Ok((sim, None));
                        }
                        // It lacked our band, or the gradient we need: simulate with ours.
                        Some(_) => break None,
                        // It failed or was cancelled: look again (cache, or lead).
                        None => continue,
                    }
                }
            }
        };
        let request = request(spec, densities, gradient);
        let answer = self.answer(self.pool.evaluate(job_id, &request).await, &request, what)?;
        let untrusted = self.pool.trust(answer.worker()) != proto::Trust::Trusted;
        let answer = if untrusted && self.must_check(spec, densities, &answer, check) {
            self.verify(job_id, &request, what, answer).await?
        } else {
            answer
        };
        match answer {
            Answer::Sim(sim) => {
                if let Some(flight) = &flight {
                    flight.land(&sim);
                }
                Ok((Point::Simulated(sim), flight))
            }
            Answer::Unstable { message, worker } => Ok((Point::Unstable { message, worker }, None)),
        }
    }

    /// Whether an untrusted worker's `answer` is checked before the search sees it: it
    /// would be the baseline or the job's best value, or it is in the seeded sample.
    fn must_check(&self, spec: &JobSpec, densities: &[f64], answer: &Answer, check: Check) -> bool {
        let new_best = match (answer, &check.baseline) {
            (_, None) => true,
            (Answer::Sim(sim), Some(b)) => sim
                .energies(spec.objective.bands())
                .is_none_or(|l| spec.objective.value(&l, b) < check.best),
            (Answer::Unstable { .. }, Some(_)) => false,
        };
        new_best || self.pool.sampled(&spec.fingerprint, densities)
    }

    /// A cached simulation (or another job's flight) as an answer: checked first when no
    /// trusted worker produced it and nobody reproduced it yet.
    async fn checked_cache(
        &self,
        job_id: &str,
        spec: &JobSpec,
        densities: &[f64],
        gradient: bool,
        what: &str,
        sim: Simulation,
    ) -> Result<Point> {
        if sim.verified {
            return Ok(Point::Cached(sim));
        }
        let request = request(spec, densities, gradient);
        match self
            .verify(job_id, &request, what, Answer::Sim(sim))
            .await?
        {
            Answer::Sim(checked) => {
                self.store
                    .mark_verified(&spec.fingerprint, densities)
                    .await?;
                Ok(Point::Cached(checked))
            }
            Answer::Unstable { message, worker } => Ok(Point::Unstable { message, worker }),
        }
    }

    /// Checks `first` by re-evaluating `request` elsewhere until a trusted worker answers or
    /// two workers agree, quarantining every worker whose answer differs from the deciding
    /// one; returns the deciding answer, verified.
    async fn verify(
        &self,
        job_id: &str,
        request: &proto::EvaluationRequest,
        what: &str,
        first: Answer,
    ) -> Result<Answer> {
        let mut seen = vec![first];
        loop {
            let not_on: Vec<String> = seen.iter().map(|a| a.worker().to_owned()).collect();
            let reply = self.pool.evaluate_elsewhere(job_id, request, not_on).await;
            let other = self.answer(reply, request, what)?;
            let deciding = self.pool.trust(other.worker()) == proto::Trust::Trusted
                || seen.iter().any(|a| a.agrees_with(&other).is_ok());
            if deciding {
                for a in &seen {
                    match a.agrees_with(&other) {
                        Ok(()) => {
                            self.pool.credit(a.worker());
                            self.store.worker_checked(a.worker(), None).await?;
                        }
                        Err(why) => {
                            let why =
                                format!("{what}: answered {why} (checked on {})", other.worker());
                            self.store.worker_checked(a.worker(), Some(&why)).await?;
                            self.pool.quarantine(a.worker(), &why);
                        }
                    }
                }
                if self.pool.trust(other.worker()) != proto::Trust::Trusted {
                    self.pool.credit(other.worker());
                    self.store.worker_checked(other.worker(), None).await?;
                }
                return Ok(match other {
                    Answer::Sim(mut sim) => {
                        sim.verified = true;
                        Answer::Sim(sim)
                    }
                    unstable => unstable,
                });
            }
            seen.push(other);
            if seen.len() >= MAX_OPINIONS {
                return Err(Error::EvaluationFailed {
                    what: what.to_owned(),
                    attempts: u32::try_from(seen.len()).unwrap_or(u32::MAX),
                    cause: "no two of the untrusted workers asked agree on this point, and the \
                            pool has no trusted worker"
                        .to_owned(),
                });
            }
        }
    }

    /// A pool reply as an answer (or the job's error).
    fn answer(
        &self,
        reply: std::result::Result<Outcome, DispatchError>,
        request: &proto::EvaluationRequest,
        what: &str,
    ) -> Result<Answer> {
        match reply {
            Ok(Outcome::Simulated { response, worker }) => {
                let bands = &request.bands;
                Ok(Answer::Sim(Simulation {
                    bands: bands
                        .iter()
                        .copied()
                        .zip(response.band_energy.iter().copied())
                        .collect(),
                    // Checked by the pool: one row per band when asked for.
                    gradients: match response.band_gradient {
                        Some(rows) => bands.iter().copied().zip(rows).collect(),
                        None => Vec::new(),
                    },
                    smooth: response.smooth,
                    time_step: response.time_step,
                    steps: response.steps,
                    elapsed_s: response.elapsed_s,
                    verified: self.pool.trust(&worker) == proto::Trust::Trusted,
                    workers: vec![worker.clone()],
                    worker,
                }))
            }
            Ok(Outcome::Unstable { message, worker }) => Ok(Answer::Unstable { message, worker }),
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

/// The worker request for `densities`. With the gradient, the objective's bands alone
/// (a band job's one, a filter's stop and pass bands): each band's gradient is one more
/// reverse pass (about 2.4 values, BENCHMARKS.md), and a search needs only its own. The
/// other bands of a point come with its value-only evaluations (the cache merges).
fn request(spec: &JobSpec, densities: &[f64], gradient: bool) -> proto::EvaluationRequest {
    proto::EvaluationRequest {
        experiment: spec.request.experiment.clone(),
        densities: densities.to_vec(),
        bands: if gradient {
            spec.objective.bands().to_vec()
        } else {
            spec.bands.clone()
        },
        spectrum: false,
        gradient,
    }
}
