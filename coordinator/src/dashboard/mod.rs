//! The dashboard (API.md "Coordinator": `GET /`): one HTML page, one script and one style
//! sheet, embedded in the binary with `include_str!` so the coordinator serves it offline
//! (no CDN, no build step, no external request: the charts are drawn by the page itself on
//! canvas and SVG).
//!
//! Routes, both open (no token): `GET /` ([`index`]) and `GET /assets/{name}` ([`asset`]).
//! They may be open because the page holds no data: everything it shows comes from the
//! `/v1/...` API, called by the script with the bearer token, so the token guards the data
//! exactly as it does for any other client.
//!
//! Auth in the browser: when a `/v1` call answers 401, the page asks for the token once,
//! keeps it in `sessionStorage` (gone with the tab) and sends it as
//! `Authorization: Bearer` on every call. No cookie is ever set, so a cross-site page
//! cannot make the browser send a credential (no CSRF surface).
//!
//! Live updates: the job view loads its history with the paged JSON of
//! `GET /v1/jobs/{id}/evaluations`, then follows `GET /v1/jobs/{id}/events`. It does not use
//! `EventSource`, which cannot send an `Authorization` header: it reads the stream with
//! `fetch()` and a `ReadableStream` reader, parses the server-sent events itself, sends
//! `Authorization` and `Last-Event-ID` (the last `seq` it holds), and reconnects with
//! backoff.
//!
//! Every response carries `Cache-Control: no-cache` (a new binary's page is picked up at
//! once) and a strict `Content-Security-Policy` (`'self'` only: no inline script or style,
//! no foreign origin), so everything the page runs is in these three files.

use axum::extract::Path;
use axum::http::{header, HeaderValue};
use axum::response::{IntoResponse, Response};

use crate::error::Error;

/// The page: the shell every view is drawn into (hash routes `#/jobs`, `#/jobs/ID`,
/// `#/campaigns`, `#/campaigns/ID`, `#/workers`).
const INDEX_HTML: &str = include_str!("index.html");
/// The page's script: API calls, routing, views, charts.
const APP_JS: &str = include_str!("app.js");
/// The page's style sheet.
const STYLE_CSS: &str = include_str!("style.css");

/// The `Content-Security-Policy` of every dashboard response.
pub const CSP: &str = "default-src 'self'; img-src 'self' data:; style-src 'self'; \
                       script-src 'self'; connect-src 'self'";

/// An embedded file as a response of `content_type`, with the dashboard's headers.
fn file(content_type: &'static str, body: &'static str) -> Response {
    let mut response = ([(header::CONTENT_TYPE, content_type)], body).into_response();
    let headers = response.headers_mut();
    headers.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    headers.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(CSP),
    );
    headers.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    response
}

/// `GET /`: the dashboard page.
#[utoipa::path(get, path = "/", tag = "dashboard",
    responses((status = 200, description = "The dashboard page", content_type = "text/html", body = String)))]
pub async fn index() -> Response {
    file("text/html; charset=utf-8", INDEX_HTML)
}

/// `GET /assets/{name}`: `app.js` or `style.css`; anything else 404 (the API's error body).
#[utoipa::path(get, path = "/assets/{name}", tag = "dashboard",
    params(("name" = String, Path, description = "`app.js` or `style.css`")),
    responses(
        (status = 200, description = "The page's script or style sheet", content(
            (String = "text/javascript"),
            (String = "text/css"),
        )),
        (status = 404, description = "No such asset", body = proto::ErrorBody),
    ))]
pub async fn asset(Path(name): Path<String>) -> Response {
    match name.as_str() {
        "app.js" => file("text/javascript; charset=utf-8", APP_JS),
        "style.css" => file("text/css; charset=utf-8", STYLE_CSS),
        _ => Error::NotFound(format!("no dashboard asset {name:?}")).into_response(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::http::StatusCode;

    #[tokio::test]
    async fn serves_the_page_and_its_assets_with_strict_headers() {
        for (response, ty) in [
            (index().await, "text/html; charset=utf-8"),
            (
                asset(Path("app.js".to_owned())).await,
                "text/javascript; charset=utf-8",
            ),
            (
                asset(Path("style.css".to_owned())).await,
                "text/css; charset=utf-8",
            ),
        ] {
            assert_eq!(response.status(), StatusCode::OK);
            let h = response.headers();
            assert_eq!(h[header::CONTENT_TYPE], ty);
            assert_eq!(h[header::CACHE_CONTROL], "no-cache");
            assert_eq!(h[header::CONTENT_SECURITY_POLICY], CSP);
        }
        let missing = asset(Path("secret.txt".to_owned())).await;
        assert_eq!(missing.status(), StatusCode::NOT_FOUND);
    }

    #[test]
    fn the_page_loads_only_its_own_files() {
        // The CSP forbids inline code: the page must reference its assets and hold no
        // <script> body or style attribute, and nothing may come from another origin.
        assert!(INDEX_HTML.contains(r#"src="/assets/app.js""#));
        assert!(INDEX_HTML.contains(r#"href="/assets/style.css""#));
        assert!(!INDEX_HTML.contains("style="));
        for text in [INDEX_HTML, APP_JS, STYLE_CSS] {
            // The SVG namespace is a name, not a request.
            let text = text.replace("http://www.w3.org/2000/svg", "");
            assert!(!text.contains("http://") && !text.contains("https://"));
        }
    }
}
