//! The transposed Jacobian of one contact's step (`HertzMindlin::interact_block`): the
//! scalar reference [`contact_vjp`], checked against differences of the kernel itself, and
//! [`block_vjp`], the same statements on a block's four SIMD lanes, checked against the
//! reference lane by lane.

use nalgebra::Vector3;
use wide::f64x4;

use crate::dem::contact::HertzMindlin;
use crate::dem::kernel::{
    self, columns, gather, load, store, ContactBlock, Kin, MomentBlock, LANES,
};

type V3 = Vector3<f64>;
type Rows = [[f64; LANES]; 3];

#[cfg(test)]
/// What one contact's reverse hands to its two spheres: bars of `d = d_j - d_i`,
/// `dv = vh_j - vh_i`, `ws = wh_i + wh_j` and `wr = wh_j - wh_i`.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct ContactBar {
    pub(super) d: V3,
    pub(super) dv: V3,
    pub(super) ws: V3,
    pub(super) wr: V3,
}

#[cfg(test)]
/// What a contact's step read: its fixed geometry, the two spheres' kinematics and its
/// stored state before the step.
pub(super) struct ContactInput<'a> {
    pub(super) branch: V3,
    pub(super) length: f64,
    pub(super) ki: &'a Kin,
    pub(super) kj: &'a Kin,
    pub(super) shear: V3,
    pub(super) normal: V3,
    pub(super) moment: Option<V3>,
    pub(super) dt: f64,
}

#[cfg(test)]
/// The bars of what a contact's step produced: the force on `j`, the torque on both, the
/// rolling moment (as exerted and as stored), the stored shear and normal.
pub(super) struct OutputBar {
    pub(super) force: V3,
    pub(super) torque: V3,
    pub(super) moment: V3,
    pub(super) shear: V3,
    pub(super) normal: V3,
}

#[cfg(test)]
/// `a . b` as the kernel computes it (fused), for the overlap's sign.
fn dot_fused(a: &V3, b: &V3) -> f64 {
    a.z.mul_add(b.z, a.y.mul_add(b.y, a.x * b.x))
}

#[cfg(test)]
/// The bar of a vector `x` capped to length `cap` (`x cap / |x|` when `|x|^2 > cap^2`):
/// returns the bar of `x` and of `cap`.
fn cap_bar(x: V3, mag2: f64, cap: f64, bar: V3) -> (V3, f64) {
    let r = mag2.sqrt();
    let k = cap / r;
    let along = x.dot(&bar);
    (bar * k - x * (k * along / mag2), along / r)
}

