//! `coordinator bench [--evaluations N] [--in-flight M] [--watch]`: prints the overhead report
//! as JSON (one Powell search on a real worker; or, with `--in-flight`, a global screen of
//! `2^--crystal` layouts against a stand-in worker keeping M evaluations out; with
//! `--watch`, that screen followed over `GET /v1/jobs/{id}/events`, then its
//! `evaluations.csv` streamed while the process's memory is sampled).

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
    /// Keep this many evaluations in flight (a global screen against a stand-in worker).
    #[arg(long)]
    in_flight: Option<usize>,
    /// Crystal layers of the `--in-flight` or `--watch` screen: `2^crystal` evaluations.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(2..=18))]
    crystal: u32,
    /// Follow the screen's events over HTTP and stream its evaluations.csv: event latency
    /// and the memory the CSV costs (`--crystal 17`: 131,072 rows).
    #[arg(long)]
    watch: bool,
    /// With `--watch`: the stand-in worker's time per evaluation, ms.
    #[arg(long, default_value_t = 0)]
    delay_ms: u64,
}

fn to_json<T: serde::Serialize>(r: &T) -> coordinator::error::Result<String> {
    serde_json::to_string_pretty(r)
        .map_err(|e| coordinator::error::Error::Internal(format!("report: {e}")))
}

/// Runs `coordinator bench`.
pub async fn run(args: Args) -> ExitCode {
    super::init_logging("warn");
    let report = match args.in_flight {
        _ if args.watch => coordinator::bench::run_watch(
            args.crystal,
            args.in_flight.unwrap_or(8).max(1),
            std::time::Duration::from_millis(args.delay_ms),
        )
        .await
        .and_then(|r| to_json(&r)),
        Some(m) => coordinator::bench::run_concurrent(args.crystal, m.max(1), !args.no_fsync)
            .await
            .and_then(|r| to_json(&r)),
        None => coordinator::bench::run(args.evaluations, !args.no_fsync)
            .await
            .and_then(|r| to_json(&r)),
    };
    match report {
        Ok(s) => {
            println!("{s}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}
