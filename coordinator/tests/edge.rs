//! The services' edge against untrusted input (issue 24): a campaign over the caps is
//! refused before anything is stored; a worker's reply larger than its request allows is
//! refused without being read whole; a band outside the spectrum is refused by both
//! services, naming the field; and every answer of both services says `nosniff`.

mod support;

use axum::http::header;
use serde_json::json;

/// A campaign of `jobs` job entries and `fixed` fixed entries on the tiny column.
fn campaign(jobs: usize, fixed: usize) -> String {
    let mut text = String::from(
        "name = \"huge\"\n[experiment.column]\nk = 2\nn = 8\nbuffer = 1\ncrystal = 2\n\
         detector = 3\n",
    );
    for i in 0..jobs {
        text.push_str(&format!(
            "[[job]]\nid = \"j{i}\"\nband = \"G{}\"\n",
            i % 5 + 1
        ));
    }
    for i in 0..fixed {
        text.push_str(&format!("[[fixed]]\nid = \"f{i}\"\n"));
    }
    text
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_campaign_over_the_caps_is_refused_and_stores_nothing() {
    let t = support::TestApp::spawn(&[], |c| c.synchronous_full = false).await;
    for (text, needle) in [
        (campaign(20_000, 0), "job: at most 1000 entries, got 20000"),
        (
            campaign(1, 10_001),
            "fixed: at most 10000 entries, got 10001",
        ),
    ] {
        let (s, v) = t
            .api
            .post_body("/v1/campaigns", Some("application/toml"), text)
            .await;
        assert_eq!(
            (s, v["error"]["code"].as_str()),
            (413, Some("too_large")),
            "{v}"
        );
        let m = v["error"]["message"].as_str().expect("message");
        assert!(m.contains(needle), "{m}");
    }
    assert_eq!(t.app.store().row_counts().await.expect("counts").0, 0);
    assert!(t
        .app
        .store()
        .campaigns()
        .await
        .expect("campaigns")
        .is_empty());
    // The command line's path (`coordinator run CAMPAIGN.toml`) parses with the same caps.
    let err = coordinator::campaign::Campaign::parse(&campaign(1001, 0)).expect_err("cap");
    assert!(matches!(err, coordinator::Error::TooLarge(_)), "{err}");
    t.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_campaign_is_stored_with_its_jobs_or_not_at_all() {
    // No worker: the jobs stay queued, which is all this test looks at.
    let t = support::TestApp::spawn(&[], |c| c.synchronous_full = false).await;
    // The last entry is refused (no such stripe): nothing of the others is stored, no job,
    // no campaign.
    let mut text = campaign(50, 3);
    text.push_str("[[job]]\nid = \"bad\"\nband = \"Gamma_9\"\n");
    let (s, v) = t
        .api
        .post_body("/v1/campaigns", Some("application/toml"), text)
        .await;
    assert_eq!(s, 400, "{v}");
    let m = v["error"]["message"].as_str().expect("message");
    assert_eq!(m, "job bad: band \"Gamma_9\" is not Gamma_1..Gamma_5");
    assert_eq!(t.app.store().row_counts().await.expect("counts").0, 0);
    assert!(t
        .app
        .store()
        .campaigns()
        .await
        .expect("campaigns")
        .is_empty());

    // A valid one is stored whole: every job, every entry; submitted again, the same jobs.
    let text = campaign(50, 3);
    let (s, v) = t
        .api
        .post_body("/v1/campaigns", Some("application/toml"), text.clone())
        .await;
    assert_eq!(s, 201, "{v}");
    let id = v["id"].as_str().expect("id").to_owned();
    assert_eq!(t.app.store().row_counts().await.expect("counts").0, 50);
    let jobs = t.app.store().campaign_jobs(&id).await.expect("jobs");
    assert_eq!(jobs.len(), 50);
    assert_eq!(
        t.app
            .store()
            .fixed_evaluations(&id)
            .await
            .expect("fixed")
            .len(),
        3
    );
    let (s, v) = t
        .api
        .post_body("/v1/campaigns", Some("application/toml"), text)
        .await;
    assert_eq!(s, 200, "{v}");
    assert_eq!(t.app.store().row_counts().await.expect("counts").0, 50);
    assert_eq!(t.app.store().campaign_jobs(&id).await.expect("jobs"), jobs);
    t.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_band_outside_the_spectrum_is_refused_by_both_services() {
    let w = support::worker().await;
    let t = support::TestApp::spawn(&[], |_| {}).await;
    let band = |omega: [f64; 2], mu: [f64; 2]| json!({"omega": omega, "mu_over_pi": mu});
    let cases = [
        (
            band([0.0, 9.0], [0.0, 1.0]),
            "omega[1]: must be within [0, 4], got 9",
        ),
        (
            band([-0.5, 2.0], [0.0, 1.0]),
            "omega[0]: must be within [0, 4], got -0.5",
        ),
        (
            band([0.0, 2.0], [0.5, 1.5]),
            "mu_over_pi[1]: must be within [0, 1], got 1.5",
        ),
        (
            band([0.0, 2.0], [-1.0, 0.5]),
            "mu_over_pi[0]: must be within [0, 1], got -1",
        ),
    ];
    for (b, rule) in &cases {
        let job = json!({"experiment": support::tiny(), "band": b});
        let (s, v) = t.api.post("/v1/jobs", &job).await;
        assert_eq!(s, 400, "{v}");
        assert_eq!(v["error"]["code"], "invalid_request", "{v}");
        assert_eq!(v["error"]["message"], format!("band.{rule}"), "{v}");

        // A campaign's entry, among valid ones.
        let mut text = campaign(3, 0);
        text.push_str(&format!(
            "[[job]]\nid = \"bad\"\nband = {{ omega = {}, mu_over_pi = {} }}\n",
            b["omega"], b["mu_over_pi"]
        ));
        let (s, v) = t
            .api
            .post_body("/v1/campaigns", Some("application/toml"), text)
            .await;
        assert_eq!(s, 400, "{v}");
        assert_eq!(
            v["error"]["message"],
            format!("job bad: band.{rule}"),
            "{v}"
        );

        let request = json!({"experiment": support::tiny(), "densities": [1.0, 1.0],
            "bands": [support::stripe(1), b]});
        let (s, v) = support::Api::new(&w.url)
            .post("/v1/evaluate", &request)
            .await;
        assert_eq!(s, 400, "{v}");
        assert_eq!(v["error"]["code"], "invalid_request", "{v}");
        assert_eq!(v["error"]["message"], format!("bands[1].{rule}"), "{v}");
    }
    // The spectrum's edges themselves are a band.
    let whole = json!({"experiment": support::tiny(), "densities": [1.0, 1.0],
        "bands": [band([0.0, 4.0], [0.0, 1.0])]});
    let (s, v) = support::Api::new(&w.url).post("/v1/evaluate", &whole).await;
    assert_eq!(s, 200, "{v}");
    assert_eq!(t.app.store().row_counts().await.expect("counts").0, 0);
    t.stop().await;
}

/// Sends `req`, checks its status and its `X-Content-Type-Options`; returns its headers.
async fn nosniff(
    client: &reqwest::Client,
    req: reqwest::RequestBuilder,
    status: u16,
) -> reqwest::header::HeaderMap {
    let resp = client
        .execute(req.build().expect("request"))
        .await
        .expect("send");
    assert_eq!(resp.status().as_u16(), status, "{}", resp.url());
    assert_eq!(
        resp.headers()
            .get("x-content-type-options")
            .and_then(|v| v.to_str().ok()),
        Some("nosniff"),
        "{} {}",
        resp.status(),
        resp.url()
    );
    resp.headers().clone()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_answer_of_both_services_says_nosniff() {
    let w = support::worker().await;
    let t = support::TestApp::spawn(&[], |_| {}).await;
    let c = reqwest::Client::new();
    let long = "x".repeat(9000);
    for base in [t.api.url.clone(), w.url.clone()] {
        nosniff(&c, c.get(format!("{base}/healthz")), 200).await;
        nosniff(&c, c.get(format!("{base}/openapi.json")), 200).await;
        nosniff(&c, c.get(format!("{base}/metrics")), 200).await;
        nosniff(&c, c.get(format!("{base}/no/such/route")), 404).await;
        nosniff(&c, c.get(format!("{base}/healthz?{long}")), 414).await;
    }
    let coordinator = &t.api.url;
    let json = |c: &reqwest::Client, url: String, body: &'static str| {
        c.post(url)
            .header(header::CONTENT_TYPE.as_str(), "application/json")
            .body(body)
    };
    nosniff(&c, json(&c, format!("{coordinator}/v1/jobs"), "{"), 400).await;
    nosniff(&c, c.delete(format!("{coordinator}/v1/jobs")), 405).await;
    let page = nosniff(&c, c.get(format!("{coordinator}/")), 200).await;
    assert!(
        page.get("content-security-policy").is_some(),
        "the dashboard keeps its CSP"
    );
    let worker = &w.url;
    nosniff(&c, json(&c, format!("{worker}/v1/evaluate"), "{"), 400).await;
    nosniff(&c, c.get(format!("{worker}/v1/info")), 200).await;
    t.stop().await;
}
