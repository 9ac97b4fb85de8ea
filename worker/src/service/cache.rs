//! A single-flight LRU cache bounded by a cost (bytes for prepared columns, a count for
//! plans), used from blocking threads.
//!
//! Single flight: the first request for a missing key inserts a pending cell and computes the
//! value; a concurrent request for the same key finds the cell and waits on it, so a key is
//! never prepared twice at once. Waiting is cheap here: the waiter holds a slot it would
//! otherwise spend computing the same value. A waiter checks its own [`Cancel`] token while
//! it waits (every [`WAIT_POLL`]), so a waiter whose deadline passes or whose client goes
//! away stops waiting and frees its slot. A failed computation is not cached: the pending
//! cell is removed and waiters get the same error, and the next request tries again; but
//! when the computing request was itself cancelled (or panicked), its waiters are not: the
//! first of them computes the value in its place.
//!
//! An entry whose cost alone exceeds the capacity is handed to its caller and not kept.

use std::collections::HashMap;
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::time::Duration;

use physics::{Cancel, Error, Result};

/// How often a waiter looks at its cancellation token.
pub(crate) const WAIT_POLL: Duration = Duration::from_millis(20);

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

/// What a pending computation came to.
enum Outcome<V> {
    /// Still running.
    Running,
    /// Its result, for every waiter.
    Done(Result<(Arc<V>, usize)>),
    /// Its request was cancelled or panicked: waiters try again themselves.
    Abandoned,
}

/// A pending computation: its outcome and the condition waiters sleep on.
struct Pending<V> {
    outcome: Mutex<Outcome<V>>,
    ready: Condvar,
}

type Cell<V> = Arc<Pending<V>>;

impl<V> Pending<V> {
    fn lock(&self) -> MutexGuard<'_, Outcome<V>> {
        self.outcome.lock().unwrap_or_else(PoisonError::into_inner)
    }

    fn publish(&self, outcome: Outcome<V>) {
        *self.lock() = outcome;
        self.ready.notify_all();
    }

    /// The outcome once it is not `Running`, or `None` when `cancel` is cancelled first.
    fn wait(&self, cancel: &Cancel) -> Option<Result<(Arc<V>, usize)>> {
        let mut g = self.lock();
        loop {
            match &*g {
                Outcome::Done(r) => return Some(r.clone()),
                Outcome::Abandoned => return Some(Err(Error::Cancelled(String::new()))),
                Outcome::Running => {}
            }
            if cancel.is_cancelled() {
                return None;
            }
            g = self
                .ready
                .wait_timeout(g, WAIT_POLL)
                .unwrap_or_else(PoisonError::into_inner)
                .0;
        }
    }
}

/// Publishes `Abandoned` and removes the pending entry if the computing request unwinds
/// before it publishes its outcome.
struct Leader<'a, V> {
    lru: &'a Lru<V>,
    key: &'a str,
    cell: &'a Cell<V>,
    done: bool,
}

