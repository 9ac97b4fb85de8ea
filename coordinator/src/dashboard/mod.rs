//! The dashboard (API.md "Coordinator": `GET /`): one HTML page, its script as a few ES
//! modules (`app.js` imports `dom.js`, `lib.js` and `draw.js`; `lib.js`, the pure
//! functions, is also tested by node: `tests/browser/lib.test.mjs`) and one style sheet,
//! embedded in the binary with `include_str!` so the coordinator serves it offline (no
//! CDN, no build step, no external request: the charts are drawn by the page itself on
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
//! no foreign origin), so everything the page runs is in these files. Modules are scripts
//! of the page's own origin (`script-src 'self'` admits them and their imports) served as
//! `text/javascript`, the type a browser requires of a module.

use axum::extract::Path;
use axum::http::{header, HeaderValue};
use axum::response::{IntoResponse, Response};

use crate::error::Error;

/// The page: the shell every view is drawn into (hash routes `#/jobs`, `#/jobs/ID`,
/// `#/campaigns`, `#/campaigns/ID`, `#/workers`).
const INDEX_HTML: &str = include_str!("index.html");
/// The page's style sheet.
const STYLE_CSS: &str = include_str!("style.css");

/// The page's script modules by name: `app.js` (API calls, routing, views) and what it
/// imports: `dom.js` (element helpers), `lib.js` (the pure functions: formats, bands,
/// best so far, phase colours), `draw.js` (charts and panels).
const MODULES: [(&str, &str); 4] = [
    ("app.js", include_str!("app.js")),
    ("dom.js", include_str!("dom.js")),
    ("lib.js", include_str!("lib.js")),
    ("draw.js", include_str!("draw.js")),
];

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

/// `GET /assets/{name}`: a script module (`app.js`, `dom.js`, `lib.js`, `draw.js`) or
/// `style.css`; anything else 404 (the API's error body).
#[utoipa::path(get, path = "/assets/{name}", tag = "dashboard",
    params(("name" = String, Path, description = "`app.js`, `dom.js`, `lib.js`, `draw.js` or `style.css`")),
    responses(
        (status = 200, description = "One of the page's script modules, or its style sheet", content(
            (String = "text/javascript"),
            (String = "text/css"),
        )),
        (status = 404, description = "No such asset", body = proto::ErrorBody),
    ))]
pub async fn asset(Path(name): Path<String>) -> Response {
    if name == "style.css" {
        return file("text/css; charset=utf-8", STYLE_CSS);
    }
    match MODULES.iter().find(|(n, _)| *n == name) {
        Some((_, body)) => file("text/javascript; charset=utf-8", body),
        None => Error::NotFound(format!("no dashboard asset {name:?}")).into_response(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::http::StatusCode;

    #[tokio::test]
    async fn serves_the_page_and_its_assets_with_strict_headers() {
        let mut responses = vec![
            (index().await, "text/html; charset=utf-8"),
            (
                asset(Path("style.css".to_owned())).await,
                "text/css; charset=utf-8",
            ),
        ];
        for (name, _) in MODULES {
            responses.push((
                asset(Path(name.to_owned())).await,
                "text/javascript; charset=utf-8",
            ));
        }
        for (response, ty) in responses {
            assert_eq!(response.status(), StatusCode::OK);
            let h = response.headers();
            assert_eq!(h[header::CONTENT_TYPE], ty);
            assert_eq!(h[header::CACHE_CONTROL], "no-cache");
            assert_eq!(h[header::CONTENT_SECURITY_POLICY], CSP);
        }
        let missing = asset(Path("secret.txt".to_owned())).await;
        assert_eq!(missing.status(), StatusCode::NOT_FOUND);
        // Only the listed names: no path into the source folder.
        let missing = asset(Path("mod.rs".to_owned())).await;
        assert_eq!(missing.status(), StatusCode::NOT_FOUND);
    }

    #[test]
    fn the_page_loads_only_its_own_files() {
        // The CSP forbids inline code: the page must reference its assets and hold no
        // <script> body or style attribute, and nothing may come from another origin.
        assert!(INDEX_HTML.contains(r#"<script type="module" src="/assets/app.js">"#));
        assert!(INDEX_HTML.contains(r#"href="/assets/style.css""#));
        assert!(!INDEX_HTML.contains("style="));
        // app.js's imports are preloaded beside it (no waterfall before the first paint).
        for (name, _) in MODULES.iter().filter(|(n, _)| *n != "app.js") {
            assert!(
                INDEX_HTML.contains(&format!(
                    r#"<link rel="modulepreload" href="/assets/{name}">"#
                )),
                "index.html does not preload {name}"
            );
        }
        let texts = [INDEX_HTML, STYLE_CSS]
            .into_iter()
            .chain(MODULES.iter().map(|(_, t)| *t));
        for text in texts {
            // The SVG namespace is a name, not a request.
            let text = text.replace("http://www.w3.org/2000/svg", "");
            assert!(!text.contains("http://") && !text.contains("https://"));
        }
    }

    #[test]
    fn every_import_is_a_served_module() {
        // A module the page imports but the route does not serve would fail in the browser
        // only; the imports are `from './NAME.js'`.
        for (name, text) in MODULES {
            for line in text.lines().filter(|l| l.contains(" from './")) {
                let target = line
                    .split(" from './")
                    .nth(1)
                    .and_then(|t| t.split('\'').next())
                    .unwrap_or_default();
                assert!(
                    MODULES.iter().any(|(n, _)| *n == target),
                    "{name} imports {target:?}, which /assets does not serve"
                );
            }
        }
    }
}
