//! The `worker bench` measurement (issue 2): DEM throughput on the default column, P-wave,
//! SPEC defaults, preparation excluded (it is cached in service use).

use std::time::Instant;

use crate::dem::{self, Plan};
use crate::error::{Error, Result};
use crate::experiment::Experiment;

/// One benchmark result; medians over the repetitions.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BenchReport {
    /// Spheres in the column.
    pub particles: usize,
    /// Contacts in the pulse-time column.
    pub contacts: usize,
    /// Rayon threads used.
    pub threads: usize,
    /// Steps of one pulse simulation.
    pub steps: usize,
    /// Repetitions measured.
    pub repetitions: usize,
    /// Median particle-steps per second.
    pub particle_steps_per_s: f64,
    /// Median contact updates per second.
    pub contact_updates_per_s: f64,
    /// Median wall time per step, s.
    pub step_wall_s: f64,
    /// Median wall time of one full pulse simulation, s.
    pub pulse_wall_s: f64,
    /// Wall time of the preparation (done once), s.
    pub prepare_wall_s: f64,
    /// Wall time of the time-step computation (done once per experiment), s.
    pub plan_wall_s: f64,
}

/// Runs `repetitions` default pulse simulations on `threads` threads.
pub fn run(threads: usize, repetitions: usize) -> Result<BenchReport> {
    if threads == 0 {
        return Err(Error::invalid("threads", "must be at least 1"));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::Simulation(format!("thread pool: {e}")))?;
    pool.install(|| {
        let exp = Experiment::default();
        let t = Instant::now();
        let prepared = crate::evaluation::prepare_column(&exp)?;
        let prepare_wall_s = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let plan = Plan::new(&prepared, &exp)?;
        let plan_wall_s = t.elapsed().as_secs_f64();
        let densities = vec![1.0; exp.column.crystal];
        let contacts = prepared
            .pulse_assembly(&exp.cell_layer_densities(&densities))
            .contacts()
            .len();
        let mut walls = Vec::with_capacity(repetitions);
        for _ in 0..repetitions.max(1) {
            let t = Instant::now();
            let rec = dem::simulate(&prepared, &exp, &plan, &densities)?;
            walls.push(t.elapsed().as_secs_f64());
            std::hint::black_box(rec);
        }
        walls.sort_by(f64::total_cmp);
        let pulse_wall_s = walls[walls.len() / 2];
        let particles = exp.column.particles();
        let step_wall_s = pulse_wall_s / plan.steps as f64;
        Ok(BenchReport {
            particles,
            contacts,
            threads,
            steps: plan.steps,
            repetitions: walls.len(),
            particle_steps_per_s: particles as f64 / step_wall_s,
            contact_updates_per_s: contacts as f64 / step_wall_s,
            step_wall_s,
            pulse_wall_s,
            prepare_wall_s,
            plan_wall_s,
        })
    })
}
