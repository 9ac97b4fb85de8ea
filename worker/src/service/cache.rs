//! A single-flight LRU cache bounded by a cost (bytes for prepared columns, a count for
//! plans), used from blocking threads.
//!
//! Single flight: the first request for a missing key inserts a pending cell and computes the
//! value; a concurrent request for the same key finds the cell and waits on it
//! ([`OnceLock::get_or_init`] runs one initialiser and blocks the others), so a key is never
//! prepared twice at once. Waiting is cheap here: the waiter holds a slot it would otherwise
//! spend computing the same value. A failed computation is not cached: the pending cell is
//! removed, waiters get the same error, and the next request tries again.
//!
//! An entry whose cost alone exceeds the capacity is handed to its caller and not kept.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, MutexGuard, OnceLock, PoisonError};

use physics::Result;

/// How a lookup was served.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Lookup {
    /// The value was cached.
    Hit,
    /// Another request was computing it; this one waited and shares its result.
    Joined,
    /// This request computed it.
    Miss,
}

impl Lookup {
    /// Whether the value was computed by someone else (a hit or a joined wait).
    pub(crate) fn reused(self) -> bool {
        !matches!(self, Lookup::Miss)
    }
}

type Cell<V> = Arc<OnceLock<Result<(Arc<V>, usize)>>>;

enum Entry<V> {
    Ready {
        value: Arc<V>,
        cost: usize,
        last_used: u64,
    },
    Pending(Cell<V>),
}

struct Inner<V> {
    entries: HashMap<String, Entry<V>>,
    tick: u64,
    used: usize,
}

/// The cache: `get_or_try_insert` is the whole interface.
pub(crate) struct Lru<V> {
    capacity: usize,
    inner: Mutex<Inner<V>>,
}

impl<V> Lru<V> {
    /// An empty cache holding at most `capacity` cost units.
    pub(crate) fn new(capacity: usize) -> Self {
        Lru {
            capacity,
            inner: Mutex::new(Inner {
                entries: HashMap::new(),
                tick: 0,
                used: 0,
            }),
        }
    }

    fn lock(&self) -> MutexGuard<'_, Inner<V>> {
        // The lock is never held while user code runs, so a poisoned lock has consistent data.
        self.inner.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// The value for `key`, computing it with `make` (which returns the value and its cost)
    /// if it is neither cached nor being computed. Blocks while another thread computes it.
    pub(crate) fn get_or_try_insert(
        &self,
        key: &str,
        make: impl FnOnce() -> Result<(V, usize)>,
    ) -> Result<(Arc<V>, Lookup)> {
        let cell = {
            let mut g = self.lock();
            g.tick += 1;
            let now = g.tick;
            match g.entries.get_mut(key) {
                Some(Entry::Ready {
                    value, last_used, ..
                }) => {
                    *last_used = now;
                    return Ok((value.clone(), Lookup::Hit));
                }
                Some(Entry::Pending(cell)) => cell.clone(),
                None => {
                    let cell: Cell<V> = Arc::new(OnceLock::new());
                    g.entries
                        .insert(key.to_owned(), Entry::Pending(cell.clone()));
                    cell
                }
            }
        };
        let mut ran = false;
        let result = cell
            .get_or_init(|| {
                ran = true;
                make().map(|(v, cost)| (Arc::new(v), cost))
            })
            .clone();
        if ran {
            self.finish(key, &cell, &result);
        }
        let lookup = if ran { Lookup::Miss } else { Lookup::Joined };
        result.map(|(v, _)| (v, lookup))
    }

    /// Inserts a value computed elsewhere (replacing any ready entry; a pending computation
    /// of the same key keeps running and then overwrites it with an equal value).
    pub(crate) fn insert(&self, key: &str, value: Arc<V>, cost: usize) {
        let mut g = self.lock();
        if let Some(Entry::Ready { cost: old, .. }) = g.entries.remove(key) {
            g.used -= old;
        }
        self.store(&mut g, key, value, cost);
    }

    /// Replaces the pending cell of `key` (if it is still `cell`) by the outcome.
    fn finish(&self, key: &str, cell: &Cell<V>, result: &Result<(Arc<V>, usize)>) {
        let mut g = self.lock();
        let ours = matches!(g.entries.get(key), Some(Entry::Pending(c)) if Arc::ptr_eq(c, cell));
        if !ours {
            return;
        }
        g.entries.remove(key);
        if let Ok((value, cost)) = result {
            self.store(&mut g, key, value.clone(), *cost);
        }
    }

