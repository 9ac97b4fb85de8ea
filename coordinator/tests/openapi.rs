//! `/openapi.json` against the wire: every route of the router is documented, with the
//! bearer requirement exactly where the router asks for the token; every schema (derived
//! from the `proto` types, `proto`'s `openapi` feature) has exactly the fields its type
//! writes, requires exactly those always written (views) or that cannot be omitted
//! (requests), and admits the values the types write; every enum lists the wire names.

use std::collections::BTreeSet;

use axum::body::Body;
use axum::http::{Request, StatusCode};
use coordinator::api::{Access, ApiDoc, BEARER, REGISTER, ROUTES};
use coordinator::campaign::Figure;
use coordinator::{App, Config};
use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_json::{json, Value};
use tower::ServiceExt;
use utoipa::OpenApi;

fn doc() -> Value {
    serde_json::to_value(ApiDoc::openapi()).expect("document")
}

fn to_json(v: impl Serialize) -> Value {
    serde_json::to_value(v).expect("json")
}

fn keys(v: &Value) -> BTreeSet<String> {
    v.as_object()
        .map(|o| o.keys().cloned().collect())
        .unwrap_or_default()
}

fn names(v: &Value) -> BTreeSet<String> {
    v.as_array()
        .map(|a| {
            a.iter()
                .filter_map(|s| s.as_str().map(str::to_owned))
                .collect()
        })
        .unwrap_or_default()
}

/// The OpenAPI methods a path item holds.
const METHODS: [&str; 8] = [
    "get", "put", "post", "delete", "options", "head", "patch", "trace",
];

// ---------------------------------------------------------------------------------------
// Routes.

#[test]
fn every_route_is_documented_with_its_access() {
    let doc = doc();
    let paths = doc["paths"].as_object().expect("paths");
    let mut listed = BTreeSet::new();
    for r in ROUTES {
        assert!(
            listed.insert((r.path, r.method)),
            "{} {} listed twice",
            r.method,
            r.path
        );
        let op = &doc["paths"][r.path][r.method];
        assert!(
            op.is_object(),
            "{} {} is not in /openapi.json",
            r.method,
            r.path
        );
        match r.access {
            Access::Token => {
                assert_eq!(
                    op["security"],
                    json!([{ BEARER: [] }]),
                    "{} {} takes the token",
                    r.method,
                    r.path
                );
                assert!(
                    op["responses"]["401"].is_object(),
                    "{} {} answers 401",
                    r.method,
                    r.path
                );
            }
            Access::Register => {
                assert_eq!(
                    op["security"],
                    json!([{ REGISTER: [] }]),
                    "{} {} takes the registration token",
                    r.method,
                    r.path
                );
                assert!(op["responses"]["401"].is_object());
            }
            Access::Open => assert!(
                op.get("security").is_none(),
                "{} {} is open",
                r.method,
                r.path
            ),
        }
        // Every `{param}` of the path is a documented path parameter, and no other.
        let params: BTreeSet<String> = op["parameters"]
            .as_array()
            .into_iter()
            .flatten()
            .filter(|p| p["in"] == "path")
            .filter_map(|p| p["name"].as_str().map(str::to_owned))
            .collect();
        let in_path: BTreeSet<String> = r
            .path
            .split('/')
            .filter_map(|s| s.strip_prefix('{').and_then(|s| s.strip_suffix('}')))
            .map(str::to_owned)
            .collect();
        assert_eq!(params, in_path, "{} {}", r.method, r.path);
    }
    // Nothing documented that is not served; no global requirement to override.
    for (path, item) in paths {
        for m in METHODS.iter().filter(|m| item.get(**m).is_some()) {
            assert!(
                listed.contains(&(path.as_str(), *m)),
                "{m} {path} is documented but not routed"
            );
        }
    }
    assert!(doc.get("security").is_none());
    assert_eq!(
        doc["components"]["securitySchemes"][BEARER],
        json!({
            "type": "http",
            "scheme": "bearer",
            "description": doc["components"]["securitySchemes"][BEARER]["description"],
        })
    );
    // Open exactly: the probes and the document; everything under /v1/ takes the token.
    for r in ROUTES {
        assert_eq!(
            r.access == Access::Open,
            [
                "/healthz",
                "/metrics",
                "/openapi.json",
                "/",
                "/assets/{name}"
            ]
            .contains(&r.path),
            "{} {}",
            r.method,
            r.path
        );
        // Under /v1/ the token, but registration, which takes its own credential only.
        assert_eq!(
            r.access != Access::Open,
            r.path.starts_with("/v1/"),
            "{} {}",
            r.method,
            r.path
        );
        assert_eq!(
            r.access == Access::Register,
            (r.method, r.path) == ("post", "/v1/workers"),
            "{} {}",
            r.method,
            r.path
        );
    }
}

