//! The contact kernel: the Hertz-Mindlin law of [`HertzMindlin`] evaluated on four contacts
//! at once (SIMD lanes of `wide::f64x4`), on contact state stored as blocks of four.
//!
//! Every lane performs exactly the IEEE operations, in exactly the order, of the scalar
//! reference (`tests::reference`), so results are bit-identical whatever the SIMD width the
//! binary was built for (SSE2 or AVX), and the tests check it lane by lane. Products that are
//! summed (dot and cross products, `b - a k` updates) are fused multiply-adds, rounded once:
//! the FMA instruction where the build has it (x86-64-v3), the correctly rounded
//! `f64::mul_add` lane by lane where it does not, so the bits are the same either way.

use nalgebra::Vector3;
use wide::f64x4;

use super::contact::HertzMindlin;

type V3 = Vector3<f64>;

/// Contacts per block (SIMD lanes).
pub const LANES: usize = 4;

/// Four contacts' identity and persistent state, structure-of-arrays. What a step needs and
/// nothing more (the step streams every block through the cache once): the rolling moments,
/// when on, are a [`MomentBlock`] beside it, and the overlap is recomputed from the branch
/// when asked for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactBlock {
    /// First sphere of each lane.
    pub i: [u32; LANES],
    /// Second sphere of each lane.
    pub j: [u32; LANES],
    /// Reference branch vector `x_ref_j + image - x_ref_i` (x, y, z rows), m.
    pub branch: [[f64; LANES]; 3],
    /// Its length `|l_ref|`, m: the overlap is `(2R - |l_ref|)` minus the stretch since the
    /// reference, which is computed from the small displacements alone (`interact_block`).
    pub length: [f64; LANES],
    /// Accumulated tangential force on `j`, N.
    pub shear: [[f64; LANES]; 3],
    /// Unit normal at the previous step (all zero before the first touch).
    pub normal: [[f64; LANES]; 3],
}

/// Four contacts' accumulated rolling moment on `j` (x, y, z rows), N m: kept only when
/// rolling resistance is on.
pub type MomentBlock = [[f64; LANES]; 3];

/// A lane no sphere pair occupies: its branch is far beyond any contact, so it never touches.
const IDLE_BRANCH: f64 = 1e150;

impl Default for ContactBlock {
    fn default() -> Self {
        ContactBlock {
            i: [0; LANES],
            j: [0; LANES],
            branch: [[IDLE_BRANCH; LANES], [0.0; LANES], [0.0; LANES]],
            length: [IDLE_BRANCH; LANES],
            shear: [[0.0; LANES]; 3],
            normal: [[0.0; LANES]; 3],
        }
    }
}

/// What one contact exerts this step, laid out for the per-sphere sums: the force on `j`
/// (`-` that on `i`) and the torque of the tangential force, the same on both spheres for
/// equal radii. A rolling moment, when on, stays in the [`MomentBlock`] and acts `-` on
/// `i`, `+` on `j`.
///
/// Each vector is padded to four values (the fourth is always 0) and the whole is one cache
/// line: the kernel writes it with two 4x4 transposes and the per-sphere sums read each
/// vector as one SIMD register.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C, align(64))]
pub struct ContactForce {
    /// Force on `j`, N (x, y, z, 0).
    pub force: [f64; 4],
    /// Torque of the tangential force on each sphere, N m (x, y, z, 0).
    pub torque: [f64; 4],
}

/// What the kernel reads of one sphere, packed so that one lookup serves all of it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Kin {
    /// Displacement from the reference position, m.
    pub disp: V3,
    /// Velocity over the step (the half-step velocity of velocity Verlet), m/s.
    pub vel: V3,
    /// Angular velocity over the step, rad/s.
    pub angvel: V3,
}

/// Per-sphere inputs of one step.
pub struct StepInput<'a> {
    /// Per-sphere kinematics.
    pub kin: &'a [Kin],
    /// The time step, s.
    pub dt: f64,
}

