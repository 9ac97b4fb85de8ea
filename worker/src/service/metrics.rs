//! The worker's counters and their Prometheus text form (`GET /metrics`), written by hand:
//! a few atomics and one histogram do not need a metrics crate.

use std::fmt::Write as _;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

/// How an evaluation request ended; the `outcome` label of `worker_evaluations_total`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Reply {
    /// 200.
    Ok,
    /// 400: malformed, mistyped or invalid input.
    Invalid,
    /// 413: over a cap (body, particles, steps, work, memory).
    TooLarge,
    /// 503: every slot busy.
    Busy,
    /// 500: the simulation went unstable.
    SimulationFailed,
    /// 500: anything else.
    Internal,
    /// 504: stopped at the worker's deadline (`max_eval_s`).
    DeadlineExceeded,
    /// Stopped because its client went away (nobody got an answer) or the worker shut down
    /// (503).
    Cancelled,
}

impl Reply {
    const ALL: [Reply; 8] = [
        Reply::Ok,
        Reply::Invalid,
        Reply::TooLarge,
        Reply::Busy,
        Reply::SimulationFailed,
        Reply::Internal,
        Reply::DeadlineExceeded,
        Reply::Cancelled,
    ];

    fn label(self) -> &'static str {
        match self {
            Reply::Ok => "ok",
            Reply::Invalid => "invalid",
            Reply::TooLarge => "too_large",
            Reply::Busy => "busy",
            Reply::SimulationFailed => "simulation_failed",
            Reply::Internal => "internal",
            Reply::DeadlineExceeded => "deadline_exceeded",
            Reply::Cancelled => "cancelled",
        }
    }

    fn index(self) -> usize {
        self as usize
    }
}

/// Upper bounds of the duration histogram, seconds.
const BUCKETS: [f64; 14] = [
    0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0, 120.0, 300.0,
];

#[derive(Default)]
struct Histogram {
    counts: [u64; BUCKETS.len()],
    count: u64,
    sum: f64,
}

/// Every counter the worker exports.
#[derive(Default)]
pub(crate) struct Metrics {
    outcomes: [AtomicU64; Reply::ALL.len()],
    in_flight: AtomicU64,
    simulations: AtomicU64,
    column_hits: AtomicU64,
    column_misses: AtomicU64,
    plan_hits: AtomicU64,
    plan_misses: AtomicU64,
    duration: Mutex<Histogram>,
}

/// Gauges read at scrape time from elsewhere (slots, cache).
pub(crate) struct Gauges {
    pub slots: usize,
    pub threads_per_slot: usize,
    pub cache_bytes: usize,
    pub cache_capacity_bytes: usize,
    pub cache_columns: usize,
}

/// Decrements the in-flight gauge when dropped.
pub(crate) struct InFlight(Arc<Metrics>);

impl Drop for InFlight {
    fn drop(&mut self) {
        self.0.in_flight.fetch_sub(1, Ordering::Relaxed);
    }
}

impl Metrics {
    pub(crate) fn outcome(&self, o: Reply) {
        self.outcomes[o.index()].fetch_add(1, Ordering::Relaxed);
    }

    /// Counts one evaluation in flight until the guard drops.
    pub(crate) fn in_flight(self: &Arc<Self>) -> InFlight {
        self.in_flight.fetch_add(1, Ordering::Relaxed);
        InFlight(self.clone())
    }

    /// One pulse simulation started.
    pub(crate) fn simulation(&self) {
        self.simulations.fetch_add(1, Ordering::Relaxed);
    }

    pub(crate) fn column_lookup(&self, hit: bool) {
        let c = if hit {
            &self.column_hits
        } else {
            &self.column_misses
        };
        c.fetch_add(1, Ordering::Relaxed);
    }

    pub(crate) fn plan_lookup(&self, hit: bool) {
        let c = if hit {
            &self.plan_hits
        } else {
            &self.plan_misses
        };
        c.fetch_add(1, Ordering::Relaxed);
    }

    /// Records the duration of an evaluation that ran (successfully or not).
    pub(crate) fn duration(&self, d: Duration) {
        let s = d.as_secs_f64();
        let mut h = self.duration.lock().unwrap_or_else(PoisonError::into_inner);
        for (count, le) in h.counts.iter_mut().zip(BUCKETS) {
            if s <= le {
                *count += 1;
            }
        }
        h.count += 1;
        h.sum += s;
    }