/// The router built from [`ROUTES`] asks for the token exactly on the `Token` routes, serves
/// the `Open` ones without it, and serves the very document `ApiDoc` generates.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_router_guards_exactly_the_token_routes() {
    let dir = tempfile::tempdir().expect("tempdir");
    let app = App::start(Config {
        db: dir.path().join("coordinator.db"),
        token: Some("s3cret".into()),
        register_token: Some("join".into()),
        ..Config::default()
    })
    .await
    .expect("start");
    let router = coordinator::api::router(app.clone());
    for r in ROUTES {
        let uri = r
            .path
            .replace("{id}", "x")
            .replace("{url}", "x")
            .replace("{name}", "app.js");
        let request = Request::builder()
            .method(r.method.to_ascii_uppercase().as_str())
            .uri(&uri)
            .body(Body::empty())
            .expect("request");
        let response = router.clone().oneshot(request).await.expect("response");
        let status = response.status();
        let body = axum::body::to_bytes(response.into_body(), 1 << 24)
            .await
            .expect("body");
        match r.access {
            Access::Token | Access::Register => {
                assert_eq!(status, StatusCode::UNAUTHORIZED, "{} {uri}", r.method)
            }
            Access::Open => {
                assert_eq!(status, StatusCode::OK, "{} {uri}", r.method);
                if r.path == "/openapi.json" {
                    let served: Value = serde_json::from_slice(&body).expect("json");
                    assert_eq!(served, doc());
                }
            }
        }
    }
    app.shutdown().await;
}

// ---------------------------------------------------------------------------------------
// A small JSON Schema check of the keywords utoipa writes.

/// Whether `v` is an instance of `schema` (refs resolved in `doc`); else where it is not.
fn check(doc: &Value, schema: &Value, v: &Value, at: &str) -> Result<(), String> {
    if let Some(r) = schema["$ref"].as_str() {
        let name = r
            .strip_prefix("#/components/schemas/")
            .ok_or_else(|| format!("{at}: ref {r}"))?;
        let target = &doc["components"]["schemas"][name];
        if target.is_null() {
            return Err(format!("{at}: no schema {name}"));
        }
        return check(doc, target, v, at);
    }
    if let Some(all) = schema["allOf"].as_array() {
        for s in all {
            check(doc, s, v, at)?;
        }
    }
    if let Some(any) = schema["anyOf"].as_array() {
        if !any.iter().any(|s| check(doc, s, v, at).is_ok()) {
            return Err(format!("{at}: {v} matches no anyOf branch"));
        }
    }
    if let Some(one) = schema["oneOf"].as_array() {
        let n = one.iter().filter(|s| check(doc, s, v, at).is_ok()).count();
        if n != 1 {
            return Err(format!("{at}: {v} matches {n} oneOf branches"));
        }
    }
    if let Some(t) = schema.get("type") {
        let types: Vec<&str> = match t {
            Value::String(s) => vec![s.as_str()],
            Value::Array(a) => a.iter().filter_map(Value::as_str).collect(),
            _ => return Err(format!("{at}: type {t}")),
        };
        let ok = types.iter().any(|t| match *t {
            "null" => v.is_null(),
            "boolean" => v.is_boolean(),
            "string" => v.is_string(),
            "number" => v.is_number(),
            "integer" => v.is_i64() || v.is_u64(),
            "array" => v.is_array(),
            "object" => v.is_object(),
            _ => false,
        });
        if !ok {
            return Err(format!("{at}: {v} is not of type {t}"));
        }
    }
    if let Some(e) = schema["enum"].as_array() {
        if !e.contains(v) {
            return Err(format!("{at}: {v} not in {schema}"));
        }
    }
    if let (Some(min), Some(x)) = (schema["minimum"].as_f64(), v.as_f64()) {
        if x < min {
            return Err(format!("{at}: {x} < minimum {min}"));
        }
    }
    if let (Some(max), Some(x)) = (schema["maximum"].as_f64(), v.as_f64()) {
        if x > max {
            return Err(format!("{at}: {x} > maximum {max}"));
        }
    }
    if let (Some(max), Some(s)) = (schema["maxLength"].as_u64(), v.as_str()) {
        if s.chars().count() as u64 > max {
            return Err(format!("{at}: {} characters > maxLength {max}", s.len()));
        }
    }
    if let (Some(s), Some("date-time")) = (v.as_str(), schema["format"].as_str()) {
        if proto::timestamp::epoch_seconds(s).is_none() {
            return Err(format!("{at}: {s:?} is not a date-time"));
        }
    }
    if let Some(a) = v.as_array() {
        let len = a.len() as u64;
        if schema["minItems"].as_u64().is_some_and(|m| len < m)
            || schema["maxItems"].as_u64().is_some_and(|m| len > m)
        {
            return Err(format!("{at}: {len} items against {schema}"));
        }
        if let Some(items) = schema.get("items") {
            for (i, x) in a.iter().enumerate() {
                check(doc, items, x, &format!("{at}[{i}]"))?;
            }
        }
    }
    if let (Some(o), Some(props)) = (v.as_object(), schema["properties"].as_object()) {
        for name in names(&schema["required"]) {
            if !o.contains_key(&name) {
                return Err(format!("{at}: required {name} missing"));
            }
        }
        for (k, x) in o {
            let s = props
                .get(k)
                .ok_or_else(|| format!("{at}: {k} is not in the schema"))?;
            check(doc, s, x, &format!("{at}.{k}"))?;
        }
    }
    Ok(())
}

