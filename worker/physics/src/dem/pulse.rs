//! The pulse experiment (SPEC section 4): the scales it is measured in, the time step, and the
//! simulation that records the layer-mean velocities.

use super::assembly::{Assembly, Drive};
use super::prepare::PreparedColumn;
use super::recording::Recording;
use super::timestep::{stiffest_mode_cancellable, LANCZOS_STEPS};
use crate::cancel::{Cancel, CHECK_EVERY};
use crate::cost::{self, Metric};
use crate::error::{Error, Result};
use crate::experiment::{Experiment, Wave};

/// Everything about a pulse run that follows from the experiment alone (never from the
/// densities being evaluated): scales, durations and the time step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plan {
    /// Equilibrium normal stiffness `k_n`, N/m.
    pub k_n: f64,
    /// Equilibrium tangential stiffness `k_s` (0 without friction), N/m.
    pub k_s: f64,
    /// Linearised chain stiffness per sphere: `2 (k_n + k_s)` for P, `k_n + 3 k_s` for S.
    pub k_mode: f64,
    /// Reference-density sphere mass `M0`, kg.
    pub m0: f64,
    /// `w_ref = sqrt(k_mode / M0)`, rad/s.
    pub w_ref: f64,
    /// Long-wave speed in layers/s: `w_ref` (P) or `sqrt((k_n + k_s) / M0)` (S).
    pub w_travel: f64,
    /// Pulse angular frequency `w_p = frequency_ratio * 2 w_ref`, rad/s.
    pub w_p: f64,
    /// Pulse amplitude `A = amplitude_ratio * u_eq`, m.
    pub amplitude: f64,
    /// Pulse period `T_p`, s.
    pub pulse_period: f64,
    /// Duration `T = T_p + 1.2 * 2N / w_travel`, s.
    pub duration: f64,
    /// Sampling interval `dt_s = pi / (4 w_ref)`, s.
    pub dt_s: f64,
    /// Samples recorded, `floor(T / dt_s) + 1`.
    pub samples: usize,
    /// `w_max` of the column at the lightest admissible density, rad/s.
    pub omega_max: f64,
    /// Steps per sampling interval.
    pub steps_per_sample: usize,
    /// The time step `dt_s / steps_per_sample`, s.
    pub dt: f64,
    /// Total steps, `(samples - 1) * steps_per_sample`.
    pub steps: usize,
}

/// Largest count a plan holds: every integer up to it is exact in `f64`, where the counts are
/// worked out.
const MAX_COUNT: f64 = (1u64 << 53) as f64;

/// `x` (a whole number worked out in `f64`) as a count: [`Error::TooLarge`] naming the field
/// [`cost::blame`] finds for `metric` when it is infinite or above [`MAX_COUNT`],
/// [`Error::Simulation`] when it is NaN or negative.
fn count(x: f64, what: &str, exp: &Experiment, metric: Metric) -> Result<usize> {
    if x.is_nan() || x < 0.0 {
        return Err(Error::Simulation(format!("{what} is {x}")));
    }
    if x > MAX_COUNT {
        let (field, why) = cost::blame(exp, metric);
        return Err(Error::too_large(
            field,
            format!("the experiment needs {x:.3e} {what}, more than a plan counts (2^53){why}"),
        ));
    }
    usize::try_from(x as u64).map_err(|_| {
        let (field, why) = cost::blame(exp, metric);
        Error::too_large(
            field,
            format!("the experiment needs {x:.3e} {what}, more than this platform counts{why}"),
        )
    })
}

impl Plan {
    /// Works out the plan of `exp` on its prepared column (SPEC sections 2 and 4).
    pub fn new(prepared: &PreparedColumn, exp: &Experiment) -> Result<Plan> {
        Plan::new_cancellable(prepared, exp, &Cancel::new())
    }

