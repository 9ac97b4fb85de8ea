//! Who may join the pool by registration (`POST /v1/workers`), and as what.
//!
//! - **Addresses.** The URL's host is resolved at registration (a literal address as is, a
//!   name by `tokio::net::lookup_host`) and every address it resolves to is checked: one
//!   that is link-local (169.254/16, fe80::/10), multicast, unspecified (0.0.0.0/8, ::) or
//!   broadcast is refused always; the others must fall in `--register-allow` ([`Cidr`];
//!   default: loopback and the private ranges, [`default_register_allow`]). One address
//!   refused refuses the registration.
//! - **The worker's own word.** The coordinator asks the URL `GET /v1/info`, presenting the
//!   bearer derived for that URL, and takes the worker's own `slots`: a claim above it is
//!   refused, and the pool uses the worker's number, whatever a registrant claims. A URL
//!   that does not answer is not registered.
//! - **Identity.** A registered worker is its URL together with what the worker there said
//!   of itself when it joined (`version`, `slots`, `cores`: [`Identity`]). While it is in
//!   the pool, a registration whose `/v1/info` answers otherwise (another worker now
//!   answers at that address) is refused until the entry expires or is removed.

use std::collections::HashMap;
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr};
use std::str::FromStr;
use std::sync::Mutex;
use std::time::Duration;

use super::Pool;

/// Time allowed for resolving a registered host, and for its `GET /v1/info`.
const REGISTRATION_TIMEOUT: Duration = Duration::from_secs(3);

/// An address range, `ADDR/PREFIX` (a bare address is `/32` or `/128`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Cidr {
    net: IpAddr,
    prefix: u8,
}

impl FromStr for Cidr {
    type Err = String;

    /// Parses `10.0.0.0/8`, `fc00::/7`, `8.8.8.8`. Errors say which rule failed.
    fn from_str(s: &str) -> Result<Cidr, String> {
        let (addr, prefix) = match s.split_once('/') {
            Some((a, p)) => (a, Some(p)),
            None => (s, None),
        };
        let net: IpAddr = addr
            .trim_start_matches('[')
            .trim_end_matches(']')
            .parse()
            .map_err(|_| format!("{s:?}: not an IP address or ADDR/PREFIX range"))?;
        let max = if net.is_ipv4() { 32 } else { 128 };
        let prefix = match prefix {
            None => max,
            Some(p) => p
                .parse::<u8>()
                .ok()
                .filter(|p| *p <= max)
                .ok_or_else(|| format!("{s:?}: the prefix must be 0 to {max}"))?,
        };
        Ok(Cidr { net, prefix })
    }
}

impl std::fmt::Display for Cidr {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.net, self.prefix)
    }
}

impl Cidr {
    /// Whether `ip` lies in the range (an IPv4-mapped IPv6 address as its IPv4 one).
    pub fn contains(&self, ip: IpAddr) -> bool {
        match (self.net, ip.to_canonical()) {
            (IpAddr::V4(n), IpAddr::V4(a)) => {
                let mask = u32::MAX
                    .checked_shl(32 - u32::from(self.prefix))
                    .unwrap_or(0);
                u32::from(n) & mask == u32::from(a) & mask
            }
            (IpAddr::V6(n), IpAddr::V6(a)) => {
                let mask = u128::MAX
                    .checked_shl(128 - u32::from(self.prefix))
                    .unwrap_or(0);
                u128::from(n) & mask == u128::from(a) & mask
            }
            _ => false,
        }
    }
}

/// The default of `--register-allow`: loopback (127.0.0.0/8, ::1) and the private ranges
/// (10/8, 172.16/12, 192.168/16, fc00::/7).
pub fn default_register_allow() -> Vec<Cidr> {
    let v4 = |a, b, c, d, prefix| Cidr {
        net: IpAddr::V4(Ipv4Addr::new(a, b, c, d)),
        prefix,
    };
    vec![
        v4(127, 0, 0, 0, 8),
        Cidr {
            net: IpAddr::V6(Ipv6Addr::LOCALHOST),
            prefix: 128,
        },
        v4(10, 0, 0, 0, 8),
        v4(172, 16, 0, 0, 12),
        v4(192, 168, 0, 0, 16),
        Cidr {
            net: IpAddr::V6(Ipv6Addr::new(0xfc00, 0, 0, 0, 0, 0, 0, 0)),
            prefix: 7,
        },
    ]
}

