//! `coordinator report` on a database `coordinator run` wrote: `--job ID` and the job file
//! give the same files as `run`, by the same function; what is not there exits non-zero
//! naming what was looked for.

use std::collections::BTreeSet;
use std::path::Path;
use std::process::{Command, Output};

const JOB: &str = r#"name = "tiny-report"
[experiment.column]
k = 2
n = 8
buffer = 1
crystal = 2
detector = 3
[band]
omega = [0.0, 2.0]
mu_over_pi = [0.2, 0.4]
[optimizer]
maxfev = 6
"#;

fn coordinator() -> Command {
    Command::new(env!("CARGO_BIN_EXE_coordinator"))
}

fn names(dir: &Path) -> BTreeSet<String> {
    std::fs::read_dir(dir)
        .expect("read dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect()
}

fn png_size(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).expect("png");
    assert!(
        bytes.starts_with(b"\x89PNG\r\n\x1a\n"),
        "{}",
        path.display()
    );
    let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    (be(&bytes[16..20]), be(&bytes[20..24]))
}

fn text(out: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn report_writes_what_run_writes_and_misses_fail() {
    let dir = tempfile::tempdir().expect("dir");
    let job_file = dir.path().join("job.toml");
    std::fs::write(&job_file, JOB).expect("write");
    let db = dir.path().join("r.db");
    let run_dir = dir.path().join("run");
    let out = coordinator()
        .arg("run")
        .arg(&job_file)
        .args(["--local-workers", "1", "--quiet", "--json", "--db"])
        .arg(&db)
        .arg("--report")
        .arg(&run_dir)
        .output()
        .expect("run");
    let (stdout, stderr) = text(&out);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    let job: serde_json::Value = serde_json::from_str(&stdout).expect("the job on stdout");
    let id = job["id"].as_str().expect("id").to_owned();

    // run's folder: exactly the job report's files.
    let expected: BTreeSet<String> = coordinator::report::job_files("tiny-report")
        .into_iter()
        .collect();
    assert_eq!(names(&run_dir), expected);
    // The spectrum: the best crystal beside the homogeneous column, one note line.
    assert_eq!(png_size(&run_dir.join("spectrum.png")), plot::size(2, 1));
    assert_eq!(
        png_size(&run_dir.join("job-tiny-report.png")),
        plot::charts::JOB_FIGURE_SIZE
    );
    let md = std::fs::read_to_string(run_dir.join("README.md")).expect("README");
    assert!(md.starts_with("# Job `tiny-report`"), "{md}");
    assert!(!md.contains("Campaign") && !md.contains("paper"), "{md}");
    assert!(md.contains(" dB |"), "the suppression in dB:\n{md}");

    // report --job ID and report JOB-FILE: the same names, no worker needed (the spectra
    // were stored by run).
    let by_id = dir.path().join("by-id");
    let out = coordinator()
        .args(["report", "--job", &id, "--db"])
        .arg(&db)
        .arg("--out")
        .arg(&by_id)
        .output()
        .expect("report --job");
    assert_eq!(out.status.code(), Some(0), "{}", text(&out).1);
    assert_eq!(names(&by_id), expected);
    assert_eq!(
        std::fs::read(by_id.join("spectrum.png")).expect("png"),
        std::fs::read(run_dir.join("spectrum.png")).expect("png"),
        "the same picture from the stored answers"
    );
    let by_file = dir.path().join("by-file");
    let out = coordinator()
        .arg("report")
        .arg(&job_file)
        .arg("--db")
        .arg(&db)
        .arg("--out")
        .arg(&by_file)
        .output()
        .expect("report FILE");
    assert_eq!(out.status.code(), Some(0), "{}", text(&out).1);
    assert_eq!(names(&by_file), expected);

    // A job id that is not there: non-zero, the id named.
    let out = coordinator()
        .args(["report", "--job", "no-such-job-42", "--db"])
        .arg(&db)
        .arg("--out")
        .arg(dir.path().join("missing"))
        .output()
        .expect("report missing");
    let (_, stderr) = text(&out);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("no-such-job-42"), "{stderr}");
    assert!(!dir.path().join("missing").exists());

    // A job file whose request was never run, and a campaign with nothing stored.
    let other = dir.path().join("other.toml");
    std::fs::write(&other, JOB.replace("maxfev = 6", "maxfev = 7")).expect("write");
    let out = coordinator()
        .arg("report")
        .arg(&other)
        .arg("--db")
        .arg(&db)
        .output()
        .expect("report other");
    let (_, stderr) = text(&out);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("tiny-report"), "{stderr}");
    let campaign = dir.path().join("camp.toml");
    std::fs::write(
        &campaign,
        "name = \"never-run\"\nfigure = \"table1\"\n\n[[job]]\nid = \"a\"\nband = \"Gamma_1\"\n",
    )
    .expect("write");
    let out = coordinator()
        .arg("report")
        .arg(&campaign)
        .arg("--db")
        .arg(&db)
        .output()
        .expect("report campaign");
    let (_, stderr) = text(&out);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("never-run"), "{stderr}");

    // --job and a file together: a usage error.
    let out = coordinator()
        .arg("report")
        .arg(&job_file)
        .args(["--job", &id, "--db"])
        .arg(&db)
        .output()
        .expect("report both");
    assert_eq!(out.status.code(), Some(2), "{}", text(&out).1);
}
