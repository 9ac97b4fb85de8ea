//! Bad input over HTTP to both binaries: each gets its 4xx and error code, and nothing is
//! stored (coordinator: job and evaluation counts over REST; worker: no simulation run).

#![allow(clippy::unwrap_used)]

use std::time::Duration;

use e2e::{coordinator, post_expect_continue, worker, Api};
use serde_json::json;

const TOKEN: &str = "api-secret";

fn tiny_text() -> &'static str {
    r#""experiment": {"column": {"k": 2, "n": 8, "buffer": 1, "crystal": 2, "detector": 3}}"#
}

fn band_text() -> &'static str {
    r#""band": {"omega": [0, 2], "mu_over_pi": [0.2, 0.4]}"#
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_jobs_get_4xx_and_leave_the_database_unchanged() {
    let dir = tempfile::tempdir().unwrap();
    let w = worker(1, &[]);
    let c = coordinator(
        &dir.path().join("c.db"),
        &["--worker", &w.url],
        &[("PCO_TOKEN", TOKEN)],
    );
    let api = c.api.clone().with_token(TOKEN);
    // One good job first, so that "unchanged" is about non-empty tables.
    let id = api.create_job(&e2e::job("good", e2e::tiny(), 10)).await;
    let done = api.wait_done(&id, Duration::from_secs(60)).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let before = api.row_counts().await;
    assert!(before.0 == 1 && before.1 >= 1, "{before:?}");
    let sims = w.api.simulations().await;

    let (e, b) = (tiny_text(), band_text());
    let huge_x0 = format!(
        "{{{e}, {b}, \"optimizer\": {{\"x0\": [{}]}}}}",
        vec!["1.0"; 1_000_000].join(",")
    );
    let cases: Vec<(String, u16, &str, &str)> = vec![
        ("{".into(), 400, "invalid_request", "body"),
        ("not json at all".into(), 400, "invalid_request", "body"),
        ("[1, 2]".into(), 400, "invalid_request", "body"),
        (format!("{{{e}, \"band\": 7}}"), 400, "invalid_request", "band"),
        (
            format!("{{{e}, {b}, \"optimizer\": {{\"xtol\": \"small\"}}}}"),
            400,
            "invalid_request",
            "optimizer.xtol",
        ),
        (
            format!("{{{e}, {b}, \"name\": 42}}"),
            400,
            "invalid_request",
            "name",
        ),
        (
            format!("{{{e}, {b}, \"optimizer\": {{\"x0\": [\"a\", 1]}}}}"),
            400,
            "invalid_request",
            "optimizer.x0",
        ),
        (
            format!("{{{e}, {b}, \"optimizer\": {{\"x0\": [NaN, 1]}}}}"),
            400,
            "invalid_request",
            "optimizer.x0",
        ),
        (
            format!("{{{e}, {b}, \"optimizer\": {{\"x0\": [1e999, 1]}}}}"),
            400,
            "invalid_request",
            "optimizer.x0",
        ),
        (
            format!("{{{e}, {b}, \"optimizer\": {{\"x0\": [1, 2, 3]}}}}"),
            400,
            "invalid_request",
            "optimizer.x0",
        ),
        (huge_x0, 413, "too_large", ""),
        (
            format!("{{{e}, {b}, \"optimizer\": {{\"method\": \"annealing\"}}}}"),
            400,
            "invalid_request",
            "optimizer.method",
        ),
        (
            format!("{{{e}, {b}, \"optimizer\": {{\"method\": \"global\", \"polish\": 0}}}}"),
            400,
            "invalid_request",
            "optimizer.polish",
        ),
        (
            format!("{{{e}, {b}, \"optimizer\": {{\"method\": \"global\", \"screen_budget\": 1}}}}"),
            400,
            "invalid_request",
            "optimizer.screen_budget",
        ),
        (
            format!("{{{e}, {b}, \"optimizer\": {{\"method\": \"global\", \"sceen_budget\": 64}}}}"),
            400,
            "invalid_request",
            "unknown field `sceen_budget`",
        ),
        (
            format!("{{{e}, {b}, \"optimizer\": {{\"starts\": [[1.0, 2.0], [1.0]]}}}}"),
            400,
            "invalid_request",
            "optimizer.starts[1]",
        ),
        (
            format!("{{{e}, {b}, \"optimizer\": {{\"starts\": [[1.0, 1e999]]}}}}"),
            400,
            "invalid_request",
            "optimizer.starts",
        ),
        (
            format!("{{{e}, {b}, \"optimizer\": {{\"starts\": 0}}}}"),
            400,
            "invalid_request",
            "optimizer.starts",
        ),
        (
            format!("{{{e}, {b}, \"typo\": 1}}"),
            400,
            "invalid_request",
            "unknown field `typo`",
        ),
        (
            format!("{{{b}, \"experiment\": {{\"lateral\": \"primitive\"}}}}"),
            400,
            "invalid_experiment",
            "experiment.lateral",
        ),
        (
            format!("{{{e}, \"band\": {{\"omega\": [0, 2], \"mu_over_pi\": [0.2, 0.4], \"x\": 1}}}}"),
            400,
            "invalid_request",
            "unknown field `x`",
        ),
        (
            format!("{{{b}, \"experiment\": {{\"column\": {{\"k\": 2, \"n\": 8, \"buffer\": 1, \"crystal\": 2, \"detector\": 3, \"extra\": 1}}}}}}"),
            400,
            "invalid_experiment",
            "extra",
        ),
        (
            format!("{{{b}, \"experiment\": {{\"column\": {{\"k\": 2, \"n\": 8, \"buffer\": 1, \"crystal\": 2, \"detector\": 9}}}}}}"),
            400,
            "invalid_experiment",
            "column",
        ),
        (
            format!("{{{b}, \"experiment\": {{\"column\": {{\"k\": -3, \"n\": 8, \"buffer\": 1, \"crystal\": 2, \"detector\": 3}}}}}}"),
            400,
            "invalid_experiment",
            "column.k",
        ),
        (
            format!("{{{b}, {e}, \"experiment\": {{\"density_range\": [-1.0, 1.6]}}}}"),
            400,
            "invalid_request",
            "experiment",
        ),
        (
            format!("{{{b}, \"experiment\": {{\"density_range\": [-1.0, 1.6]}}}}"),
            400,
            "invalid_experiment",
            "density_range",
        ),
    ];
    for (body, status, code, needle) in &cases {
        let short: String = body.chars().take(160).collect();
        let (s, v) = if body.len() > 1 << 20 {
            post_expect_continue(&c.url, "/v1/jobs", Some(TOKEN), body)
        } else {
            api.post_raw("/v1/jobs", body.clone()).await
        };
        assert_eq!(s, *status, "{short}: {v}");
        assert_eq!(v["error"]["code"], *code, "{short}: {v}");
        let msg = v["error"]["message"].as_str().expect("message");
        assert!(msg.contains(needle), "{short}: {msg}");
    }
    // Missing and wrong tokens, on reads and writes.
    let good = e2e::job("unauthorised", e2e::tiny(), 5);
    for anon in [Api::new(&c.url), Api::new(&c.url).with_token("wrong")] {
        let (s, v) = anon.post("/v1/jobs", &good).await;
        assert_eq!(
            (s, v["error"]["code"].as_str()),
            (401, Some("unauthorized")),
            "{v}"
        );
        let (s, _) = anon.get("/v1/jobs").await;
        assert_eq!(s, 401);
        let (s, _) = anon
            .post(&format!("/v1/jobs/{id}/resume"), &json!({}))
            .await;
        assert_eq!(s, 401);
        let (s, _) = anon
            .post(
                "/v1/workers",
                &json!({"url": "http://127.0.0.1:1", "slots": 1}),
            )
            .await;
        assert_eq!(s, 401);
    }
    assert_eq!(api.row_counts().await, before);
    assert!(
        api.workers().await.len() == 1,
        "a worker registered without a token"
    );
    assert_eq!(
        w.api.simulations().await,
        sims,
        "a bad job reached the worker"
    );

    // An absurd column (k = 1000: 4 K^2 N = 32 million particles) is refused at submission
    // with 413 naming the column, and nothing is stored or simulated.
    let absurd = json!({"name": "absurd", "band": e2e::band(),
        "experiment": {"column": {"k": 1000, "n": 8, "buffer": 1, "crystal": 2, "detector": 3}},
        "optimizer": {"maxfev": 5}});
    let (s, v) = api.post("/v1/jobs", &absurd).await;
    assert_eq!(s, 413, "{v}");
    assert_eq!(v["error"]["code"], "too_large", "{v}");
    assert!(
        v["error"]["message"]
            .as_str()
            .unwrap_or("")
            .starts_with("column"),
        "{v}"
    );
    assert_eq!(api.row_counts().await, before);
    assert_eq!(
        w.api.simulations().await,
        sims,
        "the absurd column was simulated"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_evaluations_get_4xx_and_simulate_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let token = dir.path().join("token");
    std::fs::write(&token, "worker-secret\n").unwrap();
    let w = worker(1, &["--token-file", token.to_str().unwrap()]);
    let api = w.api.clone().with_token("worker-secret");
    let req = |densities: serde_json::Value| json!({"experiment": e2e::tiny(), "densities": densities, "bands": [e2e::band()]});
    // A good request first: the service works.
    let (s, v) = api.post("/v1/evaluate", &req(json!([1.0, 1.0]))).await;
    assert_eq!(s, 200, "{v}");
    let sims = api.simulations().await;
    assert_eq!(sims, 1);
    let e = tiny_text();
    let bands = r#""bands": [{"omega": [0, 2], "mu_over_pi": [0.2, 0.4]}]"#;
    let huge = format!(
        "{{{e}, {bands}, \"densities\": [{}]}}",
        vec!["1.0"; 1_000_000].join(",")
    );
    let bad = "invalid_request";
    let cases: Vec<(String, u16, &str)> = vec![
        ("{".into(), 400, bad),
        (format!("{{{e}, {bands}, \"densities\": \"dense\"}}"), 400, bad),
        (format!("{{{e}, {bands}, \"densities\": [-1.0, 1.0]}}"), 400, bad),
        (format!("{{{e}, {bands}, \"densities\": [NaN, 1.0]}}"), 400, bad),
        (format!("{{{e}, {bands}, \"densities\": [\"NaN\", 1.0]}}"), 400, bad),
        (format!("{{{e}, {bands}, \"densities\": [1e999, 1.0]}}"), 400, bad),
        (format!("{{{e}, {bands}, \"densities\": [1e300, 1.0]}}"), 400, bad),
        (format!("{{{e}, {bands}, \"densities\": [1.0]}}"), 400, bad),
        (huge, 413, "too_large"),
        (format!("{{{e}, {bands}, \"densities\": [1.0, 1.0], \"typo\": 1}}"), 400, bad),
        (
            format!("{{{bands}, \"densities\": [1.0, 1.0], \"experiment\": {{\"column\": {{\"k\": 1000, \"n\": 8, \"buffer\": 1, \"crystal\": 2, \"detector\": 3}}}}}}"),
            413,
            "too_large",
        ),
    ];
    for (body, status, code) in &cases {
        let short: String = body.chars().take(160).collect();
        let (s, v) = if body.len() > 1 << 20 {
            post_expect_continue(&w.url, "/v1/evaluate", Some("worker-secret"), body)
        } else {
            api.post_raw("/v1/evaluate", body.clone()).await
        };
        assert_eq!(s, *status, "{short}: {v}");
        assert_eq!(v["error"]["code"], *code, "{short}: {v}");
    }
    for anon in [Api::new(&w.url), Api::new(&w.url).with_token("wrong")] {
        let (s, v) = anon.post("/v1/evaluate", &req(json!([1.0, 1.0]))).await;
        assert_eq!(
            (s, v["error"]["code"].as_str()),
            (401, Some("unauthorized")),
            "{v}"
        );
    }
    // A lateral cell other than the two is named in the message.
    let body = format!("{{{e}, {bands}, \"densities\": [1.0, 1.0]}}").replacen(
        "\"experiment\": {",
        "\"experiment\": {\"lateral\": \"Full\", ",
        1,
    );
    let (s, v) = api.post_raw("/v1/evaluate", body).await;
    assert_eq!((s, v["error"]["code"].as_str()), (400, Some(bad)), "{v}");
    let message = v["error"]["message"].as_str().unwrap_or_default();
    assert!(message.starts_with("experiment.lateral"), "{v}");
    // A valid body not sent as JSON: 415 naming what came, before anything is read.
    let good = format!("{{{e}, {bands}, \"densities\": [1.0, 1.0]}}");
    for ct in [Some("text/plain"), None] {
        let (s, v) = api.post_body("/v1/evaluate", ct, good.clone()).await;
        assert_eq!(
            (s, v["error"]["code"].as_str()),
            (415, Some("unsupported_media_type")),
            "{ct:?}: {v}"
        );
    }
    assert_eq!(api.simulations().await, sims, "a bad request was simulated");
}

/// Sends `head` on a new connection and reads the answer to its end: the status and the
/// body, or `None` when the server closed without answering.
fn raw(url: &str, head: &str) -> Option<(u16, serde_json::Value)> {
    use std::io::{Read as _, Write as _};
    let mut s = std::net::TcpStream::connect(url.trim_start_matches("http://")).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
    s.write_all(head.as_bytes()).unwrap();
    let mut out = Vec::new();
    let _ = s.read_to_end(&mut out);
    let text = String::from_utf8_lossy(&out).into_owned();
    let status = text.split_whitespace().nth(1)?.parse().ok()?;
    let body = text.split("\r\n\r\n").nth(1).unwrap_or("");
    Some((status, serde_json::from_str(body).unwrap_or(json!(body))))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn heads_and_paths_that_break_the_rules_get_the_error_body_and_slow_heads_are_cut() {
    let dir = tempfile::tempdir().unwrap();
    let w = worker(1, &[]);
    let c = coordinator(&dir.path().join("c.db"), &[], &[("PCO_TOKEN", TOKEN)]);
    let many_headers: String = (0..120).map(|i| format!("x-h{i}: v\r\n")).collect();
    let long_path = format!("/v1/jobs/{}", "a".repeat(9000));
    let big_header = format!("x-big: {}\r\n", "b".repeat(40_000));
    let cases: Vec<(&str, String, String, u16, &str)> = vec![
        (
            "coordinator",
            "/v1/jobs/%FF%FE".into(),
            String::new(),
            400,
            "invalid_request",
        ),
        (
            "coordinator",
            long_path.clone(),
            String::new(),
            414,
            "too_large",
        ),
        (
            "coordinator",
            "/v1/jobs".into(),
            many_headers.clone(),
            431,
            "too_large",
        ),
        (
            "coordinator",
            "/v1/jobs".into(),
            big_header.clone(),
            431,
            "too_large",
        ),
        ("worker", "/v1/info".into(), many_headers, 431, "too_large"),
        (
            "worker",
            format!("/v1/{}", "a".repeat(9000)),
            String::new(),
            414,
            "too_large",
        ),
        ("worker", "/v1/info".into(), big_header, 431, "too_large"),
        ("worker", "/nowhere".into(), String::new(), 404, "not_found"),
    ];
    for (who, path, headers, want, code) in cases {
        let url = if who == "worker" { &w.url } else { &c.url };
        let head = format!(
            "GET {path} HTTP/1.1\r\nhost: x\r\nauthorization: Bearer {TOKEN}\r\n{headers}\
             connection: close\r\n\r\n"
        );
        let url = url.clone();
        let (status, body) = tokio::task::spawn_blocking(move || raw(&url, &head))
            .await
            .unwrap()
            .unwrap_or_else(|| panic!("{who} {}: no answer", &path[..path.len().min(40)]));
        assert_eq!(status, want, "{who}: {body}");
        assert_eq!(body["error"]["code"], json!(code), "{who}: {body}");
    }
    // Half a head, then silence: both close the connection within their 10 s header
    // timeout (before the change, the coordinator waited for ever).
    for url in [c.url.clone(), w.url.clone()] {
        let t0 = std::time::Instant::now();
        let answer =
            tokio::task::spawn_blocking(move || raw(&url, "GET /healthz HTTP/1.1\r\nhost: x\r\n"))
                .await
                .unwrap();
        let took = t0.elapsed();
        assert!(
            took >= Duration::from_secs(9) && took < Duration::from_secs(25),
            "closed after {took:?}: {answer:?}"
        );
        if let Some((status, _)) = answer {
            assert_eq!(status, 408);
        }
    }
    assert_eq!(c.api.clone().with_token(TOKEN).row_counts().await, (0, 0));
}
