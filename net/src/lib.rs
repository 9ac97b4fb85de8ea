//! How both services meet the network, so that the worker and the coordinator hold the
//! same line against slow, oversized or malformed requests and speak TLS the same way.
//!
//! - [`serve`]: the accept loop (plain TCP or TLS with rustls), request-head and TLS
//!   handshake timeouts, graceful shutdown.
//! - [`harden`]: the layers every router gets: limits on the request head (URI length,
//!   header count and bytes) answered with the API.md error body, a deadline on reading the
//!   request body, and the error body on every rejection that lacks one (axum's own 404,
//!   405 and extractor rejections, a middleware's empty 503).
//! - [`tls`]: the server's certificate and key, and the clients' extra CA (`--ca-cert`).
//! - [`credential`]: the bearer the coordinator presents to one worker URL, derived from
//!   `PCO_WORKER_TOKEN` (HMAC-SHA256 of the normalised URL), and the doors a worker opens.
//! - [`require_json`]: the content-type rule of JSON endpoints (415).
//!
//! Nothing here knows jobs or physics; it depends on `proto` only for the error body.

pub mod credential;
mod error;
mod harden;
mod media;
mod serve;
pub mod tls;

pub use error::Error;
pub use harden::{harden, is_body_timeout, BodyTimeout, Limits};
pub use media::require_json;
pub use serve::{serve, Serve};
