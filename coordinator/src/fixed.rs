//! Fixed evaluations in the background: [`FixedRunner`] sends each pending row of the
//! `fixed_evaluations` table to the pool once and records the worker's answer.
//!
//! A row is `pending` until its answer is recorded in one statement
//! ([`Store::finish_fixed`]), so a coordinator stopped or killed mid-evaluation leaves it
//! pending, and the next start evaluates it again ([`FixedRunner::resume_all`]). A stored
//! answer is never asked for again: [`Store::save_campaign`] keeps `done` rows whose request
//! is unchanged.
//!
//! Invariant: at most one evaluation per `(campaign, entry, request)` is in flight in the
//! process, however often a campaign is submitted.

use std::collections::HashSet;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use tokio::sync::watch;

use crate::error::Result;
use crate::pool::{DispatchError, Outcome, Pool};
use crate::store::Store;

type Key = (String, String, String);

struct Inner {
    store: Store,
    pool: Pool,
    running: Mutex<HashSet<Key>>,
    stop: watch::Sender<bool>,
}

/// The background runner of fixed evaluations; cheap to clone.
#[derive(Clone)]
pub struct FixedRunner {
    inner: Arc<Inner>,
}

/// Removes its key from the running set when the task ends, however it ends.
struct Running {
    inner: Arc<Inner>,
    key: Key,
}

impl Drop for Running {
    fn drop(&mut self) {
        lock(&self.inner.running).remove(&self.key);
    }
}

fn lock(m: &Mutex<HashSet<Key>>) -> MutexGuard<'_, HashSet<Key>> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl FixedRunner {
    /// A runner over `store` and `pool`.
    pub fn new(store: Store, pool: Pool) -> FixedRunner {
        let (stop, _) = watch::channel(false);
        FixedRunner {
            inner: Arc::new(Inner {
                store,
                pool,
                running: Mutex::new(HashSet::new()),
                stop,
            }),
        }
    }

    /// Starts evaluating the pending fixed evaluation `entry` of campaign `campaign_id`
    /// with `request` (its stored JSON), unless it is in flight already or the runner
    /// stops.
    pub fn start(&self, campaign_id: &str, entry: &str, request: &str) {
        if *self.inner.stop.borrow() {
            return;
        }
        let key = (campaign_id.to_owned(), entry.to_owned(), request.to_owned());
        if !lock(&self.inner.running).insert(key.clone()) {
            return;
        }
        let guard = Running {
            inner: Arc::clone(&self.inner),
            key,
        };
        tokio::spawn(evaluate(guard));
    }

    /// Fixed evaluations of campaign `campaign_id` in flight now.
    pub fn in_flight(&self, campaign_id: &str) -> usize {
        lock(&self.inner.running)
            .iter()
            .filter(|k| k.0 == campaign_id)
            .count()
    }

    /// Starts every pending fixed evaluation of the store (at the coordinator's start);
    /// returns how many.
    pub async fn resume_all(&self) -> Result<usize> {
        let pending = self.inner.store.pending_fixed().await?;
        for f in &pending {
            self.start(&f.campaign_id, &f.entry, &f.request);
        }
        if !pending.is_empty() {
            tracing::info!(count = pending.len(), "resuming fixed evaluations");
        }
        Ok(pending.len())
    }

    /// Stops every evaluation in flight (their rows stay pending, for the next start) and
    /// waits up to `wait` for the tasks to end.
    pub async fn shutdown(&self, wait: Duration) {
        let _ = self.inner.stop.send(true);
        let t0 = Instant::now();
        while !lock(&self.inner.running).is_empty() && t0.elapsed() < wait {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }
}

async fn evaluate(guard: Running) {
    let inner = Arc::clone(&guard.inner);
    let (campaign_id, entry, request_json) = &guard.key;
    let mut stop = inner.stop.subscribe();
    let outcome = match serde_json::from_str::<proto::EvaluationRequest>(request_json) {
        Err(e) => Err(format!("the stored request is unreadable: {e}")),
        Ok(request) => {
            let tenant = format!("campaign {campaign_id}");
            let reply = tokio::select! {
                r = inner.pool.evaluate(&tenant, &request) => r,
                _ = stop.wait_for(|s| *s) => return,
            };
            match reply {
                Ok(Outcome::Simulated { response, worker }) => serde_json::to_string(&response)
                    .map(|json| (json, worker))
                    .map_err(|e| format!("the response cannot be stored: {e}")),
                Ok(Outcome::Unstable { message, worker }) => {
                    Err(format!("worker {worker}: the simulation failed: {message}"))
                }
                // The coordinator stops: the row stays pending for the next start.
                Err(DispatchError::Closed) => return,
                Err(e) => Err(e.to_string()),
            }
        }
    };
    if outcome.is_err() && *stop.borrow() {
        // A failure while stopping is no verdict on the evaluation.
        return;
    }
    let recorded = inner
        .store
        .finish_fixed(
            campaign_id,
            entry,
            request_json,
            outcome
                .as_ref()
                .map(|(json, worker)| (json.as_str(), worker.as_str()))
                .map_err(String::as_str),
        )
        .await;
    match (&outcome, recorded) {
        (_, Err(e)) => {
            tracing::warn!(%campaign_id, %entry, error = %e, "fixed evaluation not recorded")
        }
        (Err(why), Ok(_)) => {
            tracing::warn!(%campaign_id, %entry, error = %why, "fixed evaluation failed")
        }
        (Ok(_), Ok(_)) => tracing::debug!(%campaign_id, %entry, "fixed evaluation done"),
    }
}
