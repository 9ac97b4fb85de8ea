//! The FCC column: sphere positions, particle layers and cell layers (SPEC section 1).

use nalgebra::Vector3;

use super::cell::PeriodicCell;
use crate::experiment::{ColumnShape, Lateral, Region};

type V3 = Vector3<f64>;

/// How a sphere moves during the pulse (SPEC sections 3-4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Role {
    /// Integrated by velocity Verlet.
    Free,
    /// Actuator grip: rigid, displaced by the pulse.
    Actuator,
    /// Far grip: rigid, never moves.
    Fixed,
}

impl Role {
    /// The role of a sphere in particle layer `layer` of a `shape` column.
    pub fn of(shape: &ColumnShape, layer: u32) -> Role {
        match shape.region(Column::cell_layer(layer)) {
            Region::ActuatorGrip => Role::Actuator,
            Region::FarGrip => Role::Fixed,
            _ => Role::Free,
        }
    }
}

/// An FCC arrangement of identical spheres: the `K x K x N` cubic cells of a column, or the
/// reduced cell that stands for them (SPEC section 1).
#[derive(Debug, Clone, PartialEq)]
pub struct Column {
    /// The shape it was built from.
    pub shape: ColumnShape,
    /// Cubic lattice constant `a`, m.
    pub lattice_constant: f64,
    /// The periodic cell (periodic in x and y; z periodic during preparation only).
    pub cell: PeriodicCell,
    /// Sphere centres, m.
    pub positions: Vec<V3>,
    /// Particle layer of each sphere, `0 .. 2N` from z = 0.
    pub particle_layer: Vec<u32>,
}

impl Column {
    /// Places the spheres on the FCC lattice with constant `a`, particle layer `j` at
    /// `z = j a/2`, fully periodic.
    ///
    /// - [`Lateral::Full`]: the `K x K` cubic cells, per cell at `(0,0,0), (a/2,a/2,0),
    ///   (a/2,0,a/2), (0,a/2,a/2)`, `2 K^2` spheres a particle layer.
    /// - [`Lateral::Reduced`]: the primitive cell of a layer, edges `(a/2, a/2, 0)` and
    ///   `(a/2, -a/2, 0)` along [110] and [1-10]: one sphere a particle layer, at
    ///   `((j mod 2) a/2, 0, j a/2)`, the site the full lattice has there. Every sphere then
    ///   touches two images of itself within its layer and four images of each neighbouring
    ///   layer's sphere.
    ///
    /// The shape must be valid.
    pub fn fcc(shape: ColumnShape, a: f64, lateral: Lateral) -> Column {
        let h = a / 2.0;
        let height = shape.n as f64 * a;
        let mut positions = Vec::with_capacity(shape.particles());
        let mut particle_layer = Vec::with_capacity(shape.particles());
        let cell = match lateral {
            Lateral::Full => {
                let k = shape.k;
                // Ordered by layer, then y, then x: spheres of one layer are contiguous,
                // which keeps layer means cache-friendly and the order independent of any
                // search structure.
                for layer in 0..2 * shape.n {
                    let odd = layer % 2;
                    for iy in 0..2 * k {
                        for ix in 0..2 * k {
                            // In an even layer the sites have ix + iy even; in an odd one, odd.
                            if (ix + iy) % 2 != odd {
                                continue;
                            }
                            positions.push(V3::new(ix as f64 * h, iy as f64 * h, layer as f64 * h));
                            particle_layer.push(layer as u32);
                        }
                    }
                }
                let width = k as f64 * a;
                PeriodicCell::orthogonal(V3::new(width, width, height), [true; 3])
            }
            Lateral::Reduced => {
                for layer in 0..2 * shape.n {
                    positions.push(V3::new((layer % 2) as f64 * h, 0.0, layer as f64 * h));
                    particle_layer.push(layer as u32);
                }
                PeriodicCell {
                    vectors: [
                        V3::new(h, h, 0.0),
                        V3::new(h, -h, 0.0),
                        V3::new(0.0, 0.0, height),
                    ],
                    periodic: [true; 3],
                }
            }
        };
        Column {
            shape,
            lattice_constant: a,
            cell,
            positions,
            particle_layer,
        }
    }

