//! What the pool presents to a worker: never `PCO_WORKER_TOKEN` itself, but the bearer
//! derived from it for that worker's URL (`net::credential::derived_bearer`), which opens
//! that worker and no other. A registrant naming any URL learns only that URL's bearer.

use super::PoolConfig;

impl PoolConfig {
    /// The bearer sent to the worker at `url` (normalised), when a worker token is set.
    pub fn bearer_for(&self, url: &str) -> Option<String> {
        self.worker_token
            .as_deref()
            .map(|t| net::credential::derived_bearer(t, url))
    }
}
