//! The validated description of one numerical experiment (SPEC sections 1-6), free of serde:
//! the wire form lives in `proto` and converts into this with `TryFrom`.
//!
//! Units are SI throughout. Densities of crystal layers travel as multiples of the reference
//! density `material.density` (`d0`), so `d0` itself never appears in a density vector.

use crate::dem::HertzMindlin;
use crate::error::{Error, Result};

/// The equilibrium overlap per radius `u_eq / R` the model holds for, `[1e-8, 1e-2]`
/// (`u_eq` from [`HertzMindlin::fcc_equilibrium_overlap`] at the confining stress; the
/// defaults give 2.57e-4, the paper's campaigns 1.0e-4 to 1.6e-3).
///
/// - Above `1e-2` Hertz's small-strain theory no longer holds (contact radius
///   `sqrt(R u / 2)` beyond 7 % of `R`; glass would have crushed long before), and far above
///   it the FCC balance has no solution (`sigma = 1e300` sent Newton's method to nonsense and
///   the preparation to a 500).
/// - Below it the static overlap is lost in the rounding of the centre distance `2R - u`:
///   one ulp of `2R` is `4.4e-16 R`, so the overlap carries a rounding error of
///   `4.4e-16 / (u/R)` of itself and each contact stiffness (`sqrt(u)`) half that. At `1e-8`
///   that is 2e-8, within the 1e-7 on which the two lateral cells must agree (SPEC 1); at
///   1e-9 it would be 2e-7. Near `6e-10` the stress controller can no longer see the
///   1e-6 relative stress error it drives to at all: measured on the default column,
///   `sigma = 1e-5 Pa` (`u/R = 5.5e-11`) ran all 100,000 controller steps without
///   converging and `sigma = 1e-300` spun for ten minutes. The pulse's own step count does
///   not depend on `u_eq / R` (time step and duration both scale with `1 / w_ref`: 3,440
///   steps with defaults from `u/R = 2.6e-10` to `0.11`), but preparation's does: its settling
///   phase took 2,300 steps at the default stress and 8,000 to 10,000 between `1e-8` and
///   `1e-9`, half its cap of 20,000, and the controller needed 139 steps instead of 19 at
///   `1.2e-9`.
pub const OVERLAP_PER_RADIUS: (f64, f64) = (1e-8, 1e-2);

/// Sphere radii accepted, m: `[1e-6, 1]`. Below a micrometre grains cohere (van der Waals
/// forces, absent from the model, dominate their weight and contact forces); a radius of
/// metres is no granular column of this kind. The bound also keeps masses and moments of
/// inertia (`R^3`, `R^5`) far from overflow and underflow.
pub const RADIUS_RANGE: (f64, f64) = (1e-6, 1.0);

/// Young's moduli accepted, Pa: `[1e3, 1e13]`, from soft hydrogel beads (~1e4) to diamond
/// (1.2e12) with a decade of margin each side.
pub const YOUNG_RANGE: (f64, f64) = (1e3, 1e13);

/// Reference densities `material.density` accepted, kg/m^3: `[1, 1e5]`, from aerogel
/// (a few kg/m^3) to osmium (22,590) with margin.
pub const MATERIAL_DENSITY_RANGE: (f64, f64) = (1.0, 1e5);

/// Relative densities `density_range` may span: `[1e-3, 1e3]` times `material.density`,
/// the whole span of solids. Masses stay finite and the time step (set by the lightest) is
/// refused by the worker's cost caps, not by overflow, when it gets small.
pub const RELATIVE_DENSITY_RANGE: (f64, f64) = (1e-3, 1e3);

/// Smallest `pulse.amplitude_ratio`: `1e-6`. The pulse's share of each contact force is
/// `amplitude_ratio` of the static force, computed with a rounding error of a few ulps of
/// the static force, so a pulse of `0.01 u_eq` is resolved to ~1e-8 of itself (the
/// displacement form of `dem`), one of `1e-6 u_eq` to ~1e-4, and below that the band
/// energies are rounding noise.
pub const MIN_AMPLITUDE_RATIO: f64 = 1e-6;

/// Most spheres a simulation may hold: the contact arrays index spheres and contact ends
/// (12 a sphere) with `u32`, so `12 x spheres` must fit `u32`. Counted on the assembly a
/// run builds: `4 K^2 N` on the full cell, `4 N` on the reduced one (its time-step probe
/// doubles its `2 N` spheres).
pub const MAX_SIMULATED_SPHERES: u64 = u32::MAX as u64 / 12;

