//! The wire form of one numerical experiment (API.md "Types", SPEC.md sections 1-6).
//!
//! Every field at every level may be omitted and takes its SPEC.md default, so `{}` is the
//! default experiment and `{"column": {"n": 60, "detector": 48}}` changes two numbers only.
//! Unknown fields are rejected at every level. Integers must be JSON integers (`50`, not
//! `50.0`); floats accept either (`100000` or `1e5`).
//!
//! Nothing here checks physics (e.g. `buffer + crystal + detector = n - 2`): the worker's
//! conversion into its validated `Experiment` does, naming the field.

use crate::map_only::map_only;
use serde::{Deserialize, Serialize};

/// Geometry of the column in cubic FCC cells (SPEC section 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[cfg_attr(
    feature = "openapi",
    derive(utoipa::ToSchema),
    serde(default, deny_unknown_fields)
)]
pub struct Column {
    /// Cells across x and y, `K` (default 3).
    pub k: u32,
    /// Cells along z, grips included, `N` (default 50).
    pub n: u32,
    /// Buffer cell layers, `Nb` (default 2).
    pub buffer: u32,
    /// Phononic-crystal cell layers, `Nc` (default 8): one density each.
    pub crystal: u32,
    /// Detector cell layers, `Nd` (default 38).
    pub detector: u32,
}

/// The wire form of a column: every count optional. Omitted counts take SPEC's defaults,
/// except the one the others fix: an omitted `detector` is `n - 2 - buffer - crystal`. So
/// `{"crystal": 10}` alone is the default column with ten crystal layers (detector 36), and
/// the stored, canonical request shows the derived count. (`n` is never derived: a given
/// `detector` that does not fit the default `n` is an error naming the rule, not a longer
/// column.)
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ColumnDe {
    #[serde(default, deserialize_with = "present")]
    k: Option<u32>,
    #[serde(default, deserialize_with = "present")]
    n: Option<u32>,
    #[serde(default, deserialize_with = "present")]
    buffer: Option<u32>,
    #[serde(default, deserialize_with = "present")]
    crystal: Option<u32>,
    #[serde(default, deserialize_with = "present")]
    detector: Option<u32>,
}

/// A count that may be omitted but, when present, is a number (`null` is refused, as the
/// schema says).
fn present<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<u32>, D::Error> {
    u32::deserialize(d).map(Some)
}

impl From<ColumnDe> for Column {
    fn from(c: ColumnDe) -> Column {
        let d = Column::default();
        let (buffer, crystal) = (c.buffer.unwrap_or(d.buffer), c.crystal.unwrap_or(d.crystal));
        let n = c.n.unwrap_or(d.n);
        // Too few layers for the others: 0, and validation names the rule.
        let detector = c.detector.unwrap_or_else(|| {
            n.checked_sub(2)
                .and_then(|r| r.checked_sub(buffer))
                .and_then(|r| r.checked_sub(crystal))
                .unwrap_or(0)
        });
        Column {
            k: c.k.unwrap_or(d.k),
            n,
            buffer,
            crystal,
            detector,
        }
    }
}

impl<'de> Deserialize<'de> for Column {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct MapOnly;
        impl<'de> serde::de::Visitor<'de> for MapOnly {
            type Value = Column;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                write!(f, "an object (struct Column)")
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, map: A) -> Result<Column, A::Error> {
                ColumnDe::deserialize(serde::de::value::MapAccessDeserializer::new(map))
                    .map(Column::from)
            }
        }
        d.deserialize_map(MapOnly)
    }
}

impl Default for Column {
    fn default() -> Self {
        Column {
            k: 3,
            n: 50,
            buffer: 2,
            crystal: 8,
            detector: 38,
        }
    }
}

/// Bead material and contact parameters (SPEC sections 1-2); defaults are glass beads.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[cfg_attr(
    feature = "openapi",
    derive(utoipa::ToSchema),
    serde(default, deny_unknown_fields)
)]
pub struct Material {
    /// Sphere radius `R`, m (default `1e-3`).
    pub radius: f64,
    /// Young's modulus `E`, Pa (default `7.0e10`).
    pub young: f64,
    /// Poisson's ratio `nu` (default 0.2).
    pub poisson: f64,
    /// Reference density `d0`, kg/m^3 (default 2600).
    pub density: f64,
    /// Interparticle friction angle `phi`, degrees (default 30).
    pub friction_angle_deg: f64,
    /// Rolling stiffness `k_m`, N m/rad (default 0).
    pub rolling_stiffness: f64,
    /// Rolling friction coefficient `eta_m` (default 0).
    pub rolling_friction: f64,
}

