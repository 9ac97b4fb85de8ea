//! Worker services inside this process, on `127.0.0.1:0`, reached over HTTP like remote
//! ones: what `coordinator run --local-workers N`, `coordinator bench` and the tests use.

use std::time::Duration;

use tokio::sync::oneshot;
use tokio::task::JoinHandle;

/// One in-process worker service.
pub struct LocalWorker {
    /// Its base URL, `http://127.0.0.1:PORT`.
    pub url: String,
    stop: Option<oneshot::Sender<()>>,
    task: JoinHandle<std::io::Result<()>>,
}

impl LocalWorker {
    /// Binds `127.0.0.1:0` and serves `worker::service` with `config` on it.
    pub async fn start(config: worker::service::ServiceConfig) -> std::io::Result<LocalWorker> {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
        let url = format!("http://{}", listener.local_addr()?);
        let (tx, rx) = oneshot::channel::<()>();
        let task = tokio::spawn(worker::service::run(listener, config, async move {
            let _ = rx.await;
        }));
        Ok(LocalWorker {
            url,
            stop: Some(tx),
            task,
        })
    }

    /// `n` workers of `slots` slots each, sharing the machine's cores evenly.
    pub async fn start_many(n: usize, slots: usize) -> std::io::Result<Vec<LocalWorker>> {
        let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
        let threads = (cores / (n * slots).max(1)).max(1);
        let mut out = Vec::with_capacity(n);
        for _ in 0..n {
            out.push(
                LocalWorker::start(worker::service::ServiceConfig {
                    slots: slots.max(1),
                    threads_per_slot: Some(threads),
                    shutdown_timeout: Duration::from_secs(5),
                    ..Default::default()
                })
                .await?,
            );
        }
        Ok(out)
    }

    /// Stops the service (in-flight evaluations get its shutdown timeout to finish).
    pub async fn stop(mut self) {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
        match (&mut self.task).await {
            Ok(Ok(())) => {}
            Ok(Err(e)) => tracing::warn!(url = %self.url, error = %e, "local worker failed"),
            Err(e) => tracing::warn!(url = %self.url, error = %e, "local worker panicked"),
        }
    }
}