/// Why `ip` is never registered, whatever `--register-allow` says.
pub fn never_registered(ip: IpAddr) -> Option<&'static str> {
    match ip.to_canonical() {
        IpAddr::V4(a) if a.is_link_local() => Some("link-local"),
        IpAddr::V4(a) if a.is_multicast() => Some("multicast"),
        IpAddr::V4(a) if a.is_broadcast() => Some("broadcast"),
        IpAddr::V4(a) if a.octets()[0] == 0 => Some("unspecified"),
        IpAddr::V6(a) if a.is_unicast_link_local() => Some("link-local"),
        IpAddr::V6(a) if a.is_multicast() => Some("multicast"),
        IpAddr::V6(a) if a.is_unspecified() => Some("unspecified"),
        _ => None,
    }
}

/// What a registered worker said of itself when it joined (`GET /v1/info`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Identity {
    /// Its crate version.
    pub version: String,
    /// The evaluations it runs at once: the slots the pool uses.
    pub slots: u32,
    /// Its cores.
    pub cores: u32,
}

impl From<proto::WorkerInfo> for Identity {
    fn from(i: proto::WorkerInfo) -> Identity {
        Identity {
            version: i.version,
            slots: i.slots,
            cores: i.cores,
        }
    }
}

impl std::fmt::Display for Identity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "version {}, {} slots, {} cores",
            self.version, self.slots, self.cores
        )
    }
}

/// Why a registration is refused: the field, and whether it is a conflict (409) rather
/// than a bad request (400). The message starts with the field's name.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Refusal {
    /// 400: the address or the worker behind it.
    Invalid(String),
    /// 409: the claim or the identity conflicts with what is known.
    Conflict(String),
}

/// The registration rules' state: the allowed ranges and the identity of each registered
/// worker. Cheap to share (behind the app).
#[derive(Debug)]
pub struct Admission {
    allow: Vec<Cidr>,
    identities: Mutex<HashMap<String, Identity>>,
}

impl Admission {
    /// Admission within `allow` (`--register-allow`).
    pub fn new(allow: Vec<Cidr>) -> Admission {
        Admission {
            allow,
            identities: Mutex::new(HashMap::new()),
        }
    }

    /// Checks every address `url` (normalised) resolves to: 400 naming `url` when one is
    /// never registered or outside the allowed ranges, or when the host does not resolve.
    pub async fn check_address(&self, url: &str) -> Result<(), Refusal> {
        let invalid = |m: String| Refusal::Invalid(format!("url: {m}"));
        let parsed = reqwest::Url::parse(url).map_err(|e| invalid(format!("not a URL ({e})")))?;
        let host = parsed
            .host_str()
            .ok_or_else(|| invalid("has no host".to_owned()))?;
        let port = parsed.port_or_known_default().unwrap_or(80);
        let literal = host.trim_start_matches('[').trim_end_matches(']');
        let addresses: Vec<IpAddr> = match literal.parse::<IpAddr>() {
            Ok(ip) => vec![ip],
            Err(_) => {
                let found = tokio::time::timeout(
                    REGISTRATION_TIMEOUT,
                    tokio::net::lookup_host((host, port)),
                )
                .await
                .map_err(|_| {
                    invalid(format!(
                        "{host} did not resolve within {REGISTRATION_TIMEOUT:?}"
                    ))
                })?
                .map_err(|e| invalid(format!("{host} does not resolve: {e}")))?;
                found.map(|a| a.ip()).collect()
            }
        };
        if addresses.is_empty() {
            return Err(invalid(format!("{host} resolves to no address")));
        }
        for ip in addresses {
            if let Some(why) = never_registered(ip) {
                return Err(invalid(format!(
                    "{host} is {ip}, a {why} address: never registered"
                )));
            }
            if !self.allow.iter().any(|c| c.contains(ip)) {
                let allowed: Vec<String> = self.allow.iter().map(Cidr::to_string).collect();
                return Err(invalid(format!(
                    "{host} is {ip}, outside --register-allow ({})",
                    allowed.join(", ")
                )));
            }
        }
        Ok(())
    }

