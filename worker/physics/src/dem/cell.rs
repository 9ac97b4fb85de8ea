//! The periodic cell of an assembly (SPEC section 1): two lateral lattice vectors in the
//! xy-plane and the column axis along z, each periodic or not.
//!
//! A contact names its partner's periodic image by integer coefficients of these vectors
//! ([`PeriodicCell::shift`]), never by a minimum-image rule, so a cell may be narrower than
//! two contact distances: on the reduced cell a sphere touches images of itself, and several
//! images of one neighbour.

use nalgebra::Vector3;

type V3 = Vector3<f64>;

/// Lattice vectors `a`, `b` (lateral, `z = 0`) and `c = (0, 0, c_z)`, and which of the three
/// are periodic.
///
/// Invariant: `a` and `b` lie in the xy-plane and span it, `c` points along +z; the column
/// axis is always z, so only the lateral block can be oblique (the primitive cell of a layer).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeriodicCell {
    /// `a`, `b`, `c`, m.
    pub vectors: [V3; 3],
    /// Whether the assembly repeats along each vector.
    pub periodic: [bool; 3],
}

impl PeriodicCell {
    /// A box with edges along x, y, z.
    pub fn orthogonal(size: V3, periodic: [bool; 3]) -> PeriodicCell {
        PeriodicCell {
            vectors: [
                V3::new(size.x, 0.0, 0.0),
                V3::new(0.0, size.y, 0.0),
                V3::new(0.0, 0.0, size.z),
            ],
            periodic,
        }
    }

    /// The displacement of periodic image `n`: `n0 a + n1 b + n2 c`. Component by component
    /// in that order, so on an orthogonal box it is exactly `n_a L_a` per axis.
    pub fn shift(&self, n: [i32; 3]) -> V3 {
        let [a, b, c] = &self.vectors;
        let (n0, n1, n2) = (f64::from(n[0]), f64::from(n[1]), f64::from(n[2]));
        V3::from_fn(|r, _| n0 * a[r] + n1 * b[r] + n2 * c[r])
    }

    /// `a_x b_y - a_y b_x`: the signed lateral area.
    fn lateral_determinant(&self) -> f64 {
        let [a, b, _] = &self.vectors;
        a.x * b.y - a.y * b.x
    }

    /// Cell volume `|a x b| c_z`, m^3.
    pub fn volume(&self) -> f64 {
        self.lateral_determinant().abs() * self.vectors[2].z
    }

    /// Scales every vector by `factor` per Cartesian axis (an affine strain along x, y, z).
    pub fn scale(&mut self, factor: V3) {
        for v in &mut self.vectors {
            *v = v.component_mul(&factor);
        }
    }

    /// Coordinates of `x` in units of the vectors (`x = s0 a + s1 b + s2 c`).
    pub fn fractional(&self, x: &V3) -> [f64; 3] {
        let [a, b, c] = &self.vectors;
        let det = self.lateral_determinant();
        [
            (x.x * b.y - x.y * b.x) / det,
            (a.x * x.y - a.y * x.x) / det,
            x.z / c.z,
        ]
    }

    /// Distance between neighbouring lattice planes of constant `s_k`, m: how far apart two
    /// points whose coordinate `s_k` differs by 1 are at least.
    pub fn plane_spacing(&self, k: usize) -> f64 {
        let [a, b, c] = &self.vectors;
        let area = self.lateral_determinant().abs();
        match k {
            0 => area / b.norm(),
            1 => area / a.norm(),
            _ => c.z,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orthogonal_shifts_are_exact_multiples() {
        let c = PeriodicCell::orthogonal(V3::new(0.3, 0.7, 1.1), [true; 3]);
        assert_eq!(c.shift([-1, 2, 0]), V3::new(-0.3, 2.0 * 0.7, 0.0));
        assert_eq!(c.volume(), 0.3 * 0.7 * 1.1);
        assert_eq!(c.plane_spacing(0), 0.3);
        assert_eq!(c.plane_spacing(1), 0.7);
    }

    #[test]
    fn oblique_cell_coordinates_invert_shifts() {
        let h = 0.5;
        let c = PeriodicCell {
            vectors: [
                V3::new(h, h, 0.0),
                V3::new(h, -h, 0.0),
                V3::new(0.0, 0.0, 3.0),
            ],
            periodic: [true, true, false],
        };
        assert!((c.volume() - 2.0 * h * h * 3.0).abs() < 1e-15);
        let x = c.shift([2, -3, 1]);
        let s = c.fractional(&x);
        for (got, want) in s.iter().zip([2.0, -3.0, 1.0]) {
            assert!((got - want).abs() < 1e-12, "{s:?}");
        }
        // The lines s0 = const are spaced |a x b| / |b| = sqrt 2 h apart.
        assert!((c.plane_spacing(0) - 2f64.sqrt() * h).abs() < 1e-15);
    }
}
