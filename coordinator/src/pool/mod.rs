//! The worker pool: who can evaluate, how many at once, and what happens when one fails.
//!
//! - Membership: `--worker URL` entries are *static* (never leave); registered workers
//!   (`POST /v1/workers`, repeated as a heartbeat, admitted by `admission`) leave the pool
//!   once no heartbeat came for `worker_expiry`. A health check of every member,
//!   `GET /healthz` every `health_interval`, decides whether it gets work; a member out of
//!   rotation shows the error that took it out.
//! - Capacity: a worker never has more than its `slots` evaluations in flight.
//! - Fairness: the queue (`queue::FairQueue`) has one lane per tenant (a job, a
//!   campaign's fixed evaluations); lanes take turns, FIFO within each, so a job with
//!   thousands of screen layouts queued delays another job's next point by at most one
//!   evaluation per other lane. A job alone may use every slot.
//! - Placement: the queue's head goes to the healthy worker with the most free slots that
//!   it has not failed on yet (another worker when retrying), ties broken round-robin.
//! - With no usable worker an evaluation waits in the queue, as long as it takes: a job
//!   does not fail because the pool is momentarily empty.
//! - Failures: a transport error, a timeout, a 5xx or a malformed reply puts the
//!   evaluation back at the head of the queue (to run elsewhere) and takes the worker out
//!   of rotation until its next heartbeat or successful health check; after
//!   `max_attempts` attempts the evaluation fails with the last cause. A 4xx answer fails
//!   it at once (our request was bad). A 500 with code `simulation_failed` is an answer,
//!   not a failure: the simulation of that point is unstable, deterministically.
//! - Trust: operator-named workers are trusted; registered ones are untrusted (unless
//!   `trust_registered`), and their values are checked by re-evaluation on another worker
//!   (`jobs::point` decides which; [`Pool::evaluate_elsewhere`] places the check on a
//!   trusted worker when the pool has one). A worker whose value another did not reproduce
//!   is quarantined ([`Pool::quarantine`]): it gets no more work, its answers still in
//!   flight are refused, and the quarantine is announced ([`Pool::quarantines`]) so that
//!   everything it produced is undone.
//! - Cancellation: dropping the future of [`Pool::evaluate`] abandons the evaluation: a
//!   queued one is never sent, an in-flight one finishes on its worker and is discarded.

pub mod admission;
mod doors;
mod queue;
mod reply;

use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use axum::body::Bytes;
use tokio::sync::{oneshot, watch};

use crate::metrics::Metrics;
use queue::FairQueue;

/// How the pool talks to workers.
#[derive(Debug, Clone)]
pub struct PoolConfig {
    /// Time allowed for one `POST /v1/evaluate`.
    pub eval_timeout: Duration,
    /// Attempts per evaluation before it fails (at least 1).
    pub max_attempts: u32,
    /// A registered worker without heartbeat for this long leaves the pool.
    pub worker_expiry: Duration,
    /// Period of the health checks of static and out-of-rotation workers.
    pub health_interval: Duration,
    /// `PCO_WORKER_TOKEN`: the key of the bearer derived for each worker URL
    /// ([`PoolConfig::bearer_for`]); never sent itself.
    pub worker_token: Option<String>,
    /// Extra CA trusted for `https` workers (`--ca-cert`), besides the public roots.
    pub ca_cert: Option<std::path::PathBuf>,
    /// The fraction of an untrusted worker's other values checked by re-evaluation
    /// (`--verify-fraction`; 1.0 checks every value).
    pub verify_fraction: f64,
    /// Registered workers start trusted (`--trust-registered`: for a cluster whose
    /// registration credential only the operator's machines hold).
    pub trust_registered: bool,
}

impl Default for PoolConfig {
    fn default() -> Self {
        PoolConfig {
            eval_timeout: Duration::from_secs(630),
            max_attempts: 4,
            worker_expiry: Duration::from_secs(30),
            health_interval: Duration::from_secs(2),
            worker_token: None,
            ca_cert: None,
            verify_fraction: DEFAULT_VERIFY_FRACTION,
            trust_registered: false,
        }
    }
}

