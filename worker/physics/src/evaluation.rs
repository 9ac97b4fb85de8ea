//! One evaluation, end to end and pure: prepared column -> plan -> pulse -> spectrum -> band
//! energies (SPEC sections 3-6). The service and the command line wrap this; nothing here
//! does IO.

use std::sync::Arc;

use crate::cancel::Cancel;
use crate::dem::{self, group_velocity, Gradient, Plan, PreparedColumn, Recording};
use crate::error::Result;
use crate::experiment::Experiment;
use crate::spectrum::{Band, Spectrum};

/// An experiment made ready: its relaxed column (shareable between experiments that differ
/// only in wave, pulse or read-out) and its plan (scales and time step).
#[derive(Debug, Clone)]
pub struct PreparedExperiment {
    /// The validated experiment.
    pub experiment: Experiment,
    /// The relaxed column it runs on.
    pub column: Arc<PreparedColumn>,
    /// Scales and time step, independent of the densities.
    pub plan: Plan,
}

impl PreparedExperiment {
    /// Prepares the column and plans the run.
    pub fn new(experiment: &Experiment) -> Result<Self> {
        Self::new_cancellable(experiment, &Cancel::new())
    }

    /// [`PreparedExperiment::new`], stopping with [`crate::Error::Cancelled`] once `cancel`
    /// is cancelled.
    pub fn new_cancellable(experiment: &Experiment, cancel: &Cancel) -> Result<Self> {
        let column = Arc::new(prepare_column_cancellable(experiment, cancel)?);
        Self::with_column_cancellable(experiment, column, cancel)
    }

    /// Plans `experiment` on an already prepared column (which must have been prepared from
    /// the same column, material and confining stress).
    pub fn with_column(experiment: &Experiment, column: Arc<PreparedColumn>) -> Result<Self> {
        Self::with_column_cancellable(experiment, column, &Cancel::new())
    }

    /// [`PreparedExperiment::with_column`], stopping with [`crate::Error::Cancelled`] once
    /// `cancel` is cancelled.
    pub fn with_column_cancellable(
        experiment: &Experiment,
        column: Arc<PreparedColumn>,
        cancel: &Cancel,
    ) -> Result<Self> {
        let plan = Plan::new_cancellable(&column, experiment, cancel)?;
        Ok(PreparedExperiment {
            experiment: experiment.clone(),
            column,
            plan,
        })
    }

    /// Approximate heap size, bytes: what a cache of prepared experiments charges for it.
    pub fn size_bytes(&self) -> usize {
        // Per sphere ~12 vectors of 3 f64 plus scalars; per contact ~30 f64 of state.
        let n = self.column.assembly.len();
        n.saturating_mul(crate::cost::ASSEMBLY_BYTES_PER_SPHERE as usize)
    }
}

/// Relaxes the column `experiment` runs on (SPEC section 3): what the column, material,
/// confining stress and lateral cell fix, shared by every experiment with its
/// `column_fingerprint`.
pub fn prepare_column(experiment: &Experiment) -> Result<PreparedColumn> {
    prepare_column_cancellable(experiment, &Cancel::new())
}

/// [`prepare_column`], stopping with [`crate::Error::Cancelled`] once `cancel` is cancelled.
pub fn prepare_column_cancellable(
    experiment: &Experiment,
    cancel: &Cancel,
) -> Result<PreparedColumn> {
    experiment.validate()?;
    dem::prepare_cancellable(
        &experiment.column,
        &experiment.material,
        experiment.confining_stress,
        experiment.lateral,
        cancel,
    )
}

/// What one evaluation yields.
#[derive(Debug, Clone)]
pub struct Evaluation {
    /// The layer-mean velocities.
    pub recording: Recording,
    /// Their spectrum on the experiment's window and taper.
    pub spectrum: Spectrum,
    /// `L` for each band, on the experiment's direction (SPEC section 6).
    pub band_energy: Vec<f64>,
    /// Group velocity from the arrival-time fit, m/s (SPEC section 4); meaningful for a
    /// homogeneous column.
    pub group_velocity: Option<f64>,
    /// `dL_b / dd_i` for every band and crystal layer, when asked for
    /// ([`evaluate_with_gradient_cancellable`]).
    pub gradient: Option<Gradient>,
}

/// Simulates `densities` on the prepared experiment and integrates `bands`.
pub fn evaluate(
    prep: &PreparedExperiment,
    densities: &[f64],
    bands: &[Band],
) -> Result<Evaluation> {
    evaluate_cancellable(prep, densities, bands, &Cancel::new())
}

/// [`evaluate`], stopping with [`crate::Error::Cancelled`] once `cancel` is cancelled (the
/// pulse checks it every [`crate::cancel::CHECK_EVERY`] steps); the same bits when it is not.
pub fn evaluate_cancellable(
    prep: &PreparedExperiment,
    densities: &[f64],
    bands: &[Band],
    cancel: &Cancel,
) -> Result<Evaluation> {
    let exp = &prep.experiment;
    let recording = dem::simulate_cancellable(&prep.column, exp, &prep.plan, densities, cancel)?;
    cancel.check(|| "stopped after the pulse, before the spectrum".into())?;
    let spectrum = Spectrum::compute(&recording, &exp.column, exp.window, exp.taper)?;
    let band_energy = spectrum.band_energies(bands, exp.direction);
    let group_velocity = group_velocity(&recording).map(|v| v * prep.column.layer_spacing());
    Ok(Evaluation {
        recording,
        spectrum,
        band_energy,
        group_velocity,
        gradient: None,
    })
}

/// [`evaluate_cancellable`] with the exact gradient of every band energy in the crystal
/// densities (SPEC section 6, "Gradient"): the forward run keeps checkpoints, the spectrum's
/// adjoint seeds the pulse's reverse pass (`dem::adjoint`). Every value is the same bits as
/// [`evaluate_cancellable`] gives.
pub fn evaluate_with_gradient_cancellable(
    prep: &PreparedExperiment,
    densities: &[f64],
    bands: &[Band],
    cancel: &Cancel,
) -> Result<Evaluation> {
    let exp = &prep.experiment;
    let (recording, mut tape) =
        dem::simulate_taped(&prep.column, exp, &prep.plan, densities, cancel)?;
    cancel.check(|| "stopped after the pulse, before the spectrum".into())?;
    let spectrum = Spectrum::compute(&recording, &exp.column, exp.window, exp.taper)?;
    let band_energy = spectrum.band_energies(bands, exp.direction);
    let seeds = spectrum.band_seeds(&recording, &exp.column, exp.window, bands, exp.direction)?;
    let gradient = tape.backward(&seeds, cancel)?;
    let group_velocity = group_velocity(&recording).map(|v| v * prep.column.layer_spacing());
    Ok(Evaluation {
        recording,
        spectrum,
        band_energy,
        group_velocity,
        gradient: Some(gradient),
    })
}
