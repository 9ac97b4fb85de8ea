//! Contact detection by a cell list, without assuming the lattice (so random packings work
//! too): every pair closer than `2R + skin`, each with the periodic image it touches.
//!
//! A pair is `(i, j, shift)`: sphere `i` and the image of `j` displaced by
//! [`PeriodicCell::shift`]`(shift)`. Nothing assumes a minimum image, so a cell narrower than
//! two cutoffs works: a sphere may touch images of itself (`i == j`, `shift != 0`) and several
//! images of one neighbour.

use nalgebra::Vector3;

use super::cell::PeriodicCell;

type V3 = Vector3<f64>;

/// A candidate pair: the image of sphere `j` displaced by `shift` (coefficients of the cell
/// vectors) is near sphere `i`. Each pair appears once: `i < j`, or `i == j` with the first
/// non-zero coefficient of `shift` positive (the image at `-shift` is the same contact seen
/// from the other side).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Pair {
    /// First sphere.
    pub i: u32,
    /// Second sphere.
    pub j: u32,
    /// Periodic image of `j`, in cell vectors `a`, `b`, `c`.
    pub shift: [i32; 3],
}

/// True when `(i, i, shift)` is the representative of the self-contact pair `+-shift`.
fn canonical_self_shift(shift: [i32; 3]) -> bool {
    shift.iter().find(|&&s| s != 0).is_some_and(|&s| s > 0)
}

/// Per axis of the search: how space is cut into bins and how to read a sphere's bin.
#[derive(Debug, Clone, Copy)]
struct Axis {
    periodic: bool,
    /// Lower bound of the coordinate (non-periodic axes), in cell-vector units.
    lo: f64,
    /// Extent of the coordinate covered by the bins, in cell-vector units.
    span: f64,
    bins: usize,
    /// Bins to look at on each side: enough that every point within the cutoff is visited.
    reach: i64,
}

impl Axis {
    fn new(cell: &PeriodicCell, k: usize, coords: &[[f64; 3]], cutoff: f64) -> Axis {
        let periodic = cell.periodic[k];
        let spacing = cell.plane_spacing(k);
        let (lo, span) = if periodic {
            (0.0, 1.0)
        } else {
            let (mn, mx) = coords
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(mn, mx), s| {
                    (mn.min(s[k]), mx.max(s[k]))
                });
            (mn, (mx - mn).max(cutoff / spacing))
        };
        // Bins at least one cutoff wide (in distance), at most 2^20 of them.
        let width = span * spacing;
        let bins = ((width / cutoff).floor() as usize).clamp(1, 1 << 20);
        let reach = (cutoff / (width / bins as f64)).ceil().max(1.0) as i64;
        Axis {
            periodic,
            lo,
            span,
            bins,
            reach,
        }
    }

    /// `(bin, wraps)`: the bin of coordinate `s`, and for a periodic axis how many whole
    /// periods `s` lies beyond `[0, 1)`.
    fn bin(&self, s: f64) -> (usize, i64) {
        let mut x = (s - self.lo) / self.span;
        let mut wraps = 0;
        if self.periodic {
            let w = x.floor();
            x -= w;
            wraps = w as i64;
        }
        let b = ((x * self.bins as f64) as i64).clamp(0, self.bins as i64 - 1);
        (b as usize, wraps)
    }
}