    fn store(&self, g: &mut Inner<V>, key: &str, value: Arc<V>, cost: usize) {
        if cost > self.capacity {
            return;
        }
        g.tick += 1;
        let last_used = g.tick;
        g.entries.insert(
            key.to_owned(),
            Entry::Ready {
                value,
                cost,
                last_used,
            },
        );
        g.used += cost;
        while g.used > self.capacity {
            let oldest = g
                .entries
                .iter()
                .filter(|(k, _)| k.as_str() != key)
                .filter_map(|(k, e)| match e {
                    Entry::Ready { last_used, .. } => Some((*last_used, k.clone())),
                    Entry::Pending(_) => None,
                })
                .min();
            let Some((_, k)) = oldest else { break };
            if let Some(Entry::Ready { cost, .. }) = g.entries.remove(&k) {
                g.used -= cost;
            }
        }
    }

    /// Cost units held by ready entries.
    pub(crate) fn used(&self) -> usize {
        self.lock().used
    }

    /// Number of ready entries.
    pub(crate) fn len(&self) -> usize {
        self.lock()
            .entries
            .values()
            .filter(|e| matches!(e, Entry::Ready { .. }))
            .count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use physics::Error;
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::sync::Barrier;
    use std::time::Duration;

    #[test]
    fn hits_misses_and_eviction_by_cost() {
        let c = Lru::new(10);
        let (v, l) = c.get_or_try_insert("a", || Ok((1, 4))).expect("a");
        assert_eq!((*v, l), (1, Lookup::Miss));
        let (v, l) = c.get_or_try_insert("a", || Ok((9, 4))).expect("a");
        assert_eq!((*v, l), (1, Lookup::Hit));
        c.get_or_try_insert("b", || Ok((2, 4))).expect("b");
        // Touch a, so b is the least recently used when c arrives.
        c.get_or_try_insert("a", || Ok((9, 4))).expect("a");
        c.get_or_try_insert("c", || Ok((3, 4))).expect("c");
        assert_eq!((c.len(), c.used()), (2, 8));
        assert_eq!(
            c.get_or_try_insert("a", || Ok((9, 4))).expect("a").1,
            Lookup::Hit
        );
        assert_eq!(
            c.get_or_try_insert("b", || Ok((9, 4))).expect("b").1,
            Lookup::Miss
        );
        // Too big to keep: returned, not stored.
        let (v, l) = c.get_or_try_insert("big", || Ok((7, 11))).expect("big");
        assert_eq!((*v, l), (7, Lookup::Miss));
        assert_eq!(
            c.get_or_try_insert("big", || Ok((8, 11))).expect("big").1,
            Lookup::Miss
        );
        c.insert("d", Arc::new(4), 2);
        assert_eq!(
            c.get_or_try_insert("d", || Ok((0, 2))).expect("d").1,
            Lookup::Hit
        );
        assert!(c.used() <= 10);
    }

    #[test]
    fn errors_are_not_cached() {
        let c: Lru<i32> = Lru::new(10);
        let e = c
            .get_or_try_insert("a", || Err(Error::Simulation("boom".into())))
            .expect_err("fails");
        assert_eq!(e, Error::Simulation("boom".into()));
        assert_eq!(c.len(), 0);
        assert_eq!(
            c.get_or_try_insert("a", || Ok((1, 1))).expect("a").1,
            Lookup::Miss
        );
    }

    #[test]
    fn concurrent_requests_compute_once() {
        let c: Arc<Lru<usize>> = Arc::new(Lru::new(100));
        let calls = Arc::new(AtomicUsize::new(0));
        let barrier = Arc::new(Barrier::new(4));
        let threads: Vec<_> = (0..4)
            .map(|_| {
                let (c, calls, barrier) = (c.clone(), calls.clone(), barrier.clone());
                std::thread::spawn(move || {
                    barrier.wait();
                    c.get_or_try_insert("k", || {
                        calls.fetch_add(1, Ordering::SeqCst);
                        std::thread::sleep(Duration::from_millis(100));
                        Ok((42, 1))
                    })
                    .expect("k")
                })
            })
            .collect();
        let lookups: Vec<_> = threads
            .into_iter()
            .map(|t| t.join().expect("join"))
            .collect();
        assert_eq!(calls.load(Ordering::SeqCst), 1);
        assert!(lookups.iter().all(|(v, _)| **v == 42));
        assert_eq!(
            lookups.iter().filter(|(_, l)| *l == Lookup::Miss).count(),
            1
        );
    }
}
