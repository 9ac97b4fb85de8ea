//! Campaigns end to end on tiny columns: every example file parses, a campaign of three
//! searches and a few fixed evaluations runs over real local workers, and its report (and
//! the `coordinator report` command) lists every entry and draws the PNGs; the same over
//! REST (`/v1/campaigns`, both report archives), and fixed evaluations resumed by a
//! restarted coordinator.

mod support;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use coordinator::campaign::{self, Campaign};
use coordinator::local::LocalWorker;
use coordinator::{App, Config};

fn examples() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples")
}

#[test]
fn every_example_campaign_parses() {
    let expect = [
        ("table1.toml", 20, 0),
        ("fig2-wave-speed.toml", 0, 16),
        ("fig3-homogeneous.toml", 0, 2),
        ("fig6-meander.toml", 0, 5),
        ("filter-front.toml", 6, 0),
    ];
    for (file, jobs, fixed) in expect {
        let c = Campaign::read(&examples().join(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
        assert_eq!(c.jobs.len(), jobs, "{file}");
        assert_eq!(c.fixed.len(), fixed, "{file}");
    }
    let t = Campaign::read(&examples().join("table1.toml")).expect("table1");
    assert!(t.jobs.iter().all(|j| j.paper_delta.is_some()));
    let j4 = t.jobs.iter().find(|j| j.id == "S-Nc8-G4").expect("run 14");
    assert_eq!(j4.paper_delta, Some(0.014));
    assert_eq!(j4.spec.request.experiment.column.detector, 38);
    let m = Campaign::read(&examples().join("fig6-meander.toml")).expect("fig6");
    let e3 = m
        .fixed
        .iter()
        .find(|f| f.id == "every-3rd")
        .expect("every 3rd");
    assert_eq!(e3.densities.len(), 64);
    assert_eq!(e3.densities[2], 1.0);
    assert_eq!(e3.densities[0], 0.4);
    // The quick example is a plain job, not a campaign.
    let quick = std::fs::read_to_string(examples().join("quick.toml")).expect("quick");
    assert!(!campaign::is_campaign(&quick));
    let _: proto::JobRequest = toml::from_str(&quick).expect("quick.toml is a job");
    // So is its L-BFGS-B twin, and a valid one.
    let text = std::fs::read_to_string(examples().join("quick-lbfgsb.toml")).expect("lbfgsb");
    assert!(!campaign::is_campaign(&text));
    let request: proto::JobRequest = toml::from_str(&text).expect("quick-lbfgsb.toml is a job");
    let spec = coordinator::spec::JobSpec::new(request).expect("valid");
    assert_eq!(
        spec.method,
        coordinator::search::Method::Single(coordinator::search::Local::Lbfgsb)
    );
}

const TINY: &str = r#"
[experiment.column]
k = 2
n = 8
buffer = 1
crystal = 2
detector = 3
"#;

fn tiny_texts() -> Vec<String> {
    let searches = format!(
        r#"
name = "tiny-searches"
figure = "table1"
{TINY}
[optimizer]
maxfev = 20

[[job]]
id = "P-G1"
group = "P"
run = 1
paper_delta = 0.5
band = "Gamma_1"

[[job]]
id = "P-G4"
group = "P"
run = 4
paper_delta = 0.039
band = "Gamma_4"

[[job]]
id = "S-G4"
group = "S"
run = 14
paper_delta = 0.014
band = "Gamma_4"
experiment = {{ wave = "S" }}
"#
    );
    let meander = format!(
        r#"
name = "tiny-meander"
figure = "fig6"
{TINY}
[experiment]
taper = "hann"

[[fixed]]
id = "light"
group = "m"
densities = [0.4, 0.4]

[[fixed]]
id = "contrast"
group = "m"
densities = [0.4, 1.0]
"#
    );
    // Long enough for the group velocity fit (it skips the layers near the grips).
    let mut sweep = "name = \"tiny-sweep\"\nfigure = \"fig2\"\n\
        [experiment.column]\nk = 2\nn = 24\nbuffer = 1\ncrystal = 2\ndetector = 19\n\
        [experiment.material]\nfriction_angle_deg = 0.0\n"
        .to_string();
    for rho in [1300.0, 2600.0, 5200.0] {
        sweep.push_str(&format!(
            "\n[[fixed]]\nid = \"rho-{rho}\"\nparameter = \"density\"\nvalue = {rho:?}\nexperiment = {{ material = {{ density = {rho:?} }} }}\n"
        ));
    }
    vec![searches, meander, sweep]
}

fn tiny_campaigns() -> Vec<Campaign> {
    tiny_texts()
        .iter()
        .map(|t| Campaign::parse(t).unwrap_or_else(|e| panic!("{e}\n{t}")))
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tiny_campaign_runs_and_reports() {
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("campaign.db");
    let locals = LocalWorker::start_many(2, 1).await.expect("workers");
    let app = App::start(Config {
        db: db.clone(),
        workers: locals.iter().map(|w| w.url.clone()).collect(),
        synchronous_full: false,
        ..Config::default()
    })
    .await
    .expect("app");
    let campaigns = tiny_campaigns();
    for c in &campaigns {
        let outcome = app
            .campaigns()
            .run(c, &|_| {}, Duration::from_secs(60))
            .await
            .expect("run");
        assert!(outcome.failed_jobs.is_empty(), "{:?}", outcome.failed_jobs);
        assert!(
            outcome.failed_fixed.is_empty(),
            "{:?}",
            outcome.failed_fixed
        );
        assert_eq!(outcome.jobs.len(), c.jobs.len());
    }
    // A rerun finds every job and fixed evaluation again: nothing new is created.
    let before = app.store().jobs().await.expect("jobs").len();
    let urls: Vec<String> = locals.iter().map(|w| w.url.clone()).collect();
    let simulated = || {
        let urls = urls.clone();
        async move {
            let mut n = 0;
            for u in &urls {
                n += support::simulations(u).await;
            }
            n
        }
    };
    let sims = simulated().await;
    let mut done = Vec::new();
    for c in &campaigns {
        let again = app
            .campaigns()
            .run(c, &|_| {}, Duration::from_secs(60))
            .await
            .expect("rerun");
        assert_eq!(again.jobs.len(), c.jobs.len());
        assert!(again.failed_fixed.is_empty(), "{:?}", again.failed_fixed);
        let rows = app
            .store()
            .fixed_evaluations(&again.campaign_id)
            .await
            .expect("fixed rows");
        assert_eq!(rows.len(), c.fixed.len());
        done.extend(rows.iter().map(|r| (r.entry.clone(), r.response.clone())));
    }
    assert_eq!(app.store().jobs().await.expect("jobs").len(), before);
    assert_eq!(app.store().campaigns().await.expect("campaigns").len(), 3);
    assert_eq!(simulated().await, sims, "a rerun simulated something");
    assert!(done.iter().all(|(_, r)| r.is_some()), "{done:?}");

    for c in &campaigns {
        let out = dir.path().join(format!("{}-report", c.name));
        let w = coordinator::report::campaign::write(app.store(), c, &out, "")
            .await
            .expect("report");
        assert!(w.failed.is_empty(), "{:?}", w.failed);
        let md = std::fs::read_to_string(&w.markdown).expect("markdown");
        for j in &c.jobs {
            assert!(
                md.contains(&format!("| {} |", j.id)),
                "{} missing:\n{md}",
                j.id
            );
            assert!(out.join(format!("job-{}.png", j.id)).exists());
        }
        for f in &c.fixed {
            assert!(
                md.contains(&format!("| {} |", f.id)),
                "{} missing:\n{md}",
                f.id
            );
        }
        for p in &w.figures {
            let len = std::fs::metadata(p).map(|m| m.len()).unwrap_or(0);
            assert!(len > 1000, "{} is empty", p.display());
        }
        match c.name.as_str() {
            "tiny-searches" => {
                assert!(out.join("theta-P.png").exists());
                assert!(md.contains("0.039"), "paper delta beside ours:\n{md}");
                assert!(md.contains("Θ"));
            }
            "tiny-meander" => {
                assert!(out.join("spectrum-light.png").exists());
                assert!(out.join("spectrum-contrast.png").exists());
                assert!(out.join("depth-m.png").exists());
                assert!(md.contains("decades"));
            }
            _ => {
                assert!(out.join("fig2-density.png").exists(), "{md}");
                assert!(md.contains("fitted exponent"));
            }
        }
    }
    app.shutdown().await;
    for w in locals {
        w.stop().await;
    }

    // The command line reads the same database (no workers needed), fixed evaluations
    // included: they are in its fixed_evaluations table.
    let report = |name: &str, text: &str| {
        let file = dir.path().join(format!("{name}.toml"));
        std::fs::write(&file, text).expect("write");
        let out = dir.path().join(format!("cli-{name}"));
        let status = std::process::Command::new(env!("CARGO_BIN_EXE_coordinator"))
            .args(["report"])
            .arg(&file)
            .arg("--db")
            .arg(&db)
            .arg("--out")
            .arg(&out)
            .status()
            .expect("coordinator report");
        assert!(status.success());
        let md = std::fs::read_to_string(out.join("README.md")).expect("cli markdown");
        (out, md)
    };
    let (_, md) = report("tiny-searches", &tiny_campaign_text());
    assert!(md.contains("| P-G1 |") && md.contains("| S-G4 |"));
    let (out, md) = report("tiny-meander", &tiny_texts()[1]);
    assert!(out.join("spectrum-contrast.png").exists(), "{md}");
    assert!(!md.contains("not run"), "{md}");
    assert!(
        !db.with_extension("db.fixed").exists(),
        "no DB.fixed files any more"
    );
}

/// A swept filter on a tiny column (stop Γ4, pass Γ1 and Γ2; Γ3 has no energy there): the
/// entry expands into one job per floor beside the unconstrained Γ4 job, all run, and the
/// report draws the front and tabulates every design's Θ exactly as its result's terms.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_swept_filter_runs_and_its_report_draws_the_front() {
    let text = r#"
name = "tiny-front"
[experiment.column]
k = 2
n = 10
buffer = 1
crystal = 4
detector = 3
[optimizer]
method = "global"
polish = 1
maxfev = 30
xtol = 1e-3
ftol = 1e-3

[[job]]
id = "front"
group = "g"
objective = { stop = ["Gamma_4"], pass = ["Gamma_1", "G2"], pass_at_least = [0.3, 0.9] }

[[job]]
id = "alone"
group = "g"
band = "Gamma_4"
"#;
    let c = Campaign::parse(text).expect("parse");
    let ids: Vec<&str> = c.jobs.iter().map(|j| j.id.as_str()).collect();
    assert_eq!(ids, ["front-tau0.3", "front-tau0.9", "alone"]);
    let dir = tempfile::tempdir().expect("tempdir");
    let locals = LocalWorker::start_many(2, 1).await.expect("workers");
    let app = App::start(Config {
        db: dir.path().join("front.db"),
        workers: locals.iter().map(|w| w.url.clone()).collect(),
        synchronous_full: false,
        ..Config::default()
    })
    .await
    .expect("app");
    let outcome = app
        .campaigns()
        .run(&c, &|_| {}, Duration::from_secs(120))
        .await
        .expect("run");
    assert!(outcome.failed_jobs.is_empty(), "{:?}", outcome.failed_jobs);
    assert_eq!(outcome.jobs.len(), 3);

    let out = dir.path().join("report");
    let w = coordinator::report::campaign::write(app.store(), &c, &out, "")
        .await
        .expect("report");
    assert!(w.failed.is_empty(), "{:?}", w.failed);
    let front = out.join("front-g.png");
    assert!(w.figures.contains(&front), "{:?}", w.figures);
    assert!(std::fs::metadata(&front).map(|m| m.len()).unwrap_or(0) > 1000);
    let md = std::fs::read_to_string(&w.markdown).expect("markdown");
    assert!(md.contains("## Filter fronts"), "{md}");
    assert!(
        md.contains("| Θ Γ4 (stop) | Θ Γ1 (pass) | Θ Γ2 (pass) |"),
        "{md}"
    );
    for (entry, job_id) in &outcome.jobs {
        let rec = app.store().job(job_id).await.expect("job").expect("stored");
        let view = coordinator::jobs::view::stored_view(app.store(), &rec)
            .await
            .expect("view");
        let result = view.result.as_ref().expect("a result");
        // Only the front's table starts a row with the bare id (Table 1's starts with the
        // run, the Θ matrix's with the id and its band).
        let row = md
            .lines()
            .find(|l| l.starts_with(&format!("| {entry} |")))
            .unwrap_or_else(|| panic!("no front row for {entry}:\n{md}"));
        let cells: Vec<&str> = row.split('|').map(str::trim).collect();
        // | entry | tau | F | theta G4 | theta G1 | theta G2 | holds | shortfall | kept |
        assert_eq!(cells[3], format!("{:.4}", result.fun), "{row}");
        if entry == "alone" {
            assert!(result.terms.is_none());
            assert_eq!(cells[2], "none", "{row}");
            assert!(row.contains("unconstrained"), "{row}");
            // Its Γ4 Θ is its own δ.
            assert_eq!(cells[4], format!("{:.4}", result.fun), "{row}");
            continue;
        }
        let terms = result.terms.as_ref().expect("terms");
        assert_eq!(terms.len(), 3);
        let tau = c
            .jobs
            .iter()
            .find(|j| &j.id == entry)
            .and_then(|j| j.spec.objective.floor())
            .expect("a floor");
        assert_eq!(cells[2], format!("{tau}"), "{row}");
        for (k, t) in terms.iter().enumerate() {
            let theta = t.theta.expect("finite theta");
            assert_eq!(
                cells[4 + k],
                format!("{theta:.4}"),
                "{entry} band {k}: {row}"
            );
        }
        let holds: Vec<String> = terms[1..]
            .iter()
            .map(|t| t.floor_holds.expect("a pass band's floor").to_string())
            .collect();
        assert_eq!(cells[7], holds.join(", "), "{row}");
        let worst = terms[1..]
            .iter()
            .map(|t| (tau.log10() - t.theta.expect("theta").log10()).max(0.0))
            .fold(0.0, f64::max);
        assert_eq!(cells[8], format!("{worst:.4}"), "{row}");
    }
    app.shutdown().await;
    for w in locals {
        w.stop().await;
    }
}

fn tiny_campaign_text() -> String {
    // The same searches as tiny_campaigns()[0], as a file.
    format!(
        "name = \"tiny-searches\"\nfigure = \"table1\"\n{TINY}\n[optimizer]\nmaxfev = 20\n\n\
         [[job]]\nid = \"P-G1\"\ngroup = \"P\"\nrun = 1\npaper_delta = 0.5\nband = \"Gamma_1\"\n\n\
         [[job]]\nid = \"P-G4\"\ngroup = \"P\"\nrun = 4\npaper_delta = 0.039\nband = \"Gamma_4\"\n\n\
         [[job]]\nid = \"S-G4\"\ngroup = \"S\"\nrun = 14\npaper_delta = 0.014\nband = \"Gamma_4\"\n\
         experiment = {{ wave = \"S\" }}\n"
    )
}

/// Two searches and two fixed evaluations on the tiny column.
fn rest_campaign(maxfev: u64, contrast: &str) -> String {
    format!(
        r#"
name = "rest-tiny"
description = "Over REST."
{TINY}
[optimizer]
maxfev = {maxfev}

[[job]]
id = "P-G2"
band = "Gamma_2"

[[job]]
id = "P-G4"
band = "Gamma_4"

[[fixed]]
id = "light"
group = "m"
densities = [0.4, 0.4]

[[fixed]]
id = "contrast"
group = "m"
densities = {contrast}
"#
    )
}

async fn post_toml(api: &support::Api, body: &str, content_type: &str) -> (u16, serde_json::Value) {
    api.post_body("/v1/campaigns", Some(content_type), body.to_owned())
        .await
}

async fn wait_campaign(api: &support::Api, id: &str, timeout: Duration) -> serde_json::Value {
    let t0 = Instant::now();
    loop {
        let (s, v) = api.get(&format!("/v1/campaigns/{id}")).await;
        assert_eq!(s, 200, "{v}");
        if v["status"] != "running" {
            return v;
        }
        assert!(t0.elapsed() < timeout, "campaign {id} not done: {v}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

const PNG: &[u8] = b"\x89PNG\r\n\x1a\n";

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn campaign_over_rest_runs_once_and_reports() {
    let w = support::worker().await;
    let t = support::TestApp::spawn(std::slice::from_ref(&w.url), |c| {
        c.token = Some("T".into());
        c.synchronous_full = false;
    })
    .await;
    let open = t.api.clone();
    let api = t.api.clone().with_token("T");
    let text = rest_campaign(12, "[0.4, 1.0]");

    // Refused before anything is stored.
    let (s, v) = post_toml(&open, &text, "application/toml").await;
    assert_eq!(
        (s, v["error"]["code"].as_str()),
        (401, Some("unauthorized")),
        "{v}"
    );
    let cases = [
        ("name = ", 400, "invalid_request", "line 1"),
        ("description = \"no name\"\n", 400, "invalid_request", "name"),
        (
            "name = \"x\"\n[[job]]\nid = \"a\"\nband = \"Gamma_9\"\n",
            400,
            "invalid_request",
            "job a: band \"Gamma_9\"",
        ),
        (
            "name = \"x\"\n[[job]]\nid = \"a\"\nband = \"G1\"\nexperiment = { column = { k = 1 } }\n",
            400,
            "invalid_experiment",
            "job a: column.k",
        ),
        (
            "name = \"x\"\n[[fixed]]\nid = \"f\"\ndensities = [9.0, 1.0]\nexperiment = { column = { k = 2, n = 8, buffer = 1, crystal = 2, detector = 3 } }\n",
            400,
            "invalid_request",
            "fixed f: densities",
        ),
        (
            "name = \"x\"\n[[fixed]]\nid = \"big\"\nexperiment = { column = { k = 30, n = 5000, buffer = 2, crystal = 8, detector = 4988 } }\n",
            413,
            "too_large",
            "fixed big: column",
        ),
        (
            "name = \"x\"\n[[job]]\nid = \"a\"\nband = \"G1\"\nbnad = 1\n",
            400,
            "invalid_request",
            "job[0]: unknown field `bnad`",
        ),
    ];
    for (body, status, code, needle) in cases {
        let (s, v) = post_toml(&api, body, "application/toml").await;
        assert_eq!(s, status, "{body}: {v}");
        assert_eq!(v["error"]["code"], code, "{body}: {v}");
        let m = v["error"]["message"].as_str().expect("message");
        assert!(m.contains(needle), "{body}: {m}");
    }
    let (s, v) = post_toml(&api, "{\"name\": \"x\"}", "application/json").await;
    assert_eq!(
        (s, v["error"]["code"].as_str()),
        (415, Some("unsupported_media_type")),
        "{v}"
    );
    assert_eq!(t.app.store().row_counts().await.expect("counts").0, 0);
    assert!(t
        .app
        .store()
        .campaigns()
        .await
        .expect("campaigns")
        .is_empty());

    // Submitted: 201, then done in the background.
    let (s, v) = post_toml(&api, &text, "text/plain; charset=utf-8").await;
    assert_eq!(s, 201, "{v}");
    let id = v["id"].as_str().expect("id").to_owned();
    assert_eq!(v["name"], "rest-tiny");
    assert_eq!(v["figure"], "other");
    let entries = |v: &serde_json::Value, k: &str| -> Vec<String> {
        v[k].as_array()
            .expect("entries")
            .iter()
            .map(|e| e["entry"].as_str().expect("entry").to_owned())
            .collect()
    };
    assert_eq!(entries(&v, "jobs"), ["P-G2", "P-G4"]);
    assert_eq!(entries(&v, "fixed"), ["light", "contrast"]);
    let done = wait_campaign(&api, &id, Duration::from_secs(120)).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let mut job_ids = Vec::new();
    for j in done["jobs"].as_array().expect("jobs") {
        assert_eq!(j["status"], "succeeded", "{j}");
        let job_id = j["job_id"].as_str().expect("job_id").to_owned();
        let (s, job) = api.get(&format!("/v1/jobs/{job_id}")).await;
        assert_eq!(s, 200);
        assert_eq!(job["name"], j["entry"]);
        assert_eq!(job["result"]["fun"], j["fun"]);
        assert_eq!(job["nfev"], j["nfev"]);
        assert!(j["nfev"].as_u64().expect("nfev") >= 1);
        job_ids.push(job_id);
    }
    for f in done["fixed"].as_array().expect("fixed") {
        assert_eq!(
            (f["status"].as_str(), &f["error"]),
            (Some("done"), &serde_json::Value::Null),
            "{f}"
        );
    }
    let rows = t.app.store().fixed_evaluations(&id).await.expect("rows");
    assert_eq!(rows.len(), 2);
    for r in &rows {
        let response: proto::EvaluationResponse =
            serde_json::from_str(r.response.as_deref().expect("response")).expect("json");
        assert_eq!(response.band_energy.len(), 5);
        assert!(response.spectrum.is_some());
        assert_eq!(r.worker.as_deref(), Some(w.url.as_str()));
    }
    let (s, list) = api.get("/v1/jobs").await;
    assert_eq!(s, 200);
    assert_eq!(list.as_array().map(Vec::len), Some(2));

    // The same campaign again: the same record and jobs (200), nothing simulated.
    let sims = support::simulations(&w.url).await;
    let (s, again) = post_toml(&api, &text, "application/toml").await;
    assert_eq!(s, 200, "{again}");
    assert_eq!(again["id"], json_str(&id));
    assert_eq!(again["status"], "succeeded", "{again}");
    let again_ids: Vec<&str> = again["jobs"]
        .as_array()
        .expect("jobs")
        .iter()
        .filter_map(|j| j["job_id"].as_str())
        .collect();
    assert_eq!(again_ids, job_ids);
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert_eq!(
        support::simulations(&w.url).await,
        sims,
        "a resubmission simulated"
    );
    let (_, list) = api.get("/v1/jobs").await;
    assert_eq!(list.as_array().map(Vec::len), Some(2));
    let (s, all) = api.get("/v1/campaigns").await;
    assert_eq!(s, 200);
    assert_eq!(all.as_array().map(Vec::len), Some(1));
    assert_eq!(all[0]["id"], json_str(&id));

    // Unknown ids, and no token.
    for path in [
        "/v1/campaigns/nope".to_owned(),
        "/v1/campaigns/nope/report".to_owned(),
        "/v1/jobs/nope/report".to_owned(),
    ] {
        let (s, v) = api.get(&path).await;
        assert_eq!(
            (s, v["error"]["code"].as_str()),
            (404, Some("not_found")),
            "{path}: {v}"
        );
    }
    for path in [
        "/v1/campaigns".to_owned(),
        format!("/v1/campaigns/{id}"),
        format!("/v1/campaigns/{id}/report"),
        format!("/v1/jobs/{}/report", job_ids[0]),
    ] {
        let (s, _) = open.get(&path).await;
        assert_eq!(s, 401, "{path}");
    }

    // The campaign report as a tar archive.
    let (s, content_type, bytes) = api.get_bytes(&format!("/v1/campaigns/{id}/report")).await;
    assert_eq!(s, 200);
    assert_eq!(content_type, "application/x-tar");
    let files = support::untar(&bytes);
    let md = String::from_utf8(files["README.md"].clone()).expect("utf-8");
    assert!(md.contains("# Campaign `rest-tiny`"), "{md}");
    for e in ["P-G2", "P-G4", "light", "contrast"] {
        assert!(md.contains(&format!("| {e} |")), "{e} missing:\n{md}");
    }
    assert!(!md.contains("not run"), "{md}");
    for png in [
        "job-P-G2.png",
        "job-P-G4.png",
        "spectrum-light.png",
        "spectrum-contrast.png",
    ] {
        let data = files
            .get(png)
            .unwrap_or_else(|| panic!("{png} missing: {:?}", files.keys()));
        assert!(data.starts_with(PNG), "{png} is not a PNG");
        assert!(md.contains(&format!("({png})")), "{png} not linked:\n{md}");
    }

    // A job's report: the folder `coordinator run` writes, titled as the job.
    let (s, content_type, bytes) = api
        .get_bytes(&format!("/v1/jobs/{}/report", job_ids[1]))
        .await;
    assert_eq!((s, content_type.as_str()), (200, "application/x-tar"));
    let files = support::untar(&bytes);
    let md = String::from_utf8(files["README.md"].clone()).expect("utf-8");
    assert!(md.starts_with("# Job `P-G4`"), "{md}");
    let mut names: Vec<&String> = files.keys().collect();
    names.sort();
    let mut expected: Vec<String> = coordinator::report::job_files("P-G4").into();
    expected.sort();
    assert_eq!(names, expected.iter().collect::<Vec<_>>());
    for png in ["job-P-G4.png", "spectrum.png"] {
        assert!(
            files.get(png).is_some_and(|d| d.starts_with(PNG)),
            "{png}: {:?}",
            files.keys()
        );
    }
    let result: serde_json::Value = serde_json::from_slice(&files["result.json"]).expect("result");
    assert_eq!(result["id"], json_str(&job_ids[1]));
    assert_eq!(result["status"], "succeeded");
    let csv = String::from_utf8(files["evaluations.csv"].clone()).expect("csv");
    assert!(csv.starts_with("seq,source,"), "{csv}");
    assert_eq!(
        csv.lines().count() as u64,
        1 + result["nfev"].as_u64().expect("nfev")
    );
    // The coordinator never simulates: the best point's spectrum and the homogeneous
    // column's were asked of the worker, once each, and kept; a second report draws the
    // stored answers, the same picture, and asks the worker nothing.
    let after_report = support::simulations(&w.url).await;
    assert_eq!(after_report, sims + 2);
    let (s, _, bytes) = api
        .get_bytes(&format!("/v1/jobs/{}/report", job_ids[1]))
        .await;
    assert_eq!(s, 200);
    assert_eq!(
        support::untar(&bytes)["spectrum.png"],
        files["spectrum.png"]
    );
    assert_eq!(support::simulations(&w.url).await, after_report);
    let sims = after_report;

    // A changed fixed entry is evaluated again; the unchanged one is not.
    let (s, v) = post_toml(&api, &rest_campaign(12, "[1.0, 0.4]"), "application/toml").await;
    assert_eq!(s, 200, "{v}");
    let done = wait_campaign(&api, &id, Duration::from_secs(60)).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(support::simulations(&w.url).await, sims + 1);
    t.stop().await;
    w.stop().await;
}

fn json_str(s: &str) -> serde_json::Value {
    serde_json::Value::String(s.to_owned())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn restart_resumes_pending_fixed_evaluations() {
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("restart.db");
    let config = |workers: Vec<String>| Config {
        db: db.clone(),
        workers,
        synchronous_full: false,
        ..Config::default()
    };
    // No worker: the fixed evaluations stay pending.
    let app = App::start(config(Vec::new())).await.expect("app");
    let only_fixed = format!(
        "name = \"restart\"\n{TINY}\n[[fixed]]\nid = \"a\"\ndensities = [0.4, 0.4]\n\n\
         [[fixed]]\nid = \"b\"\ndensities = [0.4, 1.0]\n"
    );
    let c = Campaign::parse(&only_fixed).unwrap_or_else(|e| panic!("{e}\n{only_fixed}"));
    assert_eq!((c.jobs.len(), c.fixed.len()), (0, 2));
    let s = app.campaigns().submit(&c).await.expect("submit");
    assert!(s.created);
    tokio::time::sleep(Duration::from_millis(200)).await;
    let view = campaign::view(app.store(), &s.campaign)
        .await
        .expect("view");
    assert_eq!(view.status, proto::CampaignStatus::Running);
    assert!(view
        .fixed
        .iter()
        .all(|f| f.status == proto::FixedStatus::Pending));
    app.shutdown().await;

    // Restarted with a worker: both are evaluated, once.
    let w = support::worker().await;
    let app = App::start(config(vec![w.url.clone()]))
        .await
        .expect("restart");
    let t0 = Instant::now();
    loop {
        let view = campaign::view(app.store(), &s.campaign)
            .await
            .expect("view");
        if view.status != proto::CampaignStatus::Running {
            assert_eq!(view.status, proto::CampaignStatus::Succeeded, "{view:?}");
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(60), "{view:?}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert_eq!(support::simulations(&w.url).await, 2);
    app.shutdown().await;
    w.stop().await;
}
