//! Process counters and the Prometheus text of `GET /metrics`.
//!
//! Counters live here (atomics, no locks on the hot path); gauges that describe stored
//! state (jobs by status, stored evaluations by source) and the pool are read when the
//! page is rendered ([`render`]).

use std::fmt::Write as _;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use proto::{EvaluationSource, JobStatus, WorkerView};

/// Upper bounds of the dispatch-latency histogram, seconds.
pub const DISPATCH_BUCKETS: [f64; 12] = [
    0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 5.0, 30.0,
];

/// The coordinator's counters.
#[derive(Debug, Default)]
pub struct Metrics {
    served_worker: AtomicU64,
    served_cache: AtomicU64,
    served_replay: AtomicU64,
    attempts_failed: AtomicU64,
    dispatch_buckets: [AtomicU64; DISPATCH_BUCKETS.len()],
    dispatch_count: AtomicU64,
    dispatch_sum_us: AtomicU64,
}

/// Where an objective value handed to a search came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Served {
    /// Simulated by a worker now.
    Worker,
    /// From the shared simulation cache.
    Cache,
    /// A stored evaluation of the same job, replayed on resume.
    Replay,
}

impl From<EvaluationSource> for Served {
    fn from(s: EvaluationSource) -> Self {
        match s {
            EvaluationSource::Worker => Served::Worker,
            EvaluationSource::Cache => Served::Cache,
        }
    }
}

impl Metrics {
    /// Counts one value handed to a search.
    pub fn served(&self, s: Served) {
        let c = match s {
            Served::Worker => &self.served_worker,
            Served::Cache => &self.served_cache,
            Served::Replay => &self.served_replay,
        };
        c.fetch_add(1, Ordering::Relaxed);
    }

    /// Counts one failed dispatch attempt (to be retried or not).
    pub fn attempt_failed(&self) {
        self.attempts_failed.fetch_add(1, Ordering::Relaxed);
    }

    /// Records one dispatch, from enqueue to reply.
    pub fn dispatched(&self, d: Duration) {
        let s = d.as_secs_f64();
        for (b, le) in self.dispatch_buckets.iter().zip(DISPATCH_BUCKETS) {
            if s <= le {
                b.fetch_add(1, Ordering::Relaxed);
            }
        }
        self.dispatch_count.fetch_add(1, Ordering::Relaxed);
        self.dispatch_sum_us.fetch_add(
            u64::try_from(d.as_micros()).unwrap_or(u64::MAX),
            Ordering::Relaxed,
        );
    }
}

/// What `/metrics` shows besides the counters.
pub struct Snapshot<'a> {
    /// Jobs per status.
    pub jobs: &'a [(JobStatus, u64)],
    /// Stored evaluations per source.
    pub evaluations: &'a [(EvaluationSource, u64)],
    /// The pool.
    pub workers: &'a [WorkerView],
    /// Evaluations waiting for a free slot.
    pub queued: usize,
}

/// The Prometheus text exposition.
pub fn render(m: &Metrics, s: &Snapshot<'_>) -> String {
    let mut o = String::new();
    let load = |a: &AtomicU64| a.load(Ordering::Relaxed);
    let _ = writeln!(o, "# HELP coordinator_jobs Jobs by status.");
    let _ = writeln!(o, "# TYPE coordinator_jobs gauge");
    for (st, n) in s.jobs {
        let _ = writeln!(o, "coordinator_jobs{{status=\"{}\"}} {n}", st.as_str());
    }
    let _ = writeln!(
        o,
        "# HELP coordinator_evaluations_stored Stored evaluation rows by source."
    );
    let _ = writeln!(o, "# TYPE coordinator_evaluations_stored gauge");
    for (src, n) in s.evaluations {
        let name = match src {
            EvaluationSource::Worker => "worker",
            EvaluationSource::Cache => "cache",
        };
        let _ = writeln!(o, "coordinator_evaluations_stored{{source=\"{name}\"}} {n}");
    }
    let _ = writeln!(
        o,
        "# HELP coordinator_evaluations_total Objective values handed to searches since start, by source."
    );
    let _ = writeln!(o, "# TYPE coordinator_evaluations_total counter");
    for (name, c) in [
        ("worker", &m.served_worker),
        ("cache", &m.served_cache),
        ("replay", &m.served_replay),
    ] {
        let _ = writeln!(
            o,
            "coordinator_evaluations_total{{source=\"{name}\"}} {}",
            load(c)
        );
    }
    let _ = writeln!(
        o,
        "# HELP coordinator_dispatch_failures_total Failed attempts to evaluate on a worker."
    );
    let _ = writeln!(o, "# TYPE coordinator_dispatch_failures_total counter");
    let _ = writeln!(
        o,
        "coordinator_dispatch_failures_total {}",
        load(&m.attempts_failed)
    );
    let _ = writeln!(
        o,
        "# HELP coordinator_dispatch_seconds Time from queueing an evaluation to its reply."
    );
    let _ = writeln!(o, "# TYPE coordinator_dispatch_seconds histogram");
    for (b, le) in m.dispatch_buckets.iter().zip(DISPATCH_BUCKETS) {
        let _ = writeln!(
            o,
            "coordinator_dispatch_seconds_bucket{{le=\"{le}\"}} {}",
            load(b)
        );
    }
    let count = load(&m.dispatch_count);
    let _ = writeln!(
        o,
        "coordinator_dispatch_seconds_bucket{{le=\"+Inf\"}} {count}"
    );
    let _ = writeln!(
        o,
        "coordinator_dispatch_seconds_sum {}",
        load(&m.dispatch_sum_us) as f64 / 1e6
    );
    let _ = writeln!(o, "coordinator_dispatch_seconds_count {count}");
    let healthy = s.workers.iter().filter(|w| w.healthy).count();
    let slots: u64 = s
        .workers
        .iter()
        .filter(|w| w.healthy)
        .map(|w| u64::from(w.slots))
        .sum();
    let in_flight: u64 = s.workers.iter().map(|w| u64::from(w.in_flight)).sum();
    let _ = writeln!(
        o,
        "# HELP coordinator_workers Workers in the pool by health."
    );
    let _ = writeln!(o, "# TYPE coordinator_workers gauge");
    let _ = writeln!(o, "coordinator_workers{{healthy=\"true\"}} {healthy}");
    let _ = writeln!(
        o,
        "coordinator_workers{{healthy=\"false\"}} {}",
        s.workers.len() - healthy
    );
    let _ = writeln!(
        o,
        "# HELP coordinator_worker_slots Slots of healthy workers."
    );
    let _ = writeln!(o, "# TYPE coordinator_worker_slots gauge");
    let _ = writeln!(o, "coordinator_worker_slots {slots}");
    let _ = writeln!(
        o,
        "# HELP coordinator_in_flight Evaluations running on workers."
    );
    let _ = writeln!(o, "# TYPE coordinator_in_flight gauge");
    let _ = writeln!(o, "coordinator_in_flight {in_flight}");
    let _ = writeln!(
        o,
        "# HELP coordinator_dispatch_queue Evaluations waiting for a free worker slot."
    );
    let _ = writeln!(o, "# TYPE coordinator_dispatch_queue gauge");
    let _ = writeln!(o, "coordinator_dispatch_queue {}", s.queued);
    o
}
