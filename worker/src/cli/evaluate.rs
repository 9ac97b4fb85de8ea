//! `worker evaluate REQUEST.json [--spectrum-png FILE] [--velocities-csv FILE]` (API.md
//! "Command lines"): one evaluation, the response JSON on stdout.
//!
//! Exit codes: 0 success; 2 bad input (unreadable request, malformed JSON, an unknown field,
//! an invalid value, an output file that cannot be written), with one line
//! `error: FIELD: RULE` on stderr; 1 a simulation that failed on valid input. Output files
//! are written before the JSON is printed, so a failure prints nothing on stdout.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use physics::dem::Recording;
use physics::evaluation::PreparedExperiment;
use physics::experiment::Direction;
use physics::Error;
use plot::{spectrum_png, PlotInfo};
use worker::wire::{self, EvaluationInput};

/// Arguments of `worker evaluate`.
#[derive(clap::Args)]
pub struct Args {
    /// The evaluation request (API.md `POST /v1/evaluate` body).
    request: PathBuf,
    /// Also draw the forward spectrum as a PNG, the request's bands outlined.
    #[arg(long, value_name = "FILE")]
    spectrum_png: Option<PathBuf>,
    /// Also write the recorded layer velocities as CSV (`t,v0,...,v{2N-1}`, s and m/s).
    #[arg(long, value_name = "FILE")]
    velocities_csv: Option<PathBuf>,
}

/// Why the command stopped: bad input (exit 2) or a failed simulation (exit 1).
enum Failure {
    Input(String),
    Simulation(String),
}

impl From<Error> for Failure {
    fn from(e: Error) -> Self {
        match e {
            Error::Simulation(_) | Error::Cancelled(_) => Failure::Simulation(e.to_string()),
            _ => Failure::Input(e.to_string()),
        }
    }
}

/// One line, whatever the message holds.
fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// Runs one evaluation and prints its response.
pub fn run(args: Args) -> ExitCode {
    match evaluate_request(&args) {
        Ok(json) => {
            let mut out = std::io::stdout().lock();
            match writeln!(out, "{json}").and_then(|()| out.flush()) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => {
                    eprintln!("error: stdout: {}", one_line(&e.to_string()));
                    ExitCode::from(1)
                }
            }
        }
        Err(Failure::Input(msg)) => super::fail(&one_line(&msg)),
        Err(Failure::Simulation(msg)) => {
            eprintln!("error: {}", one_line(&msg));
            ExitCode::from(1)
        }
    }
}

fn evaluate_request(args: &Args) -> Result<String, Failure> {
    let path = &args.request;
    let text = std::fs::read_to_string(path)
        .map_err(|e| Failure::Input(format!("request: cannot read {}: {e}", path.display())))?;
    let request: proto::EvaluationRequest =
        serde_json::from_str(&text).map_err(|e| Failure::Input(parse_error(&text, path, &e)))?;
    let input = EvaluationInput::try_from(&request)?;

    let start = Instant::now();
    let prep = PreparedExperiment::new(&input.experiment)?;
    let ev = wire::evaluate_input(&prep, &input, &physics::Cancel::new())?;
    let elapsed_s = start.elapsed().as_secs_f64();

    if let Some(png) = &args.spectrum_png {
        let grid = ev.spectrum.energy(Direction::Forward);
        // The bands of the request, outlined where they are.
        spectrum_png(png, &grid, &PlotInfo::of(&prep), &input.bands).map_err(|e| match e {
            Error::Invalid { rule, .. } => Failure::Input(format!("--spectrum-png: {rule}")),
            e => Failure::from(e),
        })?;
    }
    if let Some(csv) = &args.velocities_csv {
        write_velocities(csv, &ev.recording).map_err(|e| {
            Failure::Input(format!(
                "--velocities-csv: cannot write {}: {e}",
                csv.display()
            ))
        })?;
    }
    let response = wire::response(&input, &prep, &ev, elapsed_s);
    serde_json::to_string_pretty(&response)
        .map_err(|e| Failure::Simulation(format!("response: {e}")))
}

/// `request: FIELD: MESSAGE` for a request that does not parse into the wire types.
///
/// serde_json's message names an unknown or missing field but not where a value of the wrong
/// type or an unknown variant sits, so the dotted path of the value at the error's position
/// (`experiment.time_step_safety`, `densities[1]`) is put in front. Syntax errors (malformed
/// JSON) name the file and the position instead.
fn parse_error(text: &str, path: &Path, e: &serde_json::Error) -> String {
    if !e.is_data() {
        return format!("request: {}: {e}", path.display());
    }
    // A missing field is reported just after the closing brace of the object that lacks it,
    // so the path is that object's.
    let at = json_path_at(text, byte_offset(text, e.line(), e.column()));
    let msg = e.to_string();
    if at.is_empty() {
        format!("request: {msg}")
    } else {
        format!("request: {}: {msg}", join_path(&at))
    }
}

