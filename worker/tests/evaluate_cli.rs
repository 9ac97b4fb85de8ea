//! `worker evaluate` end to end (issue 3, API.md "Command lines"): the built binary on a small
//! request prints an `EvaluationResponse` whose band energies are bit-identical to the
//! library's, writes the PNG and CSV it is asked for, and answers bad input with exit code 2
//! and one stderr line naming the field.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use physics::evaluation::{evaluate, Evaluation, PreparedExperiment};
use serde_json::json;
use worker::wire::EvaluationInput;

/// A small column: K = 2, N = 12, buffer 2 + crystal 2 + detector 6 = N - 2 (SPEC 1), so a
/// run takes a fraction of a second.
fn small_request() -> serde_json::Value {
    json!({
        "experiment": {
            "column": {"k": 2, "n": 12, "buffer": 2, "crystal": 2, "detector": 6}
        },
        "densities": [0.7, 1.3],
        "bands": [
            {"omega": [0, 2], "mu_over_pi": [0.0, 0.2]},
            {"omega": [0, 2], "mu_over_pi": [0.2, 0.4]},
            {"omega": [0, 2], "mu_over_pi": [0.4, 0.6]},
            {"omega": [0, 2], "mu_over_pi": [0.6, 0.8]},
            {"omega": [0, 2], "mu_over_pi": [0.8, 1.0]}
        ]
    })
}

fn worker(args: &[&std::ffi::OsStr]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_worker"))
        .arg("evaluate")
        .args(args)
        .output()
        .expect("run the worker binary")
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).expect("write request");
    path
}

/// The library's own evaluation of the request text, parsed by the same serde_json.
fn library(text: &str) -> (PreparedExperiment, Evaluation) {
    let request: proto::EvaluationRequest = serde_json::from_str(text).expect("parse");
    let input = EvaluationInput::try_from(&request).expect("valid");
    let prep = PreparedExperiment::new(&input.experiment).expect("prepare");
    let ev = evaluate(&prep, &input.densities, &input.bands).expect("evaluate");
    (prep, ev)
}

/// The numbers of the JSON array `"key": [...]` in `text`, parsed by Rust's correctly
/// rounded `str::parse`. serde_json's default float parser is not correctly rounded for
/// 17-digit mantissas (it has the `float_roundtrip` feature for that, off in this
/// workspace), so a bit-for-bit comparison reads the printed digits itself.
fn json_numbers(text: &str, key: &str) -> Vec<f64> {
    let start = text
        .find(&format!("\"{key}\""))
        .unwrap_or_else(|| panic!("no {key} in {text}"));
    let open = start + text[start..].find('[').expect("[");
    let close = open + text[open..].find(']').expect("]");
    text[open + 1..close]
        .split(',')
        .map(|s| s.trim().parse::<f64>().expect("a number"))
        .collect()
}

#[test]
fn evaluate_prints_the_response_and_writes_the_files() {
    let dir = tempfile::tempdir().expect("tempdir");
    let text = small_request().to_string();
    let req = write(dir.path(), "request.json", &text);
    let png = dir.path().join("spectrum.png");
    let csv = dir.path().join("velocities.csv");
    let out = worker(&[
        req.as_os_str(),
        "--spectrum-png".as_ref(),
        png.as_os_str(),
        "--velocities-csv".as_ref(),
        csv.as_os_str(),
    ]);
    let stdout = String::from_utf8(out.stdout).expect("utf-8");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "stderr: {stderr}");

    let resp: proto::EvaluationResponse = serde_json::from_str(&stdout).expect("response");
    let (prep, ev) = library(&text);
    assert_eq!(resp.band_energy.len(), 5, "one value per band");
    let printed = json_numbers(&stdout, "band_energy");
    assert_eq!(printed.len(), 5);
    for (i, (a, b)) in printed.iter().zip(&ev.band_energy).enumerate() {
        // The same computation on the same input: equal to the last bit.
        assert_eq!(a.to_bits(), b.to_bits(), "band {i}: {a:e} vs {b:e}");
        assert!(*b > 0.0, "band {i} holds energy");
    }
    assert_eq!(resp.steps, prep.plan.steps as u64);
    assert_eq!(resp.time_step, prep.plan.dt);
    assert_eq!(resp.particles, 4 * 2 * 2 * 12);
    assert_eq!(resp.fingerprint.len(), 32);
    assert!(resp.spectrum.is_none());
    assert!(resp.elapsed_s > 0.0);

    // The PNG: the signature, an IHDR of the plot's size, and a real picture's bytes.
    let bytes = std::fs::read(&png).expect("png written");
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    assert_eq!(&bytes[12..16], b"IHDR");
    let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    assert_eq!((be(&bytes[16..20]), be(&bytes[20..24])), plot::SIZE);
    assert!(bytes.len() > 20_000, "PNG of {} bytes", bytes.len());

    // The CSV: header t, v0..v{2N-1}; one row per sample; every value back bit for bit.
    let csv = std::fs::read_to_string(&csv).expect("csv written");
    let lines: Vec<&str> = csv.lines().collect();
    let rec = &ev.recording;
    assert_eq!(rec.layers, 24);
    assert_eq!(lines.len(), rec.samples + 1, "header + one row per sample");
    let header: Vec<&str> = lines[0].split(',').collect();
    assert_eq!(header.len(), 2 * 12 + 1);
    assert_eq!(header[0], "t");
    for (k, h) in header[1..].iter().enumerate() {
        assert_eq!(*h, format!("v{k}"));
    }
    for (l, line) in lines[1..].iter().enumerate() {
        let row: Vec<f64> = line
            .split(',')
            .map(|s| s.parse().expect("number"))
            .collect();
        assert_eq!(row.len(), 25, "row {l}");
        assert_eq!(
            row[0].to_bits(),
            (l as f64 * rec.dt_s).to_bits(),
            "t at {l}"
        );
        for k in 0..rec.layers {
            assert_eq!(row[k + 1].to_bits(), rec.at(k, l).to_bits(), "v{k} at {l}");
        }
    }
    // The pulse is in the record: the actuator grip layers move.
    assert!(rec.layer(1).iter().any(|v| v.abs() > 0.0));
}

