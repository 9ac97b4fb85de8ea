//! The credential between the coordinator and a worker: one door per URL.
//!
//! The coordinator never sends `PCO_WORKER_TOKEN` itself. To the worker at URL `u` it
//! presents the bearer `hex(HMAC-SHA256(key = PCO_WORKER_TOKEN, message = normalise_url(u)))`
//! ([`derived_bearer`]); a worker accepts the bearer derived for the URLs it serves
//! ([`Doors`]: its `--advertise-url`, its `--public-url`s, and `scheme://ADDR` of its bound
//! address when that is not unspecified). So what a registrant at `u` learns from the
//! coordinator opens `u` and nothing else.
//!
//! Both sides call the functions here, so that the URL is normalised and the bearer derived
//! the same way on either end of the wire.

use sha2::{Digest, Sha256};

/// Longest worker URL taken (registration, `--worker`, `--advertise-url`, `--public-url`).
pub const MAX_URL_LEN: usize = 2048;

/// Normalises a worker base URL: `http[s]://host[:port][/prefix]`, no credentials, no query
/// or fragment, in the URL parser's canonical form (scheme and host in lower case, a default
/// port dropped) and without trailing slash. Errors say which rule failed (callers prefix
/// the field, e.g. `url: ...`).
pub fn normalise_url(url: &str) -> Result<String, String> {
    if url.len() > MAX_URL_LEN {
        return Err(format!(
            "at most {MAX_URL_LEN} bytes, got {} bytes",
            url.len()
        ));
    }
    let parsed = reqwest::Url::parse(url).map_err(|e| format!("not a URL ({e}): {url:?}"))?;
    if !parsed.username().is_empty() || parsed.password().is_some() {
        // Stored and shown in clear: no credentials in a worker's address.
        return Err("must not carry credentials (user:password@)".to_owned());
    }
    if !matches!(parsed.scheme(), "http" | "https") {
        return Err(format!("must be an http:// or https:// URL, got {url:?}"));
    }
    if parsed.host_str().is_none() || parsed.query().is_some() || parsed.fragment().is_some() {
        return Err(format!(
            "must be http[s]://host:port[/prefix] without query, got {url:?}"
        ));
    }
    Ok(parsed.as_str().trim_end_matches('/').to_owned())
}

/// The bearer the coordinator presents to the worker at `url`:
/// `hex(HMAC-SHA256(key = token, message = normalise_url(url)))`, 64 lower-case hex digits.
/// A `url` that does not normalise is taken without its trailing slashes (both sides call
/// this function, so they agree on it too).
pub fn derived_bearer(token: &str, url: &str) -> String {
    let url = normalise_url(url).unwrap_or_else(|_| url.trim_end_matches('/').to_owned());
    let tag = hmac_sha256(token.as_bytes(), url.as_bytes());
    let mut out = String::with_capacity(2 * tag.len());
    for b in tag {
        out.push(char::from(HEX[usize::from(b >> 4)]));
        out.push(char::from(HEX[usize::from(b & 0x0f)]));
    }
    out
}

const HEX: &[u8; 16] = b"0123456789abcdef";

/// HMAC-SHA256 (RFC 2104): `H((K ^ opad) || H((K ^ ipad) || message))`, the key hashed
/// first when longer than SHA-256's 64-byte block.
fn hmac_sha256(key: &[u8], message: &[u8]) -> [u8; 32] {
    const BLOCK: usize = 64;
    let mut k = [0u8; BLOCK];
    if key.len() > BLOCK {
        k[..32].copy_from_slice(&Sha256::digest(key));
    } else {
        k[..key.len()].copy_from_slice(key);
    }
    let pad = |byte: u8| k.map(|b| b ^ byte);
    let inner = Sha256::new()
        .chain_update(pad(0x36))
        .chain_update(message)
        .finalize();
    Sha256::new()
        .chain_update(pad(0x5c))
        .chain_update(inner)
        .finalize()
        .into()
}

/// Equality whose time depends on the lengths only, not on where the bytes differ.
pub fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// What a worker accepts as its bearer: the bearer derived for each URL it serves, and the
/// raw token itself when `raw` (operator tools: `curl`, `pco.evaluate`; the coordinator
/// never sends it).
#[derive(Clone, PartialEq, Eq)]
pub struct Doors {
    accepted: Vec<String>,
    urls: Vec<String>,
}

