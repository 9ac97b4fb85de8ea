//! Stable hashes of an [`Experiment`]: its identity across processes, versions and caches.
//!
//! The fingerprint is SHA-256 over a hand-written canonical byte encoding, never over JSON, so
//! field order, omitted-versus-explicit defaults and float spelling (`1e5`, `100000`,
//! `100000.0`) cannot change it, while any change of a value does. The encoding:
//!
//! 1. the version tag ([`FINGERPRINT_VERSION`], or [`COLUMN_FINGERPRINT_VERSION`] for the
//!    column fingerprint) as a string;
//! 2. every field in a fixed order (the order of API.md, except that `lateral` follows
//!    `confining_stress`: it belongs to the prepared column), each as its dotted name as a string
//!    (`column.k`, `material.radius`, ..., `density_range[0]`), one type byte and its value:
//!    - `u` + the integer as `u64` big-endian;
//!    - `f` + the IEEE-754 bits of the `f64`, big-endian, with `-0.0` written as `0.0` (the
//!      two are the same physical value, so they share a fingerprint) and every NaN written as
//!      the one quiet NaN `0x7ff8000000000000` (JSON cannot carry NaN; a Rust caller can);
//!    - `e` + the enum's wire name as a string (`"P"`, `"detector"`, ...);
//!
//!    where a string is its byte length as `u32` big-endian and then its UTF-8 bytes.
//!
//! The result is the first 16 bytes (128 bits) of the digest as 32 lower-case hex characters:
//! plenty against accidental collisions among experiments, short enough for URLs, logs and
//! database keys.
//!
//! Stability rule: adding, removing or reinterpreting a field of [`Experiment`] must bump the
//! version tag (which changes every fingerprint, so caches of the old meaning are never hit);
//! a test pins the value for the default experiment to catch accidental changes.

use sha2::{Digest, Sha256};

use crate::experiment::{Direction, Experiment, Lateral, Taper, Wave, Window};

/// Version tag that starts the canonical encoding of [`Experiment::fingerprint`].
///
/// All three tags went from v1 to v2 on 2026-12-16, when `lateral` was added: a v1 value
/// meant the full `K x K` cell.
pub const FINGERPRINT_VERSION: &str = "pco-experiment-v2";

/// Version tag that starts the canonical encoding of [`Experiment::column_fingerprint`].
pub const COLUMN_FINGERPRINT_VERSION: &str = "pco-column-v2";

/// Version tag that starts the canonical encoding of [`Experiment::evaluation_key`].
pub const EVALUATION_KEY_VERSION: &str = "pco-evaluation-v2";

/// Number of hex characters in a fingerprint (16 bytes of the SHA-256 digest).
pub const FINGERPRINT_HEX_LEN: usize = 32;

/// Builder of a canonical byte encoding.
struct Canonical(Vec<u8>);

impl Canonical {
    fn new(tag: &str) -> Self {
        let mut c = Canonical(Vec::with_capacity(512));
        c.str(tag);
        c
    }

    fn str(&mut self, s: &str) {
        let len = u32::try_from(s.len()).unwrap_or(u32::MAX);
        self.0.extend_from_slice(&len.to_be_bytes());
        self.0.extend_from_slice(s.as_bytes());
    }

    fn uint(&mut self, name: &str, v: u64) {
        self.str(name);
        self.0.push(b'u');
        self.0.extend_from_slice(&v.to_be_bytes());
    }

    fn float(&mut self, name: &str, v: f64) {
        self.str(name);
        self.0.push(b'f');
        self.0.extend_from_slice(&canonical_bits(v).to_be_bytes());
    }

    fn enumeration(&mut self, name: &str, wire_name: &str) {
        self.str(name);
        self.0.push(b'e');
        self.str(wire_name);
    }

    fn hex(&self) -> String {
        hex_prefix(&Sha256::digest(&self.0), FINGERPRINT_HEX_LEN / 2)
    }
}

/// The bits that stand for `v`: `-0.0` as `0.0`, every NaN as the one quiet NaN.
fn canonical_bits(v: f64) -> u64 {
    if v.is_nan() {
        0x7ff8_0000_0000_0000
    } else if v == 0.0 {
        0
    } else {
        v.to_bits()
    }
}

fn hex_prefix(bytes: &[u8], n: usize) -> String {
    const HEX: &[u8; 16] = b"0123456789abcdef";
    let mut s = String::with_capacity(2 * n);
    for &b in bytes.iter().take(n) {
        s.push(char::from(HEX[usize::from(b >> 4)]));
        s.push(char::from(HEX[usize::from(b & 0x0f)]));
    }
    s
}

