//! [`ApiJson`]: axum's `Json` extractor with the API.md error body.
//!
//! The body is read whole under the router's byte cap (413 `too_large` past it, naming the
//! cap) and a time limit (408), then parsed with `serde_path_to_error`, so a malformed body, a
//! wrong type, an unknown or a missing field gets 400 `invalid_request` with a message that
//! starts with the field's path: `experiment.column.K: unknown field `K`, expected one of ...`,
//! `densities[1]: invalid type: string "x", expected f64 at line 1 column 20`. Errors about
//! the body as a whole (syntax, trailing characters, not an object) start with `body`.
//!
//! The `Content-Type` header is not checked: the body must be JSON whatever it says, so
//! `curl -d @request.json` works without `-H`.

use axum::body::Bytes;
use axum::extract::{FromRequest, Request};
use axum::http::StatusCode;
use serde::de::DeserializeOwned;

use super::error::ApiError;
use physics::Error;

/// The request body cap in force, put in the request extensions by the router so the
/// extractor can name it.
#[derive(Debug, Clone, Copy)]
pub struct BodyCap(pub usize);

/// A JSON body of type `T`, or an [`ApiError`] in the API.md shape.
#[derive(Debug, Clone)]
pub struct ApiJson<T>(pub T);

impl<S: Send + Sync, T: DeserializeOwned> FromRequest<S> for ApiJson<T> {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, ApiError> {
        net::require_json(req.headers()).map_err(ApiError::UnsupportedMediaType)?;
        let cap = req.extensions().get::<BodyCap>().map(|c| c.0);
        // A body that takes too long fails here and `net::harden` answers 408 for it.
        let bytes = Bytes::from_request(req, state).await.map_err(|rejection| {
            if rejection.status() == StatusCode::PAYLOAD_TOO_LARGE {
                too_large(cap)
            } else {
                ApiError::Json {
                    path: "body".into(),
                    message: rejection.body_text(),
                }
            }
        })?;
        parse(&bytes).map(ApiJson)
    }
}

/// The 413 error for a body over the cap.
pub fn too_large(cap: Option<usize>) -> ApiError {
    let rule = match cap {
        Some(c) => format!("request body over this worker's cap of {c} bytes (max_body_bytes)"),
        None => "request body over this worker's cap (max_body_bytes)".to_owned(),
    };
    ApiError::Worker(Error::TooLarge {
        field: "body".into(),
        rule,
    })
}

/// Parses a whole JSON document into `T`, naming the failing field.
pub fn parse<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, ApiError> {
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let value = serde_path_to_error::deserialize(&mut de).map_err(|e| ApiError::Json {
        path: field_path(e.path()),
        message: e.into_inner().to_string(),
    })?;
    de.end().map_err(|e| ApiError::Json {
        path: "body".into(),
        message: e.to_string(),
    })?;
    Ok(value)
}

/// The path in API.md spelling (`experiment.column.k`, `bands[0].omega`), without the
/// segments serde could not name (a key that failed to parse); `body` when nothing is left.
fn field_path(path: &serde_path_to_error::Path) -> String {
    use serde_path_to_error::Segment;
    let mut out = String::new();
    for segment in path.iter() {
        match segment {
            Segment::Seq { index } => out.push_str(&format!("[{index}]")),
            Segment::Map { key } | Segment::Enum { variant: key } => {
                if !out.is_empty() {
                    out.push('.');
                }
                out.push_str(key);
            }
            Segment::Unknown => {}
        }
    }
    if out.is_empty() {
        "body".to_owned()
    } else {
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(body: &str) -> String {
        match parse::<proto::EvaluationRequest>(body.as_bytes()) {
            Ok(_) => panic!("{body} parsed"),
            Err(e) => e.body().error.message,
        }
    }

    #[test]
    fn errors_name_the_field() {
        for (body, start) in [
            ("", "body: EOF"),
            ("{", "body: EOF"),
            (r#"{"densities": [], "experiment": {"#, "experiment: EOF"),
            (
                r#"{"bands": [{"omega": [0, 2], "mu_over_pi": [0, 1]}, 3], "densities": []}"#,
                "bands[1]: invalid type",
            ),
            ("[]", "body: invalid type"),
            (r#"{"densities": []} x"#, "body: trailing characters"),
            (r#"{"densities": [1.0, "x"]}"#, "densities[1]: invalid type"),
            (
                r#"{"densities": [], "spectra": true}"#,
                "spectra: unknown field",
            ),
            (
                r#"{"densities": [], "experiment": {"column": {"K": 3}}}"#,
                "experiment.column.K: unknown field",
            ),
            (
                r#"{"densities": [], "experiment": {"column": {"k": 2.5}}}"#,
                "experiment.column.k: invalid type",
            ),
            (r#"{"bands": []}"#, "body: missing field `densities`"),
        ] {
            let m = err(body);
            assert!(m.starts_with(start), "{body}: {m}");
        }
    }
}