/// Geometry of the column in cubic FCC cells (SPEC section 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ColumnShape {
    /// Cells across x and y (the column is `k x k` cells wide, periodic).
    pub k: usize,
    /// Cells along z, grips included.
    pub n: usize,
    /// Buffer cell layers between the actuator grip and the crystal (`Nb`).
    pub buffer: usize,
    /// Phononic-crystal cell layers (`Nc`), one density each.
    pub crystal: usize,
    /// Detector cell layers (`Nd`) between the crystal and the far grip.
    pub detector: usize,
}

impl Default for ColumnShape {
    fn default() -> Self {
        ColumnShape {
            k: 3,
            n: 50,
            buffer: 2,
            crystal: 8,
            detector: 38,
        }
    }
}

/// Which region of the column a cell layer belongs to (SPEC section 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Region {
    /// Cell layer 0: moved by the pulse, otherwise rigid.
    ActuatorGrip,
    /// Reference-density layers after the actuator.
    Buffer,
    /// Crystal cell layer `i` (0-based), density `d_i`.
    Crystal(usize),
    /// Reference-density layers read by the detector window.
    Detector,
    /// Cell layer `n - 1`: rigid, never moves.
    FarGrip,
}

impl ColumnShape {
    /// Number of spheres `4 K^2 N`, or `None` when it does not fit a `u64` (never for a
    /// shape that passes [`ColumnShape::validate`]).
    pub fn checked_particles(&self) -> Option<u64> {
        let (k, n) = (self.k as u64, self.n as u64);
        4u64.checked_mul(k)?.checked_mul(k)?.checked_mul(n)
    }

    /// Number of spheres, `4 K^2 N`; saturates at `usize::MAX` instead of wrapping for a
    /// shape that [`ColumnShape::validate`] refuses.
    pub fn particles(&self) -> usize {
        self.checked_particles()
            .and_then(|p| usize::try_from(p).ok())
            .unwrap_or(usize::MAX)
    }

    /// Number of particle layers, `2N` (saturating, like [`ColumnShape::particles`]).
    pub fn particle_layers(&self) -> usize {
        self.n.saturating_mul(2)
    }

    /// Spheres a simulation of this column on `lateral` builds (its largest assembly):
    /// `4 K^2 N` on the full cell, `4 N` on the reduced one (the time-step probe, two copies
    /// of the `2 N` spheres). `None` when it does not fit a `u64`.
    pub fn simulated_spheres(&self, lateral: Lateral) -> Option<u64> {
        match lateral {
            Lateral::Full => self.checked_particles(),
            Lateral::Reduced => (self.n as u64).checked_mul(4),
        }
    }

    /// Region of cell layer `c` (`0 <= c < n`).
    pub fn region(&self, cell_layer: usize) -> Region {
        let c = cell_layer;
        if c == 0 {
            Region::ActuatorGrip
        } else if c + 1 >= self.n {
            Region::FarGrip
        } else if c <= self.buffer {
            Region::Buffer
        } else if c <= self.buffer + self.crystal {
            Region::Crystal(c - 1 - self.buffer)
        } else {
            Region::Detector
        }
    }

    /// Checks the SPEC section 1 rules.
    pub fn validate(&self) -> Result<()> {
        if self.k < 2 {
            return Err(Error::invalid(
                "column.k",
                format!(
                    "must be at least 2 (the narrowest full column validated), got {}",
                    self.k
                ),
            ));
        }
        if self.crystal < 1 {
            return Err(Error::invalid("column.crystal", "must be at least 1"));
        }
        if self.detector < 1 {
            return Err(Error::invalid(
                "column.detector",
                "must be at least 1 (the detector window needs layers)",
            ));
        }
        if self.n < 4 {
            return Err(Error::invalid(
                "column.n",
                format!(
                    "must be at least 4 (two grips, a crystal and a detector), got {}",
                    self.n
                ),
            ));
        }
        let inner = self
            .buffer
            .checked_add(self.crystal)
            .and_then(|s| s.checked_add(self.detector));
        if inner != Some(self.n - 2) {
            return Err(Error::invalid(
                "column",
                format!(
                    "buffer + crystal + detector must be n - 2 (got {} + {} + {} vs {})",
                    self.buffer,
                    self.crystal,
                    self.detector,
                    self.n - 2
                ),
            ));
        }
        if self.checked_particles().is_none() {
            // 4 K^2 alone overflowing is K's fault, else N's.
            let k = self.k as u64;
            let field = if 4u64.checked_mul(k).and_then(|v| v.checked_mul(k)).is_none() {
                "column.k"
            } else {
                "column.n"
            };
            return Err(Error::invalid(
                field,
                format!(
                    "4 K^2 N spheres must fit 64 bits, got K = {}, N = {}",
                    self.k, self.n
                ),
            ));
        }
        Ok(())
    }
}