impl<V> Drop for Leader<'_, V> {
    fn drop(&mut self) {
        if !self.done {
            self.lru.finish(self.key, self.cell, None);
            self.cell.publish(Outcome::Abandoned);
        }
    }
}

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
    /// if it is neither cached nor being computed. Blocks while another thread computes it,
    /// until that ends or `cancel` is cancelled ([`Error::Cancelled`]).
    pub(crate) fn get_or_try_insert(
        &self,
        key: &str,
        cancel: &Cancel,
        make: impl FnOnce() -> Result<(V, usize)>,
    ) -> Result<(Arc<V>, Lookup)> {
        let mut make = Some(make);
        loop {
            let (cell, leader) = {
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
                    Some(Entry::Pending(cell)) => (cell.clone(), false),
                    None => {
                        let cell: Cell<V> = Arc::new(Pending {
                            outcome: Mutex::new(Outcome::Running),
                            ready: Condvar::new(),
                        });
                        g.entries
                            .insert(key.to_owned(), Entry::Pending(cell.clone()));
                        (cell, true)
                    }
                }
            };
            if leader {
                let mut guard = Leader {
                    lru: self,
                    key,
                    cell: &cell,
                    done: false,
                };
                let Some(make) = make.take() else {
                    // Unreachable: a request leads at most once (it returns after).
                    return Err(Error::Cancelled("cache: no computation left".into()));
                };
                let result = make().map(|(v, cost)| (Arc::new(v), cost));
                // The entry changes before the waiters wake, so a waiter that tries again
                // finds the stored value or no entry, never this cell.
                self.finish(key, &cell, Some(&result));
                guard.done = true;
                cell.publish(match &result {
                    Err(Error::Cancelled(_)) => Outcome::Abandoned,
                    r => Outcome::Done(r.clone()),
                });
                return result.map(|(v, _)| (v, Lookup::Miss));
            }
            match cell.wait(cancel) {
                None => {
                    return Err(Error::Cancelled(
                        "while waiting for another request's preparation of the same column".into(),
                    ))
                }
                // The computing request was cancelled: compute it here instead.
                Some(Err(Error::Cancelled(_))) => continue,
                Some(r) => return r.map(|(v, _)| (v, Lookup::Joined)),
            }
        }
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

    /// Replaces the pending cell of `key` (if it is still `cell`) by the outcome (`None`: the
    /// computation was abandoned).
    fn finish(&self, key: &str, cell: &Cell<V>, result: Option<&Result<(Arc<V>, usize)>>) {
        let mut g = self.lock();
        let ours = matches!(g.entries.get(key), Some(Entry::Pending(c)) if Arc::ptr_eq(c, cell));
        if !ours {
            return;
        }
        g.entries.remove(key);
        if let Some(Ok((value, cost))) = result {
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
        let (v, l) = c
            .get_or_try_insert("a", &Cancel::new(), || Ok((1, 4)))
            .expect("a");
        assert_eq!((*v, l), (1, Lookup::Miss));
        let (v, l) = c
            .get_or_try_insert("a", &Cancel::new(), || Ok((9, 4)))
            .expect("a");
        assert_eq!((*v, l), (1, Lookup::Hit));
        c.get_or_try_insert("b", &Cancel::new(), || Ok((2, 4)))
            .expect("b");
        // Touch a, so b is the least recently used when c arrives.
        c.get_or_try_insert("a", &Cancel::new(), || Ok((9, 4)))
            .expect("a");
        c.get_or_try_insert("c", &Cancel::new(), || Ok((3, 4)))
            .expect("c");
        assert_eq!((c.len(), c.used()), (2, 8));
        assert_eq!(
            c.get_or_try_insert("a", &Cancel::new(), || Ok((9, 4)))
                .expect("a")
                .1,
            Lookup::Hit
        );
        assert_eq!(
            c.get_or_try_insert("b", &Cancel::new(), || Ok((9, 4)))
                .expect("b")
                .1,
            Lookup::Miss
        );
        // Too big to keep: returned, not stored.
        let (v, l) = c
            .get_or_try_insert("big", &Cancel::new(), || Ok((7, 11)))
            .expect("big");
        assert_eq!((*v, l), (7, Lookup::Miss));
        assert_eq!(
            c.get_or_try_insert("big", &Cancel::new(), || Ok((8, 11)))
                .expect("big")
                .1,
            Lookup::Miss
        );
        c.insert("d", Arc::new(4), 2);
        assert_eq!(
            c.get_or_try_insert("d", &Cancel::new(), || Ok((0, 2)))
                .expect("d")
                .1,
            Lookup::Hit
        );
        assert!(c.used() <= 10);
    }

    #[test]
    fn errors_are_not_cached() {
        let c: Lru<i32> = Lru::new(10);
        let e = c
            .get_or_try_insert("a", &Cancel::new(), || {
                Err(Error::Simulation("boom".into()))
            })
            .expect_err("fails");
        assert_eq!(e, Error::Simulation("boom".into()));
        assert_eq!(c.len(), 0);
        assert_eq!(
            c.get_or_try_insert("a", &Cancel::new(), || Ok((1, 1)))
                .expect("a")
                .1,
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
                    c.get_or_try_insert("k", &Cancel::new(), || {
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

    #[test]
    fn a_cancelled_waiter_stops_waiting() {
        let c: Arc<Lru<usize>> = Arc::new(Lru::new(100));
        let started = Arc::new(Barrier::new(2));
        let leader = {
            let (c, started) = (c.clone(), started.clone());
            std::thread::spawn(move || {
                c.get_or_try_insert("k", &Cancel::new(), || {
                    started.wait();
                    std::thread::sleep(Duration::from_millis(1500));
                    Ok((7, 1))
                })
            })
        };
        started.wait();
        let cancel = Cancel::new();
        let waiter = {
            let (c, cancel) = (c.clone(), cancel.clone());
            std::thread::spawn(move || {
                let r = c.get_or_try_insert("k", &cancel, || Ok((0, 1)));
                (r, std::time::Instant::now())
            })
        };
        std::thread::sleep(Duration::from_millis(100));
        let at = std::time::Instant::now();
        cancel.cancel();
        let (r, ended) = waiter.join().expect("join");
        assert!(matches!(r, Err(Error::Cancelled(_))), "{r:?}");
        assert!(ended.duration_since(at) < Duration::from_millis(500));
        // The leader is not disturbed.
        let (v, l) = leader.join().expect("join").expect("k");
        assert_eq!((*v, l), (7, Lookup::Miss));
    }

    #[test]
    fn when_the_computing_request_is_cancelled_a_waiter_computes() {
        let c: Arc<Lru<usize>> = Arc::new(Lru::new(100));
        let started = Arc::new(Barrier::new(2));
        let leader = {
            let (c, started) = (c.clone(), started.clone());
            std::thread::spawn(move || {
                c.get_or_try_insert("k", &Cancel::new(), || {
                    started.wait();
                    std::thread::sleep(Duration::from_millis(200));
                    Err(Error::Cancelled("deadline".into()))
                })
            })
        };
        started.wait();
        let (v, l) = c
            .get_or_try_insert("k", &Cancel::new(), || Ok((5, 1)))
            .expect("computed by the waiter");
        assert_eq!((*v, l), (5, Lookup::Miss));
        assert!(matches!(
            leader.join().expect("join"),
            Err(Error::Cancelled(_))
        ));
        // And a panicking computation does not leave its waiters hanging either.
        let c2 = c.clone();
        let panicker = std::thread::spawn(move || {
            let _ = c2.get_or_try_insert("p", &Cancel::new(), || -> Result<(usize, usize)> {
                std::thread::sleep(Duration::from_millis(200));
                panic!("boom")
            });
        });
        std::thread::sleep(Duration::from_millis(50));
        let (v, _) = c
            .get_or_try_insert("p", &Cancel::new(), || Ok((6, 1)))
            .expect("computed after the panic");
        assert_eq!(*v, 6);
        assert!(panicker.join().is_err());
    }
}