#[derive(Deserialize)]
#[serde(
    remote = "Material",
    default = "Material::default",
    deny_unknown_fields
)]
struct MaterialDe {
    radius: f64,
    young: f64,
    poisson: f64,
    density: f64,
    friction_angle_deg: f64,
    rolling_stiffness: f64,
    rolling_friction: f64,
}

map_only!(Material, MaterialDe);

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

/// Polarisation of the pulse: `"P"` or `"S"` (SPEC section 4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum Wave {
    /// Pressure wave along z (default).
    #[default]
    P,
    /// Shear wave along y.
    S,
}

/// The one-period sine pulse (SPEC section 4).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[cfg_attr(
    feature = "openapi",
    derive(utoipa::ToSchema),
    serde(default, deny_unknown_fields)
)]
pub struct Pulse {
    /// `w_p / w0` (default 0.2).
    pub frequency_ratio: f64,
    /// `A / u_eq` (default 0.01).
    pub amplitude_ratio: f64,
}

#[derive(Deserialize)]
#[serde(remote = "Pulse", default = "Pulse::default", deny_unknown_fields)]
struct PulseDe {
    frequency_ratio: f64,
    amplitude_ratio: f64,
}

map_only!(Pulse, PulseDe);

impl Default for Pulse {
    fn default() -> Self {
        Pulse {
            frequency_ratio: 0.2,
            amplitude_ratio: 0.01,
        }
    }
}

/// Part of the space-time record that is transformed: `"detector"` or `"full"` (SPEC 5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum Window {
    /// Detector layers while the pulse crosses them (default).
    #[default]
    Detector,
    /// All layers, all samples.
    Full,
}

/// Quadrant of the spectrum read: `"forward"`, `"backward"` or `"both"` (SPEC 5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum Direction {
    /// Waves travelling away from the actuator (default).
    #[default]
    Forward,
    /// Reflected waves.
    Backward,
    /// Both quadrants summed.
    Both,
}

/// Window applied before the DFT: `"none"` or `"hann"` (SPEC 5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum Taper {
    /// Rectangular, as the paper (default).
    #[default]
    None,
    /// Hann along both axes.
    Hann,
}

/// Which lateral cell is integrated: `"reduced"` or `"full"` (SPEC section 1).
///
/// The answer is the same either way (within 1e-7 relative): a perfect lattice under a
/// laterally uniform pulse moves layer by layer, so `"reduced"` integrates one sphere per
/// particle layer with explicit periodic images, `"full"` every sphere of the `K x K` cells.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum Lateral {
    /// The smallest periodic cell with the column's symmetry (default).
    #[default]
    Reduced,
    /// All `K x K` cubic cells.
    Full,
}

/// One simulated column and how it is read: everything but the crystal densities.
///
/// Its identity is [`Experiment::fingerprint`]; the part a prepared column depends on is
/// [`Experiment::column_fingerprint`].
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(
    feature = "openapi",
    derive(utoipa::ToSchema),
    serde(default, deny_unknown_fields)
)]
pub struct Experiment {
    /// Column geometry.
    pub column: Column,
    /// Bead material.
    pub material: Material,
    /// Isotropic confining stress `sigma`, Pa (default `1.0e5`).
    pub confining_stress: f64,
    /// `"P"` (default) or `"S"`.
    pub wave: Wave,
    /// Pulse shape.
    pub pulse: Pulse,
    /// Spectrum window (default `"detector"`).
    pub window: Window,
    /// Spectrum quadrant (default `"forward"`).
    pub direction: Direction,
    /// Spectrum taper (default `"none"`).
    pub taper: Taper,
    /// Admissible relative densities `[dmin, dmax]` of crystal layers (default `[0.4, 1.6]`):
    /// fixes the time step and bounds the search.
    #[cfg_attr(feature = "openapi", schema(min_items = 2, max_items = 2))]
    pub density_range: [f64; 2],
    /// Fraction of the critical time step used (default 0.1).
    pub time_step_safety: f64,
    /// Lateral cell integrated (default `"reduced"`).
    pub lateral: Lateral,
}

#[derive(Deserialize)]
#[serde(
    remote = "Experiment",
    default = "Experiment::default",
    deny_unknown_fields
)]
struct ExperimentDe {
    column: Column,
    material: Material,
    confining_stress: f64,
    wave: Wave,
    pulse: Pulse,
    window: Window,
    direction: Direction,
    taper: Taper,
    density_range: [f64; 2],
    time_step_safety: f64,
    lateral: Lateral,
}

map_only!(Experiment, ExperimentDe);