/// Bead material and contact parameters (SPEC sections 1-2). Defaults: glass beads.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Material {
    /// Sphere radius `R`, m.
    pub radius: f64,
    /// Young's modulus `E`, Pa.
    pub young: f64,
    /// Poisson's ratio `nu`, in (-1, 0.5).
    pub poisson: f64,
    /// Reference density `d0`, kg/m^3.
    pub density: f64,
    /// Interparticle friction angle `phi`, degrees, in [0, 90).
    pub friction_angle_deg: f64,
    /// Rolling stiffness `k_m`, N m/rad.
    pub rolling_stiffness: f64,
    /// Rolling friction coefficient `eta_m` (moment cap `R eta_m |F_n|`).
    pub rolling_friction: f64,
}

impl Default for Material {
    fn default() -> Self {
        Material {
            radius: 1e-3,
            young: 7.0e10,
            poisson: 0.2,
            density: 2600.0,
            friction_angle_deg: 30.0,
            rolling_stiffness: 0.0,
            rolling_friction: 0.0,
        }
    }
}

fn positive(field: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(
            field,
            format!("must be finite and > 0, got {v}"),
        ))
    }
}

fn non_negative(field: &str, v: f64) -> Result<()> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(
            field,
            format!("must be finite and >= 0, got {v}"),
        ))
    }
}

/// `v` finite and inside `[lo, hi]`, else an error naming `field`, its unit and `why`.
fn within(field: &str, v: f64, (lo, hi): (f64, f64), unit: &str, why: &str) -> Result<()> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(Error::invalid(
            field,
            format!("must be inside [{lo:e}, {hi:e}]{unit} ({why}), got {v:e}"),
        ))
    }
}

impl Material {
    /// Checks every value is physical: finite, and radius, modulus and density inside the
    /// ranges of granular solids ([`RADIUS_RANGE`], [`YOUNG_RANGE`],
    /// [`MATERIAL_DENSITY_RANGE`]).
    pub fn validate(&self) -> Result<()> {
        positive("material.radius", self.radius)?;
        within(
            "material.radius",
            self.radius,
            RADIUS_RANGE,
            " m",
            "non-cohesive grains",
        )?;
        positive("material.young", self.young)?;
        within(
            "material.young",
            self.young,
            YOUNG_RANGE,
            " Pa",
            "hydrogel to diamond",
        )?;
        positive("material.density", self.density)?;
        within(
            "material.density",
            self.density,
            MATERIAL_DENSITY_RANGE,
            " kg/m^3",
            "aerogel to osmium",
        )?;
        if !(self.poisson.is_finite() && self.poisson > -1.0 && self.poisson < 0.5) {
            return Err(Error::invalid(
                "material.poisson",
                format!("must be inside (-1, 0.5), got {}", self.poisson),
            ));
        }
        if !(self.friction_angle_deg.is_finite()
            && self.friction_angle_deg >= 0.0
            && self.friction_angle_deg < 90.0)
        {
            return Err(Error::invalid(
                "material.friction_angle_deg",
                format!("must be inside [0, 90), got {}", self.friction_angle_deg),
            ));
        }
        non_negative("material.rolling_stiffness", self.rolling_stiffness)?;
        non_negative("material.rolling_friction", self.rolling_friction)?;
        Ok(())
    }

    /// `tan(phi)`, the Coulomb cap on `|F_s| / |F_n|`.
    pub fn friction_coefficient(&self) -> f64 {
        self.friction_angle_deg.to_radians().tan()
    }

