//! Which part of a recording is transformed (SPEC section 5, "Window").

use std::f64::consts::PI;
use std::ops::Range;

use crate::dem::Recording;
use crate::error::{Error, Result};
use crate::experiment::{ColumnShape, Window};

/// Tolerance on the window's time bounds, in units of `dt_s` (SPEC section 5: both ends
/// included, "decided with a tolerance of `1e-9 dt_s`").
const TIME_EDGE: f64 = 1e-9;

/// Relative tolerance on `dt_s w_ref = pi / 4` (SPEC section 4). The frequency axis
/// `Omega_q = 8 q / n_t` (SPEC section 5) is only right for that sampling interval; a recording
/// made with another one is refused rather than mislabelled. `1e-9` is far above the rounding
/// of `pi / (4 w_ref)` (a few ulp) and far below any real mistake.
const SAMPLING_TOLERANCE: f64 = 1e-9;

/// The block of a recording that is transformed: particle layers `layers` and samples
/// `samples`, both half-open Rust ranges (SPEC's inclusive "layers 22..97" is `22..98`).
///
/// Inside the block, layer `layers.start` and sample `samples.start` become `k = 0`, `l = 0`
/// of the DFT (SPEC section 5).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WindowSlice {
    /// Particle layers `k0 .. k1 + 1`.
    pub layers: Range<usize>,
    /// Samples `l_first .. l_last + 1`.
    pub samples: Range<usize>,
}

impl WindowSlice {
    /// Selects the window of SPEC section 5 in `rec`:
    ///
    /// - [`Window::Detector`]: particle layers `k0 = 2 (1 + Nb + Nc) ..= k1 = 2N - 3`, over the
    ///   samples `l` with `(k0 - 1) / w_travel <= l dt_s <= (k1 - 1) / w_travel + T_p`, both
    ///   ends included with a tolerance of `1e-9 dt_s`;
    /// - [`Window::Full`]: all `2N` layers over all samples.
    ///
    /// Errors: [`Error::Simulation`] when the recording is inconsistent (not `2N` layers, a
    /// velocity array of the wrong length, non-positive scales, `dt_s w_ref != pi / 4`, or too
    /// short for the detector window); [`Error::Invalid`] (field `column` or `window`) when the
    /// column is invalid or the window holds no layer or sample.
    pub fn select(rec: &Recording, column: &ColumnShape, window: Window) -> Result<WindowSlice> {
        column.validate()?;
        check_recording(rec, column)?;
        match window {
            Window::Full => Ok(WindowSlice {
                layers: 0..rec.layers,
                samples: 0..rec.samples,
            }),
            Window::Detector => detector(rec, column),
        }
    }

    /// Number of layers in the window, `n_z`.
    pub fn n_z(&self) -> usize {
        self.layers.len()
    }

    /// Number of samples in the window, `n_t`.
    pub fn n_t(&self) -> usize {
        self.samples.len()
    }

    /// The windowed velocities `v[k][l]`, row-major, `k` and `l` from 0 inside the window.
    /// `rec` must be the recording this slice was selected from; a non-finite velocity inside
    /// the window is an [`Error::Simulation`] (the simulation went unstable).
    pub(super) fn extract(&self, rec: &Recording) -> Result<Vec<f64>> {
        let mut v = Vec::with_capacity(self.n_z() * self.n_t());
        for k in self.layers.clone() {
            let row = rec
                .velocity
                .get(k * rec.samples + self.samples.start..k * rec.samples + self.samples.end)
                .ok_or_else(|| {
                    Error::Simulation(format!(
                        "window {:?} x {:?} does not fit the recording ({} layers x {} samples)",
                        self.layers, self.samples, rec.layers, rec.samples
                    ))
                })?;
            if let Some(j) = row.iter().position(|x| !x.is_finite()) {
                return Err(Error::Simulation(format!(
                    "non-finite velocity {} at layer {k}, sample {}",
                    row[j],
                    self.samples.start + j
                )));
            }
            v.extend_from_slice(row);
        }
        Ok(v)
    }
}

