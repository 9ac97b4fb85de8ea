//! The service's one error type and its HTTP form: every failure a handler or extractor can
//! meet becomes an [`ApiError`], and [`ApiError::status`] is the one `match` from error to
//! status (library errors defer to [`crate::wire::http_status`]).

use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;

use crate::wire;
use physics::Error;

/// Why a request failed.
#[derive(Debug, Clone, PartialEq)]
pub enum ApiError {
    /// A library error: invalid experiment, densities or bands (400), over a cap (413), a
    /// failed simulation (500), a cancelled one (503 `cancelled`).
    Worker(Error),
    /// The body is not JSON of the expected shape: malformed, a wrong type, an unknown or
    /// missing field (400 `invalid_request`). `path` names the field (`experiment.column.k`,
    /// `densities[2]`) or is `body` for the body as a whole.
    Json {
        /// Where in the body, as serde_path_to_error spells it.
        path: String,
        /// What is wrong there.
        message: String,
    },
    /// The body is not sent as JSON (415 `unsupported_media_type`); the message says what
    /// came.
    UnsupportedMediaType(String),
    /// Missing or wrong bearer token (401 `unauthorized`).
    Unauthorized,
    /// The evaluation ran past the worker's deadline and was stopped (504
    /// `deadline_exceeded`); its slot is free again.
    Deadline {
        /// The deadline, s (`max_eval_s`).
        seconds: f64,
        /// Where it stopped, as the library said.
        stopped: String,
    },
    /// Every slot is busy (503 `unavailable`, `Retry-After: 1`).
    Busy {
        /// The worker's slot count.
        slots: usize,
    },
    /// No such route (404 `not_found`).
    NotFound,
    /// The route exists, the method does not (405 `invalid_request`).
    MethodNotAllowed,
    /// Our fault (500 `internal`). The cause is for the log only; the body says nothing
    /// internal.
    Internal(String),
}

impl From<Error> for ApiError {
    fn from(e: Error) -> Self {
        ApiError::Worker(e)
    }
}

impl ApiError {
    /// The HTTP status: the one place a service error meets a status.
    pub fn status(&self) -> StatusCode {
        match self {
            ApiError::Worker(e) => StatusCode::from_u16(wire::http_status(e))
                .unwrap_or(StatusCode::INTERNAL_SERVER_ERROR),
            ApiError::Json { .. } => StatusCode::BAD_REQUEST,
            ApiError::UnsupportedMediaType(_) => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            ApiError::Unauthorized => StatusCode::UNAUTHORIZED,
            ApiError::Busy { .. } => StatusCode::SERVICE_UNAVAILABLE,
            ApiError::Deadline { .. } => StatusCode::GATEWAY_TIMEOUT,
            ApiError::NotFound => StatusCode::NOT_FOUND,
            ApiError::MethodNotAllowed => StatusCode::METHOD_NOT_ALLOWED,
            ApiError::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    /// The API.md error body.
    pub fn body(&self) -> proto::ErrorBody {
        use proto::codes;
        match self {
            ApiError::Worker(e) => wire::error_body(e),
            ApiError::Json { path, message } => {
                proto::ErrorBody::new(codes::INVALID_REQUEST, format!("{path}: {message}"))
            }
            ApiError::UnsupportedMediaType(message) => {
                proto::ErrorBody::new(codes::UNSUPPORTED_MEDIA_TYPE, message.clone())
            }
            ApiError::Unauthorized => proto::ErrorBody::new(
                codes::UNAUTHORIZED,
                "missing or wrong bearer token (Authorization: Bearer <PCO_WORKER_TOKEN>)",
            ),
            ApiError::Busy { slots } => proto::ErrorBody::new(
                codes::UNAVAILABLE,
                format!("all {slots} evaluation slot(s) are busy; retry after 1 s"),
            ),
            ApiError::Deadline { seconds, stopped } => proto::ErrorBody::new(
                proto::codes::DEADLINE_EXCEEDED,
                format!(
                    "evaluation: stopped at this worker's limit of {seconds} s per evaluation \
                     (max_eval_s); {stopped}"
                ),
            ),
            ApiError::NotFound => proto::ErrorBody::new(codes::NOT_FOUND, "no such route"),
            ApiError::MethodNotAllowed => {
                proto::ErrorBody::new(codes::INVALID_REQUEST, "method not allowed on this route")
            }
            ApiError::Internal(_) => {
                proto::ErrorBody::new(codes::INTERNAL, "internal error; see the worker's log")
            }
        }
    }
}

impl std::fmt::Display for ApiError {
    /// The log form: the body's message, and the internal cause where there is one.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ApiError::Internal(cause) => write!(f, "internal: {cause}"),
            other => other.body().fmt(f),
        }
    }
}

impl std::error::Error for ApiError {}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let mut response = (self.status(), Json(self.body())).into_response();
        let headers = response.headers_mut();
        match self {
            ApiError::Busy { .. } => {
                headers.insert(header::RETRY_AFTER, HeaderValue::from_static("1"));
            }
            ApiError::Unauthorized => {
                headers.insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
            }
            _ => {}
        }
        response
    }
}
