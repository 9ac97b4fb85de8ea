//! `coordinator bench [--evaluations N]`: prints the overhead report as JSON.

use std::process::ExitCode;

/// Arguments of `coordinator bench`.
#[derive(clap::Args)]
pub struct Args {
    /// Evaluations of the measured search.
    #[arg(long, default_value_t = 300)]
    evaluations: usize,
    /// Measure without an fsync per commit (as `serve --no-fsync`).
    #[arg(long)]
    no_fsync: bool,
}

/// Runs `coordinator bench`.
pub async fn run(args: Args) -> ExitCode {
    super::init_logging("warn");
    match coordinator::bench::run(args.evaluations, !args.no_fsync).await {
        Ok(r) => match serde_json::to_string_pretty(&r) {
            Ok(s) => {
                println!("{s}");
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(1)
            }
        },
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}