/// The recording must be one of this column, with the SPEC section 4 scales.
fn check_recording(rec: &Recording, column: &ColumnShape) -> Result<()> {
    if rec.layers != column.particle_layers() {
        return Err(Error::Simulation(format!(
            "recording has {} particle layers, the column has 2N = {}",
            rec.layers,
            column.particle_layers()
        )));
    }
    if rec.samples == 0 {
        return Err(Error::Simulation("recording has no samples".into()));
    }
    if rec.layers.checked_mul(rec.samples) != Some(rec.velocity.len()) {
        return Err(Error::Simulation(format!(
            "recording velocity has {} values, expected layers x samples = {} x {}",
            rec.velocity.len(),
            rec.layers,
            rec.samples
        )));
    }
    for (name, x) in [
        ("dt_s", rec.dt_s),
        ("w_ref", rec.w_ref),
        ("w_travel", rec.w_travel),
        ("pulse_period", rec.pulse_period),
    ] {
        if !(x.is_finite() && x > 0.0) {
            return Err(Error::Simulation(format!(
                "recording {name} must be finite and > 0, got {x}"
            )));
        }
    }
    let sampling = rec.dt_s * rec.w_ref;
    if ((sampling - PI / 4.0) / (PI / 4.0)).abs() > SAMPLING_TOLERANCE {
        return Err(Error::Simulation(format!(
            "recording sampled at dt_s w_ref = {sampling}, SPEC section 4 fixes pi / 4 \
             (the Omega axis 8 q / n_t assumes it)"
        )));
    }
    Ok(())
}