fn schema<'a>(doc: &'a Value, name: &str) -> &'a Value {
    let s = &doc["components"]["schemas"][name];
    assert!(s.is_object(), "no schema {name}");
    s
}

fn admits(doc: &Value, name: &str, v: &Value) {
    if let Err(e) = check(doc, schema(doc, name), v, name) {
        panic!("{e}");
    }
}

// ---------------------------------------------------------------------------------------
// Representative values.

fn band() -> proto::Band {
    proto::Band {
        omega: [0.0, 2.0],
        mu_over_pi: [0.0, 0.2],
    }
}

fn screen() -> proto::ScreenSummary {
    proto::ScreenSummary {
        evaluations: 256,
        exhaustive: true,
        x: vec![0.0, std::f64::consts::PI],
        fun: 0.3,
    }
}

fn start(fun: Option<f64>) -> proto::StartSummary {
    proto::StartSummary {
        phase: proto::Phase::Polish,
        start: 1,
        x0: vec![0.0, 1.0],
        x: vec![0.5, 1.5],
        fun,
        nfev: 40,
        nit: 2,
        status: 0,
        message: "Optimization terminated successfully.".into(),
    }
}

fn phases(screen_too: bool) -> proto::Phases {
    proto::Phases {
        screen: screen_too.then(screen),
        starts: vec![start(Some(0.25)), start(None)],
    }
}

/// A result with every optional part (a Powell search's `direc`, an L-BFGS-B search's
/// `jac` and `njev`, the phases) set, as no real one is, or none.
fn result(full: bool) -> proto::JobResult {
    proto::JobResult {
        x: vec![0.5, 1.5],
        densities: vec![0.9, 1.1],
        fun: 0.25,
        nfev: 80,
        nit: 2,
        status: 0,
        message: "Optimization terminated successfully.".into(),
        direc: full.then(|| vec![vec![1.0, 0.0], vec![0.0, 1.0]]),
        jac: full.then(|| vec![-0.5, 0.25]),
        njev: full.then_some(80),
        phases: full.then(|| phases(true)),
        terms: full.then(terms),
    }
}

/// A filter's terms: a stop band and a pass band under its floor.
fn terms() -> Vec<proto::Term> {
    vec![
        proto::Term {
            band: band(),
            goal: proto::Goal::Stop,
            theta: Some(0.01),
            floor_holds: None,
        },
        proto::Term {
            band: pass_band(),
            goal: proto::Goal::Pass,
            theta: None,
            floor_holds: Some(false),
        },
    ]
}

fn pass_band() -> proto::Band {
    proto::Band {
        omega: [0.0, 2.0],
        mu_over_pi: [0.2, 0.4],
    }
}

fn objective() -> proto::Objective {
    proto::Objective {
        stop: vec![band()],
        pass: vec![pass_band()],
        pass_at_least: 0.3,
    }
}

fn best(full: bool) -> proto::Best {
    proto::Best {
        fun: 0.25,
        x: vec![0.5, 1.5],
        densities: vec![0.9, 1.1],
        terms: full.then(terms),
    }
}

fn progress() -> proto::JobProgress {
    proto::JobProgress {
        phase: proto::Phase::Screen,
        screen_done: 3,
        screen_total: 256,
        starts_running: 0,
        starts_done: 0,
        starts_total: 4,
    }
}

