//! The `worker` command line: `bench`, `evaluate`, `serve` (API.md "Command lines").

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
    Bench {
        /// Rayon threads.
        #[arg(long, default_value_t = 1)]
        threads: usize,
        /// Pulse simulations measured (the median is reported).
        #[arg(long, default_value_t = 5)]
        repetitions: usize,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Bench {
            threads,
            repetitions,
            json,
        } => match worker::bench::run(threads, repetitions) {
            Ok(r) if json => match serde_json::to_string(&r) {
                Ok(s) => {
                    println!("{s}");
                    std::process::ExitCode::SUCCESS
                }
                Err(e) => fail(&e.to_string()),
            },
            Ok(r) => {
                println!(
                    "{} particles, {} contacts, {} threads, {} steps: {:.2} M particle-steps/s, \
                     {:.2} M contact updates/s, {:.1} us/step, pulse {:.3} s (median of {}); \
                     prepare {:.3} s, plan {:.3} s",
                    r.particles,
                    r.contacts,
                    r.threads,
                    r.steps,
                    r.particle_steps_per_s / 1e6,
                    r.contact_updates_per_s / 1e6,
                    r.step_wall_s * 1e6,
                    r.pulse_wall_s,
                    r.repetitions,
                    r.prepare_wall_s,
                    r.plan_wall_s
                );
                std::process::ExitCode::SUCCESS
            }
            Err(e) => fail(&e.to_string()),
        },
    }
}

fn fail(msg: &str) -> std::process::ExitCode {
    eprintln!("error: {msg}");
    std::process::ExitCode::from(2)
}