/// A worker's answer to one evaluation.
#[derive(Debug, Clone)]
pub enum Outcome {
    /// The worker simulated the point.
    Simulated {
        /// Its reply, checked: one finite energy per requested band.
        response: proto::EvaluationResponse,
        /// Its URL.
        worker: String,
    },
    /// The simulation went unstable (500 `simulation_failed`).
    Unstable {
        /// The worker's message.
        message: String,
        /// Its URL.
        worker: String,
    },
}

/// Why an evaluation could not be answered. Its text is what a fixed evaluation stores as
/// its error; a job wraps it in [`crate::error::Error`] with the evaluation's name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DispatchError {
    /// Every attempt failed.
    #[error("failed after {attempts} attempts; last: {cause}")]
    Exhausted {
        /// Attempts made.
        attempts: u32,
        /// The last failure.
        cause: String,
    },
    /// A worker answered 4xx.
    #[error("worker {worker} rejected the request ({status}): {message}")]
    Rejected {
        /// Its URL.
        worker: String,
        /// Its status.
        status: u16,
        /// Its message.
        message: String,
    },
    /// The pool is gone (the coordinator stops).
    #[error("the coordinator is shutting down")]
    Closed,
}

type Reply = Result<Outcome, DispatchError>;

/// `--verify-fraction`'s default.
pub const DEFAULT_VERIFY_FRACTION: f64 = 0.05;

impl Outcome {
    /// The worker that answered.
    pub fn worker(&self) -> &str {
        match self {
            Outcome::Simulated { worker, .. } | Outcome::Unstable { worker, .. } => worker,
        }
    }
}

struct Task {
    body: Bytes,
    bands: usize,
    /// With a gradient request: the crystal layers each `band_gradient` row must have.
    gradient: Option<usize>,
    fingerprint: String,
    attempts: u32,
    tried: Vec<String>,
    /// A check of another worker's answer: never these workers, and only trusted ones when
    /// the pool has any.
    elsewhere: Option<Vec<String>>,
    enqueued: Instant,
    reply: oneshot::Sender<Reply>,
}

#[derive(Debug, Clone)]
struct Member {
    url: String,
    slots: u32,
    in_flight: u32,
    healthy: bool,
    is_static: bool,
    last_heartbeat: Instant,
    last_seen: String,
    evaluations: u64,
    failures: u64,
    trust: proto::Trust,
    verified: u64,
    mismatches: u64,
    quarantine_reason: Option<String>,
    /// Why it is out of rotation (the last failed health check or attempt).
    error: Option<String>,
}

#[derive(Default)]
struct State {
    members: Vec<Member>,
    queue: FairQueue<Task>,
    next: usize,
    /// Purged workers no longer in the pool: answers to attempts sent before the purge
    /// are refused.
    purged: Vec<(String, Instant)>,
}

struct Inner {
    state: Mutex<State>,
    client: reqwest::Client,
    config: PoolConfig,
    metrics: Arc<Metrics>,
    /// Announces each newly quarantined worker.
    quarantines: tokio::sync::broadcast::Sender<String>,
    /// The secret key of the verification sample: a worker cannot tell which of its
    /// values will be checked.
    sample_key: std::collections::hash_map::RandomState,
}

/// The pool; cheap to clone.
#[derive(Clone)]
pub struct Pool {
    inner: Arc<Inner>,
}

enum Attempt {
    /// Boxed: an answer (band gradients and all) is far larger than the other variants.
    Done(Box<Outcome>),
    Retry(String),
    Fatal {
        status: u16,
        message: String,
    },
}

/// Normalises a worker base URL (`net::credential::normalise_url`, the one rule both
/// services use): `http[s]://host:port` with a path prefix allowed, no trailing slash, no
/// query. Errors say why, for `url` in a registration.
pub fn normalise_url(url: &str) -> Result<String, String> {
    net::credential::normalise_url(url)
}