#[cfg(test)]
/// The transposed Jacobian of one contact's step (`HertzMindlin::interact_block`, one
/// lane): given the bars of its outputs, the bars of its inputs (the spheres' part as a
/// [`ContactBar`], the stored state's as `[shear, normal, moment]`), and whether the step
/// was differentiable (no cap reached, no contact opened or closed).
#[inline(never)]
pub(super) fn contact_vjp(
    law: &HertzMindlin,
    c: &ContactInput,
    out: &OutputBar,
) -> (ContactBar, [V3; 3], bool) {
    let zero = V3::zeros();
    let d = c.kj.disp - c.ki.disp;
    let br = c.branch;
    let branch = br + d;
    let dist = dot_fused(&branch, &branch).sqrt();
    let stretch = 2.0f64.mul_add(dot_fused(&br, &d), dot_fused(&d, &d)) / (dist + c.length);
    let u = (2.0 * law.radius - c.length) - stretch;
    let was_touching = c.normal != zero;
    if u <= 0.0 {
        // Apart: every output is zero whatever the inputs.
        return (ContactBar::default(), [zero; 3], !was_touching);
    }
    let mut smooth = was_touching;
    let n = branch * (1.0 / dist);
    let sq = u.sqrt();
    let fnm = law.normal_coef * u * sq;
    let ws = c.ki.angvel + c.kj.angvel;
    let wr = c.kj.angvel - c.ki.angvel;
    let half_dt = 0.5 * c.dt;
    let twist = half_dt * ws.dot(&n);
    let p = c.normal;
    let turn = p.cross(&n) + n * twist;

    let mut bar = ContactBar::default();
    let mut bar_n = out.normal + out.force * fnm;
    let mut bar_fn = n.dot(&out.force);
    let mut bar_u = 0.0;
    let mut bar_sq = 0.0;
    let mut bar_turn = zero;
    let mut bar_shear0 = zero;
    let mut bar_moment0 = zero;

    if law.shear_coef > 0.0 {
        let s0 = c.shear;
        let s1 = s0 - s0.cross(&turn);
        let spin = ws.cross(&n);
        let dv = c.kj.vel - c.ki.vel;
        let vc = dv - spin * law.radius;
        let along = vc.dot(&n);
        let vt = vc - n * along;
        let ksdt = law.shear_coef * sq * c.dt;
        let s2 = s1 - vt * ksdt;
        let cap = law.friction * fnm;
        let mag2 = s2.dot(&s2);
        let over = mag2 > cap * cap;
        let shear = if over { s2 * (cap / mag2.sqrt()) } else { s2 };
        let arm = law.radius - 0.5 * u;
        // torque = arm (shear x n); force += shear; the shear is also stored.
        let bt = out.torque * arm;
        let bar_shear = out.shear + out.force + n.cross(&bt);
        bar_n += bt.cross(&shear);
        bar_u -= 0.5 * out.torque.dot(&shear.cross(&n));
        let bar_s2 = if over {
            smooth = false;
            let (bx, bcap) = cap_bar(s2, mag2, cap, bar_shear);
            bar_fn += law.friction * bcap;
            bx
        } else {
            bar_shear
        };
        // s2 = s1 - vt ksdt, ksdt = shear_coef sqrt(u) dt.
        let bar_vt = -bar_s2 * ksdt;
        bar_sq += law.shear_coef * c.dt * -vt.dot(&bar_s2);
        // vt = vc - n (vc . n).
        let bar_along = -n.dot(&bar_vt);
        let bar_vc = bar_vt + n * bar_along;
        bar_n += -bar_vt * along + vc * bar_along;
        // vc = dv - R (ws x n).
        bar.dv = bar_vc;
        let bar_spin = -bar_vc * law.radius;
        bar.ws += n.cross(&bar_spin);
        bar_n += bar_spin.cross(&ws);
        // s1 = s0 - s0 x turn.
        bar_shear0 = bar_s2 - turn.cross(&bar_s2);
        bar_turn += s0.cross(&bar_s2);
    }
    if let Some(m0) = c.moment {
        let m1 = m0 - m0.cross(&turn);
        let k_dt = law.rolling_stiffness * c.dt;
        let m2 = m1 - wr * k_dt;
        let cap = law.rolling_cap * fnm;
        let mag2 = m2.dot(&m2);
        let bar_m2 = if mag2 > cap * cap {
            smooth = false;
            let (bx, bcap) = cap_bar(m2, mag2, cap, out.moment);
            bar_fn += law.rolling_cap * bcap;
            bx
        } else {
            out.moment
        };
        bar.wr = -bar_m2 * k_dt;
        bar_moment0 = bar_m2 - turn.cross(&bar_m2);
        bar_turn += m0.cross(&bar_m2);
    }
    // turn = p x n + n twist, twist = (dt/2) ws . n.
    bar_n += bar_turn * twist;
    let bar_twist = n.dot(&bar_turn);
    bar.ws += n * (half_dt * bar_twist);
    bar_n += ws * (half_dt * bar_twist);
    let bar_p = n.cross(&bar_turn);
    bar_n += bar_turn.cross(&p);
    // fn = normal_coef u sqrt(u).
    bar_u += law.normal_coef * sq * bar_fn;
    bar_sq += law.normal_coef * u * bar_fn;
    bar_u += bar_sq / (2.0 * sq);
    // n = l / |l|, u = 2R - |l|, l = l_ref + d.
    bar.d = (bar_n - n * n.dot(&bar_n)) / dist - n * bar_u;
    (bar, [bar_shear0, bar_p, bar_moment0], smooth)
}

type W = [f64x4; 3];

