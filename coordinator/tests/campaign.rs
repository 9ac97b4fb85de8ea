//! Campaigns end to end on tiny columns: every example file parses, a campaign of three
//! searches and a few fixed evaluations runs over real local workers, and its report (and
//! the `coordinator report` command) lists every entry and draws the PNGs.

use std::path::{Path, PathBuf};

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
}

const TINY: &str = r#"
[experiment.column]
k = 2
n = 8
buffer = 1
crystal = 2
detector = 3
"#;

fn tiny_campaigns() -> Vec<Campaign> {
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
    [searches, meander, sweep]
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
        let outcome = campaign::run(&app, &db, c, &|_| {}).await.expect("run");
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
    let again = campaign::run(&app, &db, &campaigns[0], &|_| {})
        .await
        .expect("rerun");
    assert_eq!(again.jobs.len(), 3);
    assert_eq!(app.store().jobs().await.expect("jobs").len(), before);

    for c in &campaigns {
        let out = dir.path().join(format!("{}-report", c.name));
        let w = coordinator::figures::write(app.store(), &db, c, &out)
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

    // The command line reads the same database (no workers needed).
    let file = dir.path().join("tiny-searches.toml");
    std::fs::write(&file, tiny_campaign_text()).expect("write");
    let out = dir.path().join("cli-report");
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
    assert!(md.contains("| P-G1 |") && md.contains("| S-G4 |"));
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