/// A job with every optional part set, or none.
fn job(full: bool) -> proto::Job {
    proto::Job {
        id: "j1".into(),
        name: "run-04".into(),
        status: if full {
            proto::JobStatus::Succeeded
        } else {
            proto::JobStatus::Queued
        },
        created_at: proto::timestamp::now(),
        updated_at: proto::timestamp::now(),
        nfev: 80,
        nit: 2,
        baseline: full.then_some(1.2e-9),
        baselines: full.then(|| vec![1.2e-9, 3.4e-9]),
        best: full.then(|| best(true)),
        result: full.then(|| result(true)),
        error: full.then(|| "evaluation 3: unstable".to_owned()),
        progress: full.then(progress),
        request: full.then(job_request),
    }
}

fn row(source: proto::EvaluationSource, value: f64) -> proto::EvaluationRow {
    proto::EvaluationRow {
        seq: 7,
        x: vec![0.5, 1.5],
        densities: vec![0.9, 1.1],
        band_energy: value * 1e-9,
        band_energies: (source == proto::EvaluationSource::Worker).then(|| vec![1.5e-9, 2e-9]),
        value,
        gradient: (source == proto::EvaluationSource::Worker).then(|| vec![-0.5, 0.25]),
        source,
        worker: (source == proto::EvaluationSource::Worker).then(|| "http://127.0.0.1:7001".into()),
        elapsed_s: 0.08,
        created_at: proto::timestamp::now(),
        phase: proto::Phase::Polish,
        start: 1,
        step: 3,
    }
}

fn worker_view() -> proto::WorkerView {
    proto::WorkerView {
        url: "http://127.0.0.1:7001".into(),
        slots: 2,
        in_flight: 1,
        healthy: true,
        last_seen: proto::timestamp::now(),
        evaluations: 10,
        failures: 1,
        trust: proto::Trust::Quarantined,
        verified: 4,
        mismatches: 1,
        quarantine_reason: Some("band_energy[0] differs".into()),
        error: Some("health check: GET http://127.0.0.1:7001/healthz answered 503".into()),
    }
}

fn campaign_job(full: bool) -> proto::CampaignJobView {
    proto::CampaignJobView {
        entry: "run-04".into(),
        job_id: "j1".into(),
        status: proto::JobStatus::Running,
        nfev: 3,
        fun: full.then_some(0.25),
        paper_delta: full.then_some(0.592),
        group: full.then(|| "P-Nc8".to_owned()),
        run: full.then_some(4),
    }
}

fn fixed(full: bool) -> proto::FixedView {
    proto::FixedView {
        entry: "homogeneous".into(),
        status: if full {
            proto::FixedStatus::Failed
        } else {
            proto::FixedStatus::Pending
        },
        error: full.then(|| "unstable".to_owned()),
    }
}

fn campaign(full: bool) -> proto::CampaignView {
    proto::CampaignView {
        id: "c1".into(),
        name: "table1".into(),
        figure: "table1".into(),
        description: "Table 1".into(),
        status: proto::CampaignStatus::Running,
        created_at: proto::timestamp::now(),
        updated_at: proto::timestamp::now(),
        jobs: vec![campaign_job(full)],
        fixed: vec![fixed(full)],
    }
}

/// Optimizer options with every option set (as no valid request would: the schema lists
/// them all).
fn options() -> proto::OptimizerOptions {
    proto::OptimizerOptions {
        maxiter: Some(10),
        maxfev: Some(100),
        x0: Some(vec![1.0, 2.0]),
        direc: Some(vec![vec![1.0, 0.0], vec![0.0, 1.0]]),
        starts: Some(proto::Starts::Count(2)),
        screen_budget: Some(1),
        screen_flips: Some(8),
        polish: Some(1),
        seed: Some(1),
        xtol: Some(1e-4),
        ftol: Some(1e-4),
        polish_method: Some(proto::PolishMethod::Lbfgsb),
        maxcor: Some(10),
        gtol: Some(1e-5),
        maxls: Some(20),
        maxfun: Some(100),
        ..proto::OptimizerOptions::default()
    }
}

fn job_request() -> proto::JobRequest {
    proto::JobRequest {
        name: Some("run-04".into()),
        experiment: proto::Experiment::default(),
        band: Some(band()),
        objective: Some(objective()),
        optimizer: options(),
    }
}

// ---------------------------------------------------------------------------------------
// Schemas.

