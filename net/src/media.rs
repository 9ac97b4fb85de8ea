//! The content-type rule of JSON endpoints, the same on both services.

use axum::http::{header, HeaderMap};

/// A JSON body must say so: `application/json` or a `+json` type (parameters such as
/// `charset` allowed). Anything else, or none, is refused (415, before the body is read)
/// with the message this returns.
pub fn require_json(headers: &HeaderMap) -> Result<(), String> {
    let given = headers
        .get(header::CONTENT_TYPE)
        .map(|v| String::from_utf8_lossy(v.as_bytes()).into_owned());
    let essence = given
        .as_deref()
        .and_then(|t| t.split(';').next())
        .map(|t| t.trim().to_ascii_lowercase());
    match essence.as_deref() {
        Some("application/json") => Ok(()),
        Some(t) if t.starts_with("application/") && t.ends_with("+json") => Ok(()),
        _ => Err(format!(
            "body: must be sent as Content-Type: application/json, got {}",
            given.map_or_else(|| "none".to_owned(), |g| format!("{g:?}"))
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with(t: Option<&str>) -> HeaderMap {
        let mut h = HeaderMap::new();
        if let Some(t) = t {
            h.insert(header::CONTENT_TYPE, t.parse().expect("header"));
        }
        h
    }

    #[test]
    fn json_types_pass_and_others_are_named() {
        for ok in [
            "application/json",
            "Application/JSON; charset=utf-8",
            "application/problem+json",
        ] {
            assert_eq!(require_json(&with(Some(ok))), Ok(()), "{ok}");
        }
        for bad in [
            Some("text/plain"),
            Some("application/x-www-form-urlencoded"),
            None,
        ] {
            let e = require_json(&with(bad)).expect_err("refused");
            assert!(e.starts_with("body: must be sent as Content-Type: application/json"));
            assert!(e.contains(bad.unwrap_or("none")), "{e}");
        }
    }
}
