//! What one evaluation costs, worked out from the experiment alone before any work, so a
//! worker can refuse one over its caps at once (API.md: 413 `too_large`, naming the field
//! that made it large) instead of finding out ten minutes into it.
//!
//! The model, per evaluation:
//! - **particles**: `4 K^2 N`, the column the request means (the cap a coordinator also
//!   checks at job submission).
//! - **contacts**: the pulse assembly's, [`CONTACTS_PER_SPHERE`] per simulated sphere (FCC:
//!   12 neighbours, each contact shared by two), `4 K^2 N` spheres on the full lateral cell
//!   and `2 N` on the reduced one.
//! - **steps**: the pulse's time steps, `(samples - 1) x steps_per_sample` as
//!   [`crate::dem::Plan`] works them out. Before preparation the samples follow from the
//!   experiment exactly (they depend on the stiffness ratio `k_s / k_n`, not on the
//!   overlap); the steps per sample need the stiffest mode `w_max`, which the plan finds by
//!   Lanczos iteration on the prepared column. Here it is bounded from above instead, by the
//!   Rayleigh quotient of the linearised stiffness with every contact at its equilibrium
//!   stiffness and every sphere at the lightest density: each of a sphere's 12 contacts
//!   stores at most `4 max(k_n, k_s) (|u_i|^2 + |u_j|^2 + R^2 |t_i|^2 + R^2 |t_j|^2)` and
//!   its rolling spring `2 k_m (|t_i|^2 + |t_j|^2)`, so
//!   `w_max^2 <= (120 max(k_n, k_s) + 60 k_m / R^2) / (d_min M0)` (the rotations, with
//!   inertia `0.4 M R^2`, bind). With defaults the bound is 8.92 `w_ref` against the plan's
//!   4.85: the estimate plans 36 steps per sample where the plan takes 20, so it may refuse
//!   a request within a factor two below a cap, and never lets one through that is over.
//! - **work**: contacts x steps, the "contact-steps" a pulse evaluates (each costs tens of
//!   nanoseconds on one core: 25-80 ns measured on the 2-core development machine).
//!   Preparation is not counted: it runs once per column (then cached), at most 120,000
//!   steps (its own iteration caps), and under the worker's deadline like everything else.
//! - **memory**: what one evaluation holds at its peak, from above: the prepared assembly,
//!   the pulse's copy and the time-step probe with its Lanczos basis (bytes per sphere:
//!   [`ASSEMBLY_BYTES_PER_SPHERE`], [`LANCZOS_BYTES_PER_SPHERE`]), the recording
//!   (`2N x samples x 8` bytes) and the spectrum of its window
//!   ([`SPECTRUM_BYTES_PER_VALUE`] a windowed value).
//!
//! - **the gradient** (an evaluation with `gradient: true`, SPEC section 6): the forward
//!   run, its re-run segment by segment, and one reverse pass per band, each about
//!   [`REVERSE_WORK`] forward steps: work `contacts x steps x (2 + REVERSE_WORK x bands)`;
//!   memory adds the checkpoints, one segment's states and the adjoint variables
//!   ([`crate::dem::memory_bytes`]). [`Cost::with_gradient`].
//!
//! Every count is computed in `f64` (astronomical values become large or infinite, never
//! wrapped) or with checked integer arithmetic. The field a refusal names is the one that,
//! put back to its default, shrinks the over-cap quantity the most (e.g. `column.n` for a
//! long column, `pulse.frequency_ratio` for a slow pulse, `time_step_safety` for a tiny
//! step); `column.n` when no field is above its default (a cap below the default
//! experiment's cost).

use crate::dem::HertzMindlin;
use crate::error::{Error, Result};
use crate::evaluation::PreparedExperiment;
use crate::experiment::{ColumnShape, Experiment, Lateral, Wave, Window};

/// Contacts per simulated sphere: 12 neighbours in FCC, each contact shared by two (the
/// grips' contacts across z are dropped for the pulse, so this bounds the pulse's count).
pub const CONTACTS_PER_SPHERE: u64 = 6;