/// Views: the schema's properties are the keys `full` writes, its required ones those
/// `minimal` (every optional part unset) still writes, and it admits both.
#[test]
fn views_have_the_wire_fields() {
    let doc = doc();
    let cases: Vec<(&str, Value, Value)> = vec![
        ("Job", to_json(job(true)), to_json(job(false))),
        ("Best", to_json(best(true)), to_json(best(false))),
        (
            "Term",
            to_json(&terms()[0]),
            to_json(proto::Term {
                theta: None,
                ..terms()[0].clone()
            }),
        ),
        ("JobResult", to_json(result(true)), to_json(result(false))),
        ("Phases", to_json(phases(true)), to_json(phases(false))),
        ("ScreenSummary", to_json(screen()), to_json(screen())),
        (
            "StartSummary",
            to_json(start(Some(0.1))),
            to_json(start(None)),
        ),
        (
            "JobProgress",
            to_json(progress()),
            to_json(proto::JobProgress::default()),
        ),
        (
            "EvaluationRow",
            to_json(row(proto::EvaluationSource::Worker, 0.5)),
            to_json(row(proto::EvaluationSource::Cache, 0.5)),
        ),
        (
            "WorkerView",
            to_json(worker_view()),
            to_json(proto::WorkerView {
                error: None,
                quarantine_reason: None,
                ..worker_view()
            }),
        ),
        (
            "ErrorBody",
            to_json(proto::ErrorBody::new("not_found", "no job x")),
            to_json(proto::ErrorBody::new("teapot", "")),
        ),
        (
            "ErrorDetail",
            to_json(proto::ErrorBody::new("not_found", "no job x").error),
            to_json(proto::ErrorBody::new("teapot", "").error),
        ),
        (
            "CampaignView",
            to_json(campaign(true)),
            to_json(campaign(false)),
        ),
        (
            "CampaignJobView",
            to_json(campaign_job(true)),
            to_json(campaign_job(false)),
        ),
        ("FixedView", to_json(fixed(true)), to_json(fixed(false))),
    ];
    for (name, full, minimal) in cases {
        let s = schema(&doc, name);
        assert_eq!(keys(&s["properties"]), keys(&full), "{name}: properties");
        assert_eq!(names(&s["required"]), keys(&minimal), "{name}: required");
        // Views accept unknown fields (an older client reads a newer server).
        assert!(s.get("additionalProperties").is_none(), "{name}");
        admits(&doc, name, &full);
        admits(&doc, name, &minimal);
    }
    // A failed simulation's row: NaN is written as null, which the schema admits.
    let failed = to_json(row(proto::EvaluationSource::Worker, f64::NAN));
    assert!(failed["band_energy"].is_null() && failed["value"].is_null());
    admits(&doc, "EvaluationRow", &failed);
    let mut nan = result(false);
    nan.fun = f64::NAN;
    admits(&doc, "JobResult", &to_json(nan));
    // And what the views do not write, the schema refuses.
    let mut absent = to_json(result(true));
    absent["phases"] = Value::Null;
    assert!(check(&doc, schema(&doc, "JobResult"), &absent, "JobResult").is_err());
    for k in ["direc", "jac", "njev"] {
        let mut absent = to_json(result(true));
        absent[k] = Value::Null;
        assert!(
            check(&doc, schema(&doc, "JobResult"), &absent, "JobResult").is_err(),
            "{k}: absent, never null"
        );
    }
    let mut stray = to_json(job(true));
    stray["status"] = json!("Running");
    assert!(check(&doc, schema(&doc, "Job"), &stray, "Job").is_err());
}

/// Removes `key` from the object `v`.
fn without(v: &Value, key: &str) -> Value {
    let mut v = v.clone();
    v.as_object_mut().expect("object").remove(key);
    v
}

fn with(v: &Value, key: &str, x: Value) -> Value {
    let mut v = v.clone();
    v[key] = x;
    v
}

/// Requests: the schema's properties are the keys `full` writes, and no other is taken; a
/// property is required exactly when the type refuses the body without it, and admits
/// `null` exactly when the type takes `null` for it; the schema admits `full` and the
/// bodies left without any one optional field.
fn request<T: DeserializeOwned + Serialize>(doc: &Value, name: &str, full: &T) {
    let full = to_json(full);
    let s = schema(doc, name);
    assert_eq!(keys(&s["properties"]), keys(&full), "{name}: properties");
    assert!(serde_json::from_value::<T>(full.clone()).is_ok(), "{name}");
    admits(doc, name, &full);
    // Requests refuse unknown fields, and say so.
    let unknown = with(&full, "zz_unknown", json!(1));
    assert!(serde_json::from_value::<T>(unknown).is_err(), "{name}");
    assert_eq!(s["additionalProperties"], json!(false), "{name}");
    let mut required = BTreeSet::new();
    for k in keys(&full) {
        let rest = without(&full, &k);
        if serde_json::from_value::<T>(rest.clone()).is_err() {
            required.insert(k.clone());
        } else {
            admits(doc, name, &rest);
        }
        let null = with(&full, &k, Value::Null);
        let takes_null = serde_json::from_value::<T>(null).is_ok();
        let prop = &s["properties"][&k];
        assert_eq!(
            check(doc, prop, &Value::Null, &k).is_ok(),
            takes_null,
            "{name}.{k}: null is {}taken",
            if takes_null { "" } else { "not " }
        );
        // A documented default is the type's own.
        if let Some(d) = prop.get("default") {
            if !d.is_null() {
                let mut back = full.clone();
                back[&k] = d.clone();
                assert!(
                    serde_json::from_value::<T>(back).is_ok(),
                    "{name}.{k}: default {d}"
                );
            }
        }
    }
    assert_eq!(names(&s["required"]), required, "{name}: required");
}