    /// [`Plan::new`], stopping with [`Error::Cancelled`] once `cancel` is cancelled (the
    /// time-step estimate checks it every Lanczos step). Counts that do not fit (samples,
    /// steps, the recording's length in bytes) are [`Error::TooLarge`] naming the field that
    /// makes them large, never a wrapped number.
    pub fn new_cancellable(
        prepared: &PreparedColumn,
        exp: &Experiment,
        cancel: &Cancel,
    ) -> Result<Plan> {
        exp.validate()?;
        let (k_n, k_s) = prepared.stiffness();
        let m0 = exp.material.mass(1.0);
        let k_mode = match exp.wave {
            Wave::P => 2.0 * (k_n + k_s),
            Wave::S => k_n + 3.0 * k_s,
        };
        let w_ref = (k_mode / m0).sqrt();
        let w_travel = match exp.wave {
            Wave::P => w_ref,
            Wave::S => ((k_n + k_s) / m0).sqrt(),
        };
        let w_p = exp.pulse.frequency_ratio * 2.0 * w_ref;
        let pulse_period = 2.0 * std::f64::consts::PI / w_p;
        let duration = pulse_period + 1.2 * 2.0 * exp.column.n as f64 / w_travel;
        let dt_s = std::f64::consts::PI / (4.0 * w_ref);
        let samples = count((duration / dt_s).floor(), "samples", exp, Metric::Samples)? + 1;
        // The recording, 2N x samples values of 8 bytes, must be addressable.
        let layers = exp.column.particle_layers();
        if layers
            .checked_mul(samples)
            .and_then(|v| v.checked_mul(8))
            .is_none_or(|bytes| bytes > isize::MAX as usize)
        {
            let (field, why) = cost::blame(exp, Metric::Memory);
            return Err(Error::too_large(
                field,
                format!(
                    "a recording of {layers} layers x {samples} samples does not fit this \
                     platform's memory{why}"
                ),
            ));
        }

        // The stiffest mode at the lightest admissible density (SPEC section 2).
        let lightest = vec![exp.density_range.0; exp.column.n];
        let omega_max =
            stiffest_mode_cancellable(&prepared.stiffness_probe(&lightest), LANCZOS_STEPS, cancel)?;
        // A stiffness beyond f64 (a rolling stiffness of 1e300) overflows the Lanczos
        // iteration to inf or NaN: that is a request too large, as the bound says.
        let bound = cost::estimate(exp, Metric::StepsPerSample);
        let found = omega_max.is_finite() && omega_max > 0.0;
        if !found && (bound.is_nan() || bound > MAX_COUNT) {
            let (field, why) = cost::blame(exp, Metric::StepsPerSample);
            return Err(Error::too_large(
                field,
                format!(
                    "the stiffest mode is beyond reach (w_max = {omega_max}, time steps per \
                     sample at most {bound:.3e}){why}"
                ),
            ));
        }
        if !(omega_max.is_finite() && omega_max > 0.0) {
            return Err(Error::Simulation(format!(
                "no stiff mode found (w_max = {omega_max})"
            )));
        }
        let dt_max = exp.time_step_safety * 2.0 / omega_max;
        let steps_per_sample = count(
            (dt_s / dt_max).ceil().max(1.0),
            "time steps per sample",
            exp,
            Metric::StepsPerSample,
        )?;
        let steps = (samples - 1).checked_mul(steps_per_sample).ok_or_else(|| {
            let (field, why) = cost::blame(exp, Metric::Steps);
            Error::too_large(
                field,
                format!(
                    "the experiment needs {} x {steps_per_sample} time steps, more than this \
                     platform counts{why}",
                    samples - 1
                ),
            )
        })?;
        let dt = dt_s / steps_per_sample as f64;
        Ok(Plan {
            k_n,
            k_s,
            k_mode,
            m0,
            w_ref,
            w_travel,
            w_p,
            amplitude: exp.pulse.amplitude_ratio * prepared.overlap,
            pulse_period,
            duration,
            dt_s,
            samples,
            omega_max,
            steps_per_sample,
            dt,
            steps,
        })
    }
}

