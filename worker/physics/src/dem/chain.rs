//! The linearised 1D chain of SPEC section 4: one mass per particle layer (the per-sphere mass
//! of that layer), springs `k_mode` between neighbouring layers, the first two layers driven
//! as the actuator grip and the last two fixed. An exact reference model for the DEM column
//! in the linear, frictionless regime.

use super::pulse::Plan;
use super::recording::Recording;
use crate::experiment::Experiment;

/// Sends the plan's pulse through the chain with the same step and sampling as the DEM run.
pub fn simulate_chain(exp: &Experiment, plan: &Plan, densities: &[f64]) -> Recording {
    let layers = exp.column.particle_layers();
    let cell = exp.cell_layer_densities(densities);
    let mass: Vec<f64> = (0..layers)
        .map(|k| exp.material.mass(cell[k / 2]))
        .collect();
    let k = plan.k_mode;
    let dt = plan.dt;
    let drive = plan.drive(exp.wave);
    let driven = |i: usize| i < 2;
    let fixed = |i: usize| i + 2 >= layers;
    let mut u = vec![0.0; layers];
    let mut v = vec![0.0; layers];
    v[0] = drive.velocity(0.0);
    v[1] = v[0];
    let force = |u: &[f64], f: &mut [f64]| {
        for i in 0..layers {
            let left = if i > 0 { u[i - 1] - u[i] } else { 0.0 };
            let right = if i + 1 < layers { u[i + 1] - u[i] } else { 0.0 };
            f[i] = k * (left + right);
        }
    };
    let mut f = vec![0.0; layers];
    force(&u, &mut f);
    let mut out = vec![0.0; layers * plan.samples];
    let mut t = 0.0;
    for l in 0..plan.samples {
        if l > 0 {
            for _ in 0..plan.steps_per_sample {
                let t1 = t + dt;
                for i in 0..layers {
                    if driven(i) {
                        u[i] = drive.displacement(t1);
                    } else if !fixed(i) {
                        v[i] += 0.5 * dt * f[i] / mass[i];
                        u[i] += dt * v[i];
                    }
                }
                force(&u, &mut f);
                for i in 0..layers {
                    if driven(i) {
                        v[i] = drive.velocity(t1);
                    } else if !fixed(i) {
                        v[i] += 0.5 * dt * f[i] / mass[i];
                    }
                }
                t = t1;
            }
        }
        for i in 0..layers {
            out[i * plan.samples + l] = v[i];
        }
    }
    Recording::of_plan(plan, layers, out)
}