#[test]
fn requests_have_the_wire_fields() {
    let doc = doc();
    let experiment = proto::Experiment {
        wave: proto::Wave::S,
        lateral: proto::Lateral::Full,
        ..proto::Experiment::default()
    };
    request(&doc, "JobRequest", &job_request());
    request(&doc, "Experiment", &experiment);
    request(&doc, "Column", &experiment.column);
    request(&doc, "Material", &experiment.material);
    request(&doc, "Pulse", &experiment.pulse);
    request(&doc, "Band", &band());
    request(&doc, "Objective", &objective());
    request(&doc, "OptimizerOptions", &options());
    request(
        &doc,
        "WorkerRegistration",
        &proto::WorkerRegistration {
            url: "http://127.0.0.1:7001".into(),
            slots: 2,
        },
    );
    // Every field of an experiment may be omitted, each default the documented one.
    let defaults = to_json(proto::Experiment::default());
    for (k, p) in schema(&doc, "Experiment")["properties"]
        .as_object()
        .expect("properties")
    {
        assert_eq!(p["default"], defaults[k], "Experiment.{k}");
    }
    admits(&doc, "JobRequest", &json!({"band": to_json(band())}));
    admits(
        &doc,
        "JobRequest",
        &json!({"objective": {"stop": [to_json(band())]}}),
    );
    admits(&doc, "Experiment", &json!({}));
    admits(&doc, "OptimizerOptions", &json!({}));
    // Both forms of `starts`, and the method's wire names.
    let points = proto::OptimizerOptions {
        starts: Some(proto::Starts::Points(vec![vec![0.0, 1.0], vec![1.0, 0.0]])),
        method: proto::OptimizerMethod::Global,
        ..options()
    };
    admits(&doc, "OptimizerOptions", &to_json(&points));
    let bad = with(&to_json(options()), "starts", json!([1.0, 2.0]));
    assert!(serde_json::from_value::<proto::OptimizerOptions>(bad.clone()).is_err());
    assert!(check(&doc, schema(&doc, "OptimizerOptions"), &bad, "starts").is_err());
    // A band is two numbers on each axis.
    let short = with(&to_json(band()), "omega", json!([0.0]));
    assert!(check(&doc, schema(&doc, "Band"), &short, "Band").is_err());
}

/// Lists every variant of an enum, and fails to compile when one is added.
macro_rules! variants {
    ($t:ident: $($v:ident),+) => {{
        let all = vec![$(proto::$t::$v),+];
        for v in &all {
            match v {
                $(proto::$t::$v)|+ => {}
            }
        }
        all
    }};
}

fn enum_is<T: Serialize + DeserializeOwned>(doc: &Value, name: &str, all: Vec<T>) {
    let s = schema(doc, name);
    assert_eq!(s["type"], "string", "{name}");
    let wire: BTreeSet<String> = all
        .iter()
        .map(|v| to_json(v).as_str().expect("a string").to_owned())
        .collect();
    assert_eq!(names(&s["enum"]), wire, "{name}");
    for n in &wire {
        assert!(serde_json::from_value::<T>(json!(n)).is_ok(), "{name} {n}");
    }
}