    /// The `1 x 1` cubic cell as two copies of the reduced cell `primitive` (edges `a + b`
    /// and `a - b`): the offsets to add to every sphere, and the wider cell. The stiffest
    /// lattice mode needs it: neighbours within a layer may move against each other, which
    /// one sphere a layer cannot (SPEC section 1: the time step is the full lattice's).
    pub fn cubic_from_reduced(primitive: &PeriodicCell) -> ([V3; 2], PeriodicCell) {
        let [a, b, c] = primitive.vectors;
        let cell = PeriodicCell {
            vectors: [a + b, a - b, c],
            periodic: primitive.periodic,
        };
        ([V3::zeros(), a], cell)
    }

    /// Number of spheres.
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// True for a column without spheres (never for a valid shape).
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// The cell layer of particle layer `k` (two particle layers per cell layer).
    pub fn cell_layer(particle_layer: u32) -> usize {
        particle_layer as usize / 2
    }

    /// The pulse-time role of sphere `p`.
    pub fn role(&self, p: usize) -> Role {
        Role::of(&self.shape, self.particle_layer[p])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Neighbours of sphere `i` at the nearest-neighbour distance, over every periodic image
    /// with coefficients up to 3 (the reduced cell is narrower than two neighbour distances).
    fn nearest(c: &Column, i: usize) -> usize {
        let d0 = c.lattice_constant / 2f64.sqrt();
        let mut near = 0;
        for j in 0..c.len() {
            for n0 in -3..=3 {
                for n1 in -3..=3 {
                    for n2 in -1..=1 {
                        let d = c.positions[j] + c.cell.shift([n0, n1, n2]) - c.positions[i];
                        if (d.norm() - d0).abs() < 1e-9 {
                            near += 1;
                        }
                    }
                }
            }
        }
        near
    }

    #[test]
    fn fcc_counts_and_layers() {
        let shape = ColumnShape::default();
        let c = Column::fcc(shape, 2.0, Lateral::Full);
        assert_eq!(c.len(), 4 * 9 * 50);
        for layer in 0..100u32 {
            let count = c.particle_layer.iter().filter(|&&l| l == layer).count();
            assert_eq!(count, 2 * 9, "layer {layer}");
        }
        // Every sphere has exactly 12 neighbours at a / sqrt 2 (periodic in x, y, z).
        for i in [0usize, 17, 400, 1799] {
            assert_eq!(nearest(&c, i), 12, "sphere {i}");
        }
    }

    #[test]
    fn reduced_cell_is_one_sphere_a_layer_with_the_same_neighbours() {
        let shape = ColumnShape::default();
        let c = Column::fcc(shape, 2.0, Lateral::Reduced);
        let full = Column::fcc(shape, 2.0, Lateral::Full);
        assert_eq!(c.len(), 2 * shape.n);
        assert_eq!(
            c.cell.volume() * (2 * shape.k * shape.k) as f64,
            full.cell.volume()
        );
        for i in 0..c.len() {
            assert_eq!(c.particle_layer[i], i as u32);
            assert_eq!(nearest(&c, i), 12, "sphere {i}");
            // Its site is one of the full lattice's.
            assert!(full.positions.contains(&c.positions[i]), "sphere {i}");
        }
        let (offsets, cubic) = Column::cubic_from_reduced(&c.cell);
        let one = Column::fcc(ColumnShape { k: 1, ..shape }, 2.0, Lateral::Full);
        assert_eq!(cubic, one.cell);
        // The two copies of each layer's sphere are that layer's two sites of the 1 x 1 cell,
        // up to a period of it.
        for (p, x) in c.positions.iter().enumerate() {
            let layer: Vec<V3> = one.positions[2 * p..2 * p + 2].to_vec();
            for o in offsets {
                let y = x + o;
                let s = cubic.fractional(&(y - layer[0]));
                let t = cubic.fractional(&(y - layer[1]));
                let whole = |s: [f64; 3]| s.iter().all(|v| (v - v.round()).abs() < 1e-12);
                assert!(whole(s) || whole(t), "layer {p}: {y:?} is no site");
            }
            assert_ne!(offsets[0], offsets[1]);
        }
    }
}