/// Longest worker URL taken (registration, `--worker`).
pub const MAX_URL_LEN: usize = net::credential::MAX_URL_LEN;

/// Most slots a worker may claim.
pub const MAX_SLOTS: u32 = 1024;

fn lock(m: &Mutex<State>) -> MutexGuard<'_, State> {
    // A panic while holding the lock leaves plain data behind; keep going with it.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl Pool {
    /// An empty pool.
    pub fn new(config: PoolConfig, metrics: Arc<Metrics>) -> Result<Pool, net::Error> {
        // Idle connections are dropped before a worker closes them (`net::Serve`'s header
        // timeout, 10 s, also bounds a kept-alive connection's idle time), so that an
        // evaluation is never sent on a connection the worker is closing. While a search
        // runs they stay busy, and TLS costs no handshake per evaluation.
        let client = net::tls::client_builder(config.ca_cert.as_deref())?
            .pool_idle_timeout(Duration::from_secs(5))
            .tcp_nodelay(true)
            .connect_timeout(Duration::from_secs(5))
            .build()?;
        Ok(Pool {
            inner: Arc::new(Inner {
                state: Mutex::new(State::default()),
                client,
                config: PoolConfig {
                    max_attempts: config.max_attempts.max(1),
                    verify_fraction: config.verify_fraction.clamp(0.0, 1.0),
                    ..config
                },
                metrics,
                quarantines: tokio::sync::broadcast::channel(64).0,
                sample_key: std::collections::hash_map::RandomState::new(),
            }),
        })
    }

    /// Takes worker `url` out of the pool (its evaluations in flight finish); whether it
    /// was in it.
    pub fn remove(&self, url: &str) -> bool {
        let mut st = lock(&self.inner.state);
        let before = st.members.len();
        st.members.retain(|m| m.url != url);
        before != st.members.len()
    }

    /// Takes worker `url` out of the pool for a purge: as [`Pool::remove`], and the answers
    /// of its attempts still in flight are refused (their evaluations go elsewhere).
    pub fn purge(&self, url: &str) -> bool {
        let mut st = lock(&self.inner.state);
        st.purged.retain(|(u, _)| u != url);
        st.purged.push((url.to_owned(), Instant::now()));
        let before = st.members.len();
        st.members.retain(|m| m.url != url);
        before != st.members.len()
    }

    /// The trust of worker `url` (untrusted when the pool does not know it).
    pub fn trust(&self, url: &str) -> proto::Trust {
        lock(&self.inner.state)
            .members
            .iter()
            .find(|m| m.url == url)
            .map_or(proto::Trust::Untrusted, |m| m.trust)
    }

    /// Gives member `url` the trust and counts the store keeps for it (at start, and when a
    /// known worker registers again). A static member stays trusted.
    pub fn restore(&self, w: &crate::store::StoredWorker) {
        let mut st = lock(&self.inner.state);
        if let Some(m) = st.members.iter_mut().find(|m| m.url == w.url) {
            if !m.is_static {
                m.trust = w.trust;
            }
            m.verified = w.verified;
            m.mismatches = w.mismatches;
            m.quarantine_reason.clone_from(&w.quarantine_reason);
        }
    }

    /// Books a value of `url`'s that a re-evaluation reproduced.
    pub fn credit(&self, url: &str) {
        if let Some(m) = lock(&self.inner.state)
            .members
            .iter_mut()
            .find(|m| m.url == url)
        {
            m.verified += 1;
        }
    }

    /// Quarantines worker `url` (a value of its was not reproduced: `why`): no more work,
    /// its answers in flight refused. Announced on [`Pool::quarantines`] the first time.
    /// A trusted worker is never quarantined (it was the reference); returns whether `url`
    /// was newly quarantined.
    pub fn quarantine(&self, url: &str, why: &str) -> bool {
        let mut st = lock(&self.inner.state);
        let Some(m) = st.members.iter_mut().find(|m| m.url == url) else {
            return false;
        };
        m.mismatches += 1;
        if m.trust != proto::Trust::Untrusted {
            return false;
        }
        m.trust = proto::Trust::Quarantined;
        m.quarantine_reason = Some(why.to_owned());
        tracing::warn!(worker = %url, reason = %why, "worker quarantined");
        let _ = self.inner.quarantines.send(url.to_owned());
        true
    }

    /// Every worker quarantined from now on.
    pub fn quarantines(&self) -> tokio::sync::broadcast::Receiver<String> {
        self.inner.quarantines.subscribe()
    }

    /// Whether the value of `densities` (of experiment `fingerprint`) is in the seeded
    /// sample of values checked (`verify_fraction`), by a hash keyed with a secret.
    pub fn sampled(&self, fingerprint: &str, densities: &[f64]) -> bool {
        use std::hash::{BuildHasher, Hash, Hasher};
        let f = self.inner.config.verify_fraction;
        if f >= 1.0 {
            return true;
        }
        let mut h = self.inner.sample_key.build_hasher();
        fingerprint.hash(&mut h);
        for d in densities {
            d.to_bits().hash(&mut h);
        }
        // 53 bits of the hash as a number in [0, 1).
        ((h.finish() >> 11) as f64) / ((1u64 << 53) as f64) < f
    }

    /// Whether `url` is a static (`--worker`) member.
    pub fn is_static(&self, url: &str) -> bool {
        lock(&self.inner.state)
            .members
            .iter()
            .any(|m| m.url == url && m.is_static)
    }

    /// Adds or refreshes a worker. A static worker starts out of rotation until its first
    /// health check passes; a registration is a heartbeat and puts the worker in rotation.
    /// A registration never changes a static entry.
    pub fn add(&self, url: &str, slots: u32, is_static: bool) {
        let mut st = lock(&self.inner.state);
        let now = Instant::now();
        let wall = proto::timestamp::now();
        if let Some(m) = st.members.iter_mut().find(|m| m.url == url) {
            if m.is_static && !is_static {
                // A registration never changes a static (`--worker`) entry.
                return;
            }
            m.slots = slots.max(1);
            m.last_heartbeat = now;
            m.last_seen = wall;
            m.is_static |= is_static;
            if is_static {
                m.trust = proto::Trust::Trusted;
            }
            if !is_static {
                m.healthy = true;
                m.error = None;
            }
        } else {
            let trust = if is_static || self.inner.config.trust_registered {
                proto::Trust::Trusted
            } else {
                proto::Trust::Untrusted
            };
            st.members.push(Member {
                url: url.to_owned(),
                slots: slots.max(1),
                in_flight: 0,
                healthy: !is_static,
                is_static,
                last_heartbeat: now,
                last_seen: wall,
                evaluations: 0,
                failures: 0,
                trust,
                verified: 0,
                mismatches: 0,
                quarantine_reason: None,
                error: None,
            });
        }
        self.inner.pump(&mut st);
    }

    /// The pool as `GET /v1/workers` shows it.
    pub fn views(&self) -> Vec<proto::WorkerView> {
        let st = lock(&self.inner.state);
        st.members
            .iter()
            .map(|m| proto::WorkerView {
                url: m.url.clone(),
                slots: m.slots,
                in_flight: m.in_flight,
                healthy: m.healthy,
                last_seen: m.last_seen.clone(),
                evaluations: m.evaluations,
                failures: m.failures,
                trust: m.trust,
                verified: m.verified,
                mismatches: m.mismatches,
                quarantine_reason: m.quarantine_reason.clone(),
                error: m.error.clone(),
            })
            .collect()
    }

    /// Slots of every worker in the pool (healthy or not).
    pub fn capacity(&self) -> usize {
        let st = lock(&self.inner.state);
        st.members.iter().map(|m| m.slots as usize).sum()
    }

    /// Evaluations waiting for a slot (abandoned ones are dropped first).
    pub fn queued(&self) -> usize {
        let mut st = lock(&self.inner.state);
        st.queue.retain(|t| !t.reply.is_closed());
        st.queue.len()
    }

    /// Evaluates `request` on some worker (see the module docs for placement, retries and
    /// waiting). Cancel by dropping the future.
    pub async fn evaluate(&self, tenant: &str, request: &proto::EvaluationRequest) -> Reply {
        self.enqueue(tenant, request, None).await
    }

    /// Evaluates `request` again to check another worker's answer: on a worker not in
    /// `not_on`, a trusted one whenever the pool has one (else another untrusted one; two
    /// must then agree, `jobs::point` decides). Waits, like any evaluation, for such a
    /// worker.
    pub async fn evaluate_elsewhere(
        &self,
        tenant: &str,
        request: &proto::EvaluationRequest,
        not_on: Vec<String>,
    ) -> Reply {
        self.enqueue(tenant, request, Some(not_on)).await
    }

    async fn enqueue(
        &self,
        tenant: &str,
        request: &proto::EvaluationRequest,
        elsewhere: Option<Vec<String>>,
    ) -> Reply {
        let body = match serde_json::to_vec(request) {
            Ok(b) => Bytes::from(b),
            Err(e) => {
                return Err(DispatchError::Exhausted {
                    attempts: 0,
                    cause: format!("cannot serialise the request: {e}"),
                })
            }
        };
        let (tx, rx) = oneshot::channel();
        {
            let mut st = lock(&self.inner.state);
            st.queue.push_back(
                tenant,
                Task {
                    body,
                    bands: request.bands.len(),
                    gradient: request.gradient.then_some(request.densities.len()),
                    fingerprint: request.experiment.fingerprint(),
                    attempts: 0,
                    tried: Vec::new(),
                    elsewhere,
                    enqueued: Instant::now(),
                    reply: tx,
                },
            );
            self.inner.pump(&mut st);
        }
        rx.await.unwrap_or(Err(DispatchError::Closed))
    }

    /// Runs expiry and health checks until `stop` turns true.
    pub async fn maintain(self, mut stop: watch::Receiver<bool>) {
        let period = self
            .inner
            .config
            .health_interval
            .max(Duration::from_millis(50));
        let mut tick = tokio::time::interval(period);
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        loop {
            tokio::select! {
                _ = tick.tick() => {}
                _ = stop.wait_for(|s| *s) => return,
            }
            self.expire();
            self.health_check().await;
        }
    }

    /// Drops registered workers whose heartbeat is older than `worker_expiry`.
    fn expire(&self) {
        let expiry = self.inner.config.worker_expiry;
        let mut st = lock(&self.inner.state);
        st.members.retain(|m| {
            let keep = m.is_static || m.last_heartbeat.elapsed() <= expiry;
            if !keep {
                tracing::warn!(worker = %m.url, "no heartbeat for {expiry:?}: left the pool");
            }
            keep
        });
    }

    /// `GET /healthz` on every worker; one that answers 200 is put in rotation, one that
    /// does not is taken out, with the error shown in its view.
    pub async fn health_check(&self) {
        let targets: Vec<String> = {
            let st = lock(&self.inner.state);
            st.members.iter().map(|m| m.url.clone()).collect()
        };
        for url in targets {
            let mut req = self
                .inner
                .client
                .get(format!("{url}/healthz"))
                .timeout(Duration::from_secs(2));
            if let Some(b) = self.inner.config.bearer_for(&url) {
                req = req.bearer_auth(b);
            }
            let error = match req.send().await {
                Ok(r) if r.status().is_success() => None,
                Ok(r) => Some(format!(
                    "health check: GET {url}/healthz answered {}",
                    r.status()
                )),
                Err(e) => Some(format!(
                    "health check: GET {url}/healthz: {}",
                    error_chain(&e)
                )),
            };
            let ok = error.is_none();
            let mut st = lock(&self.inner.state);
            if let Some(m) = st.members.iter_mut().find(|m| m.url == url) {
                if m.healthy != ok {
                    tracing::info!(worker = %url, healthy = ok, error = ?error, "health check");
                }
                m.healthy = ok;
                m.error = error;
            }
            self.inner.pump(&mut st);
        }
    }
}

