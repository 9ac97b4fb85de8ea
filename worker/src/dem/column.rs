//! The FCC column: sphere positions, particle layers and cell layers (SPEC section 1).

use nalgebra::Vector3;

use crate::experiment::{ColumnShape, Region};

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

/// An FCC arrangement of `4 K^2 N` identical spheres in a `K a x K a x N a` box.
#[derive(Debug, Clone, PartialEq)]
pub struct Column {
    /// The shape it was built from.
    pub shape: ColumnShape,
    /// Cubic lattice constant `a`, m.
    pub lattice_constant: f64,
    /// Box edge lengths (periodic in x and y; z periodic during preparation only), m.
    pub box_size: V3,
    /// Sphere centres, m.
    pub positions: Vec<V3>,
    /// Particle layer of each sphere, `0 .. 2N` from z = 0.
    pub particle_layer: Vec<u32>,
}

impl Column {
    /// Places the spheres on the FCC lattice with constant `a`: per cubic cell at
    /// `(0,0,0), (a/2,a/2,0), (a/2,0,a/2), (0,a/2,a/2)`, so particle layer `j` sits at `z = j a/2`
    /// and holds `2 K^2` spheres. The shape must be valid.
    pub fn fcc(shape: ColumnShape, a: f64) -> Column {
        let k = shape.k;
        let h = a / 2.0;
        let mut positions = Vec::with_capacity(shape.particles());
        let mut particle_layer = Vec::with_capacity(shape.particles());
        // Ordered by layer, then y, then x: spheres of one layer are contiguous, which keeps
        // layer means cache-friendly and the order independent of any search structure.
        for layer in 0..2 * shape.n {
            let odd = layer % 2;
            for iy in 0..2 * k {
                for ix in 0..2 * k {
                    // In an even layer the sites have ix + iy even; in an odd layer, odd.
                    if (ix + iy) % 2 != odd {
                        continue;
                    }
                    positions.push(V3::new(ix as f64 * h, iy as f64 * h, layer as f64 * h));
                    particle_layer.push(layer as u32);
                }
            }
        }
        Column {
            shape,
            lattice_constant: a,
            box_size: V3::new(k as f64 * a, k as f64 * a, shape.n as f64 * a),
            positions,
            particle_layer,
        }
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

    #[test]
    fn fcc_counts_and_layers() {
        let shape = ColumnShape::default();
        let c = Column::fcc(shape, 2.0);
        assert_eq!(c.len(), 4 * 9 * 50);
        for layer in 0..100u32 {
            let count = c.particle_layer.iter().filter(|&&l| l == layer).count();
            assert_eq!(count, 2 * 9, "layer {layer}");
        }
        // Every sphere has exactly 12 neighbours at a / sqrt 2 (periodic in x, y, z).
        let d0 = 2.0 / 2f64.sqrt();
        let l = c.box_size;
        for i in [0usize, 17, 400, 1799] {
            let mut near = 0;
            for j in 0..c.len() {
                if i == j {
                    continue;
                }
                let mut d = c.positions[j] - c.positions[i];
                for a in 0..3 {
                    d[a] -= l[a] * (d[a] / l[a]).round();
                }
                if (d.norm() - d0).abs() < 1e-9 {
                    near += 1;
                }
            }
            assert_eq!(near, 12, "sphere {i}");
        }
    }
}
