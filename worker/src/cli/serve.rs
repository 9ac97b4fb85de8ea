//! `worker serve --listen ADDR --slots N`.

use std::process::ExitCode;

/// Arguments of `worker serve`.
#[derive(clap::Args)]
pub struct Args {}

/// Not yet built.
pub fn run(_args: Args) -> ExitCode {
    super::fail("serve: not built yet")
}