impl Inner {
    /// Sends queued evaluations to free slots, in queue order.
    fn pump(self: &Arc<Self>, st: &mut State) {
        loop {
            if st.queue.front().is_some_and(|t| t.reply.is_closed()) {
                st.queue.retain(|t| !t.reply.is_closed());
            }
            let Some(task) = st.queue.front() else {
                return;
            };
            let Some(i) = choose(st, &task.tried, task.elsewhere.as_deref()) else {
                return;
            };
            let Some((tenant, task)) = st.queue.pop_front() else {
                return;
            };
            let m = &mut st.members[i];
            m.in_flight += 1;
            st.next = i + 1;
            let url = m.url.clone();
            let inner = Arc::clone(self);
            let sent = Instant::now();
            tokio::spawn(async move {
                let attempt = inner.attempt(&url, &task).await;
                inner.complete(&url, &tenant, task, attempt, sent);
            });
        }
    }

    /// One `POST /v1/evaluate`, classified.
    async fn attempt(&self, url: &str, task: &Task) -> Attempt {
        let mut req = self
            .client
            .post(format!("{url}/v1/evaluate"))
            .header(reqwest::header::CONTENT_TYPE, "application/json")
            .timeout(self.config.eval_timeout)
            .body(task.body.clone());
        if let Some(b) = self.config.bearer_for(url) {
            req = req.bearer_auth(b);
        }
        let resp = match req.send().await {
            Ok(r) => r,
            Err(e) if e.is_timeout() => {
                return Attempt::Retry(format!(
                    "{url}: no answer within {:?}",
                    self.config.eval_timeout
                ))
            }
            Err(e) => return Attempt::Retry(format!("{url}: {}", error_chain(&e))),
        };
        let status = resp.status();
        let bytes = match reply::read(resp, reply::limit(task)).await {
            Ok(b) => b,
            Err(reply::Refused::TooLarge(why)) => {
                return Attempt::Retry(format!("{url}: malformed reply: {why}"))
            }
            Err(reply::Refused::Cut(e)) => {
                return Attempt::Retry(format!("{url}: reply cut off ({})", error_chain(&e)))
            }
        };
        if status.is_success() {
            return match check_reply(&bytes, task) {
                Ok(response) => Attempt::Done(Box::new(Outcome::Simulated {
                    response,
                    worker: url.to_owned(),
                })),
                Err(why) => Attempt::Retry(format!("{url}: malformed reply: {why}")),
            };
        }
        let body: Option<proto::ErrorBody> = serde_json::from_slice(&bytes).ok();
        let message = match &body {
            Some(b) => b.to_string(),
            None => String::from_utf8_lossy(&bytes[..bytes.len().min(300)]).into_owned(),
        };
        let code = body.as_ref().map(|b| b.error.code.as_str());
        if status.as_u16() == 500 && code == Some(proto::codes::SIMULATION_FAILED) {
            return Attempt::Done(Box::new(Outcome::Unstable {
                message,
                worker: url.to_owned(),
            }));
        }
        // The worker's deadline: the same evaluation would run as long anywhere else, so
        // it is not tried again (and the worker, which stopped it as asked, stays healthy).
        let deadline = status.as_u16() == 504 && code == Some(proto::codes::DEADLINE_EXCEEDED);
        if deadline || (status.is_client_error() && !matches!(status.as_u16(), 408 | 429)) {
            return Attempt::Fatal {
                status: status.as_u16(),
                message,
            };
        }
        Attempt::Retry(format!("{url}: {status}: {message}"))
    }