/// SPEC section 5, detector window.
fn detector(rec: &Recording, column: &ColumnShape) -> Result<WindowSlice> {
    let k0 = 2 * (1 + column.buffer + column.crystal);
    let k1 = match (2 * column.n).checked_sub(3) {
        Some(k1) if k1 >= k0 => k1,
        _ => {
            return Err(Error::invalid(
                "window",
                format!("the detector window has no layers (k0 = {k0}, k1 = 2N - 3)"),
            ))
        }
    };
    // (k - 1) / w_travel: long waves reach particle layer k then (SPEC section 4); k0 >= 2.
    let t_first = (k0 - 1) as f64 / rec.w_travel;
    let t_last = (k1 - 1) as f64 / rec.w_travel + rec.pulse_period;
    // l dt_s >= t_first - 1e-9 dt_s  <=>  l >= t_first / dt_s - 1e-9, likewise for the end.
    let l_first = (t_first / rec.dt_s - TIME_EDGE).ceil().max(0.0);
    let l_last = (t_last / rec.dt_s + TIME_EDGE).floor();
    if !(l_first.is_finite() && l_last.is_finite()) {
        return Err(Error::Simulation(format!(
            "detector window bounds are not finite ({t_first} s .. {t_last} s)"
        )));
    }
    if l_last >= rec.samples as f64 {
        return Err(Error::Simulation(format!(
            "recording too short: the detector window closes at sample {l_last} \
             (t = {t_last} s) but the recording has {} samples",
            rec.samples
        )));
    }
    if l_first > l_last {
        return Err(Error::invalid(
            "window",
            format!("the detector window holds no sample ({t_first} s .. {t_last} s)"),
        ));
    }
    // Both are whole, non-negative and below rec.samples here, so the casts are exact.
    let (l_first, l_last) = (l_first as usize, l_last as usize);
    Ok(WindowSlice {
        layers: k0..k1 + 1,
        samples: l_first..l_last + 1,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A zero recording with SPEC's default P scales (`w_travel = w_ref`, `dt_s = pi/(4 w_ref)`,
    /// `T_p = 2 pi / (0.2 * 2 w_ref)`, `T = T_p + 1.2 * 2N / w_travel`).
    fn default_p_recording(w_ref: f64) -> Recording {
        let column = ColumnShape::default();
        let dt_s = PI / (4.0 * w_ref);
        let pulse_period = 2.0 * PI / (0.2 * 2.0 * w_ref);
        let duration = pulse_period + 1.2 * column.particle_layers() as f64 / w_ref;
        let samples = (duration / dt_s).floor() as usize + 1;
        let layers = column.particle_layers();
        Recording {
            layers,
            samples,
            dt_s,
            w_ref,
            w_travel: w_ref,
            pulse_period,
            velocity: vec![0.0; layers * samples],
        }
    }

    #[test]
    fn spectrum_default_detector_window_is_spec_example() {
        // SPEC section 5: layers 22..97 (n_z = 76), samples 27..142 (n_t = 116), for any w_ref.
        for w_ref in [1.0, 5.3e5, 3.7e3] {
            let rec = default_p_recording(w_ref);
            let w = WindowSlice::select(&rec, &ColumnShape::default(), Window::Detector)
                .expect("default window");
            assert_eq!(w.layers, 22..98, "w_ref {w_ref}");
            assert_eq!(w.samples, 27..143, "w_ref {w_ref}");
            assert_eq!((w.n_z(), w.n_t()), (76, 116));
        }
    }

    #[test]
    fn spectrum_full_window_is_everything() {
        let rec = default_p_recording(2.0);
        let w = WindowSlice::select(&rec, &ColumnShape::default(), Window::Full).expect("full");
        assert_eq!(w.layers, 0..100);
        assert_eq!(w.samples, 0..rec.samples);
    }

    #[test]
    fn spectrum_window_ends_are_included_within_tolerance() {
        // Choose T_p so that the window's last instant is exactly a sample, then nudge it by
        // +-1e-10 dt_s (inside the 1e-9 dt_s tolerance: still included) and by -1e-8 dt_s
        // (outside it: excluded).
        let mut rec = default_p_recording(1.0);
        let column = ColumnShape::default();
        let t_last_layers = 96.0; // (k1 - 1) / w_travel with w_travel = 1
        let target = 140.0 * rec.dt_s;
        for (nudge, last) in [(0.0, 140), (1e-10, 140), (-1e-10, 140), (-1e-8, 139)] {
            rec.pulse_period = target - t_last_layers + nudge * rec.dt_s;
            let w = WindowSlice::select(&rec, &column, Window::Detector).expect("window");
            assert_eq!(w.samples.end - 1, last, "nudge {nudge}");
        }
        // The first instant: w_travel such that (k0 - 1) / w_travel = 30 dt_s exactly-ish.
        for (nudge, first) in [(0.0, 30), (1e-10, 30), (-1e-10, 30), (1e-8, 31)] {
            rec.w_travel = 21.0 / ((30.0 + nudge) * rec.dt_s);
            rec.pulse_period = 1.0;
            let w = WindowSlice::select(&rec, &column, Window::Detector).expect("window");
            assert_eq!(w.samples.start, first, "nudge {nudge}");
        }
    }

    #[test]
    fn spectrum_window_rejects_bad_recordings_without_panicking() {
        let column = ColumnShape::default();
        let good = default_p_recording(1.0);

        let mut rec = good.clone();
        rec.layers = 98;
        rec.velocity.truncate(98 * rec.samples);
        assert!(matches!(
            WindowSlice::select(&rec, &column, Window::Detector),
            Err(Error::Simulation(_))
        ));

        let mut rec = good.clone();
        rec.velocity.pop();
        assert!(matches!(
            WindowSlice::select(&rec, &column, Window::Full),
            Err(Error::Simulation(_))
        ));

        let mut rec = good.clone();
        rec.dt_s *= 2.0;
        assert!(matches!(
            WindowSlice::select(&rec, &column, Window::Full),
            Err(Error::Simulation(_))
        ));

        let mut rec = good.clone();
        rec.w_travel = f64::NAN;
        assert!(matches!(
            WindowSlice::select(&rec, &column, Window::Detector),
            Err(Error::Simulation(_))
        ));

        // Too short for the detector window.
        let mut rec = good.clone();
        rec.samples = 100;
        rec.velocity.truncate(rec.layers * 100);
        assert!(matches!(
            WindowSlice::select(&rec, &column, Window::Detector),
            Err(Error::Simulation(_))
        ));

        // An invalid column is the caller's error, named by field.
        let mut bad = column;
        bad.detector = 0;
        let err = WindowSlice::select(&good, &bad, Window::Detector).expect_err("column");
        assert!(
            err.field().is_some_and(|f| f.starts_with("column")),
            "{err}"
        );

        // A NaN inside the window is an unstable simulation.
        let mut rec = good;
        rec.velocity[30 * rec.samples + 50] = f64::NAN;
        let w = WindowSlice::select(&rec, &column, Window::Detector).expect("window");
        assert!(matches!(w.extract(&rec), Err(Error::Simulation(_))));
    }
}
