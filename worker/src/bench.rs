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

/// A pool of `threads` (at least 1) rayon threads.
fn thread_pool(threads: usize) -> Result<rayon::ThreadPool> {
    if threads == 0 {
        return Err(Error::invalid("threads", "must be at least 1"));
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::Simulation(format!("thread pool: {e}")))
}

/// Runs `repetitions` default `wave` evaluations on `threads` threads, on each lateral cell.
pub fn run(threads: usize, repetitions: usize, wave: Wave) -> Result<BenchComparison> {
    let pool = thread_pool(threads)?;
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

/// The gradient's cost over the value's on one column (`worker bench --gradient`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct GradientReport {
    /// `"default"` (SPEC defaults, P) or `"meander"` (N = 200, Nb = 2, Nc = 64, Hann, P).
    pub column: &'static str,
    /// Spheres integrated.
    pub simulated_particles: usize,
    /// Steps of one pulse.
    pub steps: usize,
    /// Crystal layers (gradient entries per band).
    pub crystal: usize,
    /// Bands differentiated.
    pub bands: usize,
    /// Steps between checkpoints.
    pub segment: usize,
    /// Rayon threads.
    pub threads: usize,
    /// Repetitions measured.
    pub repetitions: usize,
    /// Median wall time of one evaluation (value only), s.
    pub value_wall_s: f64,
    /// Median wall time of one evaluation with the gradient, s.
    pub gradient_wall_s: f64,
    /// `gradient_wall_s / value_wall_s`.
    pub time_ratio: f64,
    /// Peak resident memory above the start of an evaluation (value only), bytes, where the
    /// platform tells it (Linux: `VmHWM` after resetting it through `/proc/self/clear_refs`).
    pub value_peak_bytes: Option<u64>,
    /// The same for an evaluation with the gradient.
    pub gradient_peak_bytes: Option<u64>,
    /// What the reverse pass is charged by `physics::cost` (checkpoints, one segment, the
    /// adjoint variables), bytes.
    pub gradient_model_bytes: f64,
}

/// Resident memory figures of this process from `/proc/self/status`, kB.
fn status_kb(field: &str) -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with(field))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Runs `f` and returns its peak resident memory above the resident memory before it.
fn peak_of<T>(f: impl FnOnce() -> Result<T>) -> Result<(T, Option<u64>)> {
    let reset = std::fs::write("/proc/self/clear_refs", "5").is_ok();
    let before = status_kb("VmRSS:");
    let out = f()?;
    let peak = status_kb("VmHWM:");
    let delta = match (reset, before, peak) {
        (true, Some(b), Some(p)) => Some(p.saturating_sub(b) * 1024),
        _ => None,
    };
    Ok((out, delta))
}

/// The meander-scale column of the paper's Fig. 6 (SPEC section 8): N = 200, Nb = 2,
/// Nc = 64, Hann-tapered P.
pub fn meander_experiment() -> Experiment {
    let mut e = Experiment::default();
    e.column.n = 200;
    e.column.crystal = 64;
    e.column.detector = 200 - 2 - 2 - 64;
    e.taper = physics::experiment::Taper::Hann;
    e
}

fn measure_gradient(
    name: &'static str,
    exp: &Experiment,
    threads: usize,
    repetitions: usize,
) -> Result<GradientReport> {
    let prep = PreparedExperiment::new(exp)?;
    let repetitions = repetitions.max(1);
    let (lo, hi) = exp.density_range;
    // A layered crystal (not the homogeneous one), so nothing is special.
    let densities: Vec<f64> = (0..exp.column.crystal)
        .map(|i| if i % 3 == 2 { hi } else { lo + 0.1 * (hi - lo) })
        .collect();
    let bands = vec![Band {
        omega: (0.47, 0.79),
        mu_over_pi: (0.0, 1.0),
    }];
    let cancel = physics::Cancel::new();
    let (_, value_peak_bytes) = peak_of(|| evaluation::evaluate(&prep, &densities, &bands))?;
    let (_, gradient_peak_bytes) = peak_of(|| {
        evaluation::evaluate_with_gradient_cancellable(&prep, &densities, &bands, &cancel)
    })?;
    let mut values = Vec::with_capacity(repetitions);
    let mut gradients = Vec::with_capacity(repetitions);
    for _ in 0..repetitions {
        let t = Instant::now();
        std::hint::black_box(evaluation::evaluate(&prep, &densities, &bands)?);
        values.push(t.elapsed().as_secs_f64());
        let t = Instant::now();
        std::hint::black_box(evaluation::evaluate_with_gradient_cancellable(
            &prep, &densities, &bands, &cancel,
        )?);
        gradients.push(t.elapsed().as_secs_f64());
    }
    let asm = prep
        .column
        .pulse_assembly(&exp.cell_layer_densities(&densities));
    let (value_wall_s, gradient_wall_s) = (median(values), median(gradients));
    Ok(GradientReport {
        column: name,
        simulated_particles: asm.len(),
        steps: prep.plan.steps,
        crystal: exp.column.crystal,
        bands: bands.len(),
        segment: dem::segment_length(prep.plan.steps),
        threads,
        repetitions,
        value_wall_s,
        gradient_wall_s,
        time_ratio: gradient_wall_s / value_wall_s,
        value_peak_bytes,
        gradient_peak_bytes,
        gradient_model_bytes: dem::memory_bytes(
            asm.len(),
            asm.contacts().len(),
            prep.plan.steps,
            bands.len(),
        ),
    })
}

/// The gradient's cost over the value's on the default and on the meander-scale column.
pub fn run_gradient(threads: usize, repetitions: usize) -> Result<Vec<GradientReport>> {
    let pool = thread_pool(threads)?;
    pool.install(|| {
        Ok(vec![
            measure_gradient("default", &Experiment::default(), threads, repetitions)?,
            measure_gradient("meander", &meander_experiment(), threads, repetitions)?,
        ])
    })
}