impl Plan {
    /// The actuator's motion for a `wave` pulse (SPEC section 4).
    pub fn drive(&self, wave: Wave) -> Drive {
        Drive {
            axis: wave.axis(),
            amplitude: self.amplitude,
            omega: self.w_p,
        }
    }
}

/// Sends the pulse of `exp` through the prepared column with crystal `densities` and records
/// the layer-mean velocity along the pulse axis (SPEC section 4).
pub fn simulate(
    prepared: &PreparedColumn,
    exp: &Experiment,
    plan: &Plan,
    densities: &[f64],
) -> Result<Recording> {
    simulate_cancellable(prepared, exp, plan, densities, &Cancel::new())
}

/// [`simulate`], stopping with [`Error::Cancelled`] within [`CHECK_EVERY`] steps once
/// `cancel` is cancelled; the same bits as [`simulate`] when it is not.
pub fn simulate_cancellable(
    prepared: &PreparedColumn,
    exp: &Experiment,
    plan: &Plan,
    densities: &[f64],
    cancel: &Cancel,
) -> Result<Recording> {
    let mut asm = pulse_assembly(prepared, exp, plan, densities)?;
    let layers = exp.column.particle_layers();
    let velocity = super::team::run_hot(|| run(&mut asm, exp, plan, cancel, |_, _| {}))?;
    Ok(Recording::of_plan(plan, layers, velocity))
}

/// The pulse-time assembly of `densities` with the plan's step and drive, after the checks
/// every run makes.
pub(super) fn pulse_assembly(
    prepared: &PreparedColumn,
    exp: &Experiment,
    plan: &Plan,
    densities: &[f64],
) -> Result<Assembly> {
    exp.validate()?;
    exp.validate_densities(densities)?;
    let layers = exp.column.particle_layers();
    layers.checked_mul(plan.samples).ok_or_else(|| {
        Error::too_large(
            "column.n",
            format!(
                "a recording of {layers} layers x {} samples does not fit",
                plan.samples
            ),
        )
    })?;
    let mut asm = prepared.pulse_assembly(&exp.cell_layer_densities(densities));
    asm.set_dt(plan.dt);
    asm.set_drive(Some(plan.drive(exp.wave)));
    Ok(asm)
}

/// Runs the pulse on `asm` and returns the recorded layer means, row-major
/// `[layer][sample]`; `before_step(g, asm)` sees the state before step `g` (0-based), which
/// the adjoint's checkpoints take and which changes nothing of the run.
pub(super) fn run(
    asm: &mut Assembly,
    exp: &Experiment,
    plan: &Plan,
    cancel: &Cancel,
    mut before_step: impl FnMut(usize, &Assembly),
) -> Result<Vec<f64>> {
    let layers = exp.column.particle_layers();
    let axis = exp.wave.axis();
    let mut velocity = vec![0.0; layers * plan.samples];
    let mut means = vec![0.0; layers];
    for l in 0..plan.samples {
        if l > 0 {
            for s in 0..plan.steps_per_sample {
                let g = (l - 1) * plan.steps_per_sample + s;
                if s % CHECK_EVERY == 0 {
                    cancel.check(|| {
                        format!(
                            "pulse stopped at sample {l} of {} (step {g} of {})",
                            plan.samples, plan.steps
                        )
                    })?;
                }
                before_step(g, asm);
                asm.step();
            }
        }
        asm.layer_mean_velocity(axis, layers, &mut means);
        for (k, &v) in means.iter().enumerate() {
            if !v.is_finite() {
                return Err(Error::Simulation(format!(
                    "unstable: layer {k} velocity is {v} at sample {l}"
                )));
            }
            velocity[k * plan.samples + l] = v;
        }
    }
    Ok(velocity)
}
