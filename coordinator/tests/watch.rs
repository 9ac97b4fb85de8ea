//! Watching a search (issue 15): live events, the rows as CSV, lists that page, the best
//! point with its Θ row and its spectrum; all against a real worker on loopback.

mod support;

use std::time::{Duration, Instant};

use serde_json::{json, Value};
use support::{stripe, tiny, TestApp};

const LONG: Duration = Duration::from_secs(120);

fn job(name: &str, band: Value, maxfev: u64) -> Value {
    json!({"name": name, "experiment": tiny(), "band": band,
           "optimizer": {"maxfev": maxfev, "xtol": 1e-3, "ftol": 1e-3}})
}

/// One server-sent event.
#[derive(Debug, Clone, PartialEq)]
struct Sse {
    event: String,
    id: Option<String>,
    data: Value,
}

/// Reads events from `url` until `stop` says so (or `timeout`), sending `last_id` as
/// `Last-Event-ID` when given.
async fn read_events(
    url: &str,
    last_id: Option<&str>,
    timeout: Duration,
    stop: impl Fn(&[Sse]) -> bool,
) -> Vec<Sse> {
    let client = reqwest::Client::new();
    let mut req = client.get(url);
    if let Some(id) = last_id {
        req = req.header("last-event-id", id);
    }
    let mut resp = req.send().await.expect("events");
    assert_eq!(resp.status(), 200);
    assert_eq!(
        resp.headers()["content-type"].to_str().expect("type"),
        "text/event-stream"
    );
    let deadline = Instant::now() + timeout;
    let mut buf = String::new();
    let mut out = Vec::new();
    while !stop(&out) {
        let left = deadline.saturating_duration_since(Instant::now());
        let chunk = tokio::time::timeout(left, resp.chunk())
            .await
            .unwrap_or_else(|_| panic!("no stop after {timeout:?}: {out:?}"))
            .expect("chunk")
            .expect("the stream ended early");
        buf.push_str(std::str::from_utf8(&chunk).expect("utf-8"));
        while let Some(end) = buf.find("\n\n") {
            let block: String = buf.drain(..end + 2).collect();
            let (mut event, mut id, mut data) = (String::from("message"), None, String::new());
            for line in block.lines() {
                if let Some(v) = line.strip_prefix("event:") {
                    event = v.trim().to_owned();
                } else if let Some(v) = line.strip_prefix("id:") {
                    id = Some(v.trim().to_owned());
                } else if let Some(v) = line.strip_prefix("data:") {
                    data.push_str(v.trim_start());
                }
            }
            if !data.is_empty() {
                let data = serde_json::from_str(&data).expect("event data is JSON");
                out.push(Sse { event, id, data });
            }
        }
    }
    out
}

