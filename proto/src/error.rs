//! The error body every endpoint of the worker and the coordinator returns (API.md "Errors"):
//! `{"error": {"code": "invalid_experiment", "message": "column: ..."}}`, with a 4xx status for
//! the caller's fault and 5xx for the server's.

use serde::{Deserialize, Serialize};

/// Machine-readable error codes. `code` is a free string on the wire (a client must accept
/// codes it does not know); these are the ones the servers use.
pub mod codes {
    /// The experiment breaks a rule (400); the message names the field.
    pub const INVALID_EXPERIMENT: &str = "invalid_experiment";
    /// Any other invalid request: malformed JSON, unknown or mistyped field, bad densities or
    /// bands, bad optimizer options (400; 422 is not used).
    pub const INVALID_REQUEST: &str = "invalid_request";
    /// Missing or wrong bearer token (401).
    pub const UNAUTHORIZED: &str = "unauthorized";
    /// No such job or route (404).
    pub const NOT_FOUND: &str = "not_found";
    /// The request conflicts with the resource's state, e.g. resuming a running job (409).
    pub const CONFLICT: &str = "conflict";
    /// Body or requested work over a configured cap (413).
    pub const TOO_LARGE: &str = "too_large";
    /// A body of a content type the endpoint does not take, e.g. JSON where TOML is
    /// expected (415).
    pub const UNSUPPORTED_MEDIA_TYPE: &str = "unsupported_media_type";
    /// The simulation went unstable or did not converge (500).
    pub const SIMULATION_FAILED: &str = "simulation_failed";
    /// No capacity now, e.g. every worker slot busy or no worker registered (503).
    pub const UNAVAILABLE: &str = "unavailable";
    /// Anything else that is the server's fault (500).
    pub const INTERNAL: &str = "internal";
    /// An evaluation stopped before it finished because its caller went away or the worker
    /// shut down (503): worth retrying elsewhere.
    pub const CANCELLED: &str = "cancelled";
    /// An evaluation stopped at the worker's deadline, `--max-eval-s` (504): the same
    /// request would pass it on no other worker of the same caps, so it is not retried.
    pub const DEADLINE_EXCEEDED: &str = "deadline_exceeded";
    /// The client sent its request head or body too slowly (408).
    pub const TIMEOUT: &str = "timeout";
}

/// The whole error body: `{"error": {...}}`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ErrorBody {
    /// What went wrong.
    pub error: ErrorDetail,
}

/// Code and human-readable message of an error.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, thiserror::Error)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[error("{code}: {message}")]
pub struct ErrorDetail {
    /// Machine-readable code, one of [`codes`] (clients must accept others).
    #[cfg_attr(
        feature = "openapi",
        schema(examples("invalid_experiment", "not_found"))
    )]
    pub code: String,
    /// Human-readable message; for invalid input it starts with the field, e.g.
    /// `column.k: must be at least 2, got 1`.
    pub message: String,
}

impl ErrorBody {
    /// An error body with `code` (see [`codes`]) and `message`.
    pub fn new(code: impl Into<String>, message: impl Into<String>) -> Self {
        ErrorBody {
            error: ErrorDetail {
                code: code.into(),
                message: message.into(),
            },
        }
    }
}

impl std::fmt::Display for ErrorBody {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.error.fmt(f)
    }
}

impl std::error::Error for ErrorBody {}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn shape_matches_api_md() {
        let e = ErrorBody::new(
            codes::INVALID_EXPERIMENT,
            "column: buffer + crystal + detector must be n - 2 (got 2 + 8 + 30 vs 48)",
        );
        let v = serde_json::to_value(&e).expect("serialize");
        assert_eq!(
            v,
            json!({"error": {"code": "invalid_experiment",
                "message": "column: buffer + crystal + detector must be n - 2 (got 2 + 8 + 30 vs 48)"}})
        );
        assert_eq!(serde_json::from_value::<ErrorBody>(v).expect("parse"), e);
        assert_eq!(
            e.to_string(),
            "invalid_experiment: column: buffer + crystal + detector must be n - 2 (got 2 + 8 + 30 vs 48)"
        );
    }

    #[test]
    fn unknown_codes_parse() {
        let e: ErrorBody =
            serde_json::from_str(r#"{"error": {"code": "teapot", "message": "short and stout"}}"#)
                .expect("parse");
        assert_eq!(e.error.code, "teapot");
    }
}