    /// The identity of the worker at `url`, as it answers now, checked against the claim
    /// and against the identity registered under that URL while `in_pool`: 400 naming `url`
    /// when it does not answer, 409 naming `slots` for a claim above its own, 409 naming
    /// `url` when another worker is registered there. Records it on success.
    pub async fn identify(
        &self,
        pool: &Pool,
        url: &str,
        claimed_slots: u32,
        in_pool: bool,
    ) -> Result<Identity, Refusal> {
        let identity: Identity = pool
            .worker_info(url)
            .await
            .map_err(Refusal::Invalid)?
            .into();
        if identity.slots == 0 || identity.slots > super::MAX_SLOTS {
            return Err(Refusal::Invalid(format!(
                "url: the worker there says it runs {} slots (1 to {} taken)",
                identity.slots,
                super::MAX_SLOTS
            )));
        }
        if claimed_slots > identity.slots {
            return Err(Refusal::Conflict(format!(
                "slots: {claimed_slots} claimed, but the worker at {url} says it runs {}: \
                 a registration never claims more than the worker serves",
                identity.slots
            )));
        }
        let mut known = self.identities.lock().unwrap_or_else(|e| e.into_inner());
        match known.get(url) {
            Some(before) if in_pool && *before != identity => Err(Refusal::Conflict(format!(
                "url: {url} is registered as another worker ({before}; it now answers \
                 {identity}); remove it (DELETE /v1/workers/{{url}}) or wait for it to expire"
            ))),
            _ => {
                known.insert(url.to_owned(), identity.clone());
                Ok(identity)
            }
        }
    }
}

impl Pool {
    /// `GET {url}/v1/info` with the bearer derived for `url`: the worker's own account of
    /// itself. Errors name `url` and say what went wrong.
    pub async fn worker_info(&self, url: &str) -> Result<proto::WorkerInfo, String> {
        let mut req = self
            .inner
            .client
            .get(format!("{url}/v1/info"))
            .timeout(REGISTRATION_TIMEOUT);
        if let Some(b) = self.inner.config.bearer_for(url) {
            req = req.bearer_auth(b);
        }
        let fail = |why: String| format!("url: GET {url}/v1/info (the worker's own slots): {why}");
        let resp = req.send().await.map_err(|e| fail(super::error_chain(&e)))?;
        let status = resp.status();
        if !status.is_success() {
            return Err(fail(format!("answered {status}")));
        }
        let bytes = resp
            .bytes()
            .await
            .map_err(|e| fail(super::error_chain(&e)))?;
        serde_json::from_slice(&bytes).map_err(|e| fail(format!("not a worker's info: {e}")))
    }

    /// Whether `url` is a registered (not static) member now.
    pub fn is_registered(&self, url: &str) -> bool {
        super::lock(&self.inner.state)
            .members
            .iter()
            .any(|m| m.url == url && !m.is_static)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ip(s: &str) -> IpAddr {
        s.parse().expect("ip")
    }

    #[test]
    fn ranges_parse_and_contain() {
        let c: Cidr = "172.16.0.0/12".parse().expect("cidr");
        assert!(c.contains(ip("172.31.255.255")));
        assert!(!c.contains(ip("172.32.0.0")));
        assert!(c.contains(ip("::ffff:172.16.0.1")));
        let one: Cidr = "8.8.8.8".parse().expect("host");
        assert_eq!(one.to_string(), "8.8.8.8/32");
        assert!(one.contains(ip("8.8.8.8")) && !one.contains(ip("8.8.8.9")));
        let all: Cidr = "0.0.0.0/0".parse().expect("all");
        assert!(all.contains(ip("1.2.3.4")) && !all.contains(ip("::1")));
        let v6: Cidr = "fc00::/7".parse().expect("v6");
        assert!(v6.contains(ip("fd12::1")) && !v6.contains(ip("fe80::1")));
        for bad in ["10.0.0.0/33", "::/129", "nope", "10.0.0.0/x", ""] {
            assert!(bad.parse::<Cidr>().is_err(), "{bad}");
        }
    }

    #[test]
    fn some_addresses_are_never_registered() {
        for (a, why) in [
            ("169.254.169.254", "link-local"),
            ("224.0.0.1", "multicast"),
            ("0.0.0.0", "unspecified"),
            ("255.255.255.255", "broadcast"),
            ("fe80::1", "link-local"),
            ("ff02::1", "multicast"),
            ("::", "unspecified"),
            ("::ffff:169.254.1.1", "link-local"),
        ] {
            assert_eq!(never_registered(ip(a)), Some(why), "{a}");
        }
        for a in ["127.0.0.1", "10.1.2.3", "8.8.8.8", "::1", "fd00::1"] {
            assert_eq!(never_registered(ip(a)), None, "{a}");
        }
        let allow = default_register_allow();
        for (a, inside) in [
            ("127.0.0.1", true),
            ("::1", true),
            ("10.200.0.2", true),
            ("172.20.0.3", true),
            ("192.168.1.1", true),
            ("fd00::1", true),
            ("8.8.8.8", false),
            ("100.64.0.1", false),
            ("2001:db8::1", false),
        ] {
            assert_eq!(allow.iter().any(|c| c.contains(ip(a))), inside, "{a}");
        }
    }
}