/// The kinematics of the four spheres `idx` as lanes: displacement, velocity, spin (x, y, z).
///
/// With AVX, each vector's x and y of spheres (0, 2) and of (1, 3) come as two 16-byte loads
/// into one register each, which one unpack turns into the x and the y lanes; z likewise
/// from the (y, z) pairs. That is 8 loads and 3 shuffles per vector where building every
/// lane from a scalar takes 12 loads, 8 of them with a shuffle.
#[cfg(target_feature = "avx")]
#[inline(always)]
pub(super) fn gather(kin: &[Kin], idx: &[u32; LANES]) -> [[f64x4; 3]; 3] {
    use safe_arch::{
        load_unaligned_m128d, m128d, set_m128d_m256d, unpack_hi_m256d, unpack_lo_m256d,
    };
    let k = [
        &kin[idx[0] as usize],
        &kin[idx[1] as usize],
        &kin[idx[2] as usize],
        &kin[idx[3] as usize],
    ];
    let lanes = |v: safe_arch::m256d| f64x4::new(v.to_array());
    let axes = |f: fn(&Kin) -> &V3| {
        // Components `at` and `at + 1` of sphere `s`'s vector.
        let pair = |s: usize, at: usize| -> m128d {
            match <&[f64; 2]>::try_from(&f(k[s]).as_slice()[at..at + 2]) {
                Ok(p) => load_unaligned_m128d(p),
                Err(_) => unreachable!("two components of a 3-vector"),
            }
        };
        let (xy02, xy13) = (
            set_m128d_m256d(pair(2, 0), pair(0, 0)),
            set_m128d_m256d(pair(3, 0), pair(1, 0)),
        );
        let (yz02, yz13) = (
            set_m128d_m256d(pair(2, 1), pair(0, 1)),
            set_m128d_m256d(pair(3, 1), pair(1, 1)),
        );
        [
            lanes(unpack_lo_m256d(xy02, xy13)),
            lanes(unpack_hi_m256d(xy02, xy13)),
            lanes(unpack_hi_m256d(yz02, yz13)),
        ]
    };
    [axes(|k| &k.disp), axes(|k| &k.vel), axes(|k| &k.angvel)]
}

/// The kinematics of the four spheres `idx` as lanes: displacement, velocity, spin (x, y, z).
#[cfg(not(target_feature = "avx"))]
#[inline(always)]
pub(super) fn gather(kin: &[Kin], idx: &[u32; LANES]) -> [[f64x4; 3]; 3] {
    let k = [
        &kin[idx[0] as usize],
        &kin[idx[1] as usize],
        &kin[idx[2] as usize],
        &kin[idx[3] as usize],
    ];
    let lane =
        |f: fn(&Kin) -> &V3, a: usize| f64x4::new([f(k[0])[a], f(k[1])[a], f(k[2])[a], f(k[3])[a]]);
    let axes = |f: fn(&Kin) -> &V3| [lane(f, 0), lane(f, 1), lane(f, 2)];
    [axes(|k| &k.disp), axes(|k| &k.vel), axes(|k| &k.angvel)]
}

/// Lanes of three rows (x, y, z) as four padded vectors `[x, y, z, 0]`, one per lane: with
/// AVX a 4x4 transpose in eight shuffles.
#[inline(always)]
pub(super) fn columns(rows: [f64x4; 3]) -> [[f64; 4]; LANES] {
    #[cfg(target_feature = "avx")]
    {
        use safe_arch::{m256d, permute2z_m256d, unpack_hi_m256d, unpack_lo_m256d};
        let [x, y, z] = rows.map(|r| m256d::from_array(r.to_array()));
        let zero = m256d::default();
        // Lanes (0, 2) and (1, 3): e.g. xy02 = [x0 y0 | x2 y2].
        let (xy02, xy13) = (unpack_lo_m256d(x, y), unpack_hi_m256d(x, y));
        let (z02, z13) = (unpack_lo_m256d(z, zero), unpack_hi_m256d(z, zero));
        [
            permute2z_m256d::<0x20>(xy02, z02).to_array(),
            permute2z_m256d::<0x20>(xy13, z13).to_array(),
            permute2z_m256d::<0x31>(xy02, z02).to_array(),
            permute2z_m256d::<0x31>(xy13, z13).to_array(),
        ]
    }
    #[cfg(not(target_feature = "avx"))]
    {
        let [x, y, z] = rows.map(f64x4::to_array);
        [0, 1, 2, 3].map(|l| [x[l], y[l], z[l], 0.0])
    }
}

#[inline(always)]
pub(super) fn load(a: &[[f64; LANES]; 3]) -> [f64x4; 3] {
    [f64x4::new(a[0]), f64x4::new(a[1]), f64x4::new(a[2])]
}