    /// Mass of a sphere of relative density `rel`: `M = rel d0 (4/3) pi R^3`.
    pub fn mass(&self, rel: f64) -> f64 {
        rel * self.density * 4.0 / 3.0 * std::f64::consts::PI * self.radius.powi(3)
    }
}

/// Checks that a (valid) column on `lateral` stays within [`MAX_SIMULATED_SPHERES`]; the
/// error names `column.k` or `column.n`, whichever is further above its default.
pub fn check_simulated_spheres(column: &ColumnShape, lateral: Lateral) -> Result<()> {
    let spheres = column.simulated_spheres(lateral).unwrap_or(u64::MAX);
    if spheres <= MAX_SIMULATED_SPHERES {
        return Ok(());
    }
    let (cell, k_is_larger) = match lateral {
        Lateral::Full => (
            "full",
            (column.k as f64 / 3.0).powi(2) > column.n as f64 / 50.0,
        ),
        Lateral::Reduced => ("reduced", false),
    };
    Err(Error::invalid(
        if k_is_larger { "column.k" } else { "column.n" },
        format!(
            "the {cell} lateral cell would simulate {spheres} spheres, more than the \
             {MAX_SIMULATED_SPHERES} its contact arrays index (32 bits)"
        ),
    ))
}

/// Checks a confining stress on `material` (which must be valid): finite, positive, and
/// giving an equilibrium overlap per radius inside [`OVERLAP_PER_RADIUS`]. Cheap: a closed
/// form, then at most 50 Newton steps.
pub fn check_confining_stress(material: &Material, sigma: f64) -> Result<()> {
    positive("confining_stress", sigma)?;
    let (lo, hi) = OVERLAP_PER_RADIUS;
    let law = HertzMindlin::new(material);
    let r = material.radius;
    // The closed form with l = 2R is within u/R of the root and monotone in sigma: far
    // outside the interval it decides alone (beyond u = R Newton's method has no sensible
    // root to find).
    let guess = law.fcc_equilibrium_overlap_guess(sigma) / r;
    let ratio = if guess.is_finite() && guess > lo / 100.0 && guess < 1.0 {
        law.fcc_equilibrium_overlap(sigma) / r
    } else {
        guess
    };
    if ratio.is_finite() && ratio >= lo && ratio <= hi {
        return Ok(());
    }
    Err(Error::invalid(
        "confining_stress",
        format!(
            "must give an equilibrium overlap per radius u_eq/R inside [{lo:e}, {hi:e}] (Hertz \
             needs small strains; below, the overlap is lost in the rounding of 2R), got \
             u_eq/R = {ratio:.3e} at {sigma:e} Pa with material.young = {:e} Pa, \
             material.poisson = {}",
            material.young, material.poisson
        ),
    ))
}

/// Polarisation of the pulse (SPEC section 4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Wave {
    /// Pressure wave: actuator moves along z, z velocities recorded.
    P,
    /// Shear wave: actuator moves along y, y velocities recorded.
    S,
}

impl Wave {
    /// The Cartesian axis the pulse drives and the recording reads (z = 2, y = 1).
    pub fn axis(self) -> usize {
        match self {
            Wave::P => 2,
            Wave::S => 1,
        }
    }
}

/// The one-period sine pulse (SPEC section 4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pulse {
    /// `w_p / w0`, default 0.2.
    pub frequency_ratio: f64,
    /// `A / u_eq`, default 0.01 (linear regime).
    pub amplitude_ratio: f64,
}

impl Default for Pulse {
    fn default() -> Self {
        Pulse {
            frequency_ratio: 0.2,
            amplitude_ratio: 0.01,
        }
    }
}

/// Which part of the space-time record is transformed (SPEC section 5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Window {
    /// Detector layers while the pulse crosses them.
    #[default]
    Detector,
    /// All layers, all samples.
    Full,
}

/// Which quadrant of the spectrum is read (SPEC section 5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Direction {
    /// Waves travelling away from the actuator.
    #[default]
    Forward,
    /// Reflected waves.
    Backward,
    /// Both quadrants summed, the shared `q = 0` column once.
    Both,
}

/// Window applied before the DFT (SPEC section 5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Taper {
    /// Rectangular, as the paper.
    #[default]
    None,
    /// Hann along both axes.
    Hann,
}

