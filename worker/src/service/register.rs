//! Registration with a coordinator: `POST {coordinator}/v1/workers` with
//! `{"url": ..., "slots": N}` at start and then every `heartbeat`, until shutdown begins.
//! A failure is logged and retried at the next beat, never fatal: a worker is useful to
//! anyone who knows its address, with or without a coordinator.
//!
//! The bearer token sent is the registration credential, `PCO_REGISTER_TOKEN` from the
//! environment when set: a coordinator with tokens configured takes it, and only it, on
//! `POST /v1/workers`, and it grants nothing else (the worker's `PCO_WORKER_TOKEN` guards
//! the opposite direction).

use std::path::PathBuf;
use std::time::Duration;

use tokio::sync::watch;

/// Time allowed for one registration request.
const REQUEST_TIMEOUT: Duration = Duration::from_secs(5);

/// Registers `url` with `slots` at `coordinator` every `every` until `stop` turns true.
pub(crate) async fn heartbeat(
    coordinator: String,
    registration: proto::WorkerRegistration,
    every: Duration,
    ca_cert: Option<PathBuf>,
    mut stop: watch::Receiver<bool>,
) {
    let endpoint = format!("{}/v1/workers", coordinator.trim_end_matches('/'));
    let token = std::env::var("PCO_REGISTER_TOKEN")
        .ok()
        .filter(|t| !t.is_empty());
    let client = net::tls::client_builder(ca_cert.as_deref())
        // Idle connections go before the coordinator closes them (its 10 s header timeout).
        .and_then(|b| {
            Ok(b.timeout(REQUEST_TIMEOUT)
                .pool_idle_timeout(Duration::from_secs(5))
                .build()?)
        });
    let client = match client {
        Ok(c) => c,
        Err(e) => {
            tracing::error!(error = %e, "cannot build the registration client; not registering");
            return;
        }
    };
    let mut ticks = tokio::time::interval(every.max(Duration::from_millis(10)));
    ticks.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut registered = false;
    loop {
        tokio::select! {
            _ = ticks.tick() => {}
            _ = stop.wait_for(|s| *s) => return,
        }
        let mut req = client.post(&endpoint).json(&registration);
        if let Some(t) = &token {
            req = req.bearer_auth(t);
        }
        match req.send().await.and_then(|r| r.error_for_status()) {
            Ok(_) if !registered => {
                registered = true;
                tracing::info!(coordinator = %endpoint, url = %registration.url, "registered");
            }
            Ok(_) => tracing::debug!(coordinator = %endpoint, "heartbeat"),
            Err(e) => {
                registered = false;
                tracing::warn!(coordinator = %endpoint, error = %e, "registration failed; retrying");
            }
        }
    }
}
