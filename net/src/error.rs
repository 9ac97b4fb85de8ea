//! The crate's one error type.

/// What can go wrong setting up the network side of a service.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A certificate, key or CA file that cannot be read or used; the message names the
    /// flag and the file.
    #[error("{0}")]
    Tls(String),
    /// Building an HTTP client failed.
    #[error("http client: {0}")]
    Client(#[from] reqwest::Error),
}