/// Which lateral cell a pulse integrates (SPEC section 1, "Lateral symmetry").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Lateral {
    /// The primitive cell of a particle layer: one sphere per layer, its periodic images
    /// explicit. The layer response does not depend on `K`, so neither does the answer.
    #[default]
    Reduced,
    /// All `K x K` cubic cells, `2 K^2` spheres per layer.
    Full,
}

/// One numerical experiment: everything but the crystal densities.
#[derive(Debug, Clone, PartialEq)]
pub struct Experiment {
    /// Column geometry.
    pub column: ColumnShape,
    /// Bead material.
    pub material: Material,
    /// Isotropic confining stress `sigma`, Pa.
    pub confining_stress: f64,
    /// P or S.
    pub wave: Wave,
    /// Pulse shape.
    pub pulse: Pulse,
    /// Spectrum window.
    pub window: Window,
    /// Spectrum quadrant.
    pub direction: Direction,
    /// Spectrum taper.
    pub taper: Taper,
    /// Admissible relative densities `[dmin, dmax]` of crystal layers; fixes the time step.
    pub density_range: (f64, f64),
    /// Fraction of the critical step used (SPEC section 2), in (0, 1].
    pub time_step_safety: f64,
    /// The lateral cell integrated.
    pub lateral: Lateral,
}

impl Default for Experiment {
    fn default() -> Self {
        Experiment {
            column: ColumnShape::default(),
            material: Material::default(),
            confining_stress: 1.0e5,
            wave: Wave::P,
            pulse: Pulse::default(),
            window: Window::default(),
            direction: Direction::default(),
            taper: Taper::default(),
            density_range: (0.4, 1.6),
            time_step_safety: 0.1,
            lateral: Lateral::default(),
        }
    }
}

impl Experiment {
    /// Checks every rule of SPEC sections 1-4 that the experiment alone can break, and the
    /// range the model holds in: sizes that fit the simulation's integers
    /// ([`MAX_SIMULATED_SPHERES`]), physical material values, an equilibrium overlap per
    /// radius inside [`OVERLAP_PER_RADIUS`] ([`check_confining_stress`]), a pulse above
    /// [`MIN_AMPLITUDE_RATIO`] and relative densities inside [`RELATIVE_DENSITY_RANGE`].
    /// What the run will cost is [`crate::cost`]'s business: a valid experiment may still be
    /// too large for a worker.
    pub fn validate(&self) -> Result<()> {
        self.column.validate()?;
        check_simulated_spheres(&self.column, self.lateral)?;
        self.material.validate()?;
        check_confining_stress(&self.material, self.confining_stress)?;
        positive("pulse.frequency_ratio", self.pulse.frequency_ratio)?;
        if self.pulse.frequency_ratio >= 1.0 {
            return Err(Error::invalid(
                "pulse.frequency_ratio",
                format!(
                    "must be < 1 (w_p above the chain's highest eigenfrequency w0), got {}",
                    self.pulse.frequency_ratio
                ),
            ));
        }
        positive("pulse.amplitude_ratio", self.pulse.amplitude_ratio)?;
        if self.pulse.amplitude_ratio < MIN_AMPLITUDE_RATIO {
            return Err(Error::invalid(
                "pulse.amplitude_ratio",
                format!(
                    "must be at least {MIN_AMPLITUDE_RATIO:e} (a smaller pulse is lost in the \
                     rounding of the static contact forces), got {:e}",
                    self.pulse.amplitude_ratio
                ),
            ));
        }
        if self.pulse.amplitude_ratio >= 1.0 {
            return Err(Error::invalid(
                "pulse.amplitude_ratio",
                format!(
                    "must be < 1 (the pulse would open contacts), got {}",
                    self.pulse.amplitude_ratio
                ),
            ));
        }
        let (lo, hi) = self.density_range;
        positive("density_range[0]", lo)?;
        positive("density_range[1]", hi)?;
        let why = "relative to material.density: the span of solids";
        within("density_range[0]", lo, RELATIVE_DENSITY_RANGE, "", why)?;
        within("density_range[1]", hi, RELATIVE_DENSITY_RANGE, "", why)?;
        if lo >= hi {
            return Err(Error::invalid(
                "density_range",
                format!("must be [dmin, dmax] with dmin < dmax, got [{lo}, {hi}]"),
            ));
        }
        if !(self.time_step_safety.is_finite()
            && self.time_step_safety > 0.0
            && self.time_step_safety <= 1.0)
        {
            return Err(Error::invalid(
                "time_step_safety",
                format!("must be inside (0, 1], got {}", self.time_step_safety),
            ));
        }
        Ok(())
    }