/// Bytes one sphere of an assembly holds with its six contacts: about 12 vectors of three
/// `f64` and scalars per sphere, about 30 `f64` of state per contact (the accounting of
/// [`PreparedExperiment::size_bytes`]).
pub const ASSEMBLY_BYTES_PER_SPHERE: u64 = 12 * 24 + 64 + CONTACTS_PER_SPHERE * (30 * 8 + 16);

/// Bytes of the time step's Lanczos basis per probe sphere: 80 vectors of 6 `f64` degrees
/// of freedom.
pub const LANCZOS_BYTES_PER_SPHERE: u64 = 80 * 6 * 8;

/// Bytes per windowed value while the spectrum is computed: the window's copy and its taper
/// (16), the DFT's two complex arrays (32), the power (8) and the energy grids and response
/// built from it (8).
pub const SPECTRUM_BYTES_PER_VALUE: u64 = 64;

/// Forward steps' worth of work in one band's reverse step (the contact's transposed
/// Jacobian recomputes the kernel's intermediates and twice as many products): measured
/// 1.8-2.5 on the development machine (BENCHMARKS.md, `worker bench --gradient`).
pub const REVERSE_WORK: f64 = 2.5;

/// The caps a worker refuses work above (all inclusive).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Caps {
    /// `4 K^2 N`, the column meant (`max_particles`).
    pub particles: u64,
    /// Pulse time steps (`max_steps`).
    pub steps: u64,
    /// Contacts x pulse steps (`max_work`).
    pub work: u64,
    /// Peak bytes of one evaluation (`max_memory_bytes`).
    pub memory_bytes: u64,
}

/// What an evaluation costs: [`Cost::estimate`] before any work (bounds), or
/// [`Cost::of_prepared`] once the column is prepared and the run planned (the plan's counts).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cost {
    /// `4 K^2 N`.
    pub particles: u64,
    /// Spheres of the pulse assembly.
    pub simulated_particles: u64,
    /// Contacts of the pulse assembly.
    pub contacts: u64,
    /// Samples recorded per layer.
    pub samples: f64,
    /// Pulse time steps.
    pub steps: f64,
    /// `contacts x steps`.
    pub work: f64,
    /// Peak bytes.
    pub memory_bytes: f64,
    /// Whether these are the plan's numbers rather than the bounds worked out beforehand.
    pub planned: bool,
}

/// The quantities a cap applies to, for [`blame`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Metric {
    Particles,
    Samples,
    StepsPerSample,
    Steps,
    Work,
    Memory,
}

impl Metric {
    fn of(self, c: &Raw) -> f64 {
        match self {
            Metric::Particles => c.particles,
            Metric::Samples => c.samples,
            Metric::StepsPerSample => c.steps_per_sample,
            Metric::Steps => c.steps,
            Metric::Work => c.work,
            Metric::Memory => c.memory_bytes,
        }
    }
}

/// The estimate in `f64`, for any experiment (valid or not; an invalid one may give NaN).
#[derive(Debug, Clone, Copy)]
struct Raw {
    particles: f64,
    contacts: f64,
    samples: f64,
    steps_per_sample: f64,
    steps: f64,
    work: f64,
    memory_bytes: f64,
}

/// Peak bytes for `simulated` pulse spheres, `probe` time-step probe spheres, `layers`
/// recorded layers, `samples` samples and `window_layers` windowed layers.
fn memory(simulated: f64, probe: f64, layers: f64, samples: f64, window_layers: f64) -> f64 {
    // The cached prepared assembly, the pulse's copy, the probe and its Lanczos basis.
    let assembly = (2.0 * simulated + probe) * ASSEMBLY_BYTES_PER_SPHERE as f64
        + probe * LANCZOS_BYTES_PER_SPHERE as f64;
    assembly + layers * samples * 8.0 + window_layers * samples * SPECTRUM_BYTES_PER_VALUE as f64
}

/// Spheres of the time-step probe: the pulse assembly on the full cell, two copies of it on
/// the reduced one.
fn probe_spheres(simulated: f64, lateral: Lateral) -> f64 {
    match lateral {
        Lateral::Full => simulated,
        Lateral::Reduced => 2.0 * simulated,
    }
}

