//! Cooperative cancellation: a flag that the long loops (preparation, the time-step
//! estimate, the pulse) check as they go, so a caller can stop a run it no longer wants (a
//! deadline passed, its client went away, the process shuts down).
//!
//! Checking the flag reads one atomic and changes no computed value: a run that is not
//! cancelled gives the same bits with or without a token. A cancelled run returns
//! [`Error::Cancelled`] within a few hundred time steps of [`Cancel::cancel`] (the loops
//! check every [`CHECK_EVERY`] steps at most).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use crate::error::{Error, Result};

/// The loops check the flag at least every this many time steps (preparation, pulse) or
/// Lanczos steps. One check is an atomic load; a step is microseconds to milliseconds.
pub const CHECK_EVERY: usize = 64;

/// A cancellation token: cheap to clone, every clone shares the flag. A token made with
/// [`Cancel::child`] is cancelled with its parent (and theirs) as well as by itself.
#[derive(Debug, Clone, Default)]
pub struct Cancel {
    own: Arc<AtomicBool>,
    parent: Option<Box<Cancel>>,
}

impl Cancel {
    /// A token nobody has cancelled yet.
    pub fn new() -> Cancel {
        Cancel::default()
    }

    /// A new token that is also cancelled when `self` is (not the other way round).
    pub fn child(&self) -> Cancel {
        Cancel {
            own: Arc::new(AtomicBool::new(false)),
            parent: Some(Box::new(self.clone())),
        }
    }

    /// Asks every holder of the token to stop.
    pub fn cancel(&self) {
        self.own.store(true, Ordering::Relaxed);
    }

    /// Whether the token (or an ancestor) was cancelled.
    pub fn is_cancelled(&self) -> bool {
        self.own.load(Ordering::Relaxed) || self.parent.as_ref().is_some_and(|p| p.is_cancelled())
    }

    /// `Err(Error::Cancelled(where_()))` once cancelled, else `Ok`.
    pub fn check(&self, where_: impl FnOnce() -> String) -> Result<()> {
        if self.is_cancelled() {
            Err(Error::Cancelled(where_()))
        } else {
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clones_share_the_flag_and_children_follow_their_parent() {
        let a = Cancel::new();
        let b = a.clone();
        let c = a.child();
        let d = c.child();
        assert!(!b.is_cancelled() && !c.is_cancelled());
        assert!(b.check(|| "x".into()).is_ok());
        c.cancel();
        assert!(c.is_cancelled() && !a.is_cancelled());
        assert!(d.is_cancelled(), "a grandchild follows every ancestor");
        a.cancel();
        assert!(b.is_cancelled());
        assert_eq!(
            b.check(|| "at step 3".into()),
            Err(Error::Cancelled("at step 3".into()))
        );
        assert!(a.child().is_cancelled());
    }
}