    /// Checks a crystal density vector against this experiment (SPEC sections 1 and 2).
    pub fn validate_densities(&self, densities: &[f64]) -> Result<()> {
        if densities.len() != self.column.crystal {
            return Err(Error::invalid(
                "densities",
                format!(
                    "must have one value per crystal cell layer ({}), got {}",
                    self.column.crystal,
                    densities.len()
                ),
            ));
        }
        let (lo, hi) = self.density_range;
        for (i, &d) in densities.iter().enumerate() {
            if !(d.is_finite() && d >= lo && d <= hi) {
                return Err(Error::invalid(
                    format!("densities[{i}]"),
                    format!("must be finite and inside density_range [{lo}, {hi}], got {d}"),
                ));
            }
        }
        Ok(())
    }

    /// Relative density of every cell layer for a crystal density vector.
    pub fn cell_layer_densities(&self, densities: &[f64]) -> Vec<f64> {
        (0..self.column.n)
            .map(|c| match self.column.region(c) {
                Region::Crystal(i) => densities[i],
                _ => 1.0,
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid() {
        Experiment::default().validate().expect("defaults valid");
    }

    fn field_of(e: &Experiment) -> String {
        e.validate()
            .expect_err("invalid")
            .field()
            .expect("field")
            .to_owned()
    }

    #[test]
    fn physics_outside_the_model_is_refused_naming_the_field() {
        let with = |f: &dyn Fn(&mut Experiment)| {
            let mut e = Experiment::default();
            f(&mut e);
            e
        };
        for (e, field, says) in [
            // u_eq/R = 5.5e-21, 5.5e-11 (both too small), about 1e193 (too large).
            (
                with(&|e| e.confining_stress = 1e-300),
                "confining_stress",
                "u_eq/R = ",
            ),
            (
                with(&|e| e.confining_stress = 1e-20),
                "confining_stress",
                "5.532e-21",
            ),
            (
                with(&|e| e.confining_stress = 1e-5),
                "confining_stress",
                "5.532e-11",
            ),
            (
                with(&|e| e.confining_stress = 1e300),
                "confining_stress",
                "e19",
            ),
            (
                with(&|e| e.confining_stress = 1e9),
                "confining_stress",
                "1.105e-1",
            ),
            (
                with(&|e| e.material.young = 1e300),
                "material.young",
                "1e300",
            ),
            (
                with(&|e| e.material.young = 1.0),
                "material.young",
                "[1e3, 1e13] Pa",
            ),
            (
                with(&|e| e.material.radius = 1e-9),
                "material.radius",
                "[1e-6, 1e0] m",
            ),
            (
                with(&|e| e.material.radius = 1e200),
                "material.radius",
                "1e200",
            ),
            (
                with(&|e| e.material.density = 1e300),
                "material.density",
                "kg/m^3",
            ),
            (
                with(&|e| e.material.poisson = -1.0),
                "material.poisson",
                "(-1, 0.5)",
            ),
            (
                with(&|e| e.density_range = (1e-300, 1.6)),
                "density_range[0]",
                "1e-300",
            ),
            (
                with(&|e| e.density_range = (0.4, 1e300)),
                "density_range[1]",
                "1e300",
            ),
            (
                with(&|e| e.pulse.amplitude_ratio = 1e-300),
                "pulse.amplitude_ratio",
                "1e-6",
            ),
        ] {
            let err = e.validate().expect_err("refused");
            assert_eq!(err.field(), Some(field), "{err}");
            assert!(err.to_string().contains(says), "{err}");
            assert!(matches!(err, Error::Invalid { .. }), "{err}");
        }
        // The stress bounds, at the default glass: u_eq/R = 1e-8 near 0.024 Pa and 1e-2
        // near 2.4e7 Pa.
        for sigma in [0.03, 1.0, 2.5e4, 1e5, 1.6e6, 2e7] {
            with(&|e| e.confining_stress = sigma)
                .validate()
                .unwrap_or_else(|err| panic!("{sigma}: {err}"));
        }
        for sigma in [0.02, 3e7] {
            assert_eq!(
                field_of(&with(&|e| e.confining_stress = sigma)),
                "confining_stress"
            );
        }
        // The paper's campaigns (examples/fig2-wave-speed.toml) stay valid.
        for young in [1.75e10, 3.5e10, 7e10, 1.4e11] {
            with(&|e| e.material.young = young)
                .validate()
                .expect("young");
        }
        for poisson in [0.1, 0.2, 0.3, 0.4] {
            with(&|e| e.material.poisson = poisson)
                .validate()
                .expect("poisson");
        }
    }

    #[test]
    fn sizes_never_wrap() {
        let mut e = Experiment::default();
        // 4 K^2 = 2^64: the particle count would wrap to 0.
        e.column.k = 2_147_483_648;
        assert_eq!(e.column.checked_particles(), None);
        assert_eq!(e.column.particles(), usize::MAX);
        let err = e.validate().expect_err("k");
        assert_eq!(err.field(), Some("column.k"), "{err}");
        assert!(err.to_string().contains("must fit 64 bits"), "{err}");
        e.column.k = u32::MAX as usize;
        assert_eq!(field_of(&e), "column.k");
        // 4 K^2 fits, 4 K^2 N does not.
        e.column = ColumnShape {
            k: 1 << 16,
            n: u32::MAX as usize,
            buffer: 2,
            crystal: 8,
            detector: u32::MAX as usize - 12,
        };
        assert_eq!(field_of(&e), "column.n");
        // Fits 64 bits, but not the simulation's 32-bit indices: K on the full cell...
        e.column = ColumnShape {
            k: 10_000,
            ..ColumnShape::default()
        };
        e.lateral = Lateral::Full;
        let err = e.validate().expect_err("indices");
        assert_eq!(err.field(), Some("column.k"), "{err}");
        assert!(err.to_string().contains("32 bits"), "{err}");
        // ... while the reduced cell does not care about K, and N counts there.
        e.lateral = Lateral::Reduced;
        e.validate().expect("K is free on the reduced cell");
        e.column = ColumnShape {
            k: 3,
            n: 100_000_000,
            buffer: 2,
            crystal: 8,
            detector: 100_000_000 - 12,
        };
        assert_eq!(field_of(&e), "column.n");
        assert_eq!(e.column.particle_layers(), 200_000_000);
        let huge = ColumnShape {
            n: usize::MAX,
            ..ColumnShape::default()
        };
        assert_eq!(huge.particle_layers(), usize::MAX);
    }

    #[test]
    fn regions_follow_spec_order() {
        let c = ColumnShape::default();
        assert_eq!(c.region(0), Region::ActuatorGrip);
        assert_eq!(c.region(1), Region::Buffer);
        assert_eq!(c.region(2), Region::Buffer);
        assert_eq!(c.region(3), Region::Crystal(0));
        assert_eq!(c.region(10), Region::Crystal(7));
        assert_eq!(c.region(11), Region::Detector);
        assert_eq!(c.region(48), Region::Detector);
        assert_eq!(c.region(49), Region::FarGrip);
    }

    #[test]
    fn errors_name_the_field() {
        let mut e = Experiment::default();
        e.column.detector = 30;
        let err = e.validate().expect_err("bad sum");
        assert_eq!(err.field(), Some("column"));
        assert!(err.to_string().contains("2 + 8 + 30 vs 48"), "{err}");

        let mut e = Experiment::default();
        e.column.k = 1;
        assert_eq!(e.validate().expect_err("k").field(), Some("column.k"));

        let mut e = Experiment::default();
        e.material.poisson = 0.5;
        assert_eq!(
            e.validate().expect_err("nu").field(),
            Some("material.poisson")
        );

        let mut e = Experiment::default();
        e.material.young = f64::NAN;
        assert_eq!(e.validate().expect_err("E").field(), Some("material.young"));

        let e = Experiment::default();
        assert_eq!(
            e.validate_densities(&[1.0; 7]).expect_err("len").field(),
            Some("densities")
        );
        let mut d = [1.0; 8];
        d[3] = f64::NAN;
        assert_eq!(
            e.validate_densities(&d).expect_err("nan").field(),
            Some("densities[3]")
        );
        d[3] = -1.0;
        assert_eq!(
            e.validate_densities(&d).expect_err("neg").field(),
            Some("densities[3]")
        );
    }
}
