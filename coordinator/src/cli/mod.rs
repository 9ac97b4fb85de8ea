//! Subcommands. Each exposes `Args` (clap) and `run(Args) -> ExitCode`; exit code 2 means
//! bad input (one line on stderr), 1 a failure, 130 interrupted.

pub mod bench;
pub mod report;
pub mod run;
pub mod serve;

use std::process::ExitCode;

/// `coordinator`: searches over the layer densities of granular phononic crystals (methods
/// `powell`, `lbfgsb` and `global`, the first two with `starts`), stored in SQLite and
/// evaluated by a pool of workers.
#[derive(clap::Parser)]
#[command(version, about)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(clap::Subcommand)]
enum Command {
    /// Serve the REST API (API.md "Coordinator").
    Serve(serve::Args),
    /// Run one job (or a campaign of many) with in-process workers, write its report.
    Run(run::Args),
    /// Write the Markdown + PNG report of a campaign or job from its database.
    Report(report::Args),
    /// Measure the coordinator's overhead per evaluation on a tiny column.
    Bench(bench::Args),
}

/// Dispatches to the subcommand.
pub fn run(cli: Cli) -> ExitCode {
    let runtime = match tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
    {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: cannot start the async runtime: {e}");
            return ExitCode::from(1);
        }
    };
    match cli.command {
        Command::Serve(a) => runtime.block_on(serve::run(a)),
        Command::Run(a) => runtime.block_on(run::run(a)),
        Command::Bench(a) => runtime.block_on(bench::run(a)),
        Command::Report(a) => runtime.block_on(report::run(a)),
    }
}

/// Prints `error: msg` and returns exit code 2.
pub fn fail(msg: &str) -> ExitCode {
    eprintln!("error: {msg}");
    ExitCode::from(2)
}

/// Logs to stderr, filtered by `RUST_LOG` (default `default`).
pub fn init_logging(default: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    // Colour only on a terminal: a log file, journald or CI keeps plain text.
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_writer(std::io::stderr)
        .try_init();
}

/// A token from the environment; empty means none.
pub fn env_token(name: &str) -> Option<String> {
    std::env::var(name).ok().filter(|t| !t.is_empty())
}

/// Resolves on Ctrl-C or SIGTERM (the worker service's signal, shared).
pub use worker::service::shutdown_signal;
