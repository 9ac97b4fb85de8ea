//! `worker bench [--threads N] [--repetitions R] [--json]`.

use std::process::ExitCode;

/// Arguments of `worker bench`.
#[derive(clap::Args)]
pub struct Args {
    /// Rayon threads.
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Pulse simulations measured (the median is reported).
    #[arg(long, default_value_t = 5)]
    repetitions: usize,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

/// Runs the benchmark and prints its report.
pub fn run(args: Args) -> ExitCode {
    let r = match worker::bench::run(args.threads, args.repetitions) {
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
    ExitCode::SUCCESS
}
