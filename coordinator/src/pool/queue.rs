//! The pool's queue: fair across tenants (jobs, campaigns), FIFO within each.
//!
//! Each tenant has its own lane; lanes take turns, one evaluation each, in the order they
//! first queued. A job that queues four thousand screen layouts has one lane like a Powell
//! job with one point queued: the Powell job's point goes out at the next free slot but
//! at most one turn of every other lane. A retried evaluation goes back to the front of
//! its lane, and its lane to the front of the turns (it was already at the head once).

use std::collections::VecDeque;

/// Lanes of `T`, by tenant.
#[derive(Debug)]
pub struct FairQueue<T> {
    lanes: VecDeque<(String, VecDeque<T>)>,
}

impl<T> Default for FairQueue<T> {
    fn default() -> Self {
        FairQueue {
            lanes: VecDeque::new(),
        }
    }
}

impl<T> FairQueue<T> {
    /// Queues `item` at the back of `tenant`'s lane (a new lane takes the last turn).
    pub fn push_back(&mut self, tenant: &str, item: T) {
        match self.lanes.iter_mut().find(|(t, _)| t == tenant) {
            Some((_, lane)) => lane.push_back(item),
            None => self
                .lanes
                .push_back((tenant.to_owned(), VecDeque::from([item]))),
        }
    }

    /// Puts `item` back at the head of the queue: the front of its lane, its lane first.
    pub fn push_front(&mut self, tenant: &str, item: T) {
        match self.lanes.iter().position(|(t, _)| t == tenant) {
            Some(i) => {
                if let Some((t, mut lane)) = self.lanes.remove(i) {
                    lane.push_front(item);
                    self.lanes.push_front((t, lane));
                }
            }
            None => self
                .lanes
                .push_front((tenant.to_owned(), VecDeque::from([item]))),
        }
    }

    /// The item whose turn it is.
    pub fn front(&self) -> Option<&T> {
        self.lanes.front().and_then(|(_, lane)| lane.front())
    }

    /// Takes the item whose turn it is; its lane moves to the last turn.
    pub fn pop_front(&mut self) -> Option<(String, T)> {
        let (tenant, mut lane) = self.lanes.pop_front()?;
        let item = lane.pop_front();
        if !lane.is_empty() {
            self.lanes.push_back((tenant.clone(), lane));
        }
        item.map(|i| (tenant, i))
    }

    /// Keeps the items for which `keep` holds (empty lanes leave).
    pub fn retain(&mut self, mut keep: impl FnMut(&T) -> bool) {
        for (_, lane) in &mut self.lanes {
            lane.retain(&mut keep);
        }
        self.lanes.retain(|(_, lane)| !lane.is_empty());
    }

    /// Items queued.
    pub fn len(&self) -> usize {
        self.lanes.iter().map(|(_, l)| l.len()).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn drain(q: &mut FairQueue<u32>) -> Vec<(String, u32)> {
        std::iter::from_fn(|| q.pop_front()).collect()
    }

    #[test]
    fn lanes_take_turns_and_each_is_fifo() {
        let mut q = FairQueue::default();
        for i in 0..4 {
            q.push_back("screen", i);
        }
        q.push_back("powell", 100);
        assert_eq!(q.len(), 5);
        let order: Vec<u32> = drain(&mut q).into_iter().map(|(_, i)| i).collect();
        // The Powell point goes second, not fifth.
        assert_eq!(order, [0, 100, 1, 2, 3]);
        assert_eq!(q.len(), 0);
    }

    #[test]
    fn a_retry_goes_back_to_the_head() {
        let mut q = FairQueue::default();
        q.push_back("a", 1);
        q.push_back("b", 2);
        q.push_back("a", 3);
        let (t, first) = q.pop_front().expect("item");
        assert_eq!((t.as_str(), first), ("a", 1));
        q.push_front(&t, first);
        assert_eq!(q.front(), Some(&1));
        let order: Vec<u32> = drain(&mut q).into_iter().map(|(_, i)| i).collect();
        assert_eq!(order, [1, 2, 3]);
    }

    #[test]
    fn retain_drops_items_and_empty_lanes() {
        let mut q = FairQueue::default();
        q.push_back("a", 1);
        q.push_back("b", 2);
        q.push_back("b", 3);
        q.retain(|&i| i != 1 && i != 3);
        assert_eq!(q.len(), 1);
        assert_eq!(q.front(), Some(&2));
    }
}
