//! `worker bench [--threads N] [--repetitions R] [--wave P|S] [--json]`: both lateral cells
//! of the default column, side by side.

use std::process::ExitCode;

use physics::experiment::Wave;
use worker::bench::BenchReport;

/// Arguments of `worker bench`.
#[derive(clap::Args)]
pub struct Args {
    /// Rayon threads.
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Pulse simulations and evaluations measured per cell (the median is reported).
    #[arg(long, default_value_t = 5)]
    repetitions: usize,
    /// Wave of the default experiment: P or S.
    #[arg(long, default_value = "P", value_parser = parse_wave)]
    wave: Wave,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

fn parse_wave(s: &str) -> Result<Wave, String> {
    match s {
        "P" => Ok(Wave::P),
        "S" => Ok(Wave::S),
        _ => Err(format!("must be P or S, got {s:?}")),
    }
}

fn line(r: &BenchReport) -> String {
    format!(
        "{:>7}: {} of {} particles simulated, {} contacts, {} threads, {} steps: \
         evaluation {:.1} ms, pulse {:.1} ms ({:.1} us/step, {:.2} M particle-steps/s); \
         cold start {:.1} ms (prepare {:.1}, plan {:.1}); median of {}",
        r.lateral,
        r.simulated_particles,
        r.particles,
        r.contacts,
        r.threads,
        r.steps,
        r.evaluation_wall_s * 1e3,
        r.pulse_wall_s * 1e3,
        r.step_wall_s * 1e6,
        r.particle_steps_per_s / 1e6,
        (r.prepare_wall_s + r.plan_wall_s) * 1e3,
        r.prepare_wall_s * 1e3,
        r.plan_wall_s * 1e3,
        r.repetitions,
    )
}

/// Runs the benchmark and prints its report.
pub fn run(args: Args) -> ExitCode {
    let r = match worker::bench::run(args.threads, args.repetitions, args.wave) {
        Ok(r) => r,
        Err(e) => return super::fail(&e.to_string()),
    };
    if args.json {
        return match serde_json::to_string(&r) {
            Ok(s) => {
                println!("{s}");
                ExitCode::SUCCESS
            }
            Err(e) => super::fail(&e.to_string()),
        };
    }
    println!("{} wave, default column", r.wave);
    println!("{}", line(&r.reduced));
    println!("{}", line(&r.full));
    println!(
        "reduced/full: evaluation {:.1}x faster, cold start {:.1}x faster",
        r.evaluation_speedup, r.cold_start_speedup
    );
    ExitCode::SUCCESS
}