fn wave_name(w: Wave) -> &'static str {
    match w {
        Wave::P => "P",
        Wave::S => "S",
    }
}

fn window_name(w: Window) -> &'static str {
    match w {
        Window::Detector => "detector",
        Window::Full => "full",
    }
}

fn direction_name(d: Direction) -> &'static str {
    match d {
        Direction::Forward => "forward",
        Direction::Backward => "backward",
        Direction::Both => "both",
    }
}

fn lateral_name(l: Lateral) -> &'static str {
    match l {
        Lateral::Reduced => "reduced",
        Lateral::Full => "full",
    }
}

fn taper_name(t: Taper) -> &'static str {
    match t {
        Taper::None => "none",
        Taper::Hann => "hann",
    }
}

impl Experiment {
    /// Writes the fields a prepared column depends on: column, material, confining stress and
    /// the lateral cell.
    fn encode_column(&self, c: &mut Canonical) {
        let col = &self.column;
        c.uint("column.k", u64::from(col.k));
        c.uint("column.n", u64::from(col.n));
        c.uint("column.buffer", u64::from(col.buffer));
        c.uint("column.crystal", u64::from(col.crystal));
        c.uint("column.detector", u64::from(col.detector));
        let m = &self.material;
        c.float("material.radius", m.radius);
        c.float("material.young", m.young);
        c.float("material.poisson", m.poisson);
        c.float("material.density", m.density);
        c.float("material.friction_angle_deg", m.friction_angle_deg);
        c.float("material.rolling_stiffness", m.rolling_stiffness);
        c.float("material.rolling_friction", m.rolling_friction);
        c.float("confining_stress", self.confining_stress);
        c.enumeration("lateral", lateral_name(self.lateral));
    }

    /// Writes every field, in API.md order.
    fn encode(&self, c: &mut Canonical) {
        self.encode_column(c);
        c.enumeration("wave", wave_name(self.wave));
        c.float("pulse.frequency_ratio", self.pulse.frequency_ratio);
        c.float("pulse.amplitude_ratio", self.pulse.amplitude_ratio);
        c.enumeration("window", window_name(self.window));
        c.enumeration("direction", direction_name(self.direction));
        c.enumeration("taper", taper_name(self.taper));
        c.float("density_range[0]", self.density_range[0]);
        c.float("density_range[1]", self.density_range[1]);
        c.float("time_step_safety", self.time_step_safety);
    }

    /// The canonical byte encoding hashed by [`Experiment::fingerprint`] (module docs).
    pub fn canonical_bytes(&self) -> Vec<u8> {
        let mut c = Canonical::new(FINGERPRINT_VERSION);
        self.encode(&mut c);
        c.0
    }

    /// Stable identity of the experiment: 32 lower-case hex characters (module docs).
    ///
    /// Two requests that mean the same experiment (defaults omitted or spelled out, fields in
    /// any order, floats in any notation, `-0.0` or `0.0`) have the same fingerprint; any
    /// other change of any field changes it. Crystal densities are not part of an experiment
    /// and not of its fingerprint (see [`Experiment::evaluation_key`]).
    pub fn fingerprint(&self) -> String {
        let mut c = Canonical::new(FINGERPRINT_VERSION);
        self.encode(&mut c);
        c.hex()
    }

    /// Identity of the prepared column (SPEC section 3): hashes only what the prepared
    /// equilibrium depends on, `column`, `material`, `confining_stress` and `lateral` (the two
    /// cells are different assemblies), under its own version tag
    /// ([`COLUMN_FINGERPRINT_VERSION`]), so it never equals an experiment fingerprint.
    /// Experiments that differ only in wave, pulse, window, direction, taper, density range or
    /// time-step safety share it, and so can share one prepared column.
    ///
    /// The whole material is included, even parameters the preparation may not use (rolling
    /// resistance), so that a cache keyed by it never serves a column prepared differently.
    pub fn column_fingerprint(&self) -> String {
        let mut c = Canonical::new(COLUMN_FINGERPRINT_VERSION);
        self.encode_column(&mut c);
        c.hex()
    }