impl Doors {
    /// The doors of a worker holding `token` and serving `urls` (each normalised; one that
    /// does not normalise is an error naming it). `raw`: also accept `token` itself.
    pub fn new(token: &str, urls: &[String], raw: bool) -> Result<Doors, String> {
        let mut normal: Vec<String> = Vec::with_capacity(urls.len());
        for u in urls {
            let n = normalise_url(u).map_err(|e| format!("{u}: {e}"))?;
            if !normal.contains(&n) {
                normal.push(n);
            }
        }
        let mut accepted: Vec<String> = normal.iter().map(|u| derived_bearer(token, u)).collect();
        if raw {
            accepted.push(token.to_owned());
        }
        Ok(Doors {
            accepted,
            urls: normal,
        })
    }

    /// The URLs whose derived bearer opens this worker, normalised.
    pub fn urls(&self) -> &[String] {
        &self.urls
    }

    /// Whether `presented` opens a door. Every door is compared, in constant time each, so
    /// the time taken says nothing about which one matched or where a guess differs.
    pub fn open(&self, presented: &str) -> bool {
        self.accepted.iter().fold(false, |any, a| {
            any | constant_time_eq(presented.as_bytes(), a.as_bytes())
        })
    }
}

impl std::fmt::Debug for Doors {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Doors")
            .field("urls", &self.urls)
            .field(
                "accepted",
                &format_args!("<{} redacted>", self.accepted.len()),
            )
            .finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls_are_normalised() {
        assert_eq!(
            normalise_url("http://127.0.0.1:7001/").expect("ok"),
            "http://127.0.0.1:7001"
        );
        assert_eq!(normalise_url("https://x:1/").expect("https"), "https://x:1");
        assert_eq!(
            normalise_url("HTTP://Worker-1:7001/prefix/").expect("case"),
            "http://worker-1:7001/prefix"
        );
        assert_eq!(
            normalise_url("http://[::1]:7/").expect("v6"),
            "http://[::1]:7"
        );
        assert!(normalise_url("ftp://x:1").is_err());
        assert!(normalise_url("127.0.0.1:7001").is_err());
        assert!(normalise_url("http://x:1/?a=b").is_err());
        assert!(normalise_url("http://u:p@x:1").is_err());
    }

    #[test]
    fn the_bearer_is_hmac_sha256_of_the_normalised_url() {
        // RFC 4231, test cases 2 (a short key) and 6 (a key longer than the block).
        let hex = |t: [u8; 32]| t.iter().map(|b| format!("{b:02x}")).collect::<String>();
        assert_eq!(
            hex(hmac_sha256(b"Jefe", b"what do ya want for nothing?")),
            "5bdcc146bf60754e6a042426089575c75a003f089d2739839dec58b964ec3843"
        );
        assert_eq!(
            hex(hmac_sha256(
                &[0xaa; 131],
                b"Test Using Larger Than Block-Size Key - Hash Key First"
            )),
            "60e431591ee0b67f0d8a26aacbf5b77f8e0bc6213728c5140546040f0ee37f54"
        );
        let b = derived_bearer("tok", "http://w:1/");
        assert_eq!(b.len(), 64);
        assert_eq!(b, derived_bearer("tok", "http://w:1"));
        assert_eq!(b, derived_bearer("tok", "HTTP://W:1"));
        assert_ne!(b, derived_bearer("tok", "http://w:2"));
        assert_ne!(b, derived_bearer("tok2", "http://w:1"));
    }

    #[test]
    fn a_door_opens_for_its_own_url_only() {
        let doors = Doors::new("tok", &["http://a:1/".to_owned()], false).expect("doors");
        assert!(doors.open(&derived_bearer("tok", "http://a:1")));
        // Another URL's bearer, another key's, the raw token when not accepted, and a
        // bearer derived from another URL's bearer as if it were the token.
        let other = derived_bearer("tok", "http://b:1");
        assert!(!doors.open(&other));
        assert!(!doors.open(&derived_bearer("other", "http://a:1")));
        assert!(!doors.open("tok"));
        assert!(!doors.open(&derived_bearer(&other, "http://a:1")));
        assert!(!doors.open(""));
        let with_raw = Doors::new("tok", &["http://a:1".to_owned()], true).expect("doors");
        assert!(with_raw.open("tok"));
        assert!(!with_raw.open(&other));
        assert!(Doors::new("tok", &["ftp://a".to_owned()], true).is_err());
    }

    #[test]
    fn compares_bytes() {
        assert!(constant_time_eq(b"secret", b"secret"));
        assert!(!constant_time_eq(b"secret", b"secreT"));
        assert!(!constant_time_eq(b"secret", b"secre"));
        assert!(constant_time_eq(b"", b""));
    }
}