/// Every pair within `cutoff` of each other in `cell` (periodic where the cell says so). The
/// result is sorted by `(i, j, shift)`, independent of the bin layout.
///
/// Spheres are binned by their coordinates in cell vectors. From each sphere the search
/// visits the bins within `reach` on every axis, unfolded: bin `v` of a periodic axis is bin
/// `v mod bins` moved by `floor(v / bins)` periods, so on a narrow axis the same bin is
/// visited again as a different image, never twice as the same one.
pub fn find_pairs(positions: &[V3], cell: &PeriodicCell, cutoff: f64) -> Vec<Pair> {
    let n = positions.len();
    if n == 0 {
        return Vec::new();
    }
    let coords: Vec<[f64; 3]> = positions.iter().map(|p| cell.fractional(p)).collect();
    let axes: [Axis; 3] = std::array::from_fn(|k| Axis::new(cell, k, &coords, cutoff));
    let index = |b: [usize; 3]| (b[2] * axes[1].bins + b[1]) * axes[0].bins + b[0];
    let total = axes[0].bins * axes[1].bins * axes[2].bins;
    // Counting sort of spheres into bins.
    let placed: Vec<([usize; 3], [i64; 3])> = coords
        .iter()
        .map(|s| {
            let mut b = [0; 3];
            let mut w = [0; 3];
            for k in 0..3 {
                (b[k], w[k]) = axes[k].bin(s[k]);
            }
            (b, w)
        })
        .collect();
    let mut start = vec![0usize; total + 1];
    for (b, _) in &placed {
        start[index(*b) + 1] += 1;
    }
    for c in 0..total {
        start[c + 1] += start[c];
    }
    let mut fill = start.clone();
    let mut members = vec![0u32; n];
    for (s, (b, _)) in placed.iter().enumerate() {
        let c = index(*b);
        members[fill[c]] = s as u32;
        fill[c] += 1;
    }

    let cutoff2 = cutoff * cutoff;
    let mut pairs = Vec::new();
    // Per axis, the (bin, periods) of every visited offset.
    let mut visits: [Vec<(usize, i64)>; 3] = Default::default();
    for i in 0..n {
        let (bi, wi) = placed[i];
        for k in 0..3 {
            let ax = &axes[k];
            visits[k].clear();
            for d in -ax.reach..=ax.reach {
                let v = bi[k] as i64 + d;
                let m = ax.bins as i64;
                if ax.periodic {
                    visits[k].push((v.rem_euclid(m) as usize, v.div_euclid(m)));
                } else if (0..m).contains(&v) {
                    visits[k].push((v as usize, 0));
                }
            }
        }
        for &(bz, pz) in &visits[2] {
            for &(by, py) in &visits[1] {
                for &(bx, px) in &visits[0] {
                    let c = index([bx, by, bz]);
                    let periods = [px, py, pz];
                    for &j in &members[start[c]..start[c + 1]] {
                        if (j as usize) < i {
                            continue;
                        }
                        let wj = placed[j as usize].1;
                        let mut shift = [0i32; 3];
                        for k in 0..3 {
                            if axes[k].periodic {
                                // j's image in the visited bin, relative to i's own period.
                                let s = periods[k] - wj[k] + wi[k];
                                shift[k] = s as i32;
                            }
                        }
                        if j as usize == i && !canonical_self_shift(shift) {
                            continue;
                        }
                        let d = positions[j as usize] + cell.shift(shift) - positions[i];
                        if d.norm_squared() < cutoff2 {
                            pairs.push(Pair {
                                i: i as u32,
                                j,
                                shift,
                            });
                        }
                    }
                }
            }
        }
    }
    pairs.sort_unstable();
    pairs
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::column::Column;
    use crate::experiment::{ColumnShape, Lateral};

    /// Every pair, every image with coefficients below `max_shift`: no cell list, no
    /// minimum image.
    fn brute(positions: &[V3], cell: &PeriodicCell, cutoff: f64, max_shift: i32) -> Vec<Pair> {
        let range = |k: usize| {
            if cell.periodic[k] {
                -max_shift..=max_shift
            } else {
                0..=0
            }
        };
        let mut out = Vec::new();
        for i in 0..positions.len() {
            for j in i..positions.len() {
                for n0 in range(0) {
                    for n1 in range(1) {
                        for n2 in range(2) {
                            let shift = [n0, n1, n2];
                            if i == j && !canonical_self_shift(shift) {
                                continue;
                            }
                            let d = positions[j] + cell.shift(shift) - positions[i];
                            if d.norm() < cutoff {
                                assert!(
                                    shift.iter().all(|s| s.abs() < max_shift),
                                    "brute force range too small"
                                );
                                out.push(Pair {
                                    i: i as u32,
                                    j: j as u32,
                                    shift,
                                });
                            }
                        }
                    }
                }
            }
        }
        out.sort_unstable();
        out
    }

    /// A deterministic jitter of up to `amplitude` per coordinate, so a test does not rely on
    /// lattice symmetry.
    fn jitter(positions: &mut [V3], amplitude: f64) {
        let mut s = 12345u64;
        for p in positions {
            for a in 0..3 {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                p[a] += ((s >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 2.0 * amplitude;
            }
        }
    }

    fn shape(k: usize) -> ColumnShape {
        ColumnShape {
            k,
            n: 6,
            buffer: 1,
            crystal: 2,
            detector: 1,
        }
    }

    /// Wide cells (K = 2..4), the 1 x 1 cubic cell and the primitive cell of a layer, each on
    /// the lattice and jittered, with z periodic and open: the narrow ones have self-images
    /// and several images of one neighbour within the cutoff.
    #[test]
    fn cell_list_matches_brute_force_on_wide_and_narrow_cells() {
        let a = 2.0 * 2f64.sqrt();
        let cut = 2.2;
        let mut columns: Vec<Column> = [2usize, 3, 4]
            .iter()
            .map(|&k| Column::fcc(shape(k), a, Lateral::Full))
            .collect();
        columns.push(Column::fcc(shape(1), a, Lateral::Full));
        columns.push(Column::fcc(shape(3), a, Lateral::Reduced));
        for mut c in columns {
            for periodic in [[true, true, true], [true, true, false]] {
                let cell = PeriodicCell { periodic, ..c.cell };
                assert_eq!(
                    find_pairs(&c.positions, &cell, cut),
                    brute(&c.positions, &cell, cut, 4)
                );
            }
            jitter(&mut c.positions, 0.15);
            let cell = PeriodicCell {
                periodic: [true, true, false],
                ..c.cell
            };
            let fast = find_pairs(&c.positions, &cell, cut);
            assert_eq!(fast, brute(&c.positions, &cell, cut, 4));
        }
    }

    /// Spheres pushed out of the cell by whole periods find the same contacts, with shifts
    /// that say where the partner's image is.
    #[test]
    fn positions_outside_the_cell_are_found_through_their_images() {
        let c = Column::fcc(shape(1), 2.0 * 2f64.sqrt(), Lateral::Reduced);
        let mut moved = c.positions.clone();
        for (p, x) in moved.iter_mut().enumerate() {
            *x += c.cell.shift([p as i32 % 3 - 1, 2 - p as i32 % 5, 0]);
        }
        let cell = PeriodicCell {
            periodic: [true, true, false],
            ..c.cell
        };
        assert_eq!(find_pairs(&moved, &cell, 2.2), brute(&moved, &cell, 2.2, 8));
    }

    /// On every cell each sphere of a fully periodic FCC touches 12 spheres: 6 contacts each.
    #[test]
    fn fcc_has_six_contacts_per_sphere() {
        for lateral in [Lateral::Full, Lateral::Reduced] {
            let c = Column::fcc(ColumnShape::default(), 2.0 * 2f64.sqrt(), lateral);
            let pairs = find_pairs(&c.positions, &c.cell, 2.1);
            assert_eq!(pairs.len(), 6 * c.len(), "{lateral:?}");
        }
        let reduced = Column::fcc(ColumnShape::default(), 2.0 * 2f64.sqrt(), Lateral::Reduced);
        let pairs = find_pairs(&reduced.positions, &reduced.cell, 2.1);
        // Per sphere: 2 with images of itself (in-layer), 4 with images of the sphere above.
        assert_eq!(
            pairs.iter().filter(|p| p.i == p.j).count(),
            2 * reduced.len()
        );
    }
}
