//! Wire types shared by the worker and the coordinator (API.md).
//!
//! Everything here is a plain serde struct: what crosses a process boundary as JSON. Field
//! names are fixed by `shared/API.md`; a field may be added, none renamed.
//!
//! Conventions:
//! - Request types reject unknown fields (`deny_unknown_fields`), so a typo never runs a
//!   silently different experiment. Response types accept unknown fields, so an older client
//!   can read a newer server's answer.
//! - Every field of an [`Experiment`] may be omitted and takes its SPEC.md default; `{}` is
//!   the default experiment.
//! - No validation of physics happens here: the worker's `TryFrom<&proto::Experiment>` does
//!   that and names the offending field.
//! - Timestamps are RFC 3339 UTC strings ([`timestamp`]).
//!
//! Feature `openapi` (off by default; the coordinator turns it on for `/openapi.json`): every
//! type of the coordinator's API derives `utoipa::ToSchema` (and [`EvaluationsQuery`]
//! `utoipa::IntoParams`), so the document is these very types: their doc comments are its
//! descriptions, the enums its string enums under their serde names. Where serde's view is
//! not one utoipa can see, a `schema(...)` attribute under the feature says what the wire is:
//! - a request type deserialised through a mirror ([`map_only`]) repeats the mirror's
//!   `#[serde(deny_unknown_fields)]` under the feature (`additionalProperties: false`), and
//!   its `#[serde(default)]` when every field may be omitted (no field `required`, each
//!   showing its default); serialisation ignores both. A field the mirror alone defaults is
//!   `required = false`;
//! - a view's `Option` field that is always written (as `null`) is `required = true`, one
//!   that is left out instead of `null` has the inner type as `value_type`;
//! - an `f64` that may be NaN (written `null`) is `nullable`.
//!
//! Modules:
//! - [`experiment`]: [`Experiment`] and its parts.
//! - [`fingerprint`]: the stable hash of an experiment ([`Experiment::fingerprint`]).
//! - [`evaluation`]: the worker's `POST /v1/evaluate` request and response, [`Band`].
//! - [`job`]: the coordinator's jobs, results and evaluation rows.
//! - [`campaign`]: the coordinator's campaign views (`/v1/campaigns`).
//! - [`workers`]: worker registration and the worker list, the worker's `/v1/info`.
//! - [`error`]: the error body every endpoint returns.
//! - [`names`]: the status enums' wire names, both ways.

#![deny(missing_docs)]

pub mod campaign;
pub mod error;
pub mod evaluation;
pub mod experiment;
pub mod fingerprint;
pub mod job;
mod map_only;
pub mod names;
pub mod timestamp;
pub mod workers;

pub use campaign::{CampaignJobView, CampaignStatus, CampaignView, FixedStatus, FixedView};
pub use error::{codes, ErrorBody, ErrorDetail};
pub use evaluation::{Band, EvaluationRequest, EvaluationResponse, SpectrumGrid};
pub use experiment::{
    Column, Direction, Experiment, Lateral, Material, Pulse, Taper, Wave, Window,
};
pub use fingerprint::FINGERPRINT_VERSION;
pub use job::{
    Best, BestView, EvaluationRow, EvaluationSource, EvaluationsQuery, Goal, Job, JobProgress,
    JobRequest, JobResult, JobStatus, ListQuery, Objective, OptimizerMethod, OptimizerOptions,
    Phase, Phases, PolishMethod, ScreenSummary, StartSummary, Starts, Term, DEFAULT_PASS_AT_LEAST,
};
pub use workers::{Trust, WorkerInfo, WorkerRegistration, WorkerRemoval, WorkerView};
