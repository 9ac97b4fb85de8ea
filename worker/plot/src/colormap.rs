//! The one colour map of every picture: viridis (van der Walt and Smith, matplotlib's
//! default), perceptually uniform and sequential, readable in grey and by most colour-blind
//! readers. Log energies and log ratios are drawn on it, dark (low) to yellow (high).
//!
//! Nine anchors, matplotlib's own values at `t = i / 8`, linear in RGB between them (within
//! a few levels of the full 256-entry table).

/// viridis at `t = 0, 1/8, ..., 1`.
const VIRIDIS: [[u8; 3]; 9] = [
    [0x44, 0x01, 0x54],
    [0x47, 0x2d, 0x7b],
    [0x3b, 0x52, 0x8b],
    [0x2c, 0x72, 0x8e],
    [0x21, 0x90, 0x8c],
    [0x27, 0xad, 0x81],
    [0x5d, 0xc8, 0x63],
    [0xaa, 0xdc, 0x32],
    [0xfd, 0xe7, 0x25],
];

/// The colour of `t` in `[0, 1]` (clamped; NaN maps to the bottom), as 8-bit RGB.
pub fn viridis(t: f64) -> [u8; 3] {
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let x = t * (VIRIDIS.len() - 1) as f64;
    let i = (x.floor() as usize).min(VIRIDIS.len() - 2);
    let f = x - i as f64;
    let (c0, c1) = (VIRIDIS[i], VIRIDIS[i + 1]);
    let mut rgb = [0u8; 3];
    for (k, out) in rgb.iter_mut().enumerate() {
        let v = f64::from(c0[k]) + f * (f64::from(c1[k]) - f64::from(c0[k]));
        *out = v.round().clamp(0.0, 255.0) as u8;
    }
    rgb
}

/// Whether text on colour `rgb` reads better in white than in black.
pub fn is_dark(rgb: [u8; 3]) -> bool {
    luminance(rgb) < 128.0
}

/// Rec. 601 luma of `rgb`, 0..255.
fn luminance([r, g, b]: [u8; 3]) -> f64 {
    0.299 * f64::from(r) + 0.587 * f64::from(g) + 0.114 * f64::from(b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn viridis_anchors_and_clamping() {
        assert_eq!(viridis(0.0), [68, 1, 84]);
        assert_eq!(viridis(0.5), [0x21, 0x90, 0x8c]);
        assert_eq!(viridis(1.0), [253, 231, 37]);
        assert_eq!(viridis(-3.0), viridis(0.0));
        assert_eq!(viridis(7.0), viridis(1.0));
        assert_eq!(viridis(f64::NAN), viridis(0.0));
    }

    #[test]
    fn viridis_is_sequential() {
        // A sequential map: lightness rises with the value everywhere (a diverging map's
        // would fall past its middle).
        // (Strictly over steps of 1/32; 8-bit rounding leaves equal neighbours at 1/256.)
        let mut last = -1.0;
        for i in 0..=256 {
            let l = luminance(viridis(f64::from(i) / 256.0));
            // 8-bit rounding of one channel may cost a fraction of a level.
            assert!(l >= last - 0.6, "luminance falls at {i}");
            last = l;
        }
        for i in 1..=32 {
            let (a, b) = (f64::from(i - 1) / 32.0, f64::from(i) / 32.0);
            assert!(luminance(viridis(b)) > luminance(viridis(a)), "flat at {b}");
        }
        assert!(is_dark(viridis(0.1)) && !is_dark(viridis(0.9)));
    }
}
