//! Where a chart's plotting area sits in its picture, and the chart's own mapping from data
//! to pixels, returned by every drawing function so callers (and tests) can find a data
//! point in the image; and the clipping that keeps lines inside it.

use std::ops::Range;

/// The plotting area of one chart: its pixels and the data ranges they show, linear on
/// both axes (a log quantity is drawn as its `log10`).
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Pixel columns `x` and rows `y` of the plotting area (end exclusive), in the
    /// picture's coordinates.
    pub pixels: (Range<i32>, Range<i32>),
    /// Data at the left and right edges.
    pub x: (f64, f64),
    /// Data at the bottom and top edges.
    pub y: (f64, f64),
}

impl Frame {
    /// The frame of a built chart: its plotting area and ranges.
    pub(crate) fn of<DB: plotters::prelude::DrawingBackend>(
        chart: &plotters::prelude::ChartContext<
            '_,
            DB,
            plotters::prelude::Cartesian2d<
                plotters::coord::types::RangedCoordf64,
                plotters::coord::types::RangedCoordf64,
            >,
        >,
    ) -> Frame {
        let xr = chart.x_range();
        let yr = chart.y_range();
        Frame {
            pixels: chart.plotting_area().get_pixel_range(),
            x: (xr.start, xr.end),
            y: (yr.start, yr.end),
        }
    }

    /// The pixel of data point `(x, y)`, as plotters maps it (its `RangedCoordf64::map` on
    /// the plotting area less its last pixel, `y` upwards).
    pub fn to_pixel(&self, x: f64, y: f64) -> (i32, i32) {
        let (px, py) = &self.pixels;
        (
            map(x, self.x, (px.start, px.end - 1)),
            map(y, self.y, (py.end - 1, py.start)),
        )
    }

    /// Whether data point `(x, y)` is inside the ranges.
    pub fn contains(&self, x: f64, y: f64) -> bool {
        let inside = |v: f64, (a, b): (f64, f64)| v >= a.min(b) && v <= a.max(b);
        inside(x, self.x) && inside(y, self.y)
    }
}

/// plotters' linear map of `v` in `(a, b)` onto pixels `limit`.
fn map(v: f64, (a, b): (f64, f64), limit: (i32, i32)) -> i32 {
    if a == b {
        return (limit.1 - limit.0) / 2;
    }
    let t = (v - a) / (b - a);
    let len = limit.1 - limit.0;
    if len > 0 {
        limit.0 + (f64::from(len) * t + 1e-3).floor() as i32
    } else {
        limit.0 + (f64::from(len) * t - 1e-3).ceil() as i32
    }
}

/// The part of segment `p`-`q` inside the box `x`, `y` (Liang-Barsky), or `None`.
pub(crate) fn clip_segment(
    p: (f64, f64),
    q: (f64, f64),
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
) -> Option<((f64, f64), (f64, f64))> {
    let (dx, dy) = (q.0 - p.0, q.1 - p.1);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (d, lo, hi) in [(dx, x0 - p.0, x1 - p.0), (dy, y0 - p.1, y1 - p.1)] {
        if d == 0.0 {
            if lo > 0.0 || hi < 0.0 {
                return None;
            }
            continue;
        }
        let (a, b) = if d > 0.0 {
            (lo / d, hi / d)
        } else {
            (hi / d, lo / d)
        };
        t0 = t0.max(a);
        t1 = t1.min(b);
        if t0 > t1 {
            return None;
        }
    }
    if !(t0.is_finite() && t1.is_finite()) {
        return None;
    }
    Some((
        (p.0 + t0 * dx, p.1 + t0 * dy),
        (p.0 + t1 * dx, p.1 + t1 * dy),
    ))
}

/// A polyline cut to the box: the pieces of `points` inside it (finite points only; a
/// non-finite point breaks the line).
pub(crate) fn clip_polyline(
    points: &[(f64, f64)],
    x: (f64, f64),
    y: (f64, f64),
) -> Vec<Vec<(f64, f64)>> {
    let mut pieces: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut current: Vec<(f64, f64)> = Vec::new();
    for w in points.windows(2) {
        let (p, q) = (w[0], w[1]);
        let finite = p.0.is_finite() && p.1.is_finite() && q.0.is_finite() && q.1.is_finite();
        match clip_segment(p, q, x, y).filter(|_| finite) {
            Some((a, b)) => {
                if current.last() != Some(&a) {
                    if current.len() > 1 {
                        pieces.push(std::mem::take(&mut current));
                    }
                    current.clear();
                    current.push(a);
                }
                current.push(b);
            }
            None => {
                if current.len() > 1 {
                    pieces.push(std::mem::take(&mut current));
                }
                current.clear();
            }
        }
    }
    if current.len() > 1 {
        pieces.push(current);
    }
    pieces
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segments_are_cut_at_the_box() {
        let b = ((0.0, 1.0), (0.0, 1.0));
        assert_eq!(
            clip_segment((0.5, 0.5), (0.5, 3.0), b.0, b.1),
            Some(((0.5, 0.5), (0.5, 1.0)))
        );
        assert_eq!(clip_segment((2.0, 2.0), (3.0, 3.0), b.0, b.1), None);
        assert_eq!(
            clip_segment((-1.0, 0.5), (2.0, 0.5), b.0, b.1),
            Some(((0.0, 0.5), (1.0, 0.5)))
        );
        let pieces = clip_polyline(
            &[
                (0.0, 0.5),
                (0.5, 5.0),
                (1.0, 0.5),
                (1.0, f64::NAN),
                (1.0, 0.2),
            ],
            (0.0, 2.0),
            b.1,
        );
        assert_eq!(pieces.len(), 2);
        for piece in pieces {
            for (x, y) in piece {
                assert!((0.0..=2.0).contains(&x) && (0.0..=1.0).contains(&y));
            }
        }
    }
}