    /// The Prometheus text exposition (version 0.0.4).
    pub(crate) fn render(&self, g: &Gauges) -> String {
        let mut out = String::with_capacity(4096);
        let load = |a: &AtomicU64| a.load(Ordering::Relaxed);

        family(
            &mut out,
            "worker_evaluations_total",
            "counter",
            "Evaluation requests by outcome.",
        );
        for o in Reply::ALL {
            let _ = writeln!(
                out,
                "worker_evaluations_total{{outcome=\"{}\"}} {}",
                o.label(),
                load(&self.outcomes[o.index()])
            );
        }

        {
            let h = self.duration.lock().unwrap_or_else(PoisonError::into_inner);
            family(
                &mut out,
                "worker_evaluation_duration_seconds",
                "histogram",
                "Wall time of evaluations that got a slot, from request to answer.",
            );
            for (count, le) in h.counts.iter().zip(BUCKETS) {
                let _ = writeln!(
                    out,
                    "worker_evaluation_duration_seconds_bucket{{le=\"{le}\"}} {count}"
                );
            }
            let _ = writeln!(
                out,
                "worker_evaluation_duration_seconds_bucket{{le=\"+Inf\"}} {}",
                h.count
            );
            let _ = writeln!(out, "worker_evaluation_duration_seconds_sum {}", h.sum);
            let _ = writeln!(out, "worker_evaluation_duration_seconds_count {}", h.count);
        }

        let simple: [(&str, &str, &str, u64); 11] = [
            (
                "worker_evaluations_in_flight",
                "gauge",
                "Evaluations holding a slot now.",
                load(&self.in_flight),
            ),
            (
                "worker_simulations_total",
                "counter",
                "Pulse simulations actually run.",
                load(&self.simulations),
            ),
            (
                "worker_column_cache_hits_total",
                "counter",
                "Prepared-column lookups served without preparing (cached, or joined a preparation in progress).",
                load(&self.column_hits),
            ),
            (
                "worker_column_cache_misses_total",
                "counter",
                "Prepared-column lookups that prepared the column.",
                load(&self.column_misses),
            ),
            (
                "worker_plan_cache_hits_total",
                "counter",
                "Experiment plan lookups served without planning.",
                load(&self.plan_hits),
            ),
            (
                "worker_plan_cache_misses_total",
                "counter",
                "Experiment plan lookups that planned (time step, scales).",
                load(&self.plan_misses),
            ),
            (
                "worker_column_cache_bytes",
                "gauge",
                "Approximate bytes held by cached prepared columns.",
                g.cache_bytes as u64,
            ),
            (
                "worker_column_cache_capacity_bytes",
                "gauge",
                "Byte bound of the prepared-column cache.",
                g.cache_capacity_bytes as u64,
            ),
            (
                "worker_column_cache_entries",
                "gauge",
                "Prepared columns cached.",
                g.cache_columns as u64,
            ),
            (
                "worker_slots",
                "gauge",
                "Evaluations this worker runs at once.",
                g.slots as u64,
            ),
            (
                "worker_threads_per_slot",
                "gauge",
                "Threads of each slot's pool.",
                g.threads_per_slot as u64,
            ),
        ];
        for (name, kind, help, v) in simple {
            family(&mut out, name, kind, help);
            let _ = writeln!(out, "{name} {v}");
        }
        out
    }
}

fn family(out: &mut String, name: &str, kind: &str, help: &str) {
    let _ = writeln!(out, "# HELP {name} {help}");
    let _ = writeln!(out, "# TYPE {name} {kind}");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn renders_counters_and_cumulative_buckets() {
        let m = Arc::new(Metrics::default());
        m.outcome(Reply::Ok);
        m.outcome(Reply::Busy);
        m.outcome(Reply::Busy);
        m.simulation();
        m.column_lookup(false);
        m.column_lookup(true);
        m.duration(Duration::from_millis(70));
        m.duration(Duration::from_secs(3));
        let guard = m.in_flight();
        let text = m.render(&Gauges {
            slots: 2,
            threads_per_slot: 1,
            cache_bytes: 10,
            cache_capacity_bytes: 100,
            cache_columns: 1,
        });
        drop(guard);
        for line in [
            "worker_evaluations_total{outcome=\"ok\"} 1",
            "worker_evaluations_total{outcome=\"busy\"} 2",
            "worker_evaluations_total{outcome=\"internal\"} 0",
            "worker_evaluation_duration_seconds_bucket{le=\"0.05\"} 0",
            "worker_evaluation_duration_seconds_bucket{le=\"0.1\"} 1",
            "worker_evaluation_duration_seconds_bucket{le=\"5\"} 2",
            "worker_evaluation_duration_seconds_bucket{le=\"+Inf\"} 2",
            "worker_evaluation_duration_seconds_count 2",
            "worker_evaluations_in_flight 1",
            "worker_simulations_total 1",
            "worker_column_cache_hits_total 1",
            "worker_column_cache_misses_total 1",
            "worker_slots 2",
        ] {
            assert!(text.lines().any(|l| l == line), "{line} missing in\n{text}");
        }
    }
}