impl Default for Experiment {
    fn default() -> Self {
        Experiment {
            column: Column::default(),
            material: Material::default(),
            confining_stress: 1.0e5,
            wave: Wave::default(),
            pulse: Pulse::default(),
            window: Window::default(),
            direction: Direction::default(),
            taper: Taper::default(),
            density_range: [0.4, 1.6],
            time_step_safety: 0.1,
            lateral: Lateral::default(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_omitted_count_is_derived_from_the_others() {
        let c = |v: serde_json::Value| serde_json::from_value::<Column>(v).expect("column");
        assert_eq!(c(serde_json::json!({})), Column::default());
        let ten = c(serde_json::json!({"crystal": 10}));
        assert_eq!((ten.n, ten.detector), (50, 36));
        let short = c(serde_json::json!({"n": 20, "buffer": 1, "crystal": 4}));
        assert_eq!(short.detector, 13);
        // n is not derived: the default stays, and validation names the sum.
        let by_n = c(serde_json::json!({"crystal": 4, "detector": 10}));
        assert_eq!((by_n.n, by_n.detector), (50, 10));
        // Given counts are kept as given (validation checks their sum).
        let given = c(serde_json::json!({"n": 50, "crystal": 4, "detector": 10}));
        assert_eq!((given.n, given.detector), (50, 10));
        // Too few layers: 0, which validation refuses naming the rule.
        assert_eq!(c(serde_json::json!({"n": 5, "crystal": 8})).detector, 0);
        assert!(
            serde_json::from_value::<Column>(serde_json::json!({"crystal": 4, "x": 1})).is_err()
        );
        assert!(serde_json::from_value::<Column>(serde_json::json!([3, 50, 2, 8, 38])).is_err());
        assert!(serde_json::from_value::<Column>(serde_json::json!({"detector": null})).is_err());
    }
    use serde_json::json;

    fn parse(v: serde_json::Value) -> Result<Experiment, serde_json::Error> {
        serde_json::from_value(v)
    }

    fn parse_str(s: &str) -> Result<Experiment, serde_json::Error> {
        serde_json::from_str(s)
    }

    #[test]
    fn empty_object_is_the_default() {
        let e = parse_str("{}").expect("parse");
        assert_eq!(e, Experiment::default());
        assert_eq!(e.column.k, 3);
        assert_eq!(e.column.n, 50);
        assert_eq!(e.column.buffer, 2);
        assert_eq!(e.column.crystal, 8);
        assert_eq!(e.column.detector, 38);
        assert_eq!(e.material.radius, 1e-3);
        assert_eq!(e.material.young, 7.0e10);
        assert_eq!(e.material.poisson, 0.2);
        assert_eq!(e.material.density, 2600.0);
        assert_eq!(e.material.friction_angle_deg, 30.0);
        assert_eq!(e.material.rolling_stiffness, 0.0);
        assert_eq!(e.material.rolling_friction, 0.0);
        assert_eq!(e.confining_stress, 1e5);
        assert_eq!(e.wave, Wave::P);
        assert_eq!(e.pulse.frequency_ratio, 0.2);
        assert_eq!(e.pulse.amplitude_ratio, 0.01);
        assert_eq!(e.window, Window::Detector);
        assert_eq!(e.direction, Direction::Forward);
        assert_eq!(e.taper, Taper::None);
        assert_eq!(e.density_range, [0.4, 1.6]);
        assert_eq!(e.time_step_safety, 0.1);
        assert_eq!(e.lateral, Lateral::Reduced);
    }

    #[test]
    fn partial_nested_objects_fill_defaults() {
        let e = parse(json!({"column": {"n": 60, "detector": 48}})).expect("parse");
        assert_eq!(
            e.column,
            Column {
                n: 60,
                detector: 48,
                ..Column::default()
            }
        );
        assert_eq!(e.material, Material::default());

        let e = parse(json!({"material": {"friction_angle_deg": 0}, "pulse": {}})).expect("parse");
        assert_eq!(e.material.friction_angle_deg, 0.0);
        assert_eq!(e.material.young, 7.0e10);
        assert_eq!(e.pulse, Pulse::default());
    }

    #[test]
    fn api_md_example_parses_to_the_default() {
        let e = parse(json!({
          "column":   {"k": 3, "n": 50, "buffer": 2, "crystal": 8, "detector": 38},
          "material": {"radius": 0.001, "young": 7.0e10, "poisson": 0.2, "density": 2600.0,
                       "friction_angle_deg": 30.0, "rolling_stiffness": 0.0, "rolling_friction": 0.0},
          "confining_stress": 1.0e5,
          "wave": "P",
          "pulse": {"frequency_ratio": 0.2, "amplitude_ratio": 0.01},
          "window": "detector",
          "direction": "forward",
          "taper": "none",
          "density_range": [0.4, 1.6],
          "time_step_safety": 0.1,
          "lateral": "reduced"
        }))
        .expect("parse");
        assert_eq!(e, Experiment::default());
    }

    #[test]
    fn enums_use_the_api_names() {
        let e = parse(json!({"wave": "S", "window": "full", "direction": "both", "taper": "hann"}))
            .expect("parse");
        assert_eq!(
            (e.wave, e.window, e.direction, e.taper),
            (Wave::S, Window::Full, Direction::Both, Taper::Hann)
        );
        let e = parse(json!({"direction": "backward", "lateral": "full"})).expect("parse");
        assert_eq!(e.direction, Direction::Backward);
        assert_eq!(e.lateral, Lateral::Full);
        let v = serde_json::to_value(Experiment {
            wave: Wave::S,
            window: Window::Full,
            direction: Direction::Backward,
            taper: Taper::Hann,
            lateral: Lateral::Full,
            ..Experiment::default()
        })
        .expect("serialize");
        assert_eq!(v["lateral"], "full");
        assert_eq!(v["wave"], "S");
        assert_eq!(v["window"], "full");
        assert_eq!(v["direction"], "backward");
        assert_eq!(v["taper"], "hann");
    }

    #[test]
    fn unknown_fields_are_rejected_and_named() {
        for (v, name) in [
            (json!({"colum": {}}), "colum"),
            (json!({"column": {"nc": 8}}), "nc"),
            (json!({"material": {"youngs": 1.0}}), "youngs"),
            (json!({"pulse": {"frequency": 0.1}}), "frequency"),
        ] {
            let err = parse(v).expect_err("unknown field").to_string();
            assert!(err.contains("unknown field"), "{err}");
            assert!(err.contains(&format!("`{name}`")), "{err}");
        }
    }

    #[test]
    fn wrong_types_and_values_are_rejected() {
        for v in [
            json!({"column": {"n": 50.0}}),
            json!({"column": {"n": -1}}),
            json!({"column": {"n": "50"}}),
            json!({"column": 3}),
            json!({"material": {"radius": "1e-3"}}),
            json!({"confining_stress": null}),
            json!({"wave": "p"}),
            json!({"wave": "X"}),
            json!({"window": "Detector"}),
            json!({"direction": "forwards"}),
            json!({"taper": "hamming"}),
            json!({"lateral": "Full"}),
            json!({"lateral": "primitive"}),
            json!({"lateral": null}),
            json!({"density_range": [0.4]}),
            json!({"density_range": [0.4, 1.0, 1.6]}),
            json!({"density_range": 0.4}),
            json!([]),
        ] {
            assert!(parse(v.clone()).is_err(), "accepted {v}");
        }
        let err = parse(json!({"wave": "X"}))
            .expect_err("variant")
            .to_string();
        assert!(
            err.contains("`X`") && err.contains("`P`") && err.contains("`S`"),
            "{err}"
        );
        // Floats out of f64 range are a parse error, never an infinity.
        assert!(parse_str(r#"{"confining_stress": 1e400}"#).is_err());
    }

    #[test]
    fn positional_arrays_are_not_objects() {
        for v in [
            json!([]),
            json!({"column": [3, 50, 2, 8, 38]}),
            json!({"material": [0.001, 7e10, 0.2, 2600, 30, 0, 0]}),
            json!({"pulse": [0.2, 0.01]}),
        ] {
            let err = parse(v.clone()).expect_err("array").to_string();
            assert!(err.contains("invalid type: sequence"), "{v}: {err}");
        }
    }

    #[test]
    fn integers_are_accepted_for_floats() {
        let e = parse(json!({"confining_stress": 100000, "density_range": [1, 2]})).expect("parse");
        assert_eq!(e.confining_stress, 1e5);
        assert_eq!(e.density_range, [1.0, 2.0]);
    }

    #[test]
    fn round_trip() {
        let e = Experiment {
            column: Column {
                k: 4,
                n: 200,
                buffer: 2,
                crystal: 64,
                detector: 132,
            },
            material: Material {
                radius: 2.5e-3,
                young: 1.234_567_890_123e11,
                poisson: 0.3,
                density: 7800.0,
                friction_angle_deg: 0.0,
                rolling_stiffness: 1e-6,
                rolling_friction: 0.1,
            },
            confining_stress: 3.3e4,
            wave: Wave::S,
            pulse: Pulse {
                frequency_ratio: 0.15,
                amplitude_ratio: 1.0 / 3.0,
            },
            window: Window::Full,
            direction: Direction::Both,
            taper: Taper::Hann,
            density_range: [0.1, 10.0],
            time_step_safety: 0.05,
            lateral: Lateral::Full,
        };
        let s = serde_json::to_string(&e).expect("serialize");
        let back: Experiment = serde_json::from_str(&s).expect("parse");
        assert_eq!(back, e);
        let s = serde_json::to_string(&Experiment::default()).expect("serialize");
        assert_eq!(parse_str(&s).expect("parse"), Experiment::default());
    }
}
