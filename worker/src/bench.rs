//! The `worker bench` measurement: the default column (P or S wave, SPEC defaults) on both
//! lateral cells side by side, so their ratio comes from one run on one machine state.
//!
//! Per cell: the cold start of a new experiment (preparation and plan, each once), then the
//! median of `repetitions` pulse simulations and of as many whole evaluations (pulse,
//! spectrum and the five stripes) on the warm column.

use std::time::Instant;

use physics::dem;
use physics::evaluation::{self, PreparedExperiment};
use physics::experiment::{Experiment, Lateral, Wave};
use physics::spectrum::Band;
use physics::{Error, Result};

/// One lateral cell's figures; medians over the repetitions.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BenchReport {
    /// `"reduced"` or `"full"`.
    pub lateral: &'static str,
    /// Spheres in the column the experiment names, `4 K^2 N`.
    pub particles: usize,
    /// Spheres integrated.
    pub simulated_particles: usize,
    /// Contacts in the pulse-time assembly.
    pub contacts: usize,
    /// Rayon threads used.
    pub threads: usize,
    /// Steps of one pulse simulation.
    pub steps: usize,
    /// Repetitions measured.
    pub repetitions: usize,
    /// Median integrated particle-steps per second.
    pub particle_steps_per_s: f64,
    /// Median contact updates per second.
    pub contact_updates_per_s: f64,
    /// Median wall time per step, s.
    pub step_wall_s: f64,
    /// Median wall time of one pulse simulation, s.
    pub pulse_wall_s: f64,
    /// Median wall time of one whole evaluation on the warm column, s.
    pub evaluation_wall_s: f64,
    /// Wall time of the preparation (done once per column), s.
    pub prepare_wall_s: f64,
    /// Wall time of the plan, the time-step estimate (done once per experiment), s.
    pub plan_wall_s: f64,
}

/// Both cells and how much faster the reduced one is.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BenchComparison {
    /// `"P"` or `"S"`.
    pub wave: &'static str,
    /// The reduced cell.
    pub reduced: BenchReport,
    /// The full `K x K` cell.
    pub full: BenchReport,
    /// Full over reduced median evaluation wall time.
    pub evaluation_speedup: f64,
    /// Full over reduced cold start (preparation + plan).
    pub cold_start_speedup: f64,
}

fn median(mut walls: Vec<f64>) -> f64 {
    walls.sort_by(f64::total_cmp);
    walls[walls.len() / 2]
}

/// Measures one lateral cell.
fn measure(exp: &Experiment, threads: usize, repetitions: usize) -> Result<BenchReport> {
    let t = Instant::now();
    let column = std::sync::Arc::new(evaluation::prepare_column(exp)?);
    let prepare_wall_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let prep = PreparedExperiment::with_column(exp, column)?;
    let plan_wall_s = t.elapsed().as_secs_f64();
    let densities = vec![1.0; exp.column.crystal];
    let bands: Vec<Band> = (1..=5).map(Band::stripe).collect();
    let contacts = prep
        .column
        .pulse_assembly(&exp.cell_layer_densities(&densities))
        .contacts()
        .len();
    let repetitions = repetitions.max(1);
    let mut pulses = Vec::with_capacity(repetitions);
    let mut evaluations = Vec::with_capacity(repetitions);
    for _ in 0..repetitions {
        let t = Instant::now();
        let rec = dem::simulate(&prep.column, exp, &prep.plan, &densities)?;
        pulses.push(t.elapsed().as_secs_f64());
        std::hint::black_box(rec);
        let t = Instant::now();
        let ev = evaluation::evaluate(&prep, &densities, &bands)?;
        evaluations.push(t.elapsed().as_secs_f64());
        std::hint::black_box(ev);
    }
    let pulse_wall_s = median(pulses);
    let simulated_particles = prep.column.assembly.len();
    let step_wall_s = pulse_wall_s / prep.plan.steps as f64;
    Ok(BenchReport {
        lateral: match exp.lateral {
            Lateral::Reduced => "reduced",
            Lateral::Full => "full",
        },
        particles: exp.column.particles(),
        simulated_particles,
        contacts,
        threads,
        steps: prep.plan.steps,
        repetitions,
        particle_steps_per_s: simulated_particles as f64 / step_wall_s,
        contact_updates_per_s: contacts as f64 / step_wall_s,
        step_wall_s,
        pulse_wall_s,
        evaluation_wall_s: median(evaluations),
        prepare_wall_s,
        plan_wall_s,
    })
}

/// Runs `repetitions` default `wave` evaluations on `threads` threads, on each lateral cell.
pub fn run(threads: usize, repetitions: usize, wave: Wave) -> Result<BenchComparison> {
    if threads == 0 {
        return Err(Error::invalid("threads", "must be at least 1"));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::Simulation(format!("thread pool: {e}")))?;
    pool.install(|| {
        let exp = |lateral| Experiment {
            wave,
            lateral,
            ..Experiment::default()
        };
        let reduced = measure(&exp(Lateral::Reduced), threads, repetitions)?;
        let full = measure(&exp(Lateral::Full), threads, repetitions)?;
        let cold = |r: &BenchReport| r.prepare_wall_s + r.plan_wall_s;
        Ok(BenchComparison {
            wave: match wave {
                Wave::P => "P",
                Wave::S => "S",
            },
            evaluation_speedup: full.evaluation_wall_s / reduced.evaluation_wall_s,
            cold_start_speedup: cold(&full) / cold(&reduced),
            reduced,
            full,
        })
    })
}
