//! The accept loop both services run: plain TCP or TLS, bounded time for a TLS handshake
//! and for a request head, graceful shutdown.
//!
//! HTTP/1.1 only (see [`crate::tls`]); hyper's own limits sit above [`crate::Limits`] so
//! that a head over those limits reaches the router and gets the API.md error body. Only
//! a head over [`Serve::max_head_bytes`] (the read buffer) is refused by hyper itself, with
//! a bare 431.

use std::future::Future;
use std::sync::Arc;
use std::time::Duration;

use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::server::graceful::GracefulShutdown;
use hyper_util::service::TowerToHyperService;
use tokio::net::TcpListener;

/// How connections are served.
#[derive(Clone)]
pub struct Serve {
    /// TLS, or plain TCP with `None`.
    pub tls: Option<Arc<rustls::ServerConfig>>,
    /// Time a client has to send a request's head (request line and headers), from its
    /// first byte, and to start the next one on a kept-alive connection; past it the
    /// connection is closed.
    pub header_timeout: Duration,
    /// Time a client has to finish the TLS handshake.
    pub handshake_timeout: Duration,
    /// hyper's read buffer: a request head larger than this is refused by hyper (431, no
    /// body). Above [`crate::Limits::max_uri_bytes`] and
    /// [`crate::Limits::max_header_bytes`], which answer with the error body.
    pub max_head_bytes: usize,
    /// hyper's cap on the header count (431, no body); above
    /// [`crate::Limits::max_headers`].
    pub max_headers: usize,
}

impl Default for Serve {
    fn default() -> Self {
        Serve {
            tls: None,
            header_timeout: Duration::from_secs(10),
            handshake_timeout: Duration::from_secs(10),
            max_head_bytes: 64 * 1024,
            max_headers: 256,
        }
    }
}

impl Serve {
    /// The URL scheme clients use: `https` with TLS.
    pub fn scheme(&self) -> &'static str {
        if self.tls.is_some() {
            "https"
        } else {
            "http"
        }
    }
}

/// Serves `router` on `listener` until `shutdown` resolves; then stops accepting, lets
/// every open connection finish its request in flight, and returns.
pub async fn serve(
    listener: TcpListener,
    router: axum::Router,
    config: Serve,
    shutdown: impl Future<Output = ()> + Send,
) -> std::io::Result<()> {
    let acceptor = config.tls.clone().map(tokio_rustls::TlsAcceptor::from);
    let graceful = GracefulShutdown::new();
    let mut shutdown = std::pin::pin!(shutdown);
    loop {
        let (stream, peer) = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok(a) => a,
                Err(e) => {
                    // Out of descriptors and the like: wait rather than spin.
                    tracing::warn!(error = %e, "accept failed");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    continue;
                }
            },
            () = &mut shutdown => break,
        };
        let _ = stream.set_nodelay(true);
        let service = TowerToHyperService::new(router.clone());
        let watcher = graceful.watcher();
        let acceptor = acceptor.clone();
        let config = config.clone();
        tokio::spawn(async move {
            let mut http = hyper::server::conn::http1::Builder::new();
            http.timer(TokioTimer::new())
                .header_read_timeout(config.header_timeout)
                .max_buf_size(config.max_head_bytes)
                .max_headers(config.max_headers);
            let result = match acceptor {
                None => {
                    let conn = http.serve_connection(TokioIo::new(stream), service);
                    watcher.watch(conn).await
                }
                Some(acceptor) => {
                    let tls =
                        tokio::time::timeout(config.handshake_timeout, acceptor.accept(stream))
                            .await;
                    match tls {
                        Ok(Ok(stream)) => {
                            let conn = http.serve_connection(TokioIo::new(stream), service);
                            watcher.watch(conn).await
                        }
                        Ok(Err(e)) => {
                            tracing::debug!(%peer, error = %e, "TLS handshake failed");
                            return;
                        }
                        Err(_) => {
                            tracing::debug!(%peer, "TLS handshake timed out");
                            return;
                        }
                    }
                }
            };
            if let Err(e) = result {
                tracing::debug!(%peer, error = %e, "connection ended with an error");
            }
        });
    }
    drop(listener);
    graceful.shutdown().await;
    Ok(())
}