#[test]
fn enums_are_the_wire_names() {
    let doc = doc();
    enum_is(&doc, "Wave", variants!(Wave: P, S));
    enum_is(&doc, "Window", variants!(Window: Detector, Full));
    enum_is(
        &doc,
        "Direction",
        variants!(Direction: Forward, Backward, Both),
    );
    enum_is(&doc, "Taper", variants!(Taper: None, Hann));
    enum_is(&doc, "Lateral", variants!(Lateral: Reduced, Full));
    enum_is(
        &doc,
        "OptimizerMethod",
        variants!(OptimizerMethod: Powell, Global, Lbfgsb),
    );
    enum_is(
        &doc,
        "PolishMethod",
        variants!(PolishMethod: Powell, Lbfgsb),
    );
    enum_is(&doc, "Goal", variants!(Goal: Stop, Pass));
    enum_is(
        &doc,
        "JobStatus",
        variants!(JobStatus: Queued, Running, Succeeded, Failed, Cancelled),
    );
    enum_is(
        &doc,
        "Phase",
        variants!(Phase: Powell, Screen, Polish, Lbfgsb),
    );
    enum_is(
        &doc,
        "EvaluationSource",
        variants!(EvaluationSource: Worker, Cache),
    );
    enum_is(
        &doc,
        "CampaignStatus",
        variants!(CampaignStatus: Running, Succeeded, Failed),
    );
    enum_is(
        &doc,
        "FixedStatus",
        variants!(FixedStatus: Pending, Done, Failed),
    );
    assert_eq!(proto::JobStatus::ALL.len(), 5);
    assert_eq!(proto::Phase::ALL.len(), 4);
    assert_eq!(proto::FixedStatus::ALL.len(), 3);
    // A campaign's `figure` is a string in proto, one of the coordinator's figures.
    let figures = [
        Figure::Table1,
        Figure::Fig2,
        Figure::Fig3,
        Figure::Fig6,
        Figure::Other,
    ];
    for f in figures {
        match f {
            Figure::Table1 | Figure::Fig2 | Figure::Fig3 | Figure::Fig6 | Figure::Other => {}
        }
    }
    let wire: BTreeSet<String> = figures.iter().map(|f| f.as_str().to_owned()).collect();
    let documented = names(&schema(&doc, "CampaignView")["properties"]["figure"]["enum"]);
    assert_eq!(documented, wire);
    assert_eq!(
        proto::campaign::FIGURES
            .map(str::to_owned)
            .into_iter()
            .collect::<BTreeSet<_>>(),
        wire
    );
}

/// The operations' bodies are the proto types: each JSON answer and request admits a
/// representative wire value.
#[test]
fn operations_carry_the_wire_bodies() {
    let doc = doc();
    let body = |method: &str, path: &str, status: Option<&str>| {
        let op = &doc["paths"][path][method];
        let content = match status {
            Some(s) => &op["responses"][s]["content"],
            None => &op["requestBody"]["content"],
        };
        let s = content["application/json"]["schema"].clone();
        assert!(s.is_object(), "{method} {path} {status:?}");
        s
    };
    let job = to_json(job(true));
    let error = to_json(proto::ErrorBody::new("not_found", "no job x"));
    let cases: Vec<(&str, &str, Option<&str>, Value)> = vec![
        ("post", "/v1/jobs", None, to_json(job_request())),
        ("post", "/v1/jobs", Some("201"), job.clone()),
        ("post", "/v1/jobs", Some("400"), error.clone()),
        ("post", "/v1/jobs", Some("401"), error.clone()),
        (
            "get",
            "/v1/jobs",
            Some("200"),
            json!([job.clone(), to_json(self::job(false))]),
        ),
        ("get", "/v1/jobs/{id}", Some("200"), job.clone()),
        ("get", "/v1/jobs/{id}", Some("404"), error.clone()),
        (
            "get",
            "/v1/jobs/{id}/evaluations",
            Some("200"),
            to_json(vec![
                row(proto::EvaluationSource::Worker, 1.0),
                row(proto::EvaluationSource::Cache, f64::NAN),
            ]),
        ),
        ("post", "/v1/jobs/{id}/cancel", Some("200"), job.clone()),
        ("post", "/v1/jobs/{id}/resume", Some("200"), job.clone()),
        (
            "post",
            "/v1/campaigns",
            Some("201"),
            to_json(campaign(true)),
        ),
        (
            "post",
            "/v1/campaigns",
            Some("200"),
            to_json(campaign(false)),
        ),
        (
            "get",
            "/v1/campaigns",
            Some("200"),
            to_json(vec![campaign(true)]),
        ),
        (
            "get",
            "/v1/campaigns/{id}",
            Some("200"),
            to_json(campaign(false)),
        ),
        (
            "get",
            "/v1/workers",
            Some("200"),
            to_json(vec![worker_view()]),
        ),
        (
            "post",
            "/v1/workers",
            None,
            json!({"url": "http://127.0.0.1:7001", "slots": 1}),
        ),
        ("post", "/v1/workers", Some("200"), to_json(worker_view())),
        ("get", "/v1/workers", Some("401"), error.clone()),
    ];
    for (method, path, status, value) in cases {
        let s = body(method, path, status);
        if let Err(e) = check(&doc, &s, &value, &format!("{method} {path} {status:?}")) {
            panic!("{e}");
        }
    }
    // The page's query is proto's EvaluationsQuery: both optional.
    let params = &doc["paths"]["/v1/jobs/{id}/evaluations"]["get"]["parameters"];
    let query: BTreeSet<(String, bool)> = params
        .as_array()
        .expect("parameters")
        .iter()
        .filter(|p| p["in"] == "query")
        .map(|p| {
            (
                p["name"].as_str().unwrap_or("").to_owned(),
                p["required"].as_bool().unwrap_or(false),
            )
        })
        .collect();
    assert_eq!(
        query,
        keys(&to_json(proto::EvaluationsQuery {
            after: Some(1),
            limit: Some(1)
        }))
        .into_iter()
        .map(|k| (k, false))
        .collect()
    );
    // The spectrum's query: `point`, optional, best (default) or homogeneous.
    let params = &doc["paths"]["/v1/jobs/{id}/spectrum"]["get"]["parameters"];
    let point: Vec<&Value> = params
        .as_array()
        .expect("parameters")
        .iter()
        .filter(|p| p["in"] == "query")
        .collect();
    assert_eq!(point.len(), 1, "{params}");
    assert_eq!(point[0]["name"], "point", "{params}");
    assert_ne!(point[0]["required"], true, "{params}");
    assert_eq!(
        names(&point[0]["schema"]["enum"]),
        ["best", "homogeneous"].map(str::to_owned).into(),
        "{params}"
    );
}

