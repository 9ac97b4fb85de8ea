//! Where a new evaluation's simulation comes from (steps 2 to 4 of the module docs of
//! [`super`]): the simulation cache, else a search simulating the same point right now (its
//! [`Flight`]), else the pool.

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
    ) -> Result<(Point, Option<Flight<'_>>)> {
        let key: FlightKey = (spec.fingerprint.clone(), bits::encode(densities));
        let flight = loop {
            if let Some(sim) = self.store.simulation(&spec.fingerprint, densities).await? {
                if sim.answers(spec.band(), gradient) {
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
                        Some(sim) if sim.answers(spec.band(), gradient) => {
                            return Ok((Point::Cached(sim), None))
                        }
                        // It lacked our band, or the gradient we need: simulate with ours.
                        Some(_) => break None,
                        // It failed or was cancelled: look again (cache, or lead).
                        None => continue,
                    }
                }
            }
        };
        // With the gradient, the job's band alone: each band's gradient is one more reverse
        // pass (about 2.4 values, BENCHMARKS.md), and a search needs only its own. The
        // other bands of a point come with its value-only evaluations (the cache merges).
        let bands = if gradient {
            vec![*spec.band()]
        } else {
            spec.bands.clone()
        };
        let request = proto::EvaluationRequest {
            experiment: spec.request.experiment.clone(),
            densities: densities.to_vec(),
            bands: bands.clone(),
            spectrum: false,
            gradient,
        };
        match self.pool.evaluate(job_id, &request).await {
            Ok(Outcome::Simulated { response, worker }) => {
                let sim = Simulation {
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
