//! The worker service over real HTTP (issue 4): each test starts `worker::service::run` on
//! `127.0.0.1:0` in-process and talks to it with reqwest; the last tests run the `worker
//! serve` binary. Run in release: `cargo test --release -p worker --test service`.

use std::time::{Duration, Instant};

use physics::evaluation::{evaluate, evaluate_with_gradient_cancellable, PreparedExperiment};
use serde_json::{json, Value};
use tokio::sync::oneshot;
use worker::service::{self, ServiceConfig};
use worker::wire::EvaluationInput;

/// A running in-process worker.
struct TestServer {
    url: String,
    client: reqwest::Client,
    shutdown: Option<oneshot::Sender<()>>,
    handle: tokio::task::JoinHandle<std::io::Result<()>>,
}

async fn spawn(config: ServiceConfig) -> TestServer {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let url = format!("http://{}", listener.local_addr().expect("addr"));
    let (tx, rx) = oneshot::channel::<()>();
    let handle = tokio::spawn(service::run(listener, config, async {
        let _ = rx.await;
    }));
    let client = reqwest::Client::builder()
        .timeout(Duration::from_secs(300))
        .build()
        .expect("client");
    TestServer {
        url,
        client,
        shutdown: Some(tx),
        handle,
    }
}

impl TestServer {
    fn post(&self, path: &str) -> reqwest::RequestBuilder {
        self.client.post(format!("{}{path}", self.url))
    }

    fn get(&self, path: &str) -> reqwest::RequestBuilder {
        self.client.get(format!("{}{path}", self.url))
    }

    /// `POST /v1/evaluate` with a JSON value; status and parsed body.
    async fn evaluate(&self, body: &Value) -> (u16, Value) {
        self.evaluate_raw(serde_json::to_vec(body).expect("json"))
            .await
    }

    async fn evaluate_raw(&self, body: Vec<u8>) -> (u16, Value) {
        let r = self
            .post("/v1/evaluate")
            .header("content-type", "application/json")
            .body(body)
            .send()
            .await
            .expect("send");
        let status = r.status().as_u16();
        (status, r.json().await.expect("json body"))
    }

    async fn metrics(&self) -> String {
        self.get("/metrics")
            .send()
            .await
            .expect("metrics")
            .text()
            .await
            .expect("text")
    }

    async fn metric(&self, name: &str) -> f64 {
        metric(&self.metrics().await, name)
    }