#[test]
fn evaluate_with_spectrum_true_carries_the_grid() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut v = small_request();
    v["spectrum"] = json!(true);
    let req = write(dir.path(), "request.json", &v.to_string());
    let out = worker(&[req.as_os_str()]);
    assert_eq!(out.status.code(), Some(0));
    let resp: proto::EvaluationResponse = serde_json::from_slice(&out.stdout).expect("json");
    let grid = resp.spectrum.expect("grid");
    assert!(grid.is_consistent());
    // Detector window of this column: 2 Nd = 12 layers -> mu rows 0..=6.
    assert_eq!(grid.mu.len(), 7);
    assert_eq!(grid.mu[6], 1.0);
}

/// Runs the worker on `args` and checks the bad-input contract: exit 2, nothing on stdout,
/// one stderr line that contains `field`.
fn assert_bad_input(args: &[&std::ffi::OsStr], field: &str, what: &str) {
    let out = worker(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{what}: stderr {stderr}");
    assert!(out.stdout.is_empty(), "{what}: stdout not empty");
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "{what}: one line, got {stderr:?}");
    assert!(lines[0].starts_with("error: "), "{what}: {}", lines[0]);
    assert!(
        lines[0].contains(field),
        "{what}: {:?} lacks {field:?}",
        lines[0]
    );
}

#[test]
fn bad_input_exits_2_with_one_line_naming_the_field() {
    let dir = tempfile::tempdir().expect("tempdir");
    let with = |f: &dyn Fn(&mut serde_json::Value)| {
        let mut v = small_request();
        f(&mut v);
        v.to_string()
    };
    let cases: Vec<(&str, String, &str)> = vec![
        (
            "unknown top-level field",
            with(&|v| v["densitys"] = json!([1.0, 1.0])),
            "densitys",
        ),
        (
            "unknown nested field",
            with(&|v| v["experiment"]["column"]["kk"] = json!(3)),
            "experiment.column.kk",
        ),
        (
            "densities of the wrong length",
            with(&|v| v["densities"] = json!([1.0])),
            "densities",
        ),
        (
            "negative density",
            with(&|v| v["densities"] = json!([1.0, -1])),
            "densities[1]",
        ),
        (
            "density above the range",
            with(&|v| v["densities"] = json!([1.7, 1.0])),
            "densities[0]",
        ),
        (
            "invalid experiment value",
            with(&|v| v["experiment"]["column"]["k"] = json!(1)),
            "column.k",
        ),
        (
            "column that does not add up",
            with(&|v| v["experiment"]["column"]["detector"] = json!(5)),
            "column",
        ),
        (
            "empty band",
            with(&|v| v["bands"][2]["omega"] = json!([2, 2])),
            "bands[2].omega",
        ),
        (
            "missing densities",
            json!({"experiment": {}}).to_string(),
            "densities",
        ),
        (
            "wrong type",
            with(&|v| v["experiment"]["time_step_safety"] = json!("small")),
            "experiment.time_step_safety",
        ),
        (
            "unknown wave",
            with(&|v| v["experiment"]["wave"] = json!("Q")),
            "experiment.wave",
        ),
        (
            "unknown lateral cell",
            with(&|v| v["experiment"]["lateral"] = json!("primitive")),
            "experiment.lateral",
        ),
        // JSON has no NaN: the literal is malformed JSON, rejected by the parser.
        (
            "NaN density",
            r#"{"densities": [NaN, 1.0]}"#.to_string(),
            "request",
        ),
        (
            "malformed JSON",
            r#"{"densities": [1.0, 1.0]"#.to_string(),
            "request",
        ),
    ];
    for (i, (what, text, field)) in cases.iter().enumerate() {
        let req = write(dir.path(), &format!("bad{i}.json"), text);
        assert_bad_input(&[req.as_os_str()], field, what);
    }

    let missing = dir.path().join("no-such-request.json");
    assert_bad_input(&[missing.as_os_str()], "request", "missing file");

    // An output file that cannot be created names its option.
    let good = write(dir.path(), "good.json", &small_request().to_string());
    let nowhere = dir.path().join("no-such-dir").join("x.png");
    assert_bad_input(
        &[
            good.as_os_str(),
            "--spectrum-png".as_ref(),
            nowhere.as_os_str(),
        ],
        "--spectrum-png",
        "unwritable PNG",
    );
    let nowhere = dir.path().join("no-such-dir").join("x.csv");
    assert_bad_input(
        &[
            good.as_os_str(),
            "--velocities-csv".as_ref(),
            nowhere.as_os_str(),
        ],
        "--velocities-csv",
        "unwritable CSV",
    );
}
