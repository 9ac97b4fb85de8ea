//! Bearer-token access to `/v1/*` (API.md "Errors and access").
//!
//! With a token configured, a request gets 401 `unauthorized` (and `WWW-Authenticate:
//! Bearer`) before its body is read unless its `Authorization: Bearer` opens one of the
//! worker's doors (`net::credential::Doors`): the bearer derived from the token for a URL
//! this worker serves (its `--advertise-url`, its `--public-url`s, `scheme://ADDR` of a
//! bound address that is not unspecified), which is what the coordinator presents, or the
//! raw token itself, which the coordinator never sends but operator tools (`curl`,
//! `pco.evaluate`) may. Without a token,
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
    let Some(doors) = state.doors() else {
        return next.run(req).await;
    };
    if presented_bearer(req.headers()).is_some_and(|b| doors.open(b)) {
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
    presented_bearer(headers)
        .is_some_and(|p| net::credential::constant_time_eq(p.as_bytes(), token.as_bytes()))
}

/// The credentials of `Authorization: Bearer <credentials>`, trimmed; the scheme's name is
/// case-insensitive.
fn presented_bearer(headers: &HeaderMap) -> Option<&str> {
    headers
        .get(AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.split_once(' '))
        .filter(|(scheme, _)| scheme.eq_ignore_ascii_case("bearer"))
        .map(|(_, credentials)| credentials.trim())
}