#[inline(always)]
fn add(a: W, b: W) -> W {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

#[inline(always)]
fn sub(a: W, b: W) -> W {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[inline(always)]
fn scale(a: W, s: f64x4) -> W {
    [a[0] * s, a[1] * s, a[2] * s]
}

#[inline(always)]
fn dot(a: W, b: W) -> f64x4 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline(always)]
fn cross(a: W, b: W) -> W {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[inline(always)]
fn select(mask: f64x4, t: W, f: W) -> W {
    [
        mask.select(t[0], f[0]),
        mask.select(t[1], f[1]),
        mask.select(t[2], f[2]),
    ]
}

/// The adjoint variables of one sphere: the bars of its displacement `d`, velocity `v`
/// and spin `w` (between passes: of the half-step `vh`, `wh`), and the accumulated
/// `dL/da`, `dL/db` of its `a = half / m`, `b = half / I`. The bars of the force and torque
/// on it are a [`Load`] beside it.
#[derive(Debug, Clone, Copy, Default)]
pub(in crate::dem) struct SphereAdjoint {
    pub(in crate::dem) d: V3,
    pub(in crate::dem) v: V3,
    pub(in crate::dem) w: V3,
    pub(in crate::dem) ga: f64,
    pub(in crate::dem) gb: f64,
}

/// The bars of the force `f` and torque `t` on one sphere, each padded to four values (the
/// fourth always 0) in one cache line: what the contacts' reverse reads of a sphere, four
/// spheres at a time with two 4x4 transposes.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C, align(64))]
pub(in crate::dem) struct Load {
    pub(in crate::dem) f: [f64; 4],
    pub(in crate::dem) t: [f64; 4],
}

/// What one contact's reverse hands to its two spheres, padded vectors in two cache lines
/// (written with 4x4 transposes, read as SIMD registers by the per-sphere sums): the bars
/// of `d = d_j - d_i` and `dv = vh_j - vh_i`, and the bar of the spin of `i`
/// (`ws - wr`, from the bars of `ws = wh_i + wh_j` and `wr = wh_j - wh_i`) and of `j`
/// (`ws + wr`).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C, align(64))]
pub(super) struct ContactBars {
    pub(super) d: [f64; 4],
    pub(super) v: [f64; 4],
    pub(super) wi: [f64; 4],
    pub(super) wj: [f64; 4],
}

/// What a block's four contacts hand to their spheres.
pub(super) type BlockBar = [ContactBars; LANES];

/// Four padded vectors `[x, y, z, 0]` as three rows of lanes: with AVX a 4x4 transpose.
#[inline(always)]
fn rows(c: [&[f64; 4]; LANES]) -> W {
    #[cfg(target_feature = "avx")]
    {
        use safe_arch::{m256d, permute2z_m256d, unpack_hi_m256d, unpack_lo_m256d};
        let [a0, a1, a2, a3] = c.map(|v| m256d::from_array(*v));
        // lo01 = [x0 x1 | z0 z1], hi01 = [y0 y1 | 0 0].
        let (lo01, hi01) = (unpack_lo_m256d(a0, a1), unpack_hi_m256d(a0, a1));
        let (lo23, hi23) = (unpack_lo_m256d(a2, a3), unpack_hi_m256d(a2, a3));
        [
            permute2z_m256d::<0x20>(lo01, lo23),
            permute2z_m256d::<0x20>(hi01, hi23),
            permute2z_m256d::<0x31>(lo01, lo23),
        ]
        .map(|v| f64x4::new(v.to_array()))
    }
    #[cfg(not(target_feature = "avx"))]
    {
        [0, 1, 2].map(|a| f64x4::new([c[0][a], c[1][a], c[2][a], c[3][a]]))
    }
}

/// The force and torque bars of the four spheres `idx`, as lanes.
#[inline(always)]
fn gather_loads(loads: &[Load], idx: &[u32; LANES]) -> (W, W) {
    let k = idx.map(|i| &loads[i as usize]);
    (
        rows([&k[0].f, &k[1].f, &k[2].f, &k[3].f]),
        rows([&k[0].t, &k[1].t, &k[2].t, &k[3].t]),
    )
}

/// A 64-byte-aligned local: its presence makes the compiler align the stack frame of the
/// function it lives in to 64 bytes (as the forward kernel's `evaluate`: no 32-byte spill
/// slot then straddles two cache lines).
#[repr(C, align(64))]
struct FrameAlign([u64; 8]);

/// [`block_vjp`] on a run of blocks in order (`moments` empty when rolling resistance is
/// off; `shear` and `moments` the run's state before the step). Returns false when a lane
/// was not differentiable.
#[allow(clippy::too_many_arguments)]
#[inline(never)]
pub(super) fn blocks_vjp(
    law: &HertzMindlin,
    blocks: &[ContactBlock],
    kin: &[Kin],
    (before, after): (&[Rows], &[Rows]),
    (shear, moments): (&[Rows], &[MomentBlock]),
    loads: &[Load],
    state: &mut [[Rows; 3]],
    out: &mut [BlockBar],
    dt: f64,
) -> bool {
    let frame = FrameAlign([0; 8]);
    std::hint::black_box(&frame);
    let mut ok = true;
    let mut geo = [Geometry::default(); BATCH];
    for (k, run) in blocks.chunks(BATCH).enumerate() {
        let at = k * BATCH;
        // The roots and divisions first, a batch of blocks at a time: their latencies then
        // overlap instead of each block's chain waiting on its own.
        for ((g, b), after) in geo.iter_mut().zip(run).zip(&after[at..]) {
            *g = geometry(law, b, kin, after);
        }
        for (o, (b, g)) in run.iter().zip(&geo).enumerate() {
            let c = at + o;
            let normals = (&before[c], &after[c]);
            let st = (&shear[c], moments.get(c));
            ok &= block_vjp(
                law,
                b,
                kin,
                normals,
                g,
                st,
                loads,
                &mut state[c],
                &mut out[c],
                dt,
            );
        }
    }
    ok
}

/// Blocks whose [`Geometry`] is worked out together.
const BATCH: usize = 8;

/// What a block's reverse needs of its overlap: the overlap `up` (1 where a lane does not
/// touch), `sq = sqrt(up)`, `1 / |l|` and `1 / sq`.
#[derive(Clone, Copy)]
struct Geometry {
    up: f64x4,
    sq: f64x4,
    inv_dist: f64x4,
    inv_sq: f64x4,
}

impl Default for Geometry {
    fn default() -> Self {
        let one = f64x4::splat(1.0);
        Geometry {
            up: one,
            sq: one,
            inv_dist: one,
            inv_sq: one,
        }
    }
}

/// The [`Geometry`] of block `b` with the step's kinematics `kin`; `after` is the normal the
/// kernel stored (zero where a lane does not touch).
#[inline(always)]
fn geometry(law: &HertzMindlin, b: &ContactBlock, kin: &[Kin], after: &Rows) -> Geometry {
    let zero = f64x4::splat(0.0);
    let one = f64x4::splat(1.0);
    let [di, _, _] = gather(kin, &b.i);
    let [dj, _, _] = gather(kin, &b.j);
    let d = sub(dj, di);
    let br = load(&b.branch);
    let length = f64x4::new(b.length);
    let branch = add(br, d);
    // The overlap as the kernel finds it, bit for bit (its fused products).
    let dist = kernel::dot(branch, branch).sqrt();
    let stretch =
        kernel::fma(f64x4::splat(2.0), kernel::dot(br, d), kernel::dot(d, d)) / (dist + length);
    let u = (f64x4::splat(2.0 * law.radius) - length) - stretch;
    let n = load(after);
    let up = dot(n, n).simd_gt(zero).select(u, one);
    let sq = up.sqrt();
    // One division for both reciprocals.
    let r = one / (dist * sq);
    Geometry {
        up,
        sq,
        inv_dist: sq * r,
        inv_sq: dist * r,
    }
}

/// [`contact_vjp`] on the four lanes of block `b` (the same statements; lanes that do not
/// touch give zero bars), written for the spheres as [`ContactBars`]. `kin` is the step's
/// kinematics, `normals` the normals the block stored before and after the step (the
/// kernel's own: the previous one is turned into the current one, and a zero one says the
/// contact did not touch), `shear` and `moment` the block's state before the step, `loads`
/// the bars of the force and torque on every sphere, `state` the bars of its stored state
/// after the step (on return: before it). Returns false when a lane was not differentiable.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn block_vjp(
    law: &HertzMindlin,
    b: &ContactBlock,
    kin: &[Kin],
    normals: (&Rows, &Rows),
    geo: &Geometry,
    state0: (&Rows, Option<&MomentBlock>),
    loads: &[Load],
    state: &mut [Rows; 3],
    out: &mut BlockBar,
    dt: f64,
) -> bool {
    let ([bar_d, bar_dv, bar_ws, bar_wr], smooth) =
        block_vjp_rows(law, b, kin, normals, geo, state0, loads, state, dt);
    let d = columns(bar_d);
    let v = columns(bar_dv);
    let wi = columns(sub(bar_ws, bar_wr));
    let wj = columns(add(bar_ws, bar_wr));
    for (l, o) in out.iter_mut().enumerate() {
        *o = ContactBars {
            d: d[l],
            v: v[l],
            wi: wi[l],
            wj: wj[l],
        };
    }
    smooth
}

/// [`block_vjp`] with the spheres' bars as rows of lanes: those of `d`, `dv`, `ws`, `wr`
/// ([`ContactBar`]'s), zero where a lane does not touch.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn block_vjp_rows(
    law: &HertzMindlin,
    b: &ContactBlock,
    kin: &[Kin],
    normals: (&Rows, &Rows),
    geo: &Geometry,
    (shear, moment): (&Rows, Option<&MomentBlock>),
    loads: &[Load],
    state: &mut [Rows; 3],
    dt: f64,
) -> ([W; 4], bool) {
    let zero = f64x4::splat(0.0);
    let z3 = [zero; 3];
    let [_, vi, wi] = gather(kin, &b.i);
    let [_, vj, wj] = gather(kin, &b.j);
    let Geometry {
        up,
        sq,
        inv_dist,
        inv_sq,
    } = *geo;
    // The normals the kernel stored before and after the step: unit where the contact
    // touched, zero where it did not (so they also say which lanes touched).
    let p = load(normals.0);
    let n = load(normals.1);
    let was = dot(p, p).simd_gt(zero);
    let touch = dot(n, n).simd_gt(zero);
    let mut rough = touch ^ was;
    let fnm = f64x4::splat(law.normal_coef) * up * sq;
    let ws = add(wi, wj);
    let wr = sub(wj, wi);
    let half_dt = f64x4::splat(0.5 * dt);
    let twist = half_dt * dot(ws, n);
    let turn = add(cross(p, n), scale(n, twist));

    let (lf_i, lt_i) = gather_loads(loads, &b.i);
    let (lf_j, lt_j) = gather_loads(loads, &b.j);
    let b_force = sub(lf_j, lf_i);
    let b_torque = add(lt_i, lt_j);
    let b_moment = add(load(&state[2]), sub(lt_j, lt_i));
    let b_shear = load(&state[0]);
    let b_normal = load(&state[1]);

    let mut bar_n = add(b_normal, scale(b_force, fnm));
    let mut bar_fn = dot(n, b_force);
    let mut bar_u = zero;
    let mut bar_sq = zero;
    let mut bar_turn = z3;
    let mut bar_shear0 = z3;
    let mut bar_moment0 = z3;
    let mut bar_dv = z3;
    let mut bar_ws = z3;
    let mut bar_wr = z3;

    if law.shear_coef > 0.0 {
        let s0 = load(shear);
        let s1 = sub(s0, cross(s0, turn));
        let radius = f64x4::splat(law.radius);
        let spin = cross(ws, n);
        let dv = sub(vj, vi);
        let vc = sub(dv, scale(spin, radius));
        let along = dot(vc, n);
        let vt = sub(vc, scale(n, along));
        let ksdt = f64x4::splat(law.shear_coef * dt) * sq;
        let s2 = sub(s1, scale(vt, ksdt));
        let cap = f64x4::splat(law.friction) * fnm;
        let mag2 = dot(s2, s2);
        let over = mag2.simd_gt(cap * cap);
        rough |= over & touch;
        let arm = radius - f64x4::splat(0.5) * up;
        let bt = scale(b_torque, arm);
        let bar_shear = add(add(b_shear, b_force), cross(n, bt));
        // The capped branch only where a lane took it (it costs a root and three divisions).
        let (sh, bar_s2) = if over.any() {
            let r = mag2.sqrt();
            let k = cap / r;
            let along_bar = dot(s2, bar_shear);
            let capped = sub(scale(bar_shear, k), scale(s2, k * along_bar / mag2));
            bar_fn += over.select(f64x4::splat(law.friction) * along_bar / r, zero);
            (
                select(over, scale(s2, k), s2),
                select(over, capped, bar_shear),
            )
        } else {
            (s2, bar_shear)
        };
        bar_n = add(bar_n, cross(bt, sh));
        bar_u -= f64x4::splat(0.5) * dot(b_torque, cross(sh, n));
        let bar_vt = scale(bar_s2, -ksdt);
        bar_sq -= f64x4::splat(law.shear_coef * dt) * dot(vt, bar_s2);
        let bar_along = -dot(n, bar_vt);
        let bar_vc = add(bar_vt, scale(n, bar_along));
        bar_n = add(bar_n, sub(scale(vc, bar_along), scale(bar_vt, along)));
        bar_dv = bar_vc;
        let bar_spin = scale(bar_vc, -radius);
        bar_ws = cross(n, bar_spin);
        bar_n = add(bar_n, cross(bar_spin, ws));
        bar_shear0 = sub(bar_s2, cross(turn, bar_s2));
        bar_turn = cross(s0, bar_s2);
    }
    if let Some(m) = moment {
        let m0 = load(m);
        let m1 = sub(m0, cross(m0, turn));
        let k_dt = f64x4::splat(law.rolling_stiffness * dt);
        let m2 = sub(m1, scale(wr, k_dt));
        let cap = f64x4::splat(law.rolling_cap) * fnm;
        let mag2 = dot(m2, m2);
        let over = mag2.simd_gt(cap * cap);
        rough |= over & touch;
        let bar_m2 = if over.any() {
            let r = mag2.sqrt();
            let k = cap / r;
            let along_bar = dot(m2, b_moment);
            let capped = sub(scale(b_moment, k), scale(m2, k * along_bar / mag2));
            bar_fn += over.select(f64x4::splat(law.rolling_cap) * along_bar / r, zero);
            select(over, capped, b_moment)
        } else {
            b_moment
        };
        bar_wr = scale(bar_m2, -k_dt);
        bar_moment0 = sub(bar_m2, cross(turn, bar_m2));
        bar_turn = add(bar_turn, cross(m0, bar_m2));
    }
    bar_n = add(bar_n, scale(bar_turn, twist));
    let bar_twist = half_dt * dot(n, bar_turn);
    bar_ws = add(bar_ws, scale(n, bar_twist));
    bar_n = add(bar_n, scale(ws, bar_twist));
    let bar_p = cross(n, bar_turn);
    bar_n = add(bar_n, cross(bar_turn, p));
    let cn = f64x4::splat(law.normal_coef);
    bar_u += cn * sq * bar_fn;
    bar_sq += cn * up * bar_fn;
    bar_u += bar_sq * (f64x4::splat(0.5) * inv_sq);
    let bar_d = sub(
        scale(sub(bar_n, scale(n, dot(n, bar_n))), inv_dist),
        scale(n, bar_u),
    );
    let rows = [
        select(touch, bar_d, z3),
        select(touch, bar_dv, z3),
        select(touch, bar_ws, z3),
        select(touch, bar_wr, z3),
    ];
    store(&mut state[0], select(touch, bar_shear0, z3));
    store(&mut state[1], select(touch, bar_p, z3));
    store(&mut state[2], select(touch, bar_moment0, z3));
    (rows, !rough.any())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::Material;

    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        }
        fn v3(&mut self, s: f64) -> V3 {
            V3::new(self.next(), self.next(), self.next()) * s
        }
    }

    /// One contact's step as the kernel computes it (via `interact_block` on one lane):
    /// the scalar outputs dotted with fixed weights, so one number to differentiate.
    fn forward(law: &HertzMindlin, x: &[f64], w: &[f64], rolling: bool) -> f64 {
        use crate::dem::kernel::{ContactForce, StepInput};
        let v = |o: usize| V3::new(x[o], x[o + 1], x[o + 2]);
        let kin = vec![
            Kin {
                disp: v(0),
                vel: v(3),
                angvel: v(6),
            },
            Kin {
                disp: v(9),
                vel: v(12),
                angvel: v(15),
            },
        ];
        let mut b = ContactBlock::default();
        b.i[0] = 0;
        b.j[0] = 1;
        let br = V3::new(0.3e-3, -0.2e-3, 2.0e-3 - 2.5e-7);
        let br = br * ((2.0e-3 - 2.5e-7) / br.norm());
        let mut mb: MomentBlock = [[0.0; LANES]; 3];
        for a in 0..3 {
            b.branch[a][0] = br[a];
            b.shear[a][0] = x[18 + a];
            b.normal[a][0] = x[21 + a];
            mb[a][0] = x[24 + a];
        }
        b.length[0] = br.norm();
        let mut out = [ContactForce::default(); LANES];
        law.interact_block(
            &mut b,
            rolling.then_some(&mut mb),
            &mut out,
            &StepInput {
                kin: &kin,
                dt: 7e-8,
            },
        );
        let mut s = 0.0;
        for a in 0..3 {
            s += w[a] * out[0].force[a]
                + w[3 + a] * out[0].torque[a]
                + w[6 + a] * mb[a][0]
                + w[9 + a] * b.shear[a][0]
                + w[12 + a] * b.normal[a][0];
        }
        s
    }

    /// The contact's transposed Jacobian against central differences of the kernel itself,
    /// on random states (with friction and rolling, capped and not): every input's bar.
    #[test]
    fn contact_vjp_matches_central_differences_of_the_kernel() {
        let mut rng = Rng(7);
        for (rolling, capped) in [(false, false), (true, false), (true, true)] {
            let law = HertzMindlin::new(&Material {
                rolling_stiffness: if rolling { 1e-3 } else { 0.0 },
                rolling_friction: if rolling { 0.05 } else { 0.0 },
                ..Material::default()
            });
            for _ in 0..20 {
                let mut x = vec![0.0; 27];
                let scales = [1e-8, 1e-2, 1e1];
                for s in 0..2 {
                    for (q, sc) in scales.iter().enumerate() {
                        let r = rng.v3(*sc);
                        x[9 * s + 3 * q..9 * s + 3 * q + 3].copy_from_slice(r.as_slice());
                    }
                }
                let br = V3::new(0.3e-3, -0.2e-3, 2.0e-3 - 2.5e-7).normalize();
                let prev = (br + rng.v3(1e-4)).normalize();
                let shear_scale = if capped { 10.0 } else { 1e-3 };
                let sh = rng.v3(shear_scale);
                let mo = rng.v3(if capped { 1e-2 } else { 1e-7 });
                x[18..21].copy_from_slice(sh.as_slice());
                x[21..24].copy_from_slice(prev.as_slice());
                x[24..27].copy_from_slice(mo.as_slice());
                let w: Vec<f64> = (0..15).map(|_| rng.next()).collect();
                // Analytic bars.
                let v = |o: usize| V3::new(x[o], x[o + 1], x[o + 2]);
                let ki = Kin {
                    disp: v(0),
                    vel: v(3),
                    angvel: v(6),
                };
                let kj = Kin {
                    disp: v(9),
                    vel: v(12),
                    angvel: v(15),
                };
                let br_full = V3::new(0.3e-3, -0.2e-3, 2.0e-3 - 2.5e-7);
                let br_full = br_full * ((2.0e-3 - 2.5e-7) / br_full.norm());
                let input = ContactInput {
                    branch: br_full,
                    length: br_full.norm(),
                    ki: &ki,
                    kj: &kj,
                    shear: v(18),
                    normal: v(21),
                    moment: rolling.then(|| v(24)),
                    dt: 7e-8,
                };
                let wv = |o: usize| V3::new(w[o], w[o + 1], w[o + 2]);
                let out = OutputBar {
                    force: wv(0),
                    torque: wv(3),
                    moment: if rolling { wv(6) } else { V3::zeros() },
                    shear: wv(9),
                    normal: wv(12),
                };
                let (b, st, _) = contact_vjp(&law, &input, &out);
                let mut analytic = vec![0.0; 27];
                let put = |a: &mut Vec<f64>, o: usize, v: V3| {
                    for q in 0..3 {
                        a[o + q] += v[q];
                    }
                };
                put(&mut analytic, 0, -b.d);
                put(&mut analytic, 9, b.d);
                put(&mut analytic, 3, -b.dv);
                put(&mut analytic, 12, b.dv);
                put(&mut analytic, 6, b.ws - b.wr);
                put(&mut analytic, 15, b.ws + b.wr);
                put(&mut analytic, 18, st[0]);
                put(&mut analytic, 21, st[1]);
                if rolling {
                    put(&mut analytic, 24, st[2]);
                }
                let w_use: Vec<f64> = if rolling {
                    w.clone()
                } else {
                    w.iter()
                        .enumerate()
                        .map(|(i, &v)| if (6..9).contains(&i) { 0.0 } else { v })
                        .collect()
                };
                for k in 0..27 {
                    if !rolling && k >= 24 {
                        continue;
                    }
                    let scale = x[k].abs().max(match k % 9 {
                        0..=2 if k < 18 => 1e-9,
                        3..=5 if k < 18 => 1e-3,
                        _ if k < 18 => 1.0,
                        _ => 1e-4,
                    });
                    let h = 1e-5 * scale;
                    let f = |dx: f64| {
                        let mut y = x.clone();
                        y[k] += dx;
                        forward(&law, &y, &w_use, rolling)
                    };
                    // Richardson: (4 D(h/2) - D(h)) / 3, O(h^4).
                    let d1 = (f(h) - f(-h)) / (2.0 * h);
                    let d2 = (f(h / 2.0) - f(-h / 2.0)) / h;
                    let numeric = (4.0 * d2 - d1) / 3.0;
                    let err = (numeric - analytic[k]).abs();
                    let tol =
                        1e-5 * analytic[k].abs().max(numeric.abs()) + 1e-9 * (f(0.0).abs() / scale);
                    assert!(
                        err <= tol,
                        "rolling {rolling} capped {capped} input {k}: analytic {} numeric {numeric}",
                        analytic[k]
                    );
                }
            }
        }
    }

    /// The SIMD lanes against the scalar reference (itself checked against differences of
    /// the kernel above), on blocks mixing touching, apart, fresh, capped and rolling lanes.
    /// Agreement to 1e-12 relative of each bar's largest component: both are the same
    /// statements, in a different rounding (plain products here, fused in places there).
    #[test]
    fn lanes_equal_the_scalar_reference() {
        let mut rng = Rng(11);
        for rolling in [false, true] {
            let law = HertzMindlin::new(&Material {
                rolling_stiffness: if rolling { 1e-3 } else { 0.0 },
                rolling_friction: if rolling { 0.05 } else { 0.0 },
                ..Material::default()
            });
            for case in 0..50 {
                let kin: Vec<Kin> = (0..8)
                    .map(|_| Kin {
                        disp: rng.v3(1e-8),
                        vel: rng.v3(1e-2),
                        angvel: rng.v3(1e1),
                    })
                    .collect();
                // The previous step's kinematics: lane 1's spheres apart then (fresh now).
                let mut prev: Vec<Kin> = (0..8)
                    .map(|_| Kin {
                        disp: rng.v3(1e-8),
                        ..Kin::default()
                    })
                    .collect();
                prev[5].disp = V3::new(0.0, 0.0, 1e-6);
                let lf: Vec<V3> = (0..8).map(|_| rng.v3(1.0)).collect();
                let lt: Vec<V3> = (0..8).map(|_| rng.v3(1e3)).collect();
                let mut b = ContactBlock::default();
                let (mut shear, mut moment) = ([[0.0; LANES]; 3], [[0.0; LANES]; 3]);
                let mut state = [[[0.0; LANES]; 3]; 3];
                for l in 0..LANES {
                    b.i[l] = l as u32;
                    b.j[l] = (l + 4) as u32;
                    let dir = rng.v3(1.0).normalize();
                    // Lane 3 of every other case apart; lane 1 fresh; lane 2 capped.
                    let len = if l == 3 && case % 2 == 0 {
                        2.0e-3 + 1e-7
                    } else {
                        2.0e-3 - 2.5e-7
                    };
                    b.length[l] = len;
                    let sh = rng.v3(if l == 2 { 10.0 } else { 1e-3 });
                    let mo = rng.v3(if l == 2 { 1e-2 } else { 1e-7 });
                    for a in 0..3 {
                        b.branch[a][l] = dir[a] * len;
                        if l != 1 {
                            shear[a][l] = sh[a];
                            moment[a][l] = mo[a];
                        }
                        for st in state.iter_mut() {
                            st[a][l] = rng.next();
                        }
                    }
                }
                let before = state;
                let loads: Vec<Load> = lf
                    .iter()
                    .zip(&lt)
                    .map(|(f, t)| Load {
                        f: [f.x, f.y, f.z, 0.0],
                        t: [t.x, t.y, t.z, 0.0],
                    })
                    .collect();
                let dt = 7e-8;
                // The normals the kernel stored before the step (from the previous step's
                // displacements) and after it (the kernel run on this step).
                let prev_normal = |l: usize| {
                    let col = |m: &Rows| V3::new(m[0][l], m[1][l], m[2][l]);
                    let pb = col(&b.branch) + prev[l + 4].disp - prev[l].disp;
                    if 2.0 * law.radius - pb.norm() > 0.0 {
                        pb / pb.norm()
                    } else {
                        V3::zeros()
                    }
                };
                let p = [0, 1, 2, 3].map(prev_normal);
                let normal_before: Rows = [0, 1, 2].map(|a| p.map(|v| v[a]));
                let normal_after = {
                    use crate::dem::kernel::{ContactForce, StepInput};
                    let mut run = b;
                    run.shear = shear;
                    run.normal = normal_before;
                    let mut m = moment;
                    let mut f = [ContactForce::default(); LANES];
                    let input = StepInput { kin: &kin, dt };
                    law.interact_block(&mut run, rolling.then_some(&mut m), &mut f, &input);
                    run.normal
                };
                let (rows, _) = block_vjp_rows(
                    &law,
                    &b,
                    &kin,
                    (&normal_before, &normal_after),
                    &geometry(&law, &b, &kin, &normal_after),
                    (&shear, rolling.then_some(&moment)),
                    &loads,
                    &mut state,
                    dt,
                );
                let out = rows.map(|r| {
                    let mut m = [[0.0; LANES]; 3];
                    store(&mut m, r);
                    m
                });
                for l in 0..LANES {
                    let col = |m: &Rows| V3::new(m[0][l], m[1][l], m[2][l]);
                    let (i, j) = (l, l + 4);
                    let normal = prev_normal(l);
                    let input = ContactInput {
                        branch: col(&b.branch),
                        length: b.length[l],
                        ki: &kin[i],
                        kj: &kin[j],
                        shear: col(&shear),
                        normal,
                        moment: rolling.then(|| col(&moment)),
                        dt,
                    };
                    let bar = OutputBar {
                        force: lf[j] - lf[i],
                        torque: lt[i] + lt[j],
                        moment: if rolling {
                            col(&before[2]) + (lt[j] - lt[i])
                        } else {
                            V3::zeros()
                        },
                        shear: col(&before[0]),
                        normal: col(&before[1]),
                    };
                    let (r, st, _) = contact_vjp(&law, &input, &bar);
                    let pairs = [
                        (col(&out[0]), r.d, "d"),
                        (col(&out[1]), r.dv, "dv"),
                        (col(&out[2]), r.ws, "ws"),
                        (col(&out[3]), r.wr, "wr"),
                        (col(&state[0]), st[0], "shear"),
                        (col(&state[1]), st[1], "normal"),
                        (
                            col(&state[2]),
                            if rolling { st[2] } else { V3::zeros() },
                            "moment",
                        ),
                    ];
                    for (lane, reference, what) in pairs {
                        let size = reference.amax().max(lane.amax());
                        assert!(
                            (lane - reference).amax() <= 1e-12 * size,
                            "case {case} lane {l} {what}: {lane:?} vs {reference:?}"
                        );
                    }
                }
            }
        }
    }
}
