//! The layers every router gets ([`harden`]): limits on the request head, a deadline on
//! the body, and the API.md error body on every rejection.

use std::future::Future as _;
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Duration;

use axum::body::{Body, Bytes};
use axum::extract::{Request, State};
use axum::http::{header, HeaderValue, StatusCode};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse as _, Response};
use axum::Json;
use http_body::{Frame, SizeHint};

/// Limits on a request, each answered with the error body naming it.
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    /// Longest request target (path and query), bytes: longer is 414.
    pub max_uri_bytes: usize,
    /// Most header fields: more is 431.
    pub max_headers: usize,
    /// Most bytes of header names and values together: more is 431.
    pub max_header_bytes: usize,
    /// Time the whole body may take to arrive, from the end of the head; past it the body
    /// read fails with [`BodyTimeout`] and a 4xx the handler then gives becomes 408
    /// `timeout`.
    pub body_deadline: Duration,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_uri_bytes: 8 * 1024,
            max_headers: 100,
            max_header_bytes: 32 * 1024,
            body_deadline: Duration::from_secs(30),
        }
    }
}

/// `router` with the head limits and the body deadline of `limits` in front of it, the
/// API.md error body put on any 4xx or 5xx that lacks one, and `X-Content-Type-Options:
/// nosniff` on every answer (both outermost, so that they see the rejections of every
/// other layer; only hyper's own bare 431 for a head over 64 KiB passes by them).
pub fn harden(router: axum::Router, limits: Limits) -> axum::Router {
    router
        .layer(middleware::from_fn_with_state(limits, check_head))
        .layer(middleware::map_response(with_error_body))
        .layer(middleware::map_response(nosniff))
}

/// Says that every answer is of the content type it declares: a browser never sniffs a
/// JSON error, a CSV or a tar into HTML or script.
async fn nosniff(mut resp: Response) -> Response {
    resp.headers_mut().insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    resp
}

/// The error a body read gives when [`Limits::body_deadline`] passes first.
#[derive(Debug, thiserror::Error)]
#[error("body: not received within {} s (the body deadline)", .0.as_secs_f64())]
pub struct BodyTimeout(pub Duration);

/// Whether `err` or one of its sources is a [`BodyTimeout`].
pub fn is_body_timeout(err: &(dyn std::error::Error + 'static)) -> bool {
    let mut e = Some(err);
    while let Some(cur) = e {
        if cur.is::<BodyTimeout>() {
            return true;
        }
        e = cur.source();
    }
    false
}

async fn check_head(State(limits): State<Limits>, req: Request, next: Next) -> Response {
    let target = req.uri().path_and_query().map_or(0, |p| p.as_str().len());
    if target > limits.max_uri_bytes {
        return refuse(
            StatusCode::URI_TOO_LONG,
            proto::codes::TOO_LARGE,
            format!(
                "uri: at most {} bytes of path and query, got {target}",
                limits.max_uri_bytes
            ),
        );
    }
    let headers = req.headers();
    if headers.len() > limits.max_headers {
        return refuse(
            StatusCode::REQUEST_HEADER_FIELDS_TOO_LARGE,
            proto::codes::TOO_LARGE,
            format!(
                "headers: at most {} fields, got {}",
                limits.max_headers,
                headers.len()
            ),
        );
    }
    let bytes: usize = headers
        .iter()
        .map(|(k, v)| k.as_str().len() + v.len())
        .sum();
    if bytes > limits.max_header_bytes {
        return refuse(
            StatusCode::REQUEST_HEADER_FIELDS_TOO_LARGE,
            proto::codes::TOO_LARGE,
            format!(
                "headers: at most {} bytes of names and values, got {bytes}",
                limits.max_header_bytes
            ),
        );
    }
    let fired = Arc::new(AtomicBool::new(false));
    let body = Deadline::new(limits.body_deadline, Arc::clone(&fired));
    let resp = next.run(req.map(|b| Body::new(body(b)))).await;
    if fired.load(Ordering::Relaxed) && resp.status().is_client_error() {
        // The extractor saw a failed body read; say which failure it was.
        return refuse(
            StatusCode::REQUEST_TIMEOUT,
            proto::codes::TIMEOUT,
            BodyTimeout(limits.body_deadline).to_string(),
        );
    }
    resp
}

fn refuse(status: StatusCode, code: &str, message: String) -> Response {
    (status, Json(proto::ErrorBody::new(code, message))).into_response()
}

/// The API.md code for a status whose response came without the error body.
fn code_for(status: StatusCode) -> &'static str {
    use proto::codes;
    match status.as_u16() {
        401 => codes::UNAUTHORIZED,
        404 => codes::NOT_FOUND,
        408 => codes::TIMEOUT,
        409 => codes::CONFLICT,
        413 | 414 | 431 => codes::TOO_LARGE,
        415 => codes::UNSUPPORTED_MEDIA_TYPE,
        429 | 503 => codes::UNAVAILABLE,
        400..=499 => codes::INVALID_REQUEST,
        _ => codes::INTERNAL,
    }
}

/// Most of a bare rejection's text kept as the error message.
const MAX_MESSAGE: usize = 4096;

/// Puts the error body on a 4xx/5xx without a JSON one (axum's rejections are plain text,
/// a timeout layer's 503 is empty): the code from the status, the message from the text.
async fn with_error_body(resp: Response) -> Response {
    let status = resp.status();
    let is_json = resp
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|t| t.starts_with("application/json"));
    if !(status.is_client_error() || status.is_server_error()) || is_json {
        return resp;
    }
    let (mut parts, body) = resp.into_parts();
    let text = axum::body::to_bytes(body, MAX_MESSAGE)
        .await
        .map(|b| String::from_utf8_lossy(&b).trim().to_owned())
        .unwrap_or_default();
    let message = if text.is_empty() {
        status
            .canonical_reason()
            .unwrap_or("error")
            .to_ascii_lowercase()
    } else {
        text
    };
    let body = proto::ErrorBody::new(code_for(status), message);
    let bytes = serde_json::to_vec(&body).unwrap_or_default();
    parts.headers.remove(header::CONTENT_LENGTH);
    parts.headers.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/json"),
    );
    Response::from_parts(parts, Body::from(bytes))
}

/// A request body that fails with [`BodyTimeout`] once its deadline passes, and says so
/// in `fired`.
struct Deadline {
    inner: Body,
    sleep: Pin<Box<tokio::time::Sleep>>,
    limit: Duration,
    fired: Arc<AtomicBool>,
}

impl Deadline {
    /// A wrapper of bodies whose deadline starts now.
    fn new(limit: Duration, fired: Arc<AtomicBool>) -> impl FnOnce(Body) -> Deadline {
        let sleep = Box::pin(tokio::time::sleep(limit));
        move |inner| Deadline {
            inner,
            sleep,
            limit,
            fired,
        }
    }
}

impl http_body::Body for Deadline {
    type Data = Bytes;
    type Error = axum::Error;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<Frame<Bytes>, axum::Error>>> {
        let this = &mut *self;
        if let Poll::Ready(frame) = Pin::new(&mut this.inner).poll_frame(cx) {
            return Poll::Ready(frame);
        }
        if this.sleep.as_mut().poll(cx).is_ready() {
            this.fired.store(true, Ordering::Relaxed);
            return Poll::Ready(Some(Err(axum::Error::new(BodyTimeout(this.limit)))));
        }
        Poll::Pending
    }

    fn is_end_stream(&self) -> bool {
        self.inner.is_end_stream()
    }

    fn size_hint(&self) -> SizeHint {
        self.inner.size_hint()
    }
}