#[inline(always)]
pub(super) fn store(dst: &mut [[f64; LANES]; 3], v: [f64x4; 3]) {
    for a in 0..3 {
        dst[a] = v[a].to_array();
    }
}

/// `a b + c`, rounded once (see the module doc).
#[inline(always)]
pub(super) fn fma(a: f64x4, b: f64x4, c: f64x4) -> f64x4 {
    #[cfg(target_feature = "fma")]
    {
        a.mul_add(b, c)
    }
    #[cfg(not(target_feature = "fma"))]
    {
        let (a, b, c) = (a.to_array(), b.to_array(), c.to_array());
        f64x4::new([0, 1, 2, 3].map(|l| a[l].mul_add(b[l], c[l])))
    }
}

#[inline(always)]
pub(super) fn cross(a: [f64x4; 3], b: [f64x4; 3]) -> [f64x4; 3] {
    [
        fma(a[1], b[2], -(a[2] * b[1])),
        fma(a[2], b[0], -(a[0] * b[2])),
        fma(a[0], b[1], -(a[1] * b[0])),
    ]
}

#[inline(always)]
pub(super) fn dot(a: [f64x4; 3], b: [f64x4; 3]) -> f64x4 {
    fma(a[2], b[2], fma(a[1], b[1], a[0] * b[0]))
}

/// `b + a k`, each component rounded once.
#[inline(always)]
pub(super) fn add_scaled(b: [f64x4; 3], a: [f64x4; 3], k: f64x4) -> [f64x4; 3] {
    [fma(a[0], k, b[0]), fma(a[1], k, b[1]), fma(a[2], k, b[2])]
}

/// `b - a k`, each component rounded once.
#[inline(always)]
pub(super) fn sub_scaled(b: [f64x4; 3], a: [f64x4; 3], k: f64x4) -> [f64x4; 3] {
    add_scaled(b, [-a[0], -a[1], -a[2]], k)
}

