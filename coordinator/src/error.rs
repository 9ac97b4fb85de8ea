//! The coordinator's one error type, and the one place it meets an HTTP status
//! ([`Error::status_and_code`]).
//!
//! Caller faults (4xx) carry a message that starts with the offending field, as the
//! worker's do (`optimizer.x0: must have 8 values ...`). Server faults (5xx) answer a
//! generic message; the cause is logged inside the request's span, never sent.
//!
//! The variants from [`Error::Cancelled`] on describe why a *job* stopped; they end up in
//! the job's `error` text and status, and reach HTTP only if something is badly wrong (500).

use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use axum::Json;

/// Everything that can go wrong in the coordinator.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The experiment breaks a rule (400 `invalid_experiment`); the message names the field.
    #[error("{0}")]
    InvalidExperiment(String),
    /// Any other bad input: malformed JSON, unknown field, bad band, options or query
    /// (400 `invalid_request`); the message names the field.
    #[error("{0}")]
    InvalidRequest(String),
    /// Missing or wrong bearer token (401).
    #[error("missing or wrong bearer token")]
    Unauthorized,
    /// No such job, campaign or route (404).
    #[error("{0}")]
    NotFound(String),
    /// The request conflicts with the job's state (409), e.g. resuming a running job.
    #[error("{0}")]
    Conflict(String),
    /// A body over the configured cap (413).
    #[error("{0}")]
    TooLarge(String),
    /// A body of a content type the endpoint does not take (415).
    #[error("{0}")]
    UnsupportedMediaType(String),
    /// The service is shutting down (503).
    #[error("{0}")]
    Unavailable(String),

    /// SQLite failed (500).
    #[error("database: {0}")]
    Database(#[from] sqlx::Error),
    /// A migration could not be applied (500; fatal at start).
    #[error("database migration: {0}")]
    Migrate(#[from] sqlx::migrate::MigrateError),
    /// File or socket IO failed (500).
    #[error("io: {0}")]
    Io(#[from] std::io::Error),
    /// A stored row cannot be read back (500).
    #[error("stored data is unreadable: {0}")]
    Corrupt(String),
    /// A bug or an impossible state (500).
    #[error("internal: {0}")]
    Internal(String),

    /// The job was cancelled (`POST /v1/jobs/{id}/cancel`).
    #[error("cancelled")]
    Cancelled,
    /// The coordinator is stopping; the job stays `running` and resumes at the next start.
    #[error("the coordinator is shutting down")]
    ShuttingDown,
    /// A worker's results are being undone (quarantine or purge): the search stops without
    /// changing its job's status and is started again once the job's rows are rolled back.
    #[error("stopped while a worker's results are undone; resumes by itself")]
    Undoing,
    /// An evaluation failed on every attempt (transport errors, 5xx, timeouts, malformed
    /// replies).
    #[error("evaluation {what} failed after {attempts} attempts; last: {cause}")]
    EvaluationFailed {
        /// Which evaluation: `seq 12`, or `baseline (d = 1)`.
        what: String,
        /// Attempts made.
        attempts: u32,
        /// The last attempt's failure.
        cause: String,
    },
    /// A worker answered 4xx: our request was bad, retrying elsewhere would not help.
    #[error("evaluation {what}: worker {worker} rejected the request ({status}): {message}")]
    WorkerRejected {
        /// Which evaluation: `seq 12`, or `baseline (d = 1)`.
        what: String,
        /// The worker's URL.
        worker: String,
        /// Its HTTP status.
        status: u16,
        /// Its error body, or the start of the raw body.
        message: String,
    },
    /// A resumed search asked for a different point than the stored one.
    #[error("replay diverged at seq {seq}: {detail}")]
    ReplayDiverged {
        /// The first evaluation that differs.
        seq: u64,
        /// Stored and requested points.
        detail: String,
    },
    /// The baseline `L(d = 1, band)` cannot normalise the objective.
    #[error("baseline: {0}")]
    Baseline(String),
    /// Powell itself stopped with an error (SciPy would have raised).
    #[error("search: {0}")]
    Search(String),
}

/// Result alias for the coordinator.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// The HTTP status and API.md error code of this error: the one mapping of the crate.
    pub fn status_and_code(&self) -> (StatusCode, &'static str) {
        use proto::codes;
        match self {
            Error::InvalidExperiment(_) => (StatusCode::BAD_REQUEST, codes::INVALID_EXPERIMENT),
            Error::InvalidRequest(_) => (StatusCode::BAD_REQUEST, codes::INVALID_REQUEST),
            Error::Unauthorized => (StatusCode::UNAUTHORIZED, codes::UNAUTHORIZED),
            Error::NotFound(_) => (StatusCode::NOT_FOUND, codes::NOT_FOUND),
            Error::Conflict(_) => (StatusCode::CONFLICT, codes::CONFLICT),
            Error::TooLarge(_) => (StatusCode::PAYLOAD_TOO_LARGE, codes::TOO_LARGE),
            Error::UnsupportedMediaType(_) => (
                StatusCode::UNSUPPORTED_MEDIA_TYPE,
                codes::UNSUPPORTED_MEDIA_TYPE,
            ),
            Error::Unavailable(_) | Error::ShuttingDown => {
                (StatusCode::SERVICE_UNAVAILABLE, codes::UNAVAILABLE)
            }
            Error::Database(_)
            | Error::Migrate(_)
            | Error::Io(_)
            | Error::Corrupt(_)
            | Error::Internal(_)
            | Error::Cancelled
            | Error::Undoing
            | Error::EvaluationFailed { .. }
            | Error::WorkerRejected { .. }
            | Error::ReplayDiverged { .. }
            | Error::Baseline(_)
            | Error::Search(_) => (StatusCode::INTERNAL_SERVER_ERROR, codes::INTERNAL),
        }
    }

    /// The same error with `prefix: ` before its message if it is a caller's fault (400 or
    /// 413), so a campaign's errors name the entry; any other error unchanged.
    pub fn prefixed(self, prefix: &str) -> Error {
        match self {
            Error::InvalidExperiment(m) => Error::InvalidExperiment(format!("{prefix}: {m}")),
            Error::InvalidRequest(m) => Error::InvalidRequest(format!("{prefix}: {m}")),
            Error::TooLarge(m) => Error::TooLarge(format!("{prefix}: {m}")),
            other => other,
        }
    }

    /// The API.md error body: the message for a caller's fault, a generic one for ours.
    pub fn body(&self) -> proto::ErrorBody {
        let (status, code) = self.status_and_code();
        let message = if status.is_server_error() {
            match self {
                Error::Unavailable(m) => m.clone(),
                Error::ShuttingDown => self.to_string(),
                _ => "internal error; see the coordinator's log".to_owned(),
            }
        } else {
            self.to_string()
        };
        proto::ErrorBody::new(code, message)
    }
}

impl IntoResponse for Error {
    fn into_response(self) -> Response {
        let (status, _) = self.status_and_code();
        if status.is_server_error() {
            tracing::error!(error = %self, "request failed");
        } else {
            tracing::debug!(error = %self, status = status.as_u16(), "request rejected");
        }
        let mut response = (status, Json(self.body())).into_response();
        if status == StatusCode::UNAUTHORIZED {
            response.headers_mut().insert(
                axum::http::header::WWW_AUTHENTICATE,
                axum::http::HeaderValue::from_static("Bearer"),
            );
        }
        response
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn caller_faults_keep_their_message_server_faults_hide_it() {
        let e = Error::InvalidRequest("optimizer.x0: must have 2 values, got 3".into());
        assert_eq!(e.status_and_code().0, StatusCode::BAD_REQUEST);
        assert_eq!(
            e.body().error.message,
            "optimizer.x0: must have 2 values, got 3"
        );
        let e = Error::Corrupt("jobs.spec: secret path /x".into());
        assert_eq!(e.status_and_code().0, StatusCode::INTERNAL_SERVER_ERROR);
        assert!(!e.body().error.message.contains("secret"));
        assert_eq!(Error::Unauthorized.body().error.code, "unauthorized");
        assert_eq!(
            Error::NotFound("job x".into()).status_and_code().0,
            StatusCode::NOT_FOUND
        );
        assert_eq!(
            Error::Conflict("x".into()).status_and_code().0,
            StatusCode::CONFLICT
        );
    }
}
