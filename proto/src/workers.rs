//! Workers as the coordinator sees them (API.md "Coordinator": `GET`/`POST /v1/workers`) and
//! as they describe themselves (API.md "Worker": `GET /v1/info`).

use crate::map_only::map_only;
use serde::{Deserialize, Serialize};

/// Body of `POST /v1/workers`: a worker announces itself, and repeats it as a heartbeat.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[cfg_attr(
    feature = "openapi",
    derive(utoipa::ToSchema),
    serde(deny_unknown_fields)
)]
pub struct WorkerRegistration {
    /// Base URL the coordinator reaches the worker at, e.g. `http://127.0.0.1:7001`: an
    /// `http` or `https` URL of at most 2048 bytes, no credentials, query or fragment.
    #[cfg_attr(
        feature = "openapi",
        schema(max_length = 2048, pattern = r"^[Hh][Tt][Tt][Pp][Ss]?://[^?#]+$")
    )]
    pub url: String,
    /// Evaluations the worker runs at once, 1 to 1024.
    #[cfg_attr(feature = "openapi", schema(minimum = 1, maximum = 1024))]
    pub slots: u32,
}

#[derive(Deserialize)]
#[serde(remote = "WorkerRegistration", deny_unknown_fields)]
struct WorkerRegistrationDe {
    url: String,
    slots: u32,
}

map_only!(WorkerRegistration, WorkerRegistrationDe);

/// One entry of `GET /v1/workers` (a bare JSON array of these).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct WorkerView {
    /// Base URL of the worker.
    pub url: String,
    /// Evaluations it runs at once.
    pub slots: u32,
    /// Evaluations the coordinator has in flight on it now.
    pub in_flight: u32,
    /// Whether the coordinator currently sends it work (recent heartbeat, no recent failure).
    pub healthy: bool,
    /// RFC 3339 UTC time of its last registration or heartbeat.
    #[cfg_attr(feature = "openapi", schema(format = DateTime))]
    pub last_seen: String,
    /// Evaluations it has answered successfully.
    pub evaluations: u64,
    /// Evaluations that failed on it (transport errors and 5xx answers).
    pub failures: u64,
    /// Whose word its values are taken on: `trusted` (named by the operator), `untrusted`
    /// (registered: its values are checked by re-evaluation), `quarantined` (a check found
    /// a value that differs from another worker's; it gets no more work).
    pub trust: Trust,
    /// Its values that a re-evaluation on another worker reproduced bit for bit.
    pub verified: u64,
    /// Its values that a re-evaluation did not reproduce.
    pub mismatches: u64,
    /// Why it was quarantined (the first mismatch), when it was.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quarantine_reason: Option<String>,
    /// Why it is out of rotation (`healthy` false): the last failed health check or
    /// evaluation attempt. Absent while healthy.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// A worker's trust level (API.md `GET /v1/workers`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "lowercase")]
pub enum Trust {
    /// Named by the operator (`--worker`, local workers): its values are taken as they are.
    Trusted,
    /// Registered: a value becomes a baseline, a best point or another job's cache answer
    /// only once another worker reproduced it.
    Untrusted,
    /// Caught with a value another worker did not reproduce: no more work, and everything
    /// it produced is undone.
    Quarantined,
}

impl Trust {
    /// The wire name, also the form the store keeps.
    pub fn as_str(self) -> &'static str {
        match self {
            Trust::Trusted => "trusted",
            Trust::Untrusted => "untrusted",
            Trust::Quarantined => "quarantined",
        }
    }

    /// The trust level of a wire name.
    pub fn parse(s: &str) -> Option<Trust> {
        match s {
            "trusted" => Some(Trust::Trusted),
            "untrusted" => Some(Trust::Untrusted),
            "quarantined" => Some(Trust::Quarantined),
            _ => None,
        }
    }
}

/// Response of the worker's `GET /v1/info`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct WorkerInfo {
    /// The worker's crate version.
    pub version: String,
    /// Evaluations it runs at once.
    pub slots: u32,
    /// CPU cores available to it.
    pub cores: u32,
}

/// The answer of `DELETE /v1/workers/{url}`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct WorkerRemoval {
    /// The worker removed.
    pub url: String,
    /// Cached simulations dropped with it (`?purge=true`; else 0).
    pub purged_simulations: u64,
    /// Without `purge`: the jobs with rows from this worker (their rows stay and name it).
    /// With `purge`: every job the undo touched (rows invalidated, gone back to the last
    /// point before its first invalid row, resumed).
    pub jobs: Vec<String>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn registration() {
        let r: WorkerRegistration =
            serde_json::from_value(json!({"url": "http://127.0.0.1:7001", "slots": 4}))
                .expect("parse");
        assert_eq!(r.slots, 4);
        assert_eq!(
            serde_json::from_value::<WorkerRegistration>(
                serde_json::to_value(&r).expect("serialize")
            )
            .expect("parse"),
            r
        );
        let err = serde_json::from_value::<WorkerRegistration>(
            json!({"url": "http://x", "slots": 1, "token": "t"}),
        )
        .expect_err("unknown")
        .to_string();
        assert!(err.contains("unknown field `token`"), "{err}");
        assert!(serde_json::from_value::<WorkerRegistration>(json!({"url": "http://x"})).is_err());
        assert!(serde_json::from_value::<WorkerRegistration>(
            json!({"url": "http://x", "slots": -1})
        )
        .is_err());
    }

    #[test]
    fn views_round_trip() {
        let w = WorkerView {
            url: "http://127.0.0.1:7001".into(),
            slots: 4,
            in_flight: 2,
            healthy: true,
            last_seen: "2024-05-01T12:00:00Z".into(),
            evaluations: 10,
            failures: 0,
            trust: Trust::Quarantined,
            verified: 3,
            mismatches: 1,
            quarantine_reason: Some("band_energy[0] differs".into()),
            error: None,
        };
        let s = serde_json::to_string(&w).expect("serialize");
        assert!(s.contains(r#""trust":"quarantined""#), "{s}");
        assert_eq!(serde_json::from_str::<WorkerView>(&s).expect("parse"), w);
        let i = WorkerInfo {
            version: "0.1.0".into(),
            slots: 4,
            cores: 8,
        };
        let s = serde_json::to_string(&i).expect("serialize");
        assert_eq!(serde_json::from_str::<WorkerInfo>(&s).expect("parse"), i);
    }
}