fn finished(events: &[Sse]) -> bool {
    events
        .iter()
        .any(|e| e.event == "status" && e.data["status"] == "succeeded")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn events_follow_a_running_job_and_continue_after_a_reconnect() {
    let w = support::worker().await;
    let t = TestApp::spawn(std::slice::from_ref(&w.url), |_| {}).await;
    let id = t.api.create_job(&job("watched", stripe(2), 25)).await;
    let url = format!("{}/v1/jobs/{id}/events", t.api.url);
    let live = read_events(&url, None, LONG, finished).await;

    // First the job as it stands, then every row in seq order, then the end.
    assert_eq!(live[0].event, "status", "{live:?}");
    assert_eq!(live[0].data["id"], json!(id));
    let rows: Vec<&Sse> = live.iter().filter(|e| e.event == "evaluation").collect();
    let stored = t.api.evaluations(&id).await;
    assert_eq!(rows.len(), stored.len());
    for (i, (e, r)) in rows.iter().zip(&stored).enumerate() {
        assert_eq!(e.id.as_deref(), Some(i.to_string().as_str()));
        assert_eq!(&e.data, r, "row {i}");
    }
    let last = live.last().expect("events");
    assert_eq!(last.event, "status");
    assert_eq!(last.data, t.api.job(&id).await);
    assert!(live.iter().all(|e| e.event != "status" || e.id.is_none()));

    // A reconnect after row k gets the status, then rows k + 1 .. only.
    let k = stored.len() / 2;
    let again = read_events(&url, Some(&k.to_string()), LONG, |ev| {
        ev.iter().filter(|e| e.event == "evaluation").count() == stored.len() - k - 1
    })
    .await;
    assert_eq!(again[0].event, "status");
    assert_eq!(again[0].data["status"], "succeeded");
    let seqs: Vec<u64> = again
        .iter()
        .filter(|e| e.event == "evaluation")
        .filter_map(|e| e.data["seq"].as_u64())
        .collect();
    assert_eq!(
        seqs,
        ((k as u64 + 1)..stored.len() as u64).collect::<Vec<_>>()
    );

    // Bad input.
    let client = reqwest::Client::new();
    // Not a number, and past the largest seq (found by the fuzzer: it was accepted).
    for bad in ["seven", "9223372036854775808"] {
        let r = client
            .get(&url)
            .header("last-event-id", bad)
            .send()
            .await
            .expect("send");
        assert_eq!(r.status(), 400, "{bad}");
        let body: Value = r.json().await.expect("json");
        assert!(
            body["error"]["message"]
                .as_str()
                .is_some_and(|m| m.starts_with("Last-Event-ID:")),
            "{body}"
        );
    }
    let (s, v) = t.api.get("/v1/jobs/nope/events").await;
    assert_eq!((s, v["error"]["code"].as_str()), (404, Some("not_found")));
    t.stop().await;
    w.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn csv_best_and_spectrum_read_the_stored_rows() {
    let w = support::worker().await;
    let t = TestApp::spawn(std::slice::from_ref(&w.url), |_| {}).await;
    let id = t.api.create_job(&job("csv", stripe(4), 20)).await;
    let done = t.api.wait_done(&id, LONG).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let rows = t.api.evaluations(&id).await;

    // CSV: a header naming every column, one line per row, numbers that read back exactly.
    let (s, content_type, bytes) = t
        .api
        .get_bytes(&format!("/v1/jobs/{id}/evaluations.csv"))
        .await;
    assert_eq!(s, 200);
    assert!(content_type.starts_with("text/csv"), "{content_type}");
    let text = String::from_utf8(bytes).expect("utf-8");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    assert_eq!(
        header,
        [
            "seq",
            "source",
            "worker",
            "elapsed_s",
            "band_energy",
            "value",
            "x0",
            "x1",
            "d0",
            "d1",
            "created_at",
            "phase",
            "start",
            "step",
            "L_Gamma_1",
            "L_Gamma_2",
            "L_Gamma_3",
            "L_Gamma_4",
            "L_Gamma_5",
            "g0",
            "g1"
        ]
    );
    let body: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(body.len(), rows.len());
    for (cells, r) in body.iter().zip(&rows) {
        assert_eq!(cells.len(), header.len());
        assert_eq!(cells[0].parse::<u64>().ok(), r["seq"].as_u64());
        let value: f64 = cells[5].parse().expect("value");
        assert_eq!(Some(value.to_bits()), r["value"].as_f64().map(f64::to_bits));
        assert_eq!(
            json!([
                cells[8].parse::<f64>().expect("d0"),
                cells[9].parse::<f64>().expect("d1")
            ]),
            r["densities"]
        );
        // The job's band is stripe 4: its column equals band_energy, bit for bit.
        assert_eq!(cells[17], cells[4], "{cells:?}");
        assert!(cells[14..19]
            .iter()
            .all(|c| c.parse::<f64>().is_ok_and(|v| v >= 0.0)));
        // A Powell search asks for no gradient: its cells are empty, as its rows' null.
        assert_eq!(r["gradient"], Value::Null, "{r}");
        assert_eq!(&cells[19..], &["", ""]);
    }

    // Best: the lowest value, its densities, its stripes, and Θ against the homogeneous
    // column (the job's first row, d = 1: its own Θ row would be all ones).
    let (s, best) = t.api.get(&format!("/v1/jobs/{id}/best")).await;
    assert_eq!(s, 200, "{best}");
    assert_eq!(best["fun"], done["best"]["fun"]);
    assert_eq!(best["densities"], done["best"]["densities"]);
    let line = body
        .iter()
        .find(|c| json!(c[5].parse::<f64>().expect("v")) == best["fun"])
        .expect("the best row");
    let homogeneous = &body[0];
    assert_eq!(rows[0]["densities"], json!([1.0, 1.0]));
    for k in 0..5 {
        let l: f64 = line[14 + k].parse().expect("L");
        let l0: f64 = homogeneous[14 + k].parse().expect("L0");
        assert_eq!(best["stripes"][k].as_f64(), Some(l));
        // Θ where both energies are finite and the ratio is (a band the tiny column leaves
        // empty has none).
        let theta = (l / l0).is_finite().then_some(l / l0);
        assert_eq!(best["theta"][k].as_f64(), theta, "Θ{}", k + 1);
    }
    // Θ of the job's own band is its δ.
    assert_eq!(best["theta"][3], best["fun"]);

    // Spectrum: asked of the worker once, then stored.
    let before = support::simulations(&w.url).await;
    let (s, grid) = t.api.get(&format!("/v1/jobs/{id}/spectrum")).await;
    assert_eq!(s, 200, "{grid}");
    let (nm, no) = (
        grid["mu"].as_array().map_or(0, Vec::len),
        grid["omega"].as_array().map_or(0, Vec::len),
    );
    assert!(nm > 1 && no > 1, "{nm} x {no}");
    assert_eq!(grid["energy"].as_array().map(Vec::len), Some(nm * no));
    assert_eq!(support::simulations(&w.url).await, before + 1);
    let (_, again) = t.api.get(&format!("/v1/jobs/{id}/spectrum")).await;
    assert_eq!(again, grid);
    assert_eq!(support::simulations(&w.url).await, before + 1);
    // `?point=best` is the default; `?point=homogeneous` is the homogeneous column's
    // spectrum, asked once and stored too (the same grid, other energies).
    let (_, explicit) = t
        .api
        .get(&format!("/v1/jobs/{id}/spectrum?point=best"))
        .await;
    assert_eq!(explicit, grid);
    assert_eq!(support::simulations(&w.url).await, before + 1);
    let (s, homogeneous) = t
        .api
        .get(&format!("/v1/jobs/{id}/spectrum?point=homogeneous"))
        .await;
    assert_eq!(s, 200, "{homogeneous}");
    assert_eq!(homogeneous["mu"], grid["mu"]);
    assert_eq!(homogeneous["omega"], grid["omega"]);
    assert_eq!(
        homogeneous["energy"].as_array().map(Vec::len),
        Some(nm * no)
    );
    // One more simulation, unless the best point is the homogeneous column itself (then
    // it is the stored best spectrum).
    let same = best["densities"] == json!([1.0, 1.0]);
    assert_eq!(homogeneous["energy"] == grid["energy"], same);
    let asked = support::simulations(&w.url).await;
    assert_eq!(asked, before + if same { 1 } else { 2 });
    let (_, again) = t
        .api
        .get(&format!("/v1/jobs/{id}/spectrum?point=homogeneous"))
        .await;
    assert_eq!(again, homogeneous);
    assert_eq!(support::simulations(&w.url).await, asked);
    // A strict query: an unknown point or field is a 400 naming it.
    for q in ["point=x", "point=Best", "points=best", "point=best&x=1"] {
        let (s, v) = t.api.get(&format!("/v1/jobs/{id}/spectrum?{q}")).await;
        assert_eq!(
            (s, v["error"]["code"].as_str()),
            (400, Some("invalid_request")),
            "{q}: {v}"
        );
        let message = v["error"]["message"].as_str().unwrap_or("");
        let named = if q.starts_with("point=") {
            "point"
        } else {
            "unknown field"
        };
        assert!(message.contains(named), "{q}: {message}");
    }

    // A job with no finite value yet: 404 for both; an unknown job: 404 for all three.
    for path in ["best", "spectrum", "evaluations.csv"] {
        let (s, v) = t.api.get(&format!("/v1/jobs/nope/{path}")).await;
        assert_eq!(
            (s, v["error"]["code"].as_str()),
            (404, Some("not_found")),
            "{path}"
        );
    }
    t.stop().await;
    w.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lists_filter_and_page_without_gaps() {
    // No worker: the jobs stay queued or running, which is all a list needs.
    let t = TestApp::spawn(&[], |_| {}).await;
    let mut ids = Vec::new();
    for i in 0..7 {
        let name = if i % 2 == 0 {
            format!("even-{i}")
        } else {
            format!("odd-{i}")
        };
        ids.push(t.api.create_job(&job(&name, stripe(1), 5)).await);
    }
    ids.reverse(); // newest first
    let client = reqwest::Client::new();
    let page = |query: String| {
        let client = client.clone();
        let url = format!("{}/v1/jobs?{query}", t.api.url);
        async move {
            let r = client.get(&url).send().await.expect("send");
            let status = r.status().as_u16();
            let next = r
                .headers()
                .get("x-next-cursor")
                .map(|v| v.to_str().expect("ascii").to_owned());
            let body: Value = r.json().await.expect("json");
            (status, next, body)
        }
    };
    // Pages of 3 cover every job once, newest first; the last page has no cursor.
    let mut seen = Vec::new();
    let mut cursor: Option<String> = None;
    loop {
        let q = match &cursor {
            None => "limit=3".to_owned(),
            Some(c) => format!("limit=3&cursor={c}"),
        };
        let (s, next, body) = page(q).await;
        assert_eq!(s, 200, "{body}");
        let got: Vec<String> = body
            .as_array()
            .expect("list")
            .iter()
            .map(|j| j["id"].as_str().expect("id").to_owned())
            .collect();
        assert!(got.len() <= 3);
        seen.extend(got);
        match next {
            Some(n) => cursor = Some(n),
            None => break,
        }
    }
    assert_eq!(seen, ids);
    // Filters.
    let (_, _, body) = page("name=odd".into()).await;
    let names: Vec<&str> = body
        .as_array()
        .expect("list")
        .iter()
        .filter_map(|j| j["name"].as_str())
        .collect();
    assert_eq!(names, ["odd-5", "odd-3", "odd-1"]);
    let (_, _, body) = page("status=succeeded".into()).await;
    assert_eq!(body, json!([]));
    let (_, _, body) = page("status=queued&name=even".into()).await;
    assert!(body.as_array().expect("list").len() <= 4);
    // Empty parameters, as a form leaves them, are absent: the first page, unfiltered.
    let (s, _, body) = page("status=&name=&limit=3&cursor=".into()).await;
    assert_eq!(s, 200, "{body}");
    let firsts: Vec<&str> = body
        .as_array()
        .expect("list")
        .iter()
        .filter_map(|j| j["id"].as_str())
        .collect();
    assert_eq!(
        firsts,
        ids[..3].iter().map(String::as_str).collect::<Vec<_>>()
    );
    // Bad input names the parameter.
    for (q, field) in [
        ("status=done", "status"),
        ("limit=0", "limit"),
        ("limit=1001", "limit"),
        ("cursor=nope", "cursor"),
        ("colour=red", "query"),
    ] {
        let (s, _, body) = page(q.into()).await;
        assert_eq!(s, 400, "{q}: {body}");
        let m = body["error"]["message"].as_str().unwrap_or("");
        assert!(m.starts_with(field), "{q}: {m}");
    }
    // A seq beyond SQLite's integers is the caller's mistake, not ours (issue 17).
    let (s, v) = t
        .api
        .get(&format!(
            "/v1/jobs/{}/evaluations?after=9223372036854775808",
            ids[0]
        ))
        .await;
    assert_eq!(s, 400, "{v}");
    assert!(
        v["error"]["message"]
            .as_str()
            .is_some_and(|m| m.starts_with("after:")),
        "{v}"
    );
    let (s, v) = t.api.get("/v1/campaigns?status=done").await;
    assert_eq!(s, 400, "{v}");
    let (s, v) = t.api.get("/v1/campaigns?limit=5").await;
    assert_eq!((s, v), (200, json!([])));
    t.stop().await;
}
