//! The validated description of one numerical experiment (SPEC sections 1-6), free of serde:
//! the wire form lives in `proto` and converts into this with `TryFrom`.
//!
//! Units are SI throughout. Densities of crystal layers travel as multiples of the reference
//! density `material.density` (`d0`), so `d0` itself never appears in a density vector.

use crate::error::{Error, Result};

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
    /// Number of spheres, `4 K^2 N`.
    pub fn particles(&self) -> usize {
        4 * self.k * self.k * self.n
    }

    /// Number of particle layers, `2N`.
    pub fn particle_layers(&self) -> usize {
        2 * self.n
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
        let inner = self.buffer + self.crystal + self.detector;
        if inner != self.n - 2 {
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

impl Material {
    /// Checks every value is physical.
    pub fn validate(&self) -> Result<()> {
        positive("material.radius", self.radius)?;
        positive("material.young", self.young)?;
        positive("material.density", self.density)?;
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
    /// Checks every rule of SPEC sections 1-4 that the experiment alone can break.
    pub fn validate(&self) -> Result<()> {
        self.column.validate()?;
        self.material.validate()?;
        positive("confining_stress", self.confining_stress)?;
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
