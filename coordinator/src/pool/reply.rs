//! Reading a worker's reply within a size the request allows ([`read`]): a worker is not
//! trusted to answer in proportion, so its body is never read whole before it is known to
//! fit. The limit ([`limit`]) follows from the request: a fixed allowance for the answer's
//! scalars and fingerprint, room for every band energy and, with a gradient, every row of
//! bands x crystal layers; a request with `"spectrum": true` may take [`SPECTRUM_LIMIT`]
//! (its grid is `mu x omega`, which the coordinator cannot count before the worker plans
//! the pulse). A `Content-Length` over the limit is refused before any of the body is
//! read; a body without one is read chunk by chunk and refused as soon as it passes the
//! limit, the connection then dropped.

use axum::body::Bytes;

use super::Task;

/// The allowance of every reply: its scalars, fingerprint and an error body, with room.
pub const BASE_LIMIT: u64 = 1 << 20;

/// Bytes allowed per number of the reply (a JSON f64 is at most 24 characters and a comma).
pub const PER_NUMBER: u64 = 32;

/// The limit of a reply to a request with `"spectrum": true`: the grid of the largest
/// column the default worker caps admit is far below it.
pub const SPECTRUM_LIMIT: u64 = 64 << 20;

/// The most bytes a reply to `task` may have.
pub(super) fn limit(task: &Task) -> u64 {
    if wants_spectrum(&task.body) {
        return SPECTRUM_LIMIT;
    }
    let bands = task.bands as u64;
    let layers = task.gradient.map_or(0, |l| l as u64);
    let numbers = bands.saturating_mul(layers.saturating_add(1));
    BASE_LIMIT.saturating_add(numbers.saturating_mul(PER_NUMBER))
}

/// Whether the request body (our own `proto::EvaluationRequest` JSON) asks for the
/// spectrum grid; an unreadable one is taken to, so its reply gets the larger limit.
fn wants_spectrum(body: &[u8]) -> bool {
    #[derive(serde::Deserialize)]
    struct Flag {
        #[serde(default)]
        spectrum: bool,
    }
    serde_json::from_slice::<Flag>(body).map_or(true, |f| f.spectrum)
}

/// Why a reply was not read.
#[derive(Debug)]
pub(super) enum Refused {
    /// Longer than the limit: a malformed reply, tried again elsewhere.
    TooLarge(String),
    /// The connection failed while reading.
    Cut(reqwest::Error),
}

/// Reads `resp`'s body, at most `limit` bytes: more, announced or sent, is
/// [`Refused::TooLarge`] without reading (or keeping) the rest.
pub(super) async fn read(mut resp: reqwest::Response, limit: u64) -> Result<Bytes, Refused> {
    if let Some(len) = resp.content_length().filter(|&len| len > limit) {
        return Err(Refused::TooLarge(format!(
            "reply of {len} bytes (Content-Length) over the limit of {limit} bytes for this \
             request"
        )));
    }
    let capacity = resp.content_length().unwrap_or(0).min(limit);
    let mut body = Vec::with_capacity(usize::try_from(capacity).unwrap_or(0));
    while let Some(chunk) = resp.chunk().await.map_err(Refused::Cut)? {
        if body.len() as u64 + chunk.len() as u64 > limit {
            return Err(Refused::TooLarge(format!(
                "reply over the limit of {limit} bytes for this request (stopped reading)"
            )));
        }
        body.extend_from_slice(&chunk);
    }
    Ok(Bytes::from(body))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_limit_follows_the_request() {
        assert!(wants_spectrum(br#"{"densities": [], "spectrum": true}"#));
        assert!(!wants_spectrum(br#"{"densities": [], "spectrum": false}"#));
        assert!(!wants_spectrum(br#"{"densities": []}"#));
        assert!(wants_spectrum(b"not json"));
    }
}
