//! Cross-check of `physics::spectrum` against an independent numpy implementation of SPEC
//! sections 5-6 (`tests/numpy_spectrum.py`, `numpy.fft.fft2`): window selection, both tapers,
//! all three directions, several bands, on deterministic pseudo-random recordings.
//!
//! Needs `python3` with numpy. Without them this test FAILS (it never passes silently):
//! install numpy with `pip install numpy`; CI installs it.

use std::f64::consts::PI;
use std::path::PathBuf;
use std::process::Command;

use physics::dem::Recording;
use physics::experiment::{ColumnShape, Direction, Taper, Window};
use physics::spectrum::{Band, Spectrum, WindowSlice};
use serde_json::{json, Value};

/// Deterministic pseudo-random numbers in [-1, 1) (splitmix64).
fn noise(seed: u64, n: usize) -> Vec<f64> {
    let mut s = seed;
    (0..n)
        .map(|_| {
            s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = s;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        })
        .collect()
}

/// A recording with SPEC section 4's scales: `dt_s = pi / (4 w_ref)`,
/// `T_p = 2 pi / (ratio * 2 w_ref)`, `T = T_p + 1.2 * 2N / w_travel`, samples
/// `floor(T / dt_s) + 1`, velocities pseudo-random of order 1e-4 m/s.
fn recording(column: &ColumnShape, w_ref: f64, travel: f64, ratio: f64, seed: u64) -> Recording {
    let layers = column.particle_layers();
    let w_travel = travel * w_ref;
    let dt_s = PI / (4.0 * w_ref);
    let pulse_period = 2.0 * PI / (ratio * 2.0 * w_ref);
    let duration = pulse_period + 1.2 * layers as f64 / w_travel;
    let samples = (duration / dt_s).floor() as usize + 1;
    let velocity = noise(seed, layers * samples)
        .into_iter()
        .map(|x| 1e-4 * x)
        .collect();
    Recording {
        layers,
        samples,
        dt_s,
        w_ref,
        w_travel,
        pulse_period,
        velocity,
    }
}

/// Removes the temporary input file however the test ends.
struct TempFile(PathBuf);

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

fn band_json(b: &Band) -> Value {
    json!({"omega": [b.omega.0, b.omega.1], "mu_over_pi": [b.mu_over_pi.0, b.mu_over_pi.1]})
}

#[test]
fn spectrum_bands_match_numpy() {
    let mut bands: Vec<Band> = (1..=5).map(Band::stripe).collect();
    bands.extend([
        Band {
            omega: (0.5, 3.1),
            mu_over_pi: (0.13, 0.77),
        },
        Band {
            omega: (2.0, 4.0),
            mu_over_pi: (0.0, 1.01),
        }, // includes the mu = pi row
        Band {
            omega: (0.0, 4.0),
            mu_over_pi: (0.6, 1.0000001),
        },
        Band {
            omega: (1.0, 1.5),
            mu_over_pi: (0.3, 0.5),
        },
    ]);
    let default = ColumnShape::default();
    let small = ColumnShape {
        k: 2,
        n: 12,
        buffer: 1,
        crystal: 3,
        detector: 6,
    };
    let cases = [
        (
            "default P",
            default,
            recording(&default, 5.3e5, 1.0, 0.2, 1),
        ),
        (
            "default S",
            default,
            recording(&default, 3.1e5, 0.718, 0.2, 2),
        ),
        ("small", small, recording(&small, 7.0, 1.0, 0.35, 3)),
    ];

    let input = json!({
        "cases": cases.iter().map(|(name, column, rec)| json!({
            "name": name,
            "column": {"n": column.n, "buffer": column.buffer, "crystal": column.crystal,
                       "detector": column.detector},
            "recording": {"layers": rec.layers, "samples": rec.samples, "dt_s": rec.dt_s,
                          "w_ref": rec.w_ref, "w_travel": rec.w_travel,
                          "pulse_period": rec.pulse_period, "velocity": rec.velocity},
            "bands": bands.iter().map(band_json).collect::<Vec<_>>(),
        })).collect::<Vec<_>>()
    });
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    let file = TempFile(std::env::temp_dir().join(format!(
        "pco-spectrum-numpy-{}-{nanos}.json",
        std::process::id()
    )));
    std::fs::write(&file.0, input.to_string()).expect("write the temporary input file");

    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/numpy_spectrum.py");
    let out = match Command::new("python3").arg(&script).arg(&file.0).output() {
        Ok(out) => out,
        Err(e) => panic!(
            "could not run python3 ({e}). This test needs Python 3 with numpy: install them \
             (`pip install numpy`); CI installs numpy."
        ),
    };
    let stderr = String::from_utf8_lossy(&out.stderr);
    if out.status.code() == Some(3) {
        panic!("numpy is missing: install it with `pip install numpy` (CI installs it).\n{stderr}");
    }
    assert!(
        out.status.success(),
        "numpy_spectrum.py failed ({}):\n{stderr}",
        out.status
    );
    let result: Value = serde_json::from_slice(&out.stdout).expect("numpy_spectrum.py output JSON");

    let mut compared = 0;
    let mut worst = 0.0f64;
    for ((name, column, rec), reference) in
        cases.iter().zip(result["cases"].as_array().expect("cases"))
    {
        assert_eq!(reference["name"], *name);
        for (window, wname) in [(Window::Detector, "detector"), (Window::Full, "full")] {
            // Same window, independently found (inclusive first/last indices in the JSON).
            let slice = WindowSlice::select(rec, column, window).expect("window");
            let w = &reference["windows"][wname];
            assert_eq!(
                (w["layers"][0].as_u64(), w["layers"][1].as_u64()),
                (
                    Some(slice.layers.start as u64),
                    Some(slice.layers.end as u64 - 1)
                ),
                "{name} {wname} layers"
            );
            assert_eq!(
                (w["samples"][0].as_u64(), w["samples"][1].as_u64()),
                (
                    Some(slice.samples.start as u64),
                    Some(slice.samples.end as u64 - 1)
                ),
                "{name} {wname} samples"
            );
            for (taper, tname) in [(Taper::None, "none"), (Taper::Hann, "hann")] {
                let s = Spectrum::compute(rec, column, window, taper).expect("spectrum");
                for (direction, dname) in [
                    (Direction::Forward, "forward"),
                    (Direction::Backward, "backward"),
                    (Direction::Both, "both"),
                ] {
                    let ours = s.band_energies(&bands, direction);
                    let theirs = reference["L"][wname][tname][dname].as_array().expect("L");
                    assert_eq!(ours.len(), theirs.len());
                    for (i, (a, b)) in ours.iter().zip(theirs).enumerate() {
                        let b = b.as_f64().expect("number");
                        // Two FFT implementations and two summation orders over positive
                        // terms: both agree to ~1e-14 relative; 1e-9 is the contract.
                        let rel = (a - b).abs() / a.abs().max(b.abs()).max(f64::MIN_POSITIVE);
                        assert!(
                            rel <= 1e-9,
                            "{name} {wname} {tname} {dname} band {i} {:?}: rust {a:e} numpy {b:e} (rel {rel:e})",
                            bands[i]
                        );
                        // Every band holds cells here (n_z >= 12), so none compares 0 with 0.
                        assert!(*a > 0.0, "{name} {wname} {tname} {dname} band {i} is empty");
                        compared += 1;
                        worst = worst.max(rel);
                    }
                }
            }
        }
    }
    assert_eq!(compared, 3 * 2 * 2 * 3 * bands.len());
    eprintln!("{compared} band values agree with numpy; worst relative difference {worst:e}");
}