    /// Books an attempt's end and answers, requeues or fails the task.
    fn complete(
        self: &Arc<Self>,
        url: &str,
        tenant: &str,
        mut task: Task,
        attempt: Attempt,
        sent: Instant,
    ) {
        let mut st = lock(&self.state);
        // A quarantined worker's answers, and those a purge overtook, are not taken: the
        // evaluation runs elsewhere (it costs no attempt).
        let refused = st.purged.iter().any(|(u, at)| u == url && sent < *at)
            || st
                .members
                .iter()
                .any(|m| m.url == url && m.trust == proto::Trust::Quarantined);
        if refused {
            if let Some(m) = st.members.iter_mut().find(|m| m.url == url) {
                m.in_flight = m.in_flight.saturating_sub(1);
            }
            if !task.tried.iter().any(|t| t == url) {
                task.tried.push(url.to_owned());
            }
            tracing::info!(worker = %url, "answer refused (quarantined or purged worker)");
            st.queue.push_front(tenant, task);
            self.pump(&mut st);
            return;
        }
        let member = st.members.iter_mut().find(|m| m.url == url);
        let reply = match attempt {
            Attempt::Done(outcome) => {
                if let Some(m) = member {
                    m.in_flight = m.in_flight.saturating_sub(1);
                    m.evaluations += 1;
                }
                Some(Ok(*outcome))
            }
            Attempt::Fatal { status, message } => {
                if let Some(m) = member {
                    m.in_flight = m.in_flight.saturating_sub(1);
                }
                Some(Err(DispatchError::Rejected {
                    worker: url.to_owned(),
                    status,
                    message,
                }))
            }
            Attempt::Retry(cause) => {
                self.metrics.attempt_failed();
                if let Some(m) = member {
                    m.in_flight = m.in_flight.saturating_sub(1);
                    m.failures += 1;
                    m.healthy = false;
                    m.error = Some(cause.clone());
                }
                task.attempts += 1;
                tracing::warn!(attempt = task.attempts, %cause, "evaluation attempt failed");
                if task.attempts >= self.config.max_attempts {
                    Some(Err(DispatchError::Exhausted {
                        attempts: task.attempts,
                        cause,
                    }))
                } else {
                    if !task.tried.iter().any(|t| t == url) {
                        task.tried.push(url.to_owned());
                    }
                    st.queue.push_front(tenant, task);
                    self.pump(&mut st);
                    return;
                }
            }
        };
        if let Some(r) = reply {
            self.metrics.dispatched(task.enqueued.elapsed());
            // The receiver may be gone (cancelled): the answer is discarded.
            let _ = task.reply.send(r);
        }
        self.pump(&mut st);
    }
}