#[inline(always)]
pub(super) fn sub(a: [f64x4; 3], b: [f64x4; 3]) -> [f64x4; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[inline(always)]
pub(super) fn scale(a: [f64x4; 3], s: f64x4) -> [f64x4; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}

#[inline(always)]
pub(super) fn select(mask: f64x4, t: [f64x4; 3], f: [f64x4; 3]) -> [f64x4; 3] {
    [
        mask.select(t[0], f[0]),
        mask.select(t[1], f[1]),
        mask.select(t[2], f[2]),
    ]
}

impl HertzMindlin {
    /// Advances the four contacts of `b` (and their rolling moments `m`, given exactly when
    /// rolling resistance is on) by one step and writes what they exert (SPEC 2).
    ///
    /// Order as YADE: rotate the stored shear force with the contact frame, add `-k_s du_s`
    /// from the tangential relative displacement of the contact points, cap at
    /// `tan(phi) F_n`; the rolling moment likewise with `k_m` and `R eta_m F_n`. The frame
    /// rotation is `n_prev x n` (the normal's turn) plus the twist `n (dt/2) (w_i + w_j).n`,
    /// applied as one small rotation (ScGeom::rotate applies the two in turn; the difference
    /// is their product, ~1e-12 here). The incident velocity uses arms of the full radius
    /// (YADE's `avoidGranularRatcheting`); torques act at the middle of the overlap.
    #[inline(always)]
    pub fn interact_block(
        &self,
        b: &mut ContactBlock,
        m: Option<&mut MomentBlock>,
        out: &mut [ContactForce; LANES],
        s: &StepInput,
    ) {
        let zero = f64x4::splat(0.0);
        let [di, vi, wi] = gather(s.kin, &b.i);
        let [dj, vj, wj] = gather(s.kin, &b.j);
        let d = sub(dj, di);
        let dv = sub(vj, vi);
        let br = load(&b.branch);
        let length = f64x4::new(b.length);
        let branch = [br[0] + d[0], br[1] + d[1], br[2] + d[2]];
        let dist = dot(branch, branch).sqrt();
        // |l| - |l_ref| = (2 l_ref.d + d.d) / (|l| + |l_ref|): from the displacements, so
        // the motion is resolved to round-off of itself, not of 2R - |l| (eps 2R ~ 4e-19 m,
        // ~4e-10 of a 0.01 u_eq pulse's relative motion of neighbours).
        let stretch = fma(f64x4::splat(2.0), dot(br, d), dot(d, d)) / (dist + length);
        let u = (f64x4::splat(2.0 * self.radius) - length) - stretch;
        let touch = u.simd_gt(zero);
        let n = scale(branch, f64x4::splat(1.0) / dist);
        let up = touch.select(u, zero);
        let sqrt_u = up.sqrt();
        let fn_mag = f64x4::splat(self.normal_coef) * up * sqrt_u;
        let mut force = scale(n, fn_mag);

        // A lane that did not touch last step has a zero normal and (stored under the same
        // mask, below) a +0 shear and moment, which any finite turn leaves +0 bit for bit:
        // so no lane needs to be told apart as fresh.
        let prev = load(&b.normal);
        let ws = [wi[0] + wj[0], wi[1] + wj[1], wi[2] + wj[2]];
        let twist = f64x4::splat(0.5 * s.dt) * dot(ws, n);
        let turned = cross(prev, n);
        let turn = add_scaled(turned, n, twist);

        let mut torque = [zero; 3];
        let mut shear = [zero; 3];
        if self.shear_coef > 0.0 {
            let s0 = load(&b.shear);
            let s1 = sub(s0, cross(s0, turn));
            let radius = f64x4::splat(self.radius);
            let spin = cross(ws, n);
            let vc = sub_scaled(dv, spin, radius);
            let vt = sub_scaled(vc, n, dot(vc, n));
            let ks_dt = f64x4::splat(self.shear_coef) * sqrt_u * f64x4::splat(s.dt);
            let s2 = sub_scaled(s1, vt, ks_dt);
            let cap = f64x4::splat(self.friction) * fn_mag;
            let mag2 = dot(s2, s2);
            let over = mag2.simd_gt(cap * cap);
            shear = select(over, scale(s2, cap / mag2.sqrt()), s2);
            force = [
                force[0] + shear[0],
                force[1] + shear[1],
                force[2] + shear[2],
            ];
            let arm = radius - f64x4::splat(0.5) * up;
            torque = scale(cross(shear, n), arm);
        }
        if let Some(mb) = m {
            let m0 = load(mb);
            let m1 = sub(m0, cross(m0, turn));
            let k_dt = f64x4::splat(self.rolling_stiffness * s.dt);
            let m2 = sub_scaled(m1, sub(wj, wi), k_dt);
            let cap = f64x4::splat(self.rolling_cap) * fn_mag;
            let mag2 = dot(m2, m2);
            let over = mag2.simd_gt(cap * cap);
            let moment = select(over, scale(m2, cap / mag2.sqrt()), m2);
            store(mb, select(touch, moment, [zero; 3]));
        }

        store(&mut b.shear, select(touch, shear, [zero; 3]));
        store(&mut b.normal, select(touch, n, [zero; 3]));
        let f = columns(select(touch, force, [zero; 3]));
        let t = columns(select(touch, torque, [zero; 3]));
        for ((o, f), t) in out.iter_mut().zip(f).zip(t) {
            o.force = f;
            o.torque = t;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::Material;

    /// Force, torque, shear, moment, normal and overlap of one contact.
    type Lane = ([f64; 3], [f64; 3], [f64; 3], [f64; 3], [f64; 3], f64);

    /// The scalar reference: the same operations in the same order, one contact at a time.
    #[allow(clippy::too_many_arguments)]
    fn reference(
        law: &HertzMindlin,
        (reference_branch, length, d): ([f64; 3], f64, [f64; 3]),
        dv: [f64; 3],
        wi: [f64; 3],
        wj: [f64; 3],
        prev: [f64; 3],
        shear0: [f64; 3],
        moment0: [f64; 3],
        dt: f64,
    ) -> Lane {
        let cross = |a: [f64; 3], b: [f64; 3]| {
            [
                a[1].mul_add(b[2], -(a[2] * b[1])),
                a[2].mul_add(b[0], -(a[0] * b[2])),
                a[0].mul_add(b[1], -(a[1] * b[0])),
            ]
        };
        let dot = |a: [f64; 3], b: [f64; 3]| a[2].mul_add(b[2], a[1].mul_add(b[1], a[0] * b[0]));
        // b - a k, each component rounded once.
        let sub_scaled =
            |b: [f64; 3], a: [f64; 3], k: f64| [0, 1, 2].map(|x| (-a[x]).mul_add(k, b[x]));
        let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
        let sc = |a: [f64; 3], s: f64| [a[0] * s, a[1] * s, a[2] * s];
        let z = [0.0; 3];
        let branch = [0, 1, 2].map(|x| reference_branch[x] + d[x]);
        let dist = dot(branch, branch).sqrt();
        let stretch = 2.0f64.mul_add(dot(reference_branch, d), dot(d, d)) / (dist + length);
        let u = (2.0 * law.radius - length) - stretch;
        if u <= 0.0 {
            return (z, z, z, z, z, u);
        }
        let n = sc(branch, 1.0 / dist);
        let sqrt_u = u.sqrt();
        let fn_mag = law.normal_coef * u * sqrt_u;
        let mut force = sc(n, fn_mag);
        let ws = [wi[0] + wj[0], wi[1] + wj[1], wi[2] + wj[2]];
        let twist = (0.5 * dt) * dot(ws, n);
        // A fresh contact (zero previous normal) turns nothing: its stored shear and moment
        // are +0, and so stay, bit for bit.
        let turn = if prev == [0.0; 3] {
            assert_eq!(
                (shear0, moment0),
                (z, z),
                "a fresh contact has no stored state"
            );
            z
        } else {
            let t = cross(prev, n);
            [0, 1, 2].map(|x| n[x].mul_add(twist, t[x]))
        };
        let (mut shear, mut torque, mut moment) = (z, z, z);
        if law.shear_coef > 0.0 {
            let s1 = sub(shear0, cross(shear0, turn));
            let vc = sub_scaled(dv, cross(ws, n), law.radius);
            let vt = sub_scaled(vc, n, dot(vc, n));
            let s2 = sub_scaled(s1, vt, law.shear_coef * sqrt_u * dt);
            let cap = law.friction * fn_mag;
            let mag2 = dot(s2, s2);
            shear = if mag2 > cap * cap {
                sc(s2, cap / mag2.sqrt())
            } else {
                s2
            };
            force = [
                force[0] + shear[0],
                force[1] + shear[1],
                force[2] + shear[2],
            ];
            torque = sc(cross(shear, n), law.radius - 0.5 * u);
        }
        if law.rolling_stiffness > 0.0 {
            let m1 = sub(moment0, cross(moment0, turn));
            let m2 = sub_scaled(m1, sub(wj, wi), law.rolling_stiffness * dt);
            let cap = law.rolling_cap * fn_mag;
            let mag2 = dot(m2, m2);
            moment = if mag2 > cap * cap {
                sc(m2, cap / mag2.sqrt())
            } else {
                m2
            };
        }
        (force, torque, shear, moment, n, u)
    }

    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        }
    }

    #[test]
    #[allow(clippy::needless_range_loop)] // lane l of several arrays at once
    fn lanes_equal_the_scalar_reference_bit_for_bit() {
        let mut rng = Rng(42);
        for rolling in [false, true] {
            let law = HertzMindlin::new(&Material {
                rolling_stiffness: if rolling { 1e-3 } else { 0.0 },
                rolling_friction: if rolling { 0.05 } else { 0.0 },
                ..Material::default()
            });
            for case in 0..200 {
                // Eight spheres; four contacts between 0..4 and 4..8 with random kinematics.
                let mut disp = [V3::zeros(); 8];
                let mut vel = [V3::zeros(); 8];
                let mut angvel = [V3::zeros(); 8];
                for p in 0..8 {
                    disp[p] = V3::new(rng.next(), rng.next(), rng.next()) * 1e-7;
                    vel[p] = V3::new(rng.next(), rng.next(), rng.next()) * 1e-1;
                    angvel[p] = V3::new(rng.next(), rng.next(), rng.next()) * 1e2;
                }
                let kin: Vec<Kin> = (0..8)
                    .map(|p| Kin {
                        disp: disp[p],
                        vel: vel[p],
                        angvel: angvel[p],
                    })
                    .collect();
                let mut b = ContactBlock::default();
                let mut mb: MomentBlock = [[0.0; LANES]; 3];
                for l in 0..LANES {
                    b.i[l] = l as u32;
                    b.j[l] = (l + 4) as u32;
                    // Overlaps from -1e-6 (apart) to 1e-6; some lanes fresh (no normal, so
                    // no stored shear or moment either, as the kernel leaves them), some
                    // with a large stored shear that the cap must cut.
                    let dir = V3::new(rng.next(), rng.next(), rng.next()).normalize();
                    let len = 2e-3 - 1e-6 * (2.0 * rng.next());
                    let fresh = (case + l) % 3 == 0;
                    b.length[l] = (dir * len).norm();
                    for a in 0..3 {
                        b.branch[a][l] = dir[a] * len;
                        let (shear, moment) = (rng.next(), rng.next());
                        if !fresh {
                            b.normal[a][l] = dir[a];
                            b.shear[a][l] = shear * if l == 2 { 10.0 } else { 1e-3 };
                            mb[a][l] = moment * 1e-6;
                        }
                    }
                }
                let (before, moments_before) = (b, mb);
                let mut out = [ContactForce::default(); LANES];
                let dt = 7e-8;
                let m = rolling.then_some(&mut mb);
                law.interact_block(&mut b, m, &mut out, &StepInput { kin: &kin, dt });
                for l in 0..LANES {
                    let (i, j) = (l, l + 4);
                    let col = |m: &[[f64; LANES]; 3]| [m[0][l], m[1][l], m[2][l]];
                    let d = disp[j] - disp[i];
                    let v = vel[j] - vel[i];
                    let (f, t, s, m, n, _overlap) = reference(
                        &law,
                        (col(&before.branch), before.length[l], [d.x, d.y, d.z]),
                        [v.x, v.y, v.z],
                        [angvel[i].x, angvel[i].y, angvel[i].z],
                        [angvel[j].x, angvel[j].y, angvel[j].z],
                        col(&before.normal),
                        col(&before.shear),
                        col(&moments_before),
                        dt,
                    );
                    let bits = |a: [f64; 3]| a.map(f64::to_bits);
                    let three = |a: [f64; 4]| [a[0], a[1], a[2]];
                    assert_eq!(
                        bits(three(out[l].force)),
                        bits(f),
                        "force lane {l} case {case}"
                    );
                    assert_eq!(bits(three(out[l].torque)), bits(t), "torque lane {l}");
                    assert_eq!(out[l].force[3].to_bits(), 0, "force padding lane {l}");
                    assert_eq!(out[l].torque[3].to_bits(), 0, "torque padding lane {l}");
                    assert_eq!(bits(col(&b.shear)), bits(s), "shear lane {l}");
                    if rolling {
                        assert_eq!(bits(col(&mb)), bits(m), "moment lane {l}");
                    }
                    assert_eq!(bits(col(&b.normal)), bits(n), "normal lane {l}");
                }
            }
        }
    }

    #[test]
    fn idle_lanes_exert_nothing() {
        let law = HertzMindlin::new(&Material::default());
        let mut b = ContactBlock::default();
        let mut out = [ContactForce::default(); LANES];
        let kin = vec![Kin::default(); 1];
        let mut mb: MomentBlock = [[0.0; LANES]; 3];
        law.interact_block(
            &mut b,
            Some(&mut mb),
            &mut out,
            &StepInput {
                kin: &kin,
                dt: 1e-7,
            },
        );
        assert_eq!(out, [ContactForce::default(); LANES]);
        assert_eq!(b.normal, [[0.0; LANES]; 3], "an idle lane never touches");
        assert_eq!(mb, [[0.0; LANES]; 3]);
    }

    #[test]
    fn shear_force_is_capped_by_friction() {
        let law = HertzMindlin::new(&Material::default());
        let mut b = ContactBlock::default();
        b.i[0] = 0;
        b.j[0] = 1;
        b.branch[0][0] = 0.0;
        b.branch[2][0] = 2.0e-3 - 2.5e-7;
        b.length[0] = b.branch[2][0];
        let mut kin = vec![Kin::default(); 2];
        kin[1].vel = V3::new(1.0, 0.0, 0.0);
        let mut out = [ContactForce::default(); LANES];
        law.interact_block(
            &mut b,
            None,
            &mut out,
            &StepInput {
                kin: &kin,
                dt: 1e-3,
            },
        );
        let fs = out[0].force[0].hypot(out[0].force[1]);
        // The overlap exactly as the kernel finds it (|branch| is exact on one axis).
        let fnm = law.normal_force(2.0 * law.radius - b.branch[2][0]);
        assert!((fs / (law.friction * fnm) - 1.0).abs() < 1e-12);
        // It resists the sliding of j along +x.
        assert!(out[0].force[0] < 0.0);
    }
}
