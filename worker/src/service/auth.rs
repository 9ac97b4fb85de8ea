//! Bearer-token access to `/v1/*` (API.md "Errors and access").
//!
//! With a token configured, a request without `Authorization: Bearer <token>` gets 401
//! `unauthorized` (and `WWW-Authenticate: Bearer`) before its body is read. Without one,
//! everything is open (the command line refuses that on a non-loopback address unless
//! `--insecure`). `/healthz` and `/metrics` stay open for probes and scrapers: they carry
//! counts, no experiment or result.

use axum::extract::{Request, State};
use axum::http::header::AUTHORIZATION;
use axum::http::HeaderMap;
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use super::error::ApiError;
use super::AppState;

/// The middleware: passes the request on, or answers 401.
pub(crate) async fn require_token(
    State(state): State<AppState>,
    req: Request,
    next: Next,
) -> Response {
    let Some(token) = state.token() else {
        return next.run(req).await;
    };
    if bearer_matches(req.headers(), token) {
        next.run(req).await
    } else {
        tracing::info!(path = %req.uri().path(), "rejected: missing or wrong bearer token");
        ApiError::Unauthorized.into_response()
    }
}

/// Whether the request carries `Authorization: Bearer <token>`, compared in constant time;
/// the scheme's name is case-insensitive (RFC 9110, 11.1). The coordinator's API uses the
/// same check.
pub fn bearer_matches(headers: &HeaderMap, token: &str) -> bool {
    headers
        .get(AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.split_once(' '))
        .filter(|(scheme, _)| scheme.eq_ignore_ascii_case("bearer"))
        .map(|(_, credentials)| credentials.trim())
        .is_some_and(|p| constant_time_eq(p.as_bytes(), token.as_bytes()))
}

/// Equality whose time depends on the lengths only, not on where the bytes differ.
fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

#[cfg(test)]
mod tests {
    use super::constant_time_eq;

    #[test]
    fn compares_bytes() {
        assert!(constant_time_eq(b"secret", b"secret"));
        assert!(!constant_time_eq(b"secret", b"secreT"));
        assert!(!constant_time_eq(b"secret", b"secre"));
        assert!(constant_time_eq(b"", b""));
    }
}