/// The index of the worker the next evaluation goes to: healthy with a free slot,
/// preferring those not in `tried`, then the most free slots, then round-robin order.
/// A check (`elsewhere`) never goes to the workers listed, and only to a trusted worker
/// when the pool has one; a quarantined worker gets nothing.
fn choose(st: &State, tried: &[String], elsewhere: Option<&[String]>) -> Option<usize> {
    let n = st.members.len();
    let trusted_only =
        elsewhere.is_some() && st.members.iter().any(|m| m.trust == proto::Trust::Trusted);
    let mut best: Option<(usize, (bool, u32))> = None;
    for k in 0..n {
        let i = (st.next + k) % n;
        let m = &st.members[i];
        if !m.healthy || m.in_flight >= m.slots || m.trust == proto::Trust::Quarantined {
            continue;
        }
        if let Some(not_on) = elsewhere {
            if not_on.contains(&m.url) || (trusted_only && m.trust != proto::Trust::Trusted) {
                continue;
            }
        }
        let key = (!tried.contains(&m.url), m.slots - m.in_flight);
        if best.is_none_or(|(_, b)| key > b) {
            best = Some((i, key));
        }
    }
    best.map(|(i, _)| i)
}

/// Parses and checks a 200 reply: one finite energy per band, the expected fingerprint,
/// and with a gradient request one finite gradient entry per band and crystal layer (a
/// worker that leaves it out is not speaking our protocol).
fn check_reply(bytes: &[u8], task: &Task) -> Result<proto::EvaluationResponse, String> {
    let r: proto::EvaluationResponse =
        serde_json::from_slice(bytes).map_err(|e| format!("not an evaluation response: {e}"))?;
    if r.band_energy.len() != task.bands {
        return Err(format!(
            "{} band energies for {} bands",
            r.band_energy.len(),
            task.bands
        ));
    }
    if let Some(i) = r.band_energy.iter().position(|e| !e.is_finite()) {
        return Err(format!("band_energy[{i}] is not finite"));
    }
    if r.fingerprint != task.fingerprint {
        return Err(format!(
            "fingerprint {} differs from ours {} (another protocol version?)",
            r.fingerprint, task.fingerprint
        ));
    }
    if let Some(layers) = task.gradient {
        let rows = r
            .band_gradient
            .as_ref()
            .ok_or("no band_gradient for a gradient request")?;
        if rows.len() != task.bands {
            return Err(format!(
                "{} band_gradient rows for {} bands",
                rows.len(),
                task.bands
            ));
        }
        for (b, row) in rows.iter().enumerate() {
            if row.len() != layers {
                return Err(format!(
                    "band_gradient[{b}] has {} entries for {layers} crystal layers",
                    row.len()
                ));
            }
            if let Some(i) = row.iter().position(|v| !v.is_finite()) {
                return Err(format!("band_gradient[{b}][{i}] is not finite"));
            }
        }
        if r.smooth.is_none() {
            return Err("no smooth for a gradient request".to_owned());
        }
    }
    Ok(r)
}