    /// Key of one evaluated point: the experiment and the crystal density vector, under
    /// [`EVALUATION_KEY_VERSION`]. Densities enter with their exact bits (after the same
    /// `-0.0`/NaN canonicalisation), preceded by their count, so only bit-identical density
    /// vectors share a key. Bands are not part of it: one simulation serves every band.
    pub fn evaluation_key(&self, densities: &[f64]) -> String {
        let mut c = Canonical::new(EVALUATION_KEY_VERSION);
        self.encode(&mut c);
        c.uint("densities.len", densities.len() as u64);
        for &d in densities {
            c.0.extend_from_slice(&canonical_bits(d).to_be_bytes());
        }
        c.hex()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::{Column, Material, Pulse};
    use serde_json::json;

    /// The fingerprint of the default experiment under `pco-experiment-v2`. If this test
    /// fails, the canonical encoding changed: bump [`FINGERPRINT_VERSION`] and re-pin,
    /// never re-pin alone.
    const DEFAULT_FINGERPRINT: &str = "ce9b04ab6060904ee95a7d34f65f5617";
    /// The column fingerprint of the default experiment under `pco-column-v2`.
    const DEFAULT_COLUMN_FINGERPRINT: &str = "31cfa610bbcde5d012668f13b9faae14";

    fn fp(v: serde_json::Value) -> String {
        serde_json::from_value::<Experiment>(v)
            .expect("parse")
            .fingerprint()
    }

    #[test]
    fn default_fingerprint_is_pinned() {
        let e = Experiment::default();
        assert_eq!(e.fingerprint(), DEFAULT_FINGERPRINT);
        assert_eq!(e.column_fingerprint(), DEFAULT_COLUMN_FINGERPRINT);
        assert_eq!(e.fingerprint().len(), FINGERPRINT_HEX_LEN);
        assert!(e
            .fingerprint()
            .bytes()
            .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b)));
        assert!(e
            .canonical_bytes()
            .starts_with(b"\0\0\0\x11pco-experiment-v2"));
    }

    #[test]
    fn omission_order_and_float_spelling_do_not_matter() {
        let base = Experiment::default().fingerprint();
        let spelled_out = r#"{
          "column":   {"k": 3, "n": 50, "buffer": 2, "crystal": 8, "detector": 38},
          "material": {"radius": 0.001, "young": 7.0e10, "poisson": 0.2, "density": 2600.0,
                       "friction_angle_deg": 30.0, "rolling_stiffness": 0.0, "rolling_friction": 0.0},
          "confining_stress": 1.0e5, "wave": "P",
          "pulse": {"frequency_ratio": 0.2, "amplitude_ratio": 0.01},
          "window": "detector", "direction": "forward", "taper": "none",
          "density_range": [0.4, 1.6], "time_step_safety": 0.1, "lateral": "reduced"
        }"#;
        let reordered = r#"{
          "time_step_safety": 1e-1, "density_range": [4e-1, 16e-1], "taper": "none",
          "direction": "forward", "window": "detector",
          "pulse": {"amplitude_ratio": 1e-2, "frequency_ratio": 0.20},
          "wave": "P", "confining_stress": 100000,
          "material": {"rolling_friction": -0.0, "rolling_stiffness": 0, "friction_angle_deg": 30,
                       "density": 2600, "poisson": 2e-1, "young": 70000000000, "radius": 1E-3},
          "column": {"detector": 38, "crystal": 8, "buffer": 2, "n": 50, "k": 3}
        }"#;
        for s in [
            "{}",
            r#"{"column": {}, "material": {}, "pulse": {}}"#,
            spelled_out,
            reordered,
        ] {
            let e: Experiment = serde_json::from_str(s).expect("parse");
            assert_eq!(e.fingerprint(), base, "{s}");
        }
        assert_eq!(fp(json!({"column": {"k": 3}, "wave": "P"})), base);
    }

    #[test]
    fn negative_zero_is_zero() {
        let mut e = Experiment::default();
        e.material.rolling_stiffness = -0.0;
        e.material.rolling_friction = -0.0;
        assert_eq!(e.fingerprint(), Experiment::default().fingerprint());
        assert_eq!(
            e.column_fingerprint(),
            Experiment::default().column_fingerprint()
        );
        let mut a = Experiment::default();
        a.material.young = f64::NAN;
        let mut b = Experiment::default();
        b.material.young = -f64::NAN;
        assert_eq!(a.fingerprint(), b.fingerprint());
    }

    /// One experiment per field, each differing from the default in that field only.
    fn one_change_each() -> Vec<(&'static str, Experiment, bool)> {
        let d = Experiment::default();
        let col = |f: fn(&mut Column)| {
            let mut e = d.clone();
            f(&mut e.column);
            e
        };
        let mat = |f: fn(&mut Material)| {
            let mut e = d.clone();
            f(&mut e.material);
            e
        };
        let pul = |f: fn(&mut Pulse)| {
            let mut e = d.clone();
            f(&mut e.pulse);
            e
        };
        let exp = |f: fn(&mut Experiment)| {
            let mut e = d.clone();
            f(&mut e);
            e
        };
        // (name, experiment, whether the prepared column changes)
        vec![
            ("column.k", col(|c| c.k = 4), true),
            ("column.n", col(|c| c.n = 51), true),
            ("column.buffer", col(|c| c.buffer = 3), true),
            ("column.crystal", col(|c| c.crystal = 9), true),
            ("column.detector", col(|c| c.detector = 39), true),
            ("material.radius", mat(|m| m.radius = 1.5e-3), true),
            (
                "material.young",
                mat(|m| m.young = 7.000_000_000_000_001e10),
                true,
            ),
            ("material.poisson", mat(|m| m.poisson = 0.25), true),
            ("material.density", mat(|m| m.density = 2500.0), true),
            (
                "material.friction_angle_deg",
                mat(|m| m.friction_angle_deg = 0.0),
                true,
            ),
            (
                "material.rolling_stiffness",
                mat(|m| m.rolling_stiffness = 1e-9),
                true,
            ),
            (
                "material.rolling_friction",
                mat(|m| m.rolling_friction = 0.1),
                true,
            ),
            ("confining_stress", exp(|e| e.confining_stress = 2e5), true),
            ("lateral", exp(|e| e.lateral = Lateral::Full), true),
            ("wave", exp(|e| e.wave = Wave::S), false),
            (
                "pulse.frequency_ratio",
                pul(|p| p.frequency_ratio = 0.25),
                false,
            ),
            (
                "pulse.amplitude_ratio",
                pul(|p| p.amplitude_ratio = 0.02),
                false,
            ),
            ("window", exp(|e| e.window = Window::Full), false),
            (
                "direction=backward",
                exp(|e| e.direction = Direction::Backward),
                false,
            ),
            (
                "direction=both",
                exp(|e| e.direction = Direction::Both),
                false,
            ),
            ("taper", exp(|e| e.taper = Taper::Hann), false),
            ("density_range[0]", exp(|e| e.density_range[0] = 0.5), false),
            ("density_range[1]", exp(|e| e.density_range[1] = 1.5), false),
            (
                "density_range swapped",
                exp(|e| e.density_range = [1.6, 0.4]),
                false,
            ),
            (
                "time_step_safety",
                exp(|e| e.time_step_safety = 0.05),
                false,
            ),
        ]
    }

    #[test]
    fn every_field_changes_the_fingerprint() {
        let d = Experiment::default();
        let mut seen = std::collections::HashSet::new();
        seen.insert(d.fingerprint());
        for (name, e, _) in one_change_each() {
            assert!(
                seen.insert(e.fingerprint()),
                "{name} did not change the fingerprint"
            );
        }
    }

    #[test]
    fn column_fingerprint_follows_the_prepared_column_only() {
        let d = Experiment::default();
        let mut seen = std::collections::HashSet::new();
        seen.insert(d.column_fingerprint());
        for (name, e, changes_column) in one_change_each() {
            if changes_column {
                assert!(
                    seen.insert(e.column_fingerprint()),
                    "{name} did not change it"
                );
            } else {
                assert_eq!(
                    e.column_fingerprint(),
                    d.column_fingerprint(),
                    "{name} changed it"
                );
            }
        }
        assert_ne!(d.column_fingerprint(), d.fingerprint());
    }

    #[test]
    fn evaluation_key_depends_on_experiment_and_exact_densities() {
        let d = Experiment::default();
        let x = [1.0; 8];
        let k = d.evaluation_key(&x);
        assert_eq!(k.len(), FINGERPRINT_HEX_LEN);
        assert_eq!(k, d.evaluation_key(&x));
        assert_ne!(k, d.fingerprint());
        assert_ne!(k, d.evaluation_key(&[1.0; 7]));
        let mut y = x;
        y[7] = f64::from_bits(1.0f64.to_bits() + 1);
        assert_ne!(k, d.evaluation_key(&y));
        let mut s = d.clone();
        s.wave = Wave::S;
        assert_ne!(k, s.evaluation_key(&x));
        // An empty vector still differs from the experiment fingerprint.
        assert_ne!(d.evaluation_key(&[]), d.fingerprint());
    }

    #[test]
    fn hex_prefix_formats_bytes() {
        assert_eq!(hex_prefix(&[0x00, 0x0f, 0xa5, 0xff], 4), "000fa5ff");
        assert_eq!(hex_prefix(&[0xab, 0xcd], 1), "ab");
    }
}
