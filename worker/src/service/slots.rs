//! Evaluation slots: a semaphore of `slots` permits and one rayon pool per slot.
//!
//! A request takes a permit with `try_acquire` (never waits: no permit means 503), then a
//! free pool; both return when the [`Slot`] drops, the pool first, so a permit holder always
//! finds a pool. Work runs with [`Slot::install`] from a `spawn_blocking` thread: the
//! simulation's rayon parallelism stays inside the slot's own pool and never touches the
//! async threads or another slot.

use std::sync::{Arc, Mutex, PoisonError};

use tokio::sync::{OwnedSemaphorePermit, Semaphore};

struct Inner {
    semaphore: Arc<Semaphore>,
    pools: Vec<rayon::ThreadPool>,
    free: Mutex<Vec<usize>>,
}

/// The worker's slots.
#[derive(Clone)]
pub(crate) struct Slots(Arc<Inner>);

/// One held slot: a permit and the pool that goes with it.
pub(crate) struct Slot {
    inner: Arc<Inner>,
    pool: usize,
    _permit: OwnedSemaphorePermit,
}

impl Slots {
    /// `slots` pools of `threads` threads each.
    pub(crate) fn new(slots: usize, threads: usize) -> std::io::Result<Slots> {
        let pools = (0..slots)
            .map(|s| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .thread_name(move |t| format!("slot{s}-{t}"))
                    .build()
                    .map_err(std::io::Error::other)
            })
            .collect::<std::io::Result<Vec<_>>>()?;
        Ok(Slots(Arc::new(Inner {
            semaphore: Arc::new(Semaphore::new(slots)),
            pools,
            free: Mutex::new((0..slots).rev().collect()),
        })))
    }

    /// A free slot, or `None` at once when all are busy.
    pub(crate) fn try_acquire(&self) -> Option<Slot> {
        let permit = self.0.semaphore.clone().try_acquire_owned().ok()?;
        let pool = self
            .0
            .free
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .pop()?;
        Some(Slot {
            inner: self.0.clone(),
            pool,
            _permit: permit,
        })
    }
}

impl Slot {
    /// Runs `f` inside this slot's rayon pool, blocking the calling thread (call it from
    /// `spawn_blocking`).
    pub(crate) fn install<R: Send>(&self, f: impl FnOnce() -> R + Send) -> R {
        self.inner.pools[self.pool].install(f)
    }
}

impl Drop for Slot {
    fn drop(&mut self) {
        // Runs before the fields drop: the pool is free again before the permit is.
        self.inner
            .free
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .push(self.pool);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn beyond_the_slots_there_is_none() {
        let slots = Slots::new(2, 1).expect("pools");
        let a = slots.try_acquire().expect("first");
        let b = slots.try_acquire().expect("second");
        assert!(slots.try_acquire().is_none());
        assert_ne!(a.pool, b.pool);
        assert_eq!(a.install(rayon::current_num_threads), 1);
        drop(a);
        let c = slots.try_acquire().expect("freed");
        assert!(slots.try_acquire().is_none());
        drop((b, c));
    }
}
