//! The `worker` command line (API.md "Command lines"): a table of contents; each command
//! lives in its own module under `cli/`.

mod cli;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "worker",
    version,
    about = "Granular phononic crystal column: DEM evaluations"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Measure DEM throughput on the default column (preparation excluded).
    Bench(cli::bench::Args),
    /// Evaluate one request file and print the response JSON.
    Evaluate(cli::evaluate::Args),
    /// Serve evaluations over HTTP.
    // Boxed: its many flags make it far larger than the other variants.
    Serve(Box<cli::serve::Args>),
}

fn main() -> std::process::ExitCode {
    match Cli::parse().command {
        Command::Bench(args) => cli::bench::run(args),
        Command::Evaluate(args) => cli::evaluate::run(args),
        Command::Serve(args) => cli::serve::run(*args),
    }
}
