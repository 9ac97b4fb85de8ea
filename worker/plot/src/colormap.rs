//! A cold-to-warm diverging colour map, matplotlib's `seismic`: dark blue, blue, white, red,
//! dark red, linear in RGB between the five anchors.

/// The anchors of `seismic` at 0, 1/4, 1/2, 3/4, 1.
const SEISMIC: [(f64, [f64; 3]); 5] = [
    (0.0, [0.0, 0.0, 0.3]),
    (0.25, [0.0, 0.0, 1.0]),
    (0.5, [1.0, 1.0, 1.0]),
    (0.75, [1.0, 0.0, 0.0]),
    (1.0, [0.5, 0.0, 0.0]),
];

/// The colour of `t` in `[0, 1]` (clamped; NaN maps to the bottom), as 8-bit RGB.
pub fn seismic(t: f64) -> [u8; 3] {
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let i = SEISMIC
        .windows(2)
        .position(|w| t <= w[1].0)
        .unwrap_or(SEISMIC.len() - 2);
    let (t0, c0) = SEISMIC[i];
    let (t1, c1) = SEISMIC[i + 1];
    let f = (t - t0) / (t1 - t0);
    let mut rgb = [0u8; 3];
    for (k, out) in rgb.iter_mut().enumerate() {
        let v = c0[k] + f * (c1[k] - c0[k]);
        *out = (v * 255.0).round() as u8;
    }
    rgb
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seismic_anchors() {
        assert_eq!(seismic(0.0), [0, 0, 77]);
        assert_eq!(seismic(0.25), [0, 0, 255]);
        assert_eq!(seismic(0.5), [255, 255, 255]);
        assert_eq!(seismic(0.75), [255, 0, 0]);
        assert_eq!(seismic(1.0), [128, 0, 0]);
        assert_eq!(seismic(-3.0), seismic(0.0));
        assert_eq!(seismic(7.0), seismic(1.0));
        assert_eq!(seismic(f64::NAN), seismic(0.0));
        // Cold below the middle, warm above.
        let [r, _, b] = seismic(0.4);
        assert!(b > r);
        let [r, _, b] = seismic(0.6);
        assert!(r > b);
    }
}