/// An error with its sources, `a: b: c`.
fn error_chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut cur = e.source();
    while let Some(c) = cur {
        s.push_str(": ");
        s.push_str(&c.to_string());
        cur = c.source();
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn member(url: &str, slots: u32, in_flight: u32, healthy: bool) -> Member {
        Member {
            url: url.into(),
            slots,
            in_flight,
            healthy,
            is_static: true,
            last_heartbeat: Instant::now(),
            last_seen: String::new(),
            evaluations: 0,
            failures: 0,
            trust: proto::Trust::Trusted,
            verified: 0,
            mismatches: 0,
            quarantine_reason: None,
            error: None,
        }
    }

    #[test]
    fn placement_prefers_untried_then_free_slots() {
        let st = State {
            members: vec![
                member("a", 2, 0, true),
                member("b", 4, 1, true),
                member("c", 8, 0, false),
                member("d", 1, 1, true),
            ],
            queue: FairQueue::default(),
            next: 0,
            purged: Vec::new(),
        };
        assert_eq!(choose(&st, &[], None), Some(1));
        assert_eq!(choose(&st, &["b".into()], None), Some(0));
        assert_eq!(choose(&st, &["a".into(), "b".into()], None), Some(1));
        let full = State {
            members: vec![member("a", 1, 1, true), member("c", 8, 0, false)],
            queue: FairQueue::default(),
            next: 0,
            purged: Vec::new(),
        };
        assert_eq!(choose(&full, &[], None), None);
    }

    #[test]
    fn round_robin_between_equals() {
        let mut st = State {
            members: vec![member("a", 1, 0, true), member("b", 1, 0, true)],
            queue: FairQueue::default(),
            next: 0,
            purged: Vec::new(),
        };
        assert_eq!(choose(&st, &[], None), Some(0));
        st.next = 1;
        assert_eq!(choose(&st, &[], None), Some(1));
    }

    #[test]
    fn urls_are_checked() {
        assert_eq!(
            normalise_url("http://127.0.0.1:7001/").expect("ok"),
            "http://127.0.0.1:7001"
        );
        assert_eq!(normalise_url("https://x:1/").expect("https"), "https://x:1");
        assert!(normalise_url("ftp://x:1").is_err());
        assert!(normalise_url("127.0.0.1:7001").is_err());
        assert!(normalise_url("http://x:1/?a=b").is_err());
    }
}
