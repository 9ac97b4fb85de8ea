//! `worker bench [--threads N] [--repetitions R] [--wave P|S] [--json] [--gradient]`: both
//! lateral cells of the default column, side by side; with `--gradient`, the exact
//! gradient's time and memory over the value's on the default and meander-scale columns.

use std::process::ExitCode;

use physics::experiment::Wave;
use worker::bench::{BenchReport, GradientReport};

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
    /// Measure the exact gradient's cost over the value's instead (default and meander-scale
    /// columns, P wave).
    #[arg(long)]
    gradient: bool,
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

/// Prints `r` as one line of JSON.
fn print_json(r: &impl serde::Serialize) -> ExitCode {
    match serde_json::to_string(r) {
        Ok(s) => {
            println!("{s}");
            ExitCode::SUCCESS
        }
        Err(e) => super::fail(&e.to_string()),
    }
}

fn gradient_line(r: &GradientReport) -> String {
    let mb = |b: Option<u64>| b.map_or("n/a".to_string(), |b| format!("{:.1} MB", b as f64 / 1e6));
    format!(
        "{:>7}: {} spheres, {} steps, Nc {}, {} band(s), checkpoints every {} steps, {} threads: \
         value {:.1} ms, gradient {:.1} ms ({:.2}x); peak memory value {}, gradient {} \
         (charged {:.1} MB); median of {}",
        r.column,
        r.simulated_particles,
        r.steps,
        r.crystal,
        r.bands,
        r.segment,
        r.threads,
        r.value_wall_s * 1e3,
        r.gradient_wall_s * 1e3,
        r.time_ratio,
        mb(r.value_peak_bytes),
        mb(r.gradient_peak_bytes),
        r.gradient_model_bytes / 1e6,
        r.repetitions,
    )
}

fn run_gradient(args: &Args) -> ExitCode {
    let r = match worker::bench::run_gradient(args.threads, args.repetitions) {
        Ok(r) => r,
        Err(e) => return super::fail(&e.to_string()),
    };
    if args.json {
        return print_json(&r);
    }
    println!("exact gradient over value (band Omega [0.47, 0.79), mu/pi [0, 1))");
    for g in &r {
        println!("{}", gradient_line(g));
    }
    ExitCode::SUCCESS
}

/// Runs the benchmark and prints its report.
pub fn run(args: Args) -> ExitCode {
    if args.gradient {
        return run_gradient(&args);
    }
    let r = match worker::bench::run(args.threads, args.repetitions, args.wave) {
        Ok(r) => r,
        Err(e) => return super::fail(&e.to_string()),
    };
    if args.json {
        return print_json(&r);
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