fn window_layers(e: &Experiment) -> f64 {
    match e.window {
        Window::Full => 2.0 * e.column.n as f64,
        Window::Detector => 2.0 * e.column.detector as f64,
    }
}

fn raw(e: &Experiment) -> Raw {
    let (k, n) = (e.column.k as f64, e.column.n as f64);
    let particles = 4.0 * k * k * n;
    let simulated = match e.lateral {
        Lateral::Full => particles,
        Lateral::Reduced => 2.0 * n,
    };
    let contacts = CONTACTS_PER_SPHERE as f64 * simulated;

    // The plan's scales (dem::Plan::new) from the analytic equilibrium: its samples.
    let m = &e.material;
    let law = HertzMindlin::new(m);
    let u = law.fcc_equilibrium_overlap(e.confining_stress);
    let (k_n, k_s) = (law.normal_stiffness(u), law.shear_stiffness(u));
    let m0 = m.mass(1.0);
    let k_mode = match e.wave {
        Wave::P => 2.0 * (k_n + k_s),
        Wave::S => k_n + 3.0 * k_s,
    };
    let w_ref = (k_mode / m0).sqrt();
    let w_travel = match e.wave {
        Wave::P => w_ref,
        Wave::S => ((k_n + k_s) / m0).sqrt(),
    };
    let w_p = e.pulse.frequency_ratio * 2.0 * w_ref;
    let duration = 2.0 * std::f64::consts::PI / w_p + 1.2 * 2.0 * n / w_travel;
    let dt_s = std::f64::consts::PI / (4.0 * w_ref);
    // One more than the plan's floor(T / dt_s) + 1: the prepared overlap differs from the
    // analytic one by ~1e-7, which may move the floor by one.
    let samples = (duration / dt_s).floor() + 2.0;

    // The bound on w_max (module docs), with 0.1 % to spare for the same reason.
    let r = m.radius;
    let w_bound = ((120.0 * k_n.max(k_s) + 60.0 * m.rolling_stiffness / (r * r))
        / (e.density_range.0 * m0))
        .sqrt()
        * 1.001;
    let dt_max = e.time_step_safety * 2.0 / w_bound;
    let steps_per_sample = (dt_s / dt_max).ceil().max(1.0);
    let steps = (samples - 1.0) * steps_per_sample;
    let probe = probe_spheres(simulated, e.lateral);
    Raw {
        particles,
        contacts,
        samples,
        steps_per_sample,
        steps,
        work: contacts * steps,
        memory_bytes: memory(simulated, probe, 2.0 * n, samples, window_layers(e)),
    }
}

/// The estimate of `metric` for `exp` (any experiment; NaN where it makes no sense).
pub(crate) fn estimate(exp: &Experiment, metric: Metric) -> f64 {
    metric.of(&raw(exp))
}

