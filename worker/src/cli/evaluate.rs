//! `worker evaluate REQUEST.json [--spectrum-png FILE] [--velocities-csv FILE]`.

use std::process::ExitCode;

/// Arguments of `worker evaluate`.
#[derive(clap::Args)]
pub struct Args {
    /// The evaluation request (API.md `POST /v1/evaluate` body).
    request: std::path::PathBuf,
}

/// Not yet built.
pub fn run(_args: Args) -> ExitCode {
    super::fail("evaluate: not built yet")
}