/// The bounds the services check and JSON Schema can state are in both documents, so that
/// a schema-valid band or registration is not refused for them (the fuzzer's positive
/// data, tests/fuzz) and a value outside them is schema-invalid.
#[test]
fn schemas_state_the_bounds_the_services_check() {
    let doc = doc();
    let band = schema(&doc, "Band");
    for (field, [min, max]) in [
        ("omega", worker::wire::OMEGA_RANGE),
        ("mu_over_pi", worker::wire::MU_OVER_PI_RANGE),
    ] {
        let items = &band["properties"][field]["items"];
        assert_eq!(items["minimum"].as_f64(), Some(min), "{field}: {band}");
        assert_eq!(items["maximum"].as_f64(), Some(max), "{field}: {band}");
        assert_eq!(band["properties"][field]["minItems"], 2, "{band}");
        assert_eq!(band["properties"][field]["maxItems"], 2, "{band}");
    }
    admits(
        &doc,
        "Band",
        &json!({"omega": [0.0, 4.0], "mu_over_pi": [0.0, 1.0]}),
    );
    for b in [
        json!({"omega": [0.0, 9.0], "mu_over_pi": [0.0, 1.0]}),
        json!({"omega": [-1.0, 2.0], "mu_over_pi": [0.0, 1.0]}),
        json!({"omega": [0.0, 2.0], "mu_over_pi": [0.5, 1.5]}),
        json!({"omega": [0.0, 2.0], "mu_over_pi": [-0.1, 0.5]}),
    ] {
        assert!(
            check(&doc, schema(&doc, "Band"), &b, "Band").is_err(),
            "{b}"
        );
    }
    // The worker's document has the same Band.
    let worker_doc =
        serde_json::to_value(worker::service::openapi::ApiDoc::openapi()).expect("document");
    assert_eq!(schema(&worker_doc, "Band"), band);

    let reg = schema(&doc, "WorkerRegistration");
    let slots = &reg["properties"]["slots"];
    assert_eq!(slots["minimum"].as_u64(), Some(1), "{reg}");
    assert_eq!(
        slots["maximum"].as_u64(),
        Some(u64::from(coordinator::pool::MAX_SLOTS)),
        "{reg}"
    );
    let url = &reg["properties"]["url"];
    assert_eq!(
        url["maxLength"].as_u64(),
        Some(coordinator::pool::MAX_URL_LEN as u64),
        "{reg}"
    );
    let pattern = url["pattern"].as_str().expect("a pattern");
    assert!(
        pattern.starts_with("^[Hh][Tt][Tt][Pp][Ss]?://"),
        "{pattern}"
    );
    admits(
        &doc,
        "WorkerRegistration",
        &json!({"url": "http://127.0.0.1:7001", "slots": 1024}),
    );
    let too_long = format!("http://{}", "a".repeat(coordinator::pool::MAX_URL_LEN));
    for r in [
        json!({"url": "http://127.0.0.1:7001", "slots": 1025}),
        json!({"url": too_long, "slots": 1}),
    ] {
        let err = check(&doc, reg, &r, "WorkerRegistration");
        assert!(err.is_err(), "{r}");
    }
}