/// A value for a message: plain in everyday magnitudes, else in scientific notation.
fn value(v: f64) -> String {
    if v == 0.0 || (v.abs() >= 1e-3 && v.abs() < 1e6) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// A ratio for a message, to about three significant digits.
fn times(r: f64) -> String {
    if r < 10.0 {
        format!("{r:.2}")
    } else if r < 1e6 {
        format!("{r:.0}")
    } else {
        format!("{r:.3e}")
    }
}

/// A field a request can make large, and how to put it back to its default.
struct Lever {
    field: &'static str,
    reset: fn(&mut Experiment, &Experiment),
    show: fn(&Experiment) -> String,
}

const LEVERS: [Lever; 10] = [
    Lever {
        field: "column.n",
        // The column's length with its split (the detector window follows the length).
        reset: |e, d| {
            e.column = ColumnShape {
                k: e.column.k,
                ..d.column
            }
        },
        show: |e| e.column.n.to_string(),
    },
    Lever {
        field: "column.k",
        reset: |e, d| e.column.k = d.column.k,
        show: |e| e.column.k.to_string(),
    },
    Lever {
        field: "lateral",
        reset: |e, d| e.lateral = d.lateral,
        show: |e| format!("{:?}", e.lateral).to_lowercase(),
    },
    Lever {
        field: "pulse.frequency_ratio",
        reset: |e, d| e.pulse.frequency_ratio = d.pulse.frequency_ratio,
        show: |e| value(e.pulse.frequency_ratio),
    },
    Lever {
        field: "time_step_safety",
        reset: |e, d| e.time_step_safety = d.time_step_safety,
        show: |e| value(e.time_step_safety),
    },
    Lever {
        field: "density_range[0]",
        reset: |e, d| e.density_range.0 = d.density_range.0,
        show: |e| value(e.density_range.0),
    },
    Lever {
        field: "material.rolling_stiffness",
        reset: |e, d| e.material.rolling_stiffness = d.material.rolling_stiffness,
        show: |e| value(e.material.rolling_stiffness),
    },
    Lever {
        field: "material.poisson",
        reset: |e, d| e.material.poisson = d.material.poisson,
        show: |e| e.material.poisson.to_string(),
    },
    Lever {
        field: "wave",
        reset: |e, d| e.wave = d.wave,
        show: |e| format!("{:?}", e.wave),
    },
    Lever {
        field: "window",
        reset: |e, d| e.window = d.window,
        show: |e| format!("{:?}", e.window).to_lowercase(),
    },
];

/// The field that makes `metric` large for `exp` (the one that, put back to its default,
/// shrinks it the most), and a clause saying by how much; `column.n` and no clause when no
/// field is above its default.
pub(crate) fn blame(exp: &Experiment, metric: Metric) -> (&'static str, String) {
    let d = Experiment::default();
    let whole = metric.of(&raw(exp));
    let mut best: Option<(f64, &Lever)> = None;
    for lever in &LEVERS {
        let mut e = exp.clone();
        (lever.reset)(&mut e, &d);
        let without = metric.of(&raw(&e));
        let ratio = if whole.is_infinite() && without.is_finite() {
            f64::INFINITY
        } else {
            whole / without
        };
        // NaN (both infinite) and "no larger" say nothing.
        if ratio.is_nan() || ratio <= 1.0 + 1e-9 {
            continue;
        }
        if best.is_none_or(|(r, _)| ratio > r) {
            best = Some((ratio, lever));
        }
    }
    match best {
        Some((ratio, l)) => (
            l.field,
            format!(
                "; {} = {} makes it {} times what {} (the default) would",
                l.field,
                (l.show)(exp),
                times(ratio),
                (l.show)(&d)
            ),
        ),
        None => ("column.n", String::new()),
    }
}

/// A count for a message: an integer while it is one, else 3 significant digits.
fn count(x: f64) -> String {
    if x.is_finite() && x.abs() < 1e15 && x == x.round() {
        format!("{}", x as i64)
    } else if x.is_finite() && x.abs() < 1e4 {
        format!("{x:.3}")
    } else {
        format!("{x:.3e}")
    }
}

impl Cost {
    /// The cost of `exp` from above, before any work (module docs); validates it first.
    /// Cheap: a closed form and one Newton solve.
    pub fn estimate(exp: &Experiment) -> Result<Cost> {
        exp.validate()?;
        let r = raw(exp);
        Ok(Cost {
            particles: exp.column.checked_particles().unwrap_or(u64::MAX),
            simulated_particles: match exp.lateral {
                Lateral::Full => exp.column.checked_particles().unwrap_or(u64::MAX),
                Lateral::Reduced => (exp.column.n as u64).saturating_mul(2),
            },
            contacts: (r.contacts.min(u64::MAX as f64)) as u64,
            samples: r.samples,
            steps: r.steps,
            work: r.work,
            memory_bytes: r.memory_bytes,
            planned: false,
        })
    }

    /// The cost of a prepared and planned experiment: the plan's samples and steps, the
    /// prepared column's spheres and contacts.
    pub fn of_prepared(prep: &PreparedExperiment) -> Cost {
        let e = &prep.experiment;
        let plan = &prep.plan;
        let simulated = prep.column.assembly.len() as u64;
        let contacts = prep.column.assembly.contacts().len() as u64;
        let samples = plan.samples as f64;
        let steps = plan.steps as f64;
        let probe = probe_spheres(simulated as f64, e.lateral);
        Cost {
            particles: e.column.checked_particles().unwrap_or(u64::MAX),
            simulated_particles: simulated,
            contacts,
            samples,
            steps,
            work: contacts as f64 * steps,
            memory_bytes: memory(
                simulated as f64,
                probe,
                e.column.particle_layers() as f64,
                samples,
                window_layers(e),
            ),
            planned: true,
        }
    }

    /// Refuses (with [`Error::TooLarge`] naming the field that made it large) a cost over
    /// any of `caps`, checked in the order particles, steps, work, memory. `exp` is the
    /// experiment costed.
    pub fn check(&self, exp: &Experiment, caps: &Caps) -> Result<()> {
        // NaN counts as over: nothing should get through unmeasured.
        let over = |value: f64, cap: u64| value.is_nan() || value > cap as f64;
        let bound = if self.planned { "" } else { "at most " };
        let refuse = |metric: Metric, what: String, cap: u64, name: &str| {
            let (field, why) = blame(exp, metric);
            Error::too_large(
                field,
                format!(
                    "{what}, over this worker's cap of {} ({name}){why}",
                    count(cap as f64)
                ),
            )
        };
        if over(self.particles as f64, caps.particles) {
            return Err(refuse(
                Metric::Particles,
                format!("4 K^2 N = {} particles", self.particles),
                caps.particles,
                "max_particles",
            ));
        }
        if over(self.steps, caps.steps) {
            return Err(refuse(
                Metric::Steps,
                format!(
                    "the experiment needs {bound}{} time steps ({} samples)",
                    count(self.steps),
                    count(self.samples)
                ),
                caps.steps,
                "max_steps",
            ));
        }
        if over(self.work, caps.work) {
            return Err(refuse(
                Metric::Work,
                format!(
                    "the experiment needs {bound}{} contact-steps ({} contacts x {} time steps)",
                    count(self.work),
                    self.contacts,
                    count(self.steps)
                ),
                caps.work,
                "max_work",
            ));
        }
        if over(self.memory_bytes, caps.memory_bytes) {
            return Err(refuse(
                Metric::Memory,
                format!(
                    "the experiment needs {bound}{} bytes ({} spheres, {} layers x {} samples \
                     recorded)",
                    count(self.memory_bytes),
                    self.simulated_particles,
                    exp.column.particle_layers(),
                    count(self.samples)
                ),
                caps.memory_bytes,
                "max_memory_bytes",
            ));
        }
        Ok(())
    }
}

impl Cost {
    /// The cost of the same evaluation with the gradient of `bands` bands (module docs):
    /// the forward run, its re-run and a reverse pass per band, and the reverse pass's
    /// memory on top.
    pub fn with_gradient(&self, bands: usize) -> Cost {
        let factor = 2.0 + REVERSE_WORK * bands as f64;
        let reverse = crate::dem::memory_bytes(
            self.simulated_particles as usize,
            self.contacts as usize,
            self.steps.min(usize::MAX as f64) as usize,
            bands,
        );
        Cost {
            work: self.work * factor,
            memory_bytes: self.memory_bytes + reverse,
            ..*self
        }
    }
}

/// [`Cost::estimate`] with the gradient of `bands` bands, and [`Cost::check`].
pub fn check_gradient(exp: &Experiment, caps: &Caps, bands: usize) -> Result<Cost> {
    let cost = Cost::estimate(exp)?.with_gradient(bands);
    cost.check(exp, caps)?;
    Ok(cost)
}

/// [`Cost::estimate`] and [`Cost::check`]: the cost of `exp` if it is within `caps`.
pub fn check(exp: &Experiment, caps: &Caps) -> Result<Cost> {
    let cost = Cost::estimate(exp)?;
    cost.check(exp, caps)?;
    Ok(cost)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The worker's default caps (`worker::service::ServiceConfig::default`).
    const GENEROUS: Caps = Caps {
        particles: 100_000,
        steps: 5_000_000,
        work: 10_000_000_000,
        memory_bytes: 2 << 30,
    };

    fn field(r: Result<impl std::fmt::Debug>) -> String {
        let e = r.expect_err("over a cap");
        assert!(matches!(e, Error::TooLarge { .. }), "{e}");
        e.field().expect("field").to_owned()
    }

    #[test]
    fn the_default_estimate_bounds_the_plan() {
        let e = Experiment::default();
        let c = check(&e, &GENEROUS).expect("within");
        // The plan: 173 samples, 20 steps each (3,440 steps); the bound: 36 a sample.
        assert_eq!(c.samples, 174.0);
        assert_eq!(c.steps, 173.0 * 36.0);
        assert_eq!(c.particles, 1800);
        assert_eq!(c.simulated_particles, 100);
        assert_eq!(c.contacts, 600);
        assert_eq!(c.work, 600.0 * 173.0 * 36.0);
        assert!(
            c.memory_bytes > 0.0 && c.memory_bytes < 4e6,
            "{}",
            c.memory_bytes
        );
        assert!(!c.planned);
    }

    #[test]
    fn the_paper_campaigns_fit_the_default_caps() {
        let column = |n, crystal, detector| ColumnShape {
            k: 3,
            n,
            buffer: 2,
            crystal,
            detector,
        };
        let d = Experiment::default();
        let mut campaigns = vec![
            // fig6-meander: the longest column.
            Experiment {
                column: column(200, 64, 132),
                taper: crate::experiment::Taper::Hann,
                ..d.clone()
            },
            // fig3-homogeneous: the long column, full window.
            Experiment {
                column: column(120, 8, 108),
                window: Window::Full,
                ..d.clone()
            },
            // table1: both waves, both crystals.
            Experiment {
                column: column(50, 16, 30),
                wave: Wave::S,
                ..d.clone()
            },
        ];
        // fig2-wave-speed: frictionless, density, modulus, Poisson ratio and stress swept.
        for (density, young, poisson, sigma) in [
            (1300.0, 7e10, 0.2, 1e5),
            (10400.0, 7e10, 0.2, 1e5),
            (2600.0, 1.75e10, 0.2, 1e5),
            (2600.0, 1.4e11, 0.4, 1e5),
            (2600.0, 7e10, 0.1, 2.5e4),
            (2600.0, 7e10, 0.2, 1.6e6),
        ] {
            let mut e = d.clone();
            e.material.friction_angle_deg = 0.0;
            e.material.density = density;
            e.material.young = young;
            e.material.poisson = poisson;
            e.confining_stress = sigma;
            campaigns.push(e);
        }
        // And each of them on the full lateral cell.
        let full: Vec<Experiment> = campaigns
            .iter()
            .map(|e| Experiment {
                lateral: Lateral::Full,
                ..e.clone()
            })
            .collect();
        for e in campaigns.iter().chain(&full) {
            let c = check(e, &GENEROUS).unwrap_or_else(|err| panic!("{e:?}: {err}"));
            // Far inside: no campaign comes within a factor 10 of a cap.
            assert!(c.work * 10.0 < GENEROUS.work as f64, "{c:?}");
            assert!(
                c.memory_bytes * 10.0 < GENEROUS.memory_bytes as f64,
                "{c:?}"
            );
        }
    }

    #[test]
    fn each_lever_is_named_when_it_makes_the_run_large() {
        let over = |f: &dyn Fn(&mut Experiment)| {
            let mut e = Experiment::default();
            f(&mut e);
            e.validate().expect("valid");
            field(check(&e, &GENEROUS))
        };
        // A long column: quadratic work and memory.
        assert_eq!(
            over(&|e| {
                e.column.k = 2;
                e.column.n = 6000;
                e.column.detector = 5988;
            }),
            "column.n"
        );
        assert_eq!(
            over(&|e| e.pulse.frequency_ratio = 1e-6),
            "pulse.frequency_ratio"
        );
        assert_eq!(
            over(&|e| e.pulse.frequency_ratio = 5e-324),
            "pulse.frequency_ratio"
        );
        assert_eq!(over(&|e| e.time_step_safety = 1e-9), "time_step_safety");
        assert_eq!(
            over(&|e| e.material.rolling_stiffness = 1e300),
            "material.rolling_stiffness"
        );
        assert_eq!(over(&|e| e.column.k = 200), "column.k");
        assert_eq!(
            over(&|e| {
                e.lateral = Lateral::Full;
                e.column.n = 1500;
                e.column.detector = 1488;
            }),
            "column.n"
        );
    }

    #[test]
    fn messages_name_the_cap_and_the_lever() {
        let e = Experiment {
            time_step_safety: 1e-4,
            ..Experiment::default()
        };
        let err = check(&e, &GENEROUS).expect_err("over");
        let msg = err.to_string();
        assert!(
            msg.starts_with("time_step_safety: the experiment needs at most "),
            "{msg}"
        );
        assert!(msg.contains("(max_steps)"), "{msg}");
        assert!(
            msg.contains("; time_step_safety = 1e-4 makes it 973 times"),
            "{msg}"
        );
        assert!(
            msg.ends_with(" times what 0.1 (the default) would"),
            "{msg}"
        );

        // A cap below the default experiment's cost: nothing to blame but the length.
        let tight = Caps {
            steps: 10,
            ..GENEROUS
        };
        let err = check(&Experiment::default(), &tight).expect_err("over");
        assert_eq!(err.field(), Some("column.n"));
        assert!(err.to_string().contains("cap of 10 (max_steps)"), "{err}");

        let few = Caps {
            particles: 1799,
            ..GENEROUS
        };
        let err = check(&Experiment::default(), &few).expect_err("over");
        assert_eq!(
            err.to_string(),
            "column.n: 4 K^2 N = 1800 particles, over this worker's cap of 1799 (max_particles)"
        );
        let mut wide = Experiment::default();
        wide.column.k = 30;
        let err = check(&wide, &GENEROUS).expect_err("over");
        assert!(
            err.to_string().starts_with(
                "column.k: 4 K^2 N = 180000 particles, over this worker's cap of 100000 \
                 (max_particles); column.k = 30 makes it 100 times"
            ),
            "{err}"
        );
    }

    #[test]
    fn the_plan_is_within_the_estimate() {
        for lateral in [Lateral::Reduced, Lateral::Full] {
            for wave in [Wave::P, Wave::S] {
                let e = Experiment {
                    lateral,
                    wave,
                    column: ColumnShape {
                        k: 2,
                        n: 12,
                        buffer: 1,
                        crystal: 2,
                        detector: 7,
                    },
                    ..Experiment::default()
                };
                let before = Cost::estimate(&e).expect("valid");
                let prep = PreparedExperiment::new(&e).expect("prepare");
                let after = Cost::of_prepared(&prep);
                assert!(after.planned);
                assert!(after.steps <= before.steps, "{lateral:?} {wave:?}");
                assert!(after.samples <= before.samples && after.samples + 2.0 >= before.samples);
                assert!(after.contacts <= before.contacts, "{after:?} {before:?}");
                assert!(after.memory_bytes <= before.memory_bytes);
                assert_eq!(after.simulated_particles, before.simulated_particles);
                assert!(after.check(&e, &GENEROUS).is_ok());
            }
        }
    }

    #[test]
    fn a_gradient_costs_more_work_and_memory_per_band() {
        let exp = Experiment::default();
        let value = Cost::estimate(&exp).expect("estimate");
        let one = value.with_gradient(1);
        let three = value.with_gradient(3);
        assert_eq!(one.work, value.work * (2.0 + REVERSE_WORK));
        assert!(three.work > one.work && one.memory_bytes > value.memory_bytes);
        assert!(three.memory_bytes > one.memory_bytes);
        // A cap the value fits under but the gradient does not is refused naming a field.
        let caps = Caps {
            particles: u64::MAX,
            steps: u64::MAX,
            work: (value.work * 2.0) as u64,
            memory_bytes: u64::MAX,
        };
        assert!(check(&exp, &caps).is_ok());
        let e = check_gradient(&exp, &caps, 1).expect_err("over the work cap");
        assert!(e.to_string().contains("max_work"), "{e}");
    }
}
