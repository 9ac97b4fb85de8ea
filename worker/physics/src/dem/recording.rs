//! The space-time record of one pulse simulation (SPEC section 4): the mean velocity of every
//! particle layer at every sampling instant, with the scales needed to read it.

/// Layer-mean velocities `v[k][l]` of particle layer `k` at `t_l = l dt_s`.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// Particle layers `2N`.
    pub layers: usize,
    /// Samples per layer, `floor(T / dt_s) + 1`.
    pub samples: usize,
    /// Sampling interval `dt_s = pi / (4 w_ref)`, s.
    pub dt_s: f64,
    /// Reference frequency `w_ref = sqrt(k_mode / M0)`, rad/s.
    pub w_ref: f64,
    /// Speed of long waves in layers per second (`w_ref` for P, SPEC section 4 for S).
    pub w_travel: f64,
    /// Pulse period `T_p = 2 pi / w_p`, s.
    pub pulse_period: f64,
    /// Row-major `[layer][sample]`, m/s: z component for P, y for S.
    pub velocity: Vec<f64>,
}

impl Recording {
    /// The recording of `layers` particle layers sampled as `plan` says, `velocity`
    /// row-major `[layer][sample]`.
    pub(crate) fn of_plan(plan: &super::Plan, layers: usize, velocity: Vec<f64>) -> Recording {
        Recording {
            layers,
            samples: plan.samples,
            dt_s: plan.dt_s,
            w_ref: plan.w_ref,
            w_travel: plan.w_travel,
            pulse_period: plan.pulse_period,
            velocity,
        }
    }

    /// The time series of particle layer `k`.
    pub fn layer(&self, k: usize) -> &[f64] {
        &self.velocity[k * self.samples..(k + 1) * self.samples]
    }

    /// `v[k][l]`.
    pub fn at(&self, k: usize, l: usize) -> f64 {
        self.velocity[k * self.samples + l]
    }
}