/// Byte offset of serde_json's (1-based line, column) position in `text`.
fn byte_offset(text: &str, line: usize, column: usize) -> usize {
    let start: usize = text
        .split_inclusive('\n')
        .take(line.saturating_sub(1))
        .map(str::len)
        .sum();
    let mut at = (start + column).min(text.len());
    while !text.is_char_boundary(at) {
        at -= 1;
    }
    at
}

/// One step of a JSON path.
#[derive(Debug, Clone, PartialEq)]
enum Step {
    Key(String),
    Index(usize),
}

fn join_path(steps: &[Step]) -> String {
    let mut out = String::new();
    for s in steps {
        match s {
            Step::Key(k) if out.is_empty() => out.push_str(k),
            Step::Key(k) => {
                out.push('.');
                out.push_str(k);
            }
            Step::Index(i) => out.push_str(&format!("[{i}]")),
        }
    }
    out
}

/// The path of the value being read at byte `offset` of the JSON `text`: a scan of the
/// containers opened before it, with the current key of each object and index of each array.
fn json_path_at(text: &str, offset: usize) -> Vec<Step> {
    // (step, whether an object expects a key next)
    let mut stack: Vec<(Option<Step>, bool)> = Vec::new();
    let mut chars = text[..offset].char_indices();
    while let Some((_, c)) = chars.next() {
        match c {
            '"' => {
                let mut s = String::new();
                let mut escaped = false;
                for (_, c) in chars.by_ref() {
                    if escaped {
                        s.push(c);
                        escaped = false;
                    } else if c == '\\' {
                        escaped = true;
                    } else if c == '"' {
                        break;
                    } else {
                        s.push(c);
                    }
                }
                if let Some((step, expects_key)) = stack.last_mut() {
                    if *expects_key {
                        *step = Some(Step::Key(s));
                        *expects_key = false;
                    }
                }
            }
            '{' => stack.push((None, true)),
            '[' => stack.push((Some(Step::Index(0)), false)),
            '}' | ']' => {
                stack.pop();
            }
            ',' => {
                if let Some((step, expects_key)) = stack.last_mut() {
                    match step {
                        Some(Step::Index(i)) => *i += 1,
                        _ => *expects_key = true,
                    }
                }
            }
            _ => {}
        }
    }
    stack.into_iter().filter_map(|(s, _)| s).collect()
}

/// The recording as CSV: header `t,v0,...,v{2N-1}`, then one row per sample `l` with
/// `t_l = l dt_s` in s and each layer's velocity in m/s, in Rust's shortest round-trip
/// exponent form (`1.2345e-7`), so every value reads back bit for bit.
fn write_velocities(path: &Path, rec: &Recording) -> std::io::Result<()> {
    let mut w = BufWriter::new(File::create(path)?);
    write!(w, "t")?;
    for k in 0..rec.layers {
        write!(w, ",v{k}")?;
    }
    writeln!(w)?;
    for l in 0..rec.samples {
        write!(w, "{:e}", l as f64 * rec.dt_s)?;
        for k in 0..rec.layers {
            write!(w, ",{:e}", rec.at(k, l))?;
        }
        writeln!(w)?;
    }
    w.flush()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn path_of(text: &str) -> String {
        let e = serde_json::from_str::<proto::EvaluationRequest>(text).expect_err("bad");
        parse_error(text, Path::new("r.json"), &e)
    }

    #[test]
    fn parse_errors_name_the_field() {
        for (text, expect) in [
            (
                r#"{"experiment": {"time_step_safety": "small"}, "densities": [1]}"#,
                "request: experiment.time_step_safety: invalid type",
            ),
            (
                r#"{"densities": [1.0, "x"]}"#,
                "request: densities[1]: invalid type",
            ),
            (
                r#"{"experiment": {"wave": "Q"}, "densities": []}"#,
                "request: experiment.wave: unknown variant `Q`",
            ),
            (
                "{\n  \"experiment\": {\"column\": {\"kk\": 3}},\n  \"densities\": []\n}",
                "request: experiment.column.kk: unknown field `kk`",
            ),
            (
                r#"{"experiment": {"column": {"k": 3}}}"#,
                "request: missing field `densities`",
            ),
            (
                r#"{"densities": [1], "bands": [{"omega": [0, 2]}]}"#,
                "request: bands[0]: missing field `mu_over_pi`",
            ),
            (
                "{\n \"bands\": [ {\"omega\": [0, 2]\n  } ],\n \"densities\": [1]\n}",
                "request: bands[0]: missing field `mu_over_pi`",
            ),
            (
                r#"{"densities": [1.0, 1.0]"#,
                "request: r.json: EOF while parsing",
            ),
            (r#"{"densities": [NaN]}"#, "request: r.json: expected value"),
        ] {
            let got = path_of(text);
            assert!(got.starts_with(expect), "{text}: {got}");
        }
    }

    #[test]
    fn paths_skip_strings_and_escapes() {
        let text = r#"{"a": {"b,{[": "x\"]}", "c": [1, {"d": [0, 0, 7"#;
        let steps = json_path_at(text, text.len());
        assert_eq!(join_path(&steps), "a.c[1].d[2]");
        assert_eq!(byte_offset("ab\ncd", 2, 1), 4);
        assert_eq!(byte_offset("ab", 1, 99), 2);
    }
}