    /// Waits until `n` evaluations hold a slot.
    async fn wait_in_flight(&self, n: f64) {
        let t = Instant::now();
        while self.metric("worker_evaluations_in_flight").await != n {
            assert!(t.elapsed() < Duration::from_secs(60), "never {n} in flight");
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }

    async fn stop(mut self) {
        if let Some(tx) = self.shutdown.take() {
            let _ = tx.send(());
        }
        self.handle.await.expect("join").expect("run");
    }
}

/// The value of an unlabelled sample, or of a sample whose name includes its labels.
fn metric(text: &str, name: &str) -> f64 {
    text.lines()
        .find_map(|l| l.strip_prefix(name)?.strip_prefix(' '))
        .unwrap_or_else(|| panic!("{name} missing in\n{text}"))
        .parse()
        .expect("number")
}

/// The tiny column of the issue: K = 2, N = 8, 128 particles.
fn tiny_experiment() -> Value {
    json!({"column": {"k": 2, "n": 8, "buffer": 1, "crystal": 2, "detector": 3}})
}

fn tiny() -> Value {
    json!({
        "experiment": tiny_experiment(),
        "densities": [1.0, 0.7],
        "bands": [
            {"omega": [0.0, 2.0], "mu_over_pi": [0.0, 1.0]},
            {"omega": [0.5, 4.0], "mu_over_pi": [0.2, 0.8]}
        ]
    })
}

/// A slower request (the default column, about a second): keeps a slot busy.
fn slow() -> Value {
    json!({"densities": [1.0, 0.4, 1.6, 1.0, 1.0, 1.0, 1.0, 0.7],
           "bands": [{"omega": [0.0, 2.0], "mu_over_pi": [0.6, 0.8]}]})
}

fn code(body: &Value) -> &str {
    body["error"]["code"].as_str().unwrap_or("<no code>")
}

fn message(body: &Value) -> &str {
    body["error"]["message"].as_str().unwrap_or("<no message>")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn http_result_is_bit_identical_to_the_library() {
    let request = tiny();
    let direct = tokio::task::spawn_blocking({
        let request = request.clone();
        move || {
            let wire: proto::EvaluationRequest = serde_json::from_value(request).expect("request");
            let input = EvaluationInput::try_from(&wire).expect("valid");
            let prep = PreparedExperiment::new(&input.experiment).expect("prepare");
            let ev = evaluate(&prep, &input.densities, &input.bands).expect("evaluate");
            (input, prep, ev)
        }
    })
    .await
    .expect("join");
    let (input, prep, ev) = direct;

    for threads in [1, 2] {
        let server = spawn(ServiceConfig {
            threads_per_slot: Some(threads),
            ..ServiceConfig::default()
        })
        .await;
        let (status, body) = server.evaluate(&request).await;
        assert_eq!(status, 200, "{body}");
        let r: proto::EvaluationResponse = serde_json::from_value(body).expect("response");
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(
            bits(&r.band_energy),
            bits(&ev.band_energy),
            "threads {threads}"
        );
        assert_eq!(r.band_energy.len(), 2);
        assert!(r.band_energy.iter().all(|e| *e > 0.0));
        assert_eq!(r.time_step.to_bits(), prep.plan.dt.to_bits());
        assert_eq!(r.steps, prep.plan.steps as u64);
        assert_eq!(r.particles, 128);
        assert_eq!(r.w_ref.to_bits(), prep.plan.w_ref.to_bits());
        assert_eq!(
            r.equilibrium_overlap.to_bits(),
            prep.column.overlap.to_bits()
        );
        assert_eq!(r.fingerprint, input.fingerprint);
        assert!(r.spectrum.is_none());
        server.stop().await;
    }
}

/// `"gradient": true` answers `band_gradient` (one row per band, one entry per crystal
/// layer) and `smooth`, the library's bits; every other field is the bits of the same
/// request without it, whose answer has neither key. The worker keeps prepared columns and
/// plans, never answers: whichever request came first, each gets what it asked for.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_gradient_request_answers_band_gradient_and_the_same_values() {
    let mut asked = tiny();
    asked["gradient"] = json!(true);
    let library = tokio::task::spawn_blocking({
        let request = asked.clone();
        move || {
            let wire: proto::EvaluationRequest = serde_json::from_value(request).expect("request");
            let input = EvaluationInput::try_from(&wire).expect("valid");
            let prep = PreparedExperiment::new(&input.experiment).expect("prepare");
            evaluate_with_gradient_cancellable(
                &prep,
                &input.densities,
                &input.bands,
                &physics::Cancel::new(),
            )
            .expect("evaluate")
        }
    })
    .await
    .expect("join");
    let want = library.gradient.expect("gradient");
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();

    let server = spawn(ServiceConfig::default()).await;
    // Without, with, without again: the cached column and plan serve all three.
    let (status, plain) = server.evaluate(&tiny()).await;
    assert_eq!(status, 200, "{plain}");
    assert!(plain.get("band_gradient").is_none() && plain.get("smooth").is_none());
    let (status, body) = server.evaluate(&asked).await;
    assert_eq!(status, 200, "{body}");
    let (status, again) = server.evaluate(&tiny()).await;
    assert_eq!(status, 200, "{again}");
    assert!(again.get("band_gradient").is_none(), "{again}");
    let text = server.metrics().await;
    assert_eq!(metric(&text, "worker_column_cache_hits_total"), 2.0);
    assert_eq!(metric(&text, "worker_simulations_total"), 3.0);

    let r: proto::EvaluationResponse = serde_json::from_value(body.clone()).expect("response");
    let rows = r.band_gradient.as_ref().expect("band_gradient");
    assert_eq!(rows.len(), 2, "one row per band");
    assert!(rows.iter().all(|row| row.len() == 2), "one entry per layer");
    assert!(rows.iter().flatten().all(|g| g.is_finite()));
    assert!(rows.iter().flatten().any(|g| *g != 0.0), "{rows:?}");
    for (got, want) in rows.iter().zip(&want.band_gradient) {
        assert_eq!(bits(got), bits(want));
    }
    assert_eq!(r.smooth, Some(want.smooth));
    assert_eq!(bits(&r.band_energy), bits(&library.band_energy));
    // The rest is the answer without gradient, bit for bit.
    let p: proto::EvaluationResponse = serde_json::from_value(plain).expect("response");
    assert_eq!(bits(&r.band_energy), bits(&p.band_energy));
    let mut stripped = r.clone();
    stripped.band_gradient = None;
    stripped.smooth = None;
    stripped.elapsed_s = p.elapsed_s;
    assert_eq!(stripped, p);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn spectrum_is_returned_when_asked() {
    let server = spawn(ServiceConfig::default()).await;
    let mut request = tiny();
    request["spectrum"] = json!(true);
    let (status, body) = server.evaluate(&request).await;
    assert_eq!(status, 200, "{body}");
    let r: proto::EvaluationResponse = serde_json::from_value(body).expect("response");
    let grid = r.spectrum.expect("spectrum");
    assert!(grid.is_consistent() && !grid.energy.is_empty());
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_inputs_get_their_status_and_code() {
    let server = spawn(ServiceConfig {
        max_body_bytes: 16 * 1024,
        ..ServiceConfig::default()
    })
    .await;
    let with = |f: &dyn Fn(&mut Value)| {
        let mut v = tiny();
        f(&mut v);
        serde_json::to_vec(&v).expect("json")
    };
    let cases: Vec<(&str, Vec<u8>, u16, &str, &str)> = vec![
        (
            "malformed JSON",
            br#"{"densities": [1.0, "#.to_vec(),
            400,
            "invalid_request",
            "densities: EOF while parsing",
        ),
        (
            "empty body",
            Vec::new(),
            400,
            "invalid_request",
            "body: EOF",
        ),
        (
            "not an object",
            b"[1.0, 0.7]".to_vec(),
            400,
            "invalid_request",
            "body: invalid type",
        ),
        (
            "trailing garbage",
            [with(&|_| {}), b" {}".to_vec()].concat(),
            400,
            "invalid_request",
            "body: trailing characters",
        ),
        (
            "wrong type",
            with(&|v| v["densities"] = json!("1.0, 0.7")),
            400,
            "invalid_request",
            "densities: invalid type",
        ),
        (
            "wrong element type",
            with(&|v| v["densities"] = json!([1.0, "0.7"])),
            400,
            "invalid_request",
            "densities[1]: invalid type",
        ),
        (
            "wrong nested type",
            with(&|v| v["experiment"]["column"]["k"] = json!(2.5)),
            400,
            "invalid_request",
            "experiment.column.k: invalid type",
        ),
        (
            "unknown top-level field",
            with(&|v| v["spectra"] = json!(true)),
            400,
            "invalid_request",
            "spectra: unknown field `spectra`",
        ),
        (
            "unknown nested field",
            with(&|v| v["experiment"]["column"]["K"] = json!(2)),
            400,
            "invalid_request",
            "experiment.column.K: unknown field `K`",
        ),
        (
            "unknown band field",
            with(&|v| v["bands"][0]["mu"] = json!([0, 1])),
            400,
            "invalid_request",
            "bands[0].mu: unknown field `mu`",
        ),
        (
            "missing densities",
            with(&|v| {
                v.as_object_mut().expect("object").remove("densities");
            }),
            400,
            "invalid_request",
            "body: missing field `densities`",
        ),
        (
            "wrong number of densities",
            with(&|v| v["densities"] = json!([1.0, 1.0, 1.0])),
            400,
            "invalid_request",
            "densities: must have one value per crystal cell layer (2), got 3",
        ),
        (
            "negative density",
            with(&|v| v["densities"] = json!([-1.0, 1.0])),
            400,
            "invalid_request",
            "densities[0]: must be finite and inside density_range",
        ),
        (
            "density outside the range",
            with(&|v| v["densities"] = json!([1.0, 1.7])),
            400,
            "invalid_request",
            "densities[1]: must be finite and inside density_range",
        ),
        (
            "infinite density (JSON has no NaN)",
            br#"{"densities": [1e999, 1.0]}"#.to_vec(),
            400,
            "invalid_request",
            "densities[0]: number out of range",
        ),
        (
            "NaN literal",
            br#"{"densities": [NaN, 1.0]}"#.to_vec(),
            400,
            "invalid_request",
            "densities[0]: expected value",
        ),
        (
            "invalid band",
            with(&|v| v["bands"][1]["omega"] = json!([3.0, 1.0])),
            400,
            "invalid_request",
            "bands[1].omega: must be [min, max)",
        ),
        (
            "invalid experiment",
            with(&|v| v["experiment"]["column"]["detector"] = json!(4)),
            400,
            "invalid_experiment",
            "column: buffer + crystal + detector must be n - 2",
        ),
        (
            "invalid material",
            with(&|v| v["experiment"]["material"] = json!({"poisson": 0.5})),
            400,
            "invalid_experiment",
            "material.poisson:",
        ),
        (
            "too large column",
            with(&|v| {
                v["experiment"]["column"] =
                    json!({"k": 30, "n": 50, "buffer": 2, "crystal": 2, "detector": 44})
            }),
            413,
            "too_large",
            "column.k: 4 K^2 N = 180000 particles, over this worker's cap of 100000 \
             (max_particles); column.k = 30 makes it 100 times what 3 (the default) would",
        ),
        (
            "body over the cap",
            with(&|v| {
                v["bands"] = json!(vec![
                    json!({"omega": [0.0, 2.0], "mu_over_pi": [0.0, 1.0]});
                    400
                ])
            }),
            413,
            "too_large",
            "body: request body over this worker's cap of 16384 bytes",
        ),
    ];
    let mut wrong = Vec::new();
    for (name, body, status, want_code, want_message) in cases {
        let (got, reply) = server.evaluate_raw(body).await;
        if got != status || code(&reply) != want_code || !message(&reply).starts_with(want_message)
        {
            wrong.push(format!("{name}: {got} {reply}"));
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
    // Nothing above reached a simulation.
    assert_eq!(server.metric("worker_simulations_total").await, 0.0);
    let text = server.metrics().await;
    assert_eq!(
        metric(&text, "worker_evaluations_total{outcome=\"too_large\"}"),
        2.0
    );
    assert_eq!(
        metric(&text, "worker_evaluations_total{outcome=\"invalid\"}"),
        19.0
    );

    // Routes and methods.
    let r = server.get("/v1/nope").send().await.expect("send");
    assert_eq!(r.status().as_u16(), 404);
    let body: Value = r.json().await.expect("json");
    assert_eq!(code(&body), "not_found");
    let r = server.get("/v1/evaluate").send().await.expect("send");
    assert_eq!(r.status().as_u16(), 405);
    let body: Value = r.json().await.expect("json");
    assert_eq!(code(&body), "invalid_request");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn steps_over_the_cap_get_413_before_simulating() {
    let server = spawn(ServiceConfig {
        max_steps: 10,
        ..ServiceConfig::default()
    })
    .await;
    let (status, body) = server.evaluate(&tiny()).await;
    assert_eq!(status, 413, "{body}");
    assert_eq!(code(&body), "too_large");
    // The tiny column is shorter than the default: no field is to blame but its length.
    assert!(
        message(&body).starts_with("column.n: the experiment needs at most "),
        "{body}"
    );
    assert!(
        message(&body).contains("over this worker's cap of 10 (max_steps)"),
        "{body}"
    );
    assert_eq!(server.metric("worker_simulations_total").await, 0.0);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_token_guards_v1_and_leaves_probes_open() {
    let server = spawn(ServiceConfig {
        token: Some("s3cret".into()),
        ..ServiceConfig::default()
    })
    .await;
    for (path, auth) in [
        ("/v1/evaluate", None),
        ("/v1/evaluate", Some("wrong")),
        ("/v1/evaluate", Some("s3cret-and-more")),
        ("/v1/info", None),
        ("/v1/info", Some("S3CRET")),
    ] {
        let mut req = if path == "/v1/info" {
            server.get(path)
        } else {
            server.post(path).json(&tiny())
        };
        if let Some(t) = auth {
            req = req.bearer_auth(t);
        }
        let r = req.send().await.expect("send");
        assert_eq!(r.status().as_u16(), 401, "{path} {auth:?}");
        assert_eq!(
            r.headers()
                .get("www-authenticate")
                .and_then(|v| v.to_str().ok()),
            Some("Bearer")
        );
        let body: Value = r.json().await.expect("json");
        assert_eq!(code(&body), "unauthorized", "{body}");
    }
    // A non-bearer scheme is no token either.
    let r = server
        .get("/v1/info")
        .header("authorization", "Basic czNjcmV0")
        .send()
        .await
        .expect("send");
    assert_eq!(r.status().as_u16(), 401);

    let r = server
        .post("/v1/evaluate")
        .bearer_auth("s3cret")
        .json(&tiny())
        .send()
        .await
        .expect("send");
    assert_eq!(r.status().as_u16(), 200);
    let r = server
        .get("/v1/info")
        .bearer_auth("s3cret")
        .send()
        .await
        .expect("send");
    assert_eq!(r.status().as_u16(), 200);
    let info: Value = r.json().await.expect("json");
    assert_eq!(info["auth"], json!(true));
    for open in ["/healthz", "/metrics"] {
        let r = server.get(open).send().await.expect("send");
        assert_eq!(r.status().as_u16(), 200, "{open}");
    }
    server.stop().await;
}

/// Issue 24: the coordinator presents `hex(HMAC-SHA256(token, url))` for the worker's URL,
/// never the token; the worker opens for the bearer derived for a URL it serves (the bound
/// address, `advertise_url`, `public_urls`) and for nothing derived for another URL.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_worker_opens_for_the_bearer_derived_for_its_own_urls_only() {
    use net::credential::derived_bearer;
    let server = spawn(ServiceConfig {
        token: Some("s3cret".into()),
        advertise_url: Some("http://worker.example:7001/".into()),
        public_urls: vec!["https://Proxy.example/pco/".into()],
        ..ServiceConfig::default()
    })
    .await;
    let status = |bearer: String| {
        let req = server.get("/v1/info").bearer_auth(bearer);
        async move { req.send().await.expect("send").status().as_u16() }
    };
    for url in [
        server.url.clone(),
        format!("{}/", server.url),
        "http://worker.example:7001".to_owned(),
        "https://proxy.example/pco".to_owned(),
    ] {
        assert_eq!(status(derived_bearer("s3cret", &url)).await, 200, "{url}");
    }
    // The raw token still opens it (operator tools; the coordinator never sends it).
    assert_eq!(status("s3cret".to_owned()).await, 200);
    let other = derived_bearer("s3cret", "http://169.254.169.254/latest");
    for (what, bearer) in [
        ("derived for another URL", other.clone()),
        (
            "derived for another port",
            derived_bearer("s3cret", "http://worker.example:7002"),
        ),
        (
            "derived for another path",
            derived_bearer("s3cret", "https://proxy.example/other"),
        ),
        (
            "another URL's bearer used as the token",
            derived_bearer(&other, &server.url),
        ),
        (
            "derived from another token",
            derived_bearer("s3cre", &server.url),
        ),
        (
            "another URL's bearer with the token appended",
            format!("{other}s3cret"),
        ),
    ] {
        assert_eq!(status(bearer).await, 401, "{what}");
    }
    server.stop().await;

    // On an unspecified address only the URLs named open it (and the raw token).
    let listener = tokio::net::TcpListener::bind("0.0.0.0:0")
        .await
        .expect("bind");
    let port = listener.local_addr().expect("addr").port();
    let named = format!("http://localhost:{port}");
    let (tx, rx) = oneshot::channel::<()>();
    let handle = tokio::spawn(service::run(
        listener,
        ServiceConfig {
            token: Some("s3cret".into()),
            public_urls: vec![named.clone()],
            ..ServiceConfig::default()
        },
        async {
            let _ = rx.await;
        },
    ));
    let client = reqwest::Client::new();
    for (bearer, want) in [
        (derived_bearer("s3cret", &named), 200),
        (
            derived_bearer("s3cret", &format!("http://0.0.0.0:{port}")),
            401,
        ),
        (
            derived_bearer("s3cret", &format!("http://127.0.0.1:{port}")),
            401,
        ),
    ] {
        let r = client
            .get(format!("http://127.0.0.1:{port}/v1/info"))
            .bearer_auth(bearer)
            .send()
            .await
            .expect("send");
        assert_eq!(r.status().as_u16(), want);
    }
    let _ = tx.send(());
    let _ = handle.await;
}

/// The keys of a JSON object.
fn keys(v: &Value) -> std::collections::BTreeSet<String> {
    v.as_object()
        .map(|o| o.keys().cloned().collect())
        .unwrap_or_default()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_openapi_document_tells_the_truth() {
    let server = spawn(ServiceConfig {
        token: Some("s3cret".into()),
        ..ServiceConfig::default()
    })
    .await;
    // Open, like the probes.
    let r = server.get("/openapi.json").send().await.expect("send");
    assert_eq!(r.status().as_u16(), 200);
    let doc: Value = r.json().await.expect("json");
    let paths = doc["paths"].as_object().expect("paths");
    let documented: std::collections::BTreeSet<(String, String)> = paths
        .iter()
        .flat_map(|(p, item)| keys(item).into_iter().map(move |m| (p.clone(), m)))
        .collect();
    let served = [
        ("/v1/evaluate", "post"),
        ("/v1/info", "get"),
        ("/healthz", "get"),
        ("/metrics", "get"),
        ("/openapi.json", "get"),
    ];
    let want: std::collections::BTreeSet<(String, String)> = served
        .iter()
        .map(|(p, m)| ((*p).to_owned(), (*m).to_owned()))
        .collect();
    assert_eq!(documented, want);
    for (path, method) in served {
        let op = &doc["paths"][path][method];
        // Every operation answers its unlisted rejections with the error body.
        assert_eq!(
            op["responses"]["default"]["content"]["application/json"]["schema"]["$ref"],
            json!("#/components/schemas/ErrorBody"),
            "{method} {path}"
        );
        // The token exactly where the router asks for it; the server agrees.
        let guarded = path.starts_with("/v1/");
        assert_eq!(op["security"].is_array(), guarded, "{method} {path}");
        let unauthenticated = if method == "post" {
            server.post(path).json(&tiny())
        } else {
            server.get(path)
        };
        let status = unauthenticated
            .send()
            .await
            .expect("send")
            .status()
            .as_u16();
        assert_eq!(status == 401, guarded, "{method} {path}: {status}");
        if guarded {
            assert!(op["responses"]["401"].is_object(), "{method} {path}");
        }
    }
    // The request: only `densities` required, no unknown field, bands of two-element
    // ranges; the response schema has exactly the fields a real answer carries.
    let schemas = &doc["components"]["schemas"];
    let request = &schemas["EvaluationRequest"];
    assert_eq!(request["required"], json!(["densities"]), "{request}");
    assert_eq!(request["additionalProperties"], json!(false), "{request}");
    let band = &schemas["Band"]["properties"]["omega"];
    assert_eq!(
        (band["minItems"].clone(), band["maxItems"].clone()),
        (json!(2), json!(2))
    );
    assert_eq!(
        request["properties"]["gradient"]["type"],
        json!("boolean"),
        "{request}"
    );
    // Asked for everything, an answer carries every documented field; without the
    // gradient, all but band_gradient and smooth, which are not required.
    let mut everything = tiny();
    everything["gradient"] = json!(true);
    everything["spectrum"] = json!(true);
    let r = server
        .post("/v1/evaluate")
        .bearer_auth("s3cret")
        .json(&everything)
        .send()
        .await
        .expect("send");
    assert_eq!(r.status().as_u16(), 200);
    let answer: Value = r.json().await.expect("json");
    let response = &schemas["EvaluationResponse"];
    assert_eq!(keys(&response["properties"]), keys(&answer));
    let required: std::collections::BTreeSet<String> = response["required"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|v| v.as_str().map(str::to_owned))
        .collect();
    assert!(
        !required.contains("band_gradient") && !required.contains("smooth"),
        "{response}"
    );
    let r = server
        .post("/v1/evaluate")
        .bearer_auth("s3cret")
        .json(&tiny())
        .send()
        .await
        .expect("send");
    assert_eq!(r.status().as_u16(), 200);
    let plain: Value = r.json().await.expect("json");
    let mut documented = keys(&response["properties"]);
    documented.remove("band_gradient");
    documented.remove("smooth");
    assert_eq!(documented, keys(&plain));
    let r = server
        .get("/v1/info")
        .bearer_auth("s3cret")
        .send()
        .await
        .expect("send");
    let info: Value = r.json().await.expect("json");
    let info_schema = &doc["paths"]["/v1/info"]["get"]["responses"]["200"]["content"]
        ["application/json"]["schema"];
    let name = info_schema["$ref"]
        .as_str()
        .and_then(|r| r.rsplit('/').next())
        .expect("a $ref");
    let info_doc = &schemas[name];
    // `info` is flattened: its fields sit beside the others, in an allOf.
    let mut documented_info = keys(&info_doc["properties"]);
    for part in info_doc["allOf"].as_array().into_iter().flatten() {
        documented_info.extend(keys(&part["properties"]));
        if let Some(r) = part["$ref"].as_str().and_then(|r| r.rsplit('/').next()) {
            documented_info.extend(keys(&schemas[r]["properties"]));
        }
    }
    assert_eq!(documented_info, keys(&info), "{info_doc}");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn info_and_health() {
    let server = spawn(ServiceConfig {
        slots: 2,
        threads_per_slot: Some(1),
        ..ServiceConfig::default()
    })
    .await;
    let r = server.get("/healthz").send().await.expect("send");
    assert_eq!(r.status().as_u16(), 200);
    let v: Value = server
        .get("/v1/info")
        .send()
        .await
        .expect("send")
        .json()
        .await
        .expect("json");
    let info: proto::WorkerInfo = serde_json::from_value(v.clone()).expect("WorkerInfo");
    assert_eq!(info.slots, 2);
    assert_eq!(info.version, env!("CARGO_PKG_VERSION"));
    assert!(info.cores >= 1);
    assert_eq!(v["fingerprint_version"], json!(proto::FINGERPRINT_VERSION));
    assert_eq!(v["threads_per_slot"], json!(1));
    assert_eq!(v["auth"], json!(false));
    assert_eq!(v["max_eval_s"], json!(600.0));
    assert_eq!(v["max_work"], json!(10_000_000_000u64));
    assert_eq!(v["max_memory_bytes"], json!(2u64 << 30));
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn beyond_its_slots_a_worker_answers_503_at_once() {
    let server = spawn(ServiceConfig {
        slots: 1,
        ..ServiceConfig::default()
    })
    .await;
    let first = {
        let client = server.client.clone();
        let url = format!("{}/v1/evaluate", server.url);
        tokio::spawn(async move {
            let r = client.post(url).json(&slow()).send().await.expect("send");
            r.status().as_u16()
        })
    };
    server.wait_in_flight(1.0).await;
    let t = Instant::now();
    let r = server
        .post("/v1/evaluate")
        .json(&tiny())
        .send()
        .await
        .expect("send");
    assert!(
        t.elapsed() < Duration::from_secs(1),
        "503 was not immediate"
    );
    assert_eq!(r.status().as_u16(), 503);
    assert_eq!(
        r.headers().get("retry-after").and_then(|v| v.to_str().ok()),
        Some("1")
    );
    let body: Value = r.json().await.expect("json");
    assert_eq!(code(&body), "unavailable");
    // A bad request still gets its 4xx while the slot is busy.
    let (status, _) = server.evaluate(&json!({"densities": "x"})).await;
    assert_eq!(status, 400);

    assert_eq!(first.await.expect("join"), 200);
    // The slot is free again.
    let (status, body) = server.evaluate(&tiny()).await;
    assert_eq!(status, 200, "{body}");
    let text = server.metrics().await;
    assert_eq!(
        metric(&text, "worker_evaluations_total{outcome=\"busy\"}"),
        1.0
    );
    assert_eq!(
        metric(&text, "worker_evaluations_total{outcome=\"ok\"}"),
        2.0
    );
    assert_eq!(metric(&text, "worker_simulations_total"), 2.0);
    assert_eq!(metric(&text, "worker_evaluations_in_flight"), 0.0);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_lets_an_in_flight_evaluation_finish() {
    let mut server = spawn(ServiceConfig::default()).await;
    let first = {
        let client = server.client.clone();
        let url = format!("{}/v1/evaluate", server.url);
        tokio::spawn(async move {
            let r = client.post(url).json(&slow()).send().await.expect("send");
            let status = r.status().as_u16();
            let body: Value = r.json().await.expect("json");
            (status, body)
        })
    };
    server.wait_in_flight(1.0).await;
    let _ = server.shutdown.take().expect("sender").send(());
    let (status, body) = first.await.expect("join");
    assert_eq!(status, 200, "{body}");
    assert_eq!(body["band_energy"].as_array().map(Vec::len), Some(1));
    tokio::time::timeout(Duration::from_secs(30), &mut server.handle)
        .await
        .expect("run returns after draining")
        .expect("join")
        .expect("run ok");
    // The listener is closed.
    let fresh = reqwest::Client::new();
    assert!(fresh
        .get(format!("{}/healthz", server.url))
        .send()
        .await
        .is_err());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_timeout_bounds_the_drain() {
    let mut server = spawn(ServiceConfig {
        shutdown_timeout: Duration::from_millis(50),
        ..ServiceConfig::default()
    })
    .await;
    let client = server.client.clone();
    let url = format!("{}/v1/evaluate", server.url);
    let first = tokio::spawn(async move { client.post(url).json(&slow()).send().await });
    server.wait_in_flight(1.0).await;
    let t = Instant::now();
    let _ = server.shutdown.take().expect("sender").send(());
    tokio::time::timeout(Duration::from_secs(30), &mut server.handle)
        .await
        .expect("run returns")
        .expect("join")
        .expect("run ok");
    assert!(t.elapsed() < Duration::from_secs(5), "{:?}", t.elapsed());
    first.abort();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_second_request_on_a_column_hits_the_cache() {
    let server = spawn(ServiceConfig::default()).await;
    let (status, a) = server.evaluate(&tiny()).await;
    assert_eq!(status, 200, "{a}");
    let text = server.metrics().await;
    assert_eq!(metric(&text, "worker_column_cache_misses_total"), 1.0);
    assert_eq!(metric(&text, "worker_column_cache_hits_total"), 0.0);
    assert_eq!(metric(&text, "worker_column_cache_entries"), 1.0);
    assert!(metric(&text, "worker_column_cache_bytes") > 0.0);

    // Other densities, same column and experiment: column and plan are reused.
    let mut second = tiny();
    second["densities"] = json!([0.4, 1.6]);
    let (status, b) = server.evaluate(&second).await;
    assert_eq!(status, 200, "{b}");
    assert_ne!(a["band_energy"], b["band_energy"]);
    let text = server.metrics().await;
    assert_eq!(metric(&text, "worker_column_cache_misses_total"), 1.0);
    assert_eq!(metric(&text, "worker_column_cache_hits_total"), 1.0);
    assert_eq!(metric(&text, "worker_plan_cache_hits_total"), 1.0);
    assert_eq!(metric(&text, "worker_plan_cache_misses_total"), 1.0);

    // Another pulse on the same column: the column is reused, the plan is new.
    let mut third = tiny();
    third["experiment"]["pulse"] = json!({"frequency_ratio": 0.3});
    let (status, c) = server.evaluate(&third).await;
    assert_eq!(status, 200, "{c}");
    assert_ne!(c["fingerprint"], a["fingerprint"]);
    let text = server.metrics().await;
    assert_eq!(metric(&text, "worker_column_cache_misses_total"), 1.0);
    assert_eq!(metric(&text, "worker_column_cache_hits_total"), 2.0);
    assert_eq!(metric(&text, "worker_plan_cache_misses_total"), 2.0);
    assert_eq!(metric(&text, "worker_simulations_total"), 3.0);
    assert_eq!(
        metric(&text, "worker_evaluation_duration_seconds_count"),
        3.0
    );

    // The same request again gives the same bits from the cached preparation.
    let (status, again) = server.evaluate(&tiny()).await;
    assert_eq!(status, 200);
    assert_eq!(again["band_energy"], a["band_energy"]);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn concurrent_requests_prepare_a_column_once() {
    let server = spawn(ServiceConfig {
        slots: 2,
        threads_per_slot: Some(1),
        ..ServiceConfig::default()
    })
    .await;
    // A column no other request here uses: the default one, at another stress.
    let request = |d: f64| {
        json!({"experiment": {"confining_stress": 2.0e5},
               "densities": [d, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]})
    };
    let (ra, rb) = (request(0.5), request(1.5));
    let (a, b) = tokio::join!(server.evaluate(&ra), server.evaluate(&rb));
    assert_eq!(a.0, 200, "{}", a.1);
    assert_eq!(b.0, 200, "{}", b.1);
    let text = server.metrics().await;
    assert_eq!(metric(&text, "worker_column_cache_misses_total"), 1.0);
    assert_eq!(metric(&text, "worker_column_cache_hits_total"), 1.0);
    assert_eq!(metric(&text, "worker_simulations_total"), 2.0);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn registers_with_a_coordinator_and_repeats_it() {
    use std::sync::{Arc, Mutex};

    // A stand-in coordinator that records every registration.
    let seen: Arc<Mutex<Vec<proto::WorkerRegistration>>> = Arc::default();
    let app = axum::Router::new().route(
        "/v1/workers",
        axum::routing::post({
            let seen = seen.clone();
            move |axum::Json(r): axum::Json<proto::WorkerRegistration>| async move {
                seen.lock().expect("lock").push(r);
                axum::http::StatusCode::OK
            }
        }),
    );
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let coordinator = format!("http://{}", listener.local_addr().expect("addr"));
    let fake = tokio::spawn(async move { axum::serve(listener, app).await });

    let server = spawn(ServiceConfig {
        slots: 3,
        threads_per_slot: Some(1),
        coordinator: Some(format!("{coordinator}/")),
        heartbeat: Duration::from_millis(50),
        ..ServiceConfig::default()
    })
    .await;
    let t = Instant::now();
    while seen.lock().expect("lock").len() < 3 {
        assert!(t.elapsed() < Duration::from_secs(30), "no heartbeats");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    for r in seen.lock().expect("lock").iter() {
        assert_eq!(r.url, server.url);
        assert_eq!(r.slots, 3);
    }

    // An advertised URL replaces the bound one; an unreachable coordinator is not fatal.
    let lonely = spawn(ServiceConfig {
        coordinator: Some("http://127.0.0.1:9".into()),
        advertise_url: Some("http://worker.example:7001".into()),
        heartbeat: Duration::from_millis(50),
        ..ServiceConfig::default()
    })
    .await;
    tokio::time::sleep(Duration::from_millis(200)).await;
    let r = lonely.get("/healthz").send().await.expect("send");
    assert_eq!(r.status().as_u16(), 200);
    lonely.stop().await;

    // Heartbeats stop with the server.
    server.stop().await;
    // (A beat sent just before the stop may still be landing.)
    tokio::time::sleep(Duration::from_millis(50)).await;
    let n = seen.lock().expect("lock").len();
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert_eq!(seen.lock().expect("lock").len(), n);
    fake.abort();
}

/// A request that runs for about a minute on the development machine, within every default
/// cap: the reduced cell of a 1,000-cell column (61,500 steps of 12,000 contacts).
fn long() -> Value {
    json!({"experiment": {"column": {"n": 1000, "detector": 988}},
           "densities": [1.0, 0.4, 1.6, 1.0, 1.0, 1.0, 1.0, 0.7],
           "bands": [{"omega": [0.0, 2.0], "mu_over_pi": [0.0, 0.2]}]})
}

/// A request whose pulse runs for seconds after a preparation of about 0.1 s: the default
/// column at a 200 times smaller time step (688,000 steps of 600 contacts).
fn long_pulse() -> Value {
    json!({"experiment": {"time_step_safety": 0.0005},
           "densities": [1.0, 0.4, 1.6, 1.0, 1.0, 1.0, 1.0, 0.7],
           "bands": [{"omega": [0.0, 2.0], "mu_over_pi": [0.0, 0.2]}]})
}

/// Polls the in-flight gauge every 5 ms until no evaluation holds a slot; when that was.
async fn wait_slot_free(server: &TestServer) -> Instant {
    let t = Instant::now();
    loop {
        if server.metric("worker_evaluations_in_flight").await == 0.0 {
            return Instant::now();
        }
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "the slot never came free"
        );
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn physics_outside_the_model_gets_400_naming_the_field_before_any_work() {
    let server = spawn(ServiceConfig::default()).await;
    let with = |experiment: Value| {
        let mut v = slow();
        v["experiment"] = experiment;
        v
    };
    for (experiment, field) in [
        // Each of these ran for minutes or failed with a 500 before.
        (json!({"confining_stress": 1e-300}), "confining_stress"),
        (json!({"confining_stress": 1e-20}), "confining_stress"),
        (json!({"confining_stress": 1e-5}), "confining_stress"),
        (json!({"confining_stress": 1e300}), "confining_stress"),
        (json!({"material": {"young": 1e300}}), "material.young"),
        (json!({"material": {"young": 1e-300}}), "material.young"),
        (json!({"material": {"radius": 1e300}}), "material.radius"),
        (json!({"density_range": [1e-300, 1.6]}), "density_range[0]"),
        (
            json!({"pulse": {"amplitude_ratio": 1e-300}}),
            "pulse.amplitude_ratio",
        ),
    ] {
        let t = Instant::now();
        let (status, body) = server.evaluate(&with(experiment.clone())).await;
        let took = t.elapsed();
        assert_eq!(status, 400, "{experiment}: {body}");
        assert_eq!(code(&body), "invalid_experiment", "{body}");
        assert!(
            message(&body).starts_with(&format!("{field}: ")),
            "{experiment}: {body}"
        );
        assert!(took < Duration::from_secs(2), "{experiment}: {took:?}");
        println!(
            "{experiment} -> 400 in {:.1} ms: {}",
            took.as_secs_f64() * 1e3,
            message(&body)
        );
    }
    let text = server.metrics().await;
    assert_eq!(metric(&text, "worker_simulations_total"), 0.0);
    assert_eq!(metric(&text, "worker_column_cache_misses_total"), 0.0);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sizes_that_would_wrap_are_refused_naming_column_k() {
    let server = spawn(ServiceConfig::default()).await;
    for (k, lateral, status, want) in [
        // 4 K^2 = 2^64: the particle count wrapped to 0 (and passed a cap of 4 K^2 N).
        (
            2_147_483_648u64,
            "reduced",
            400,
            "column.k: 4 K^2 N spheres must fit 64 bits",
        ),
        (
            4_294_967_295,
            "reduced",
            400,
            "column.k: 4 K^2 N spheres must fit 64 bits",
        ),
        // Fits 64 bits, not the simulation's 32-bit indices.
        (
            10_000,
            "full",
            400,
            "column.k: the full lateral cell would simulate",
        ),
        // Fits both: the particle cap.
        (
            10_000,
            "reduced",
            413,
            "column.k: 4 K^2 N = 20000000000 particles",
        ),
    ] {
        let mut v = slow();
        v["experiment"] = json!({"column": {"k": k}, "lateral": lateral});
        let (got, body) = server.evaluate(&v).await;
        assert_eq!(got, status, "{k} {lateral}: {body}");
        assert!(message(&body).starts_with(want), "{k} {lateral}: {body}");
    }
    assert_eq!(server.metric("worker_simulations_total").await, 0.0);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn work_over_the_caps_gets_413_naming_the_field_that_made_it_large() {
    let server = spawn(ServiceConfig::default()).await;
    let base = |experiment: Value| {
        let mut v = slow();
        v["experiment"] = experiment;
        v
    };
    for (experiment, field, cap) in [
        // A long column: the work grows as N^2 (hours on one core).
        (
            json!({"column": {"k": 2, "n": 6000, "detector": 5988}}),
            "column.n",
            "(max_work)",
        ),
        // The recording and its spectrum as N^2 too: the full window of a long column.
        (
            json!({"column": {"k": 2, "n": 6000, "detector": 5988}, "window": "full",
                   "time_step_safety": 1.0}),
            "column.n",
            "(max_memory_bytes)",
        ),
        (
            json!({"pulse": {"frequency_ratio": 1e-6}}),
            "pulse.frequency_ratio",
            "(max_steps)",
        ),
        (
            json!({"time_step_safety": 1e-9}),
            "time_step_safety",
            "(max_steps)",
        ),
        (
            json!({"material": {"rolling_stiffness": 1e300}}),
            "material.rolling_stiffness",
            "(max_steps)",
        ),
        (
            json!({"density_range": [0.001, 1.6], "time_step_safety": 0.001}),
            "time_step_safety",
            "(max_steps)",
        ),
        // The full lateral cell of a wide column, 128 times the work of the reduced one.
        (
            json!({"lateral": "full", "column": {"k": 8, "n": 390, "detector": 378}}),
            "lateral",
            "(max_work)",
        ),
    ] {
        let t = Instant::now();
        let (status, body) = server.evaluate(&base(experiment.clone())).await;
        let took = t.elapsed();
        assert_eq!(status, 413, "{experiment}: {body}");
        assert_eq!(code(&body), "too_large", "{body}");
        assert!(
            message(&body).starts_with(&format!("{field}: ")),
            "{experiment}: {body}"
        );
        assert!(message(&body).contains(cap), "{experiment}: {body}");
        assert!(took < Duration::from_secs(2), "{experiment}: {took:?}");
        println!(
            "{experiment} -> 413 in {:.1} ms: {}",
            took.as_secs_f64() * 1e3,
            message(&body)
        );
    }
    // Refused before taking a slot: nothing was prepared or simulated.
    let text = server.metrics().await;
    assert_eq!(metric(&text, "worker_simulations_total"), 0.0);
    assert_eq!(metric(&text, "worker_column_cache_misses_total"), 0.0);
    assert_eq!(
        metric(&text, "worker_evaluations_total{outcome=\"too_large\"}"),
        7.0
    );
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_deadline_stops_an_evaluation_and_frees_its_slot() {
    let max_eval = Duration::from_secs(1);
    let server = spawn(ServiceConfig {
        slots: 1,
        max_eval,
        ..ServiceConfig::default()
    })
    .await;
    // Stopped in the pulse (prepared in ~0.1 s), then in a preparation (of 2,000 spheres).
    for (request, phase) in [
        (long_pulse(), Some("pulse stopped at sample ")),
        (long(), None),
    ] {
        let sent = Instant::now();
        let (status, body) = server.evaluate(&request).await;
        let answered = Instant::now();
        // The deadline runs from the slot's taking, a few ms after sending: measuring from
        // the sending overstates the latency by those.
        let deadline = sent + max_eval;
        assert_eq!(status, 504, "{body}");
        assert_eq!(code(&body), "deadline_exceeded", "{body}");
        assert!(
            message(&body).starts_with(
                "evaluation: stopped at this worker's limit of 1 s per evaluation (max_eval_s); "
            ),
            "{body}"
        );
        if let Some(phase) = phase {
            assert!(message(&body).contains(phase), "{body}");
        }
        let free = wait_slot_free(&server).await;
        let answer_after = answered.saturating_duration_since(deadline);
        let free_after = free.saturating_duration_since(deadline);
        println!(
            "deadline: answered {:.0} ms and slot seen free {:.0} ms after the deadline ({})",
            answer_after.as_secs_f64() * 1e3,
            free_after.as_secs_f64() * 1e3,
            message(&body)
        );
        assert!(free_after < Duration::from_secs(3), "{free_after:?}");
        // The one slot takes the next request at once.
        let (status, body) = server.evaluate(&tiny()).await;
        assert_eq!(status, 200, "{body}");
    }
    let text = server.metrics().await;
    assert_eq!(
        metric(
            &text,
            "worker_evaluations_total{outcome=\"deadline_exceeded\"}"
        ),
        2.0
    );
    assert_eq!(
        metric(&text, "worker_evaluations_total{outcome=\"ok\"}"),
        2.0
    );
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_goes_away_frees_its_slot() {
    let server = spawn(ServiceConfig {
        slots: 1,
        ..ServiceConfig::default()
    })
    .await;
    for (n, request) in [(1.0, long_pulse()), (2.0, long())] {
        let impatient = reqwest::Client::builder()
            .timeout(Duration::from_secs(1))
            .build()
            .expect("client");
        let r = impatient
            .post(format!("{}/v1/evaluate", server.url))
            .json(&request)
            .send()
            .await;
        let gone = Instant::now();
        let e = r.expect_err("the client gives up first");
        assert!(e.is_timeout(), "{e}");
        drop(impatient);
        let free = wait_slot_free(&server).await;
        let after = free.saturating_duration_since(gone);
        println!(
            "disconnect: slot seen free {:.0} ms after the client went away ({})",
            after.as_secs_f64() * 1e3,
            request["experiment"]
        );
        assert!(after < Duration::from_secs(3), "{after:?}");
        let (status, body) = server.evaluate(&tiny()).await;
        assert_eq!(status, 200, "{body}");
        assert_eq!(
            server
                .metric("worker_evaluations_total{outcome=\"cancelled\"}")
                .await,
            n
        );
    }
    server.stop().await;
}

#[test]
fn serve_refuses_a_public_address_without_a_token() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_worker"))
        .args(["serve", "--listen", "0.0.0.0:0"])
        .env_remove("PCO_WORKER_TOKEN")
        .output()
        .expect("run worker");
    assert!(!out.status.success());
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("refusing to listen on non-loopback address 0.0.0.0:0 without a token"),
        "{stderr}"
    );
    assert!(out.stdout.is_empty());
}

#[cfg(unix)]
#[test]
fn serve_prints_its_address_serves_and_exits_0_on_sigterm() {
    use std::io::{BufRead, BufReader};
    use std::process::{Command, Stdio};

    let mut child = Command::new(env!("CARGO_BIN_EXE_worker"))
        .args([
            "serve",
            "--listen",
            "127.0.0.1:0",
            "--slots",
            "1",
            "--max-eval-s",
            "30",
            "--max-work",
            "1000000000",
            "--max-memory-mb",
            "512",
        ])
        .env("PCO_WORKER_TOKEN", "tok")
        .env("RUST_LOG", "warn")
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn worker");
    let mut line = String::new();
    BufReader::new(child.stdout.take().expect("stdout"))
        .read_line(&mut line)
        .expect("read");
    let url = line
        .trim()
        .strip_prefix("listening on ")
        .unwrap_or_else(|| panic!("first line {line:?}"))
        .to_owned();
    assert!(url.starts_with("http://127.0.0.1:"), "{url}");

    let rt = tokio::runtime::Runtime::new().expect("runtime");
    rt.block_on(async {
        let client = reqwest::Client::new();
        let r = client
            .get(format!("{url}/v1/info"))
            .send()
            .await
            .expect("info");
        assert_eq!(r.status().as_u16(), 401);
        let r = client
            .post(format!("{url}/v1/evaluate"))
            .bearer_auth("tok")
            .json(&tiny())
            .send()
            .await
            .expect("evaluate");
        assert_eq!(r.status().as_u16(), 200);
    });

    let kill = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .expect("kill");
    assert!(kill.success());
    let t = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().expect("wait") {
            break s;
        }
        assert!(t.elapsed() < Duration::from_secs(30), "did not exit");
        std::thread::sleep(Duration::from_millis(20));
    };
    assert_eq!(status.code(), Some(0));
}

/// The gradient's work is charged before any work: an evaluation within `max_work` as a
/// value but not with its reverse passes gets 413 naming the cap; the value still runs.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_gradient_over_the_work_cap_gets_413_where_the_value_fits() {
    let value = physics::cost::Cost::estimate(&physics::Experiment::default())
        .expect("estimate")
        .work;
    let server = spawn(ServiceConfig {
        max_work: (value * 1.5) as u64,
        ..ServiceConfig::default()
    })
    .await;
    let (status, body) = server.evaluate(&slow()).await;
    assert_eq!(status, 200, "{body}");
    let mut with = slow();
    with["gradient"] = json!(true);
    let (status, body) = server.evaluate(&with).await;
    assert_eq!(status, 413, "{body}");
    assert_eq!(code(&body), "too_large", "{body}");
    assert!(message(&body).contains("(max_work)"), "{body}");
    server.stop().await;
}
