//! Contact detection by a cell list, without assuming the lattice (so random packings work
//! too): every pair closer than `2R + skin`, with periodic minimum images on the periodic axes.

use nalgebra::Vector3;

type V3 = Vector3<f64>;

/// A candidate pair: sphere `j`'s image `image` (in box lengths) is near sphere `i`, `i < j`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Pair {
    /// First sphere.
    pub i: u32,
    /// Second sphere.
    pub j: u32,
    /// Periodic image of `j`, in box lengths along x, y, z.
    pub image: [i8; 3],
}

/// Every pair within `cutoff` of each other. `periodic[a]` makes axis `a` periodic with period
/// `box_size[a]` (which must then exceed `2 cutoff`, so the minimum image is unique).
/// The result is sorted by `(i, j, image)`, independent of the cell layout.
pub fn find_pairs(positions: &[V3], box_size: V3, periodic: [bool; 3], cutoff: f64) -> Vec<Pair> {
    let n = positions.len();
    if n == 0 {
        return Vec::new();
    }
    // Bounds of the search region per axis.
    let mut lo = V3::zeros();
    let mut span = V3::zeros();
    let mut cells = [1usize; 3];
    for a in 0..3 {
        if periodic[a] {
            lo[a] = 0.0;
            span[a] = box_size[a];
        } else {
            let (mn, mx) = positions
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(mn, mx), p| {
                    (mn.min(p[a]), mx.max(p[a]))
                });
            lo[a] = mn;
            span[a] = (mx - mn).max(cutoff);
        }
        let c = (span[a] / cutoff).floor() as usize;
        // With fewer than three cells a periodic neighbour cell would be visited twice; one
        // cell (all pairs) is then as fast and simpler.
        cells[a] = if c >= 3 { c.min(1 << 20) } else { 1 };
    }
    let cell_of = |p: &V3| -> [usize; 3] {
        let mut c = [0usize; 3];
        for a in 0..3 {
            let mut x = (p[a] - lo[a]) / span[a];
            if periodic[a] {
                x -= x.floor();
            }
            c[a] = ((x * cells[a] as f64) as isize).clamp(0, cells[a] as isize - 1) as usize;
        }
        c
    };
    let index = |c: [usize; 3]| (c[2] * cells[1] + c[1]) * cells[0] + c[0];
    let total = cells[0] * cells[1] * cells[2];
    // Counting sort of spheres into cells.
    let mut start = vec![0usize; total + 1];
    let sphere_cell: Vec<usize> = positions.iter().map(|p| index(cell_of(p))).collect();
    for &c in &sphere_cell {
        start[c + 1] += 1;
    }
    for c in 0..total {
        start[c + 1] += start[c];
    }
    let mut fill = start.clone();
    let mut members = vec![0u32; n];
    for (s, &c) in sphere_cell.iter().enumerate() {
        members[fill[c]] = s as u32;
        fill[c] += 1;
    }

    let cutoff2 = cutoff * cutoff;
    let mut pairs = Vec::new();
    let mut neighbour_cells = Vec::with_capacity(27);
    for i in 0..n {
        let ci = cell_of(&positions[i]);
        neighbour_cells.clear();
        for dz in -1i64..=1 {
            for dy in -1i64..=1 {
                for dx in -1i64..=1 {
                    let d = [dx, dy, dz];
                    let mut c = [0usize; 3];
                    let mut inside = true;
                    for a in 0..3 {
                        let m = cells[a] as i64;
                        if m == 1 && d[a] != 0 {
                            inside = false;
                            break;
                        }
                        let v = ci[a] as i64 + d[a];
                        if periodic[a] {
                            c[a] = v.rem_euclid(m) as usize;
                        } else if v < 0 || v >= m {
                            inside = false;
                            break;
                        } else {
                            c[a] = v as usize;
                        }
                    }
                    if inside {
                        neighbour_cells.push(index(c));
                    }
                }
            }
        }
        neighbour_cells.sort_unstable();
        neighbour_cells.dedup();
        for &c in &neighbour_cells {
            for &j in &members[start[c]..start[c + 1]] {
                if (j as usize) <= i {
                    continue;
                }
                let mut d = positions[j as usize] - positions[i];
                let mut image = [0i8; 3];
                for a in 0..3 {
                    if periodic[a] {
                        let k = -(d[a] / box_size[a]).round();
                        d[a] += k * box_size[a];
                        image[a] = k as i8;
                    }
                }
                if d.norm_squared() < cutoff2 {
                    pairs.push(Pair {
                        i: i as u32,
                        j,
                        image,
                    });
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
    use crate::experiment::ColumnShape;

    fn brute(positions: &[V3], l: V3, periodic: [bool; 3], cutoff: f64) -> Vec<Pair> {
        let mut out = Vec::new();
        for i in 0..positions.len() {
            for j in i + 1..positions.len() {
                let mut d = positions[j] - positions[i];
                let mut image = [0i8; 3];
                for a in 0..3 {
                    if periodic[a] {
                        let k = -(d[a] / l[a]).round();
                        d[a] += k * l[a];
                        image[a] = k as i8;
                    }
                }
                if d.norm() < cutoff {
                    out.push(Pair {
                        i: i as u32,
                        j: j as u32,
                        image,
                    });
                }
            }
        }
        out
    }

    #[test]
    fn cell_list_matches_brute_force_on_lattice_and_jittered() {
        for k in [2usize, 3, 4] {
            let shape = ColumnShape {
                k,
                n: 6,
                buffer: 1,
                crystal: 2,
                detector: 1,
            };
            let mut c = Column::fcc(shape, 2.0 * 2f64.sqrt());
            let cut = 2.2;
            for periodic in [[true, true, true], [true, true, false]] {
                let fast = find_pairs(&c.positions, c.box_size, periodic, cut);
                assert_eq!(fast, brute(&c.positions, c.box_size, periodic, cut));
            }
            // A deterministic jitter, so the test does not rely on lattice symmetry.
            let mut s = 12345u64;
            for p in &mut c.positions {
                for a in 0..3 {
                    s = s
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    p[a] += ((s >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.3;
                }
            }
            let fast = find_pairs(&c.positions, c.box_size, [true, true, false], cut);
            assert_eq!(
                fast,
                brute(&c.positions, c.box_size, [true, true, false], cut)
            );
        }
    }

    #[test]
    fn fcc_has_six_contacts_per_sphere() {
        let c = Column::fcc(ColumnShape::default(), 2.0 * 2f64.sqrt());
        let pairs = find_pairs(&c.positions, c.box_size, [true; 3], 2.1);
        assert_eq!(pairs.len(), 6 * c.len());
    }
}
