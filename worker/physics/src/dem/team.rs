//! Keeps the other threads of the current rayon pool hot while one thread runs a pulse.
//!
//! A pulse is about 10,000 short parallel passes (three per step, 10-100 us each). Between
//! passes rayon's idle workers yield and then sleep, and waking a sleeping vCPU costs as much
//! as a pass (measured: two threads gained nothing on the per-sphere passes; BENCHMARKS.md).
//! Here every other thread spins in [`rayon::yield_now`], which takes the queued half of a
//! pass the moment it appears. Which thread runs which half does not change any value:
//! each pass writes every item from its own inputs only (assembly.rs), so the bits stay
//! those of one thread.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

/// Sets the flag when dropped, so the spinners stop even if the job panics.
struct Done<'a>(&'a AtomicBool);

impl Drop for Done<'_> {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Release);
    }
}

/// Runs `job` on one thread of the current pool while the pool's other threads spin, ready
/// for its parallel passes; with one thread (or outside a pool), just runs it.
pub fn run_hot<T: Send>(job: impl FnOnce() -> T + Send) -> T {
    if rayon::current_num_threads() < 2 {
        return job();
    }
    let job = Mutex::new(Some(job));
    let done = AtomicBool::new(false);
    let results = rayon::broadcast(|ctx| {
        if ctx.index() == 0 {
            let _done = Done(&done);
            let job = job.lock().unwrap_or_else(|e| e.into_inner()).take();
            job.map(|job| job())
        } else {
            while !done.load(Ordering::Acquire) {
                if rayon::yield_now() != Some(rayon::Yield::Executed) {
                    std::hint::spin_loop();
                }
            }
            None
        }
    });
    match results.into_iter().flatten().next() {
        Some(out) => out,
        // Unreachable: thread 0 always takes the job (a panic in it propagates above).
        None => unreachable!("run_hot: the job did not run"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rayon::prelude::*;

    #[test]
    fn runs_the_job_once_with_its_parallel_passes() {
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("pool");
            let sum = pool.install(|| {
                run_hot(|| {
                    (0..200)
                        .map(|k| (0..1000u64).into_par_iter().map(|i| i * k).sum::<u64>())
                        .sum::<u64>()
                })
            });
            assert_eq!(sum, 499_500 * 19_900, "threads {threads}");
        }
    }
}
