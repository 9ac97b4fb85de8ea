//! The running DEM state and its velocity Verlet step (SPEC section 2).
//!
//! Positions are kept as a fixed reference (the lattice) plus a displacement, and each contact
//! keeps the reference branch vector: the overlap is then computed from small differences of
//! small numbers, so a pulse of `0.01 u_eq` is resolved to ~1e-8 of itself instead of being
//! lost in the ~1e-17 m round-off of absolute coordinates ~0.1 m.
//!
//! Determinism: contacts are evaluated independently (each owns its state and output), and
//! each sphere sums its own contacts in a fixed order (the adjacency built with the contact
//! list), so the bits do not depend on the number of threads.

use std::collections::HashMap;

use nalgebra::Vector3;
use rayon::prelude::*;
use wide::f64x4;

use super::cell::PeriodicCell;
use super::column::Role;
use super::contact::{ContactState, HertzMindlin};
use super::kernel::{ContactBlock, ContactForce, Kin, MomentBlock, StepInput, LANES};
use super::neighbours::{find_pairs, Pair};

type V3 = Vector3<f64>;

/// Chunk length for a parallel pass over `n` items: one contiguous chunk per thread. Rayon
/// then hands each pass's halves to the same threads every step, so the spheres and contacts a
/// thread writes stay in its core's cache; small dynamic chunks would move them between cores
/// every pass (measured: two threads were slower than one).
pub(super) fn chunk(n: usize) -> usize {
    n.div_ceil(rayon::current_num_threads()).max(1)
}

/// `a . b` as the kernel computes it: `a_z b_z + (a_y b_y + a_x b_x)`, fused.
fn dot(a: &V3, b: &V3) -> f64 {
    a.z.mul_add(b.z, a.y.mul_add(b.y, a.x * b.x))
}

/// A 64-byte-aligned local: its presence makes the compiler align the stack frame of the
/// function it lives in to 64 bytes.
#[repr(C, align(64))]
struct FrameAlign([u64; 8]);

/// Evaluates a run of blocks (and their rolling moments, when `moments` is not empty) in
/// order.
///
/// The kernel keeps more values live than there are vector registers, so the compiler
/// spills some to the stack. The frame is aligned to 64 bytes so that no 32-byte spill slot
/// straddles two cache lines: without it the alignment depended on the callers' frames, and
/// unrelated changes elsewhere moved one pulse between ~150 and ~250 us per step
/// (BENCHMARKS.md).
#[inline(never)]
fn evaluate(
    law: &HertzMindlin,
    blocks: &mut [ContactBlock],
    moments: &mut [MomentBlock],
    forces: &mut [[ContactForce; LANES]],
    input: &StepInput,
) {
    let frame = FrameAlign([0; 8]);
    std::hint::black_box(&frame);
    if moments.is_empty() {
        for (b, o) in blocks.iter_mut().zip(forces) {
            law.interact_block(b, None, o, input);
        }
    } else {
        for ((b, m), o) in blocks.iter_mut().zip(moments).zip(forces) {
            law.interact_block(b, Some(m), o, input);
        }
    }
}

/// The prescribed motion of the actuator grip: `u(t) = A sin(w t)` on `[0, T_p)`, then 0
/// (SPEC section 4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Drive {
    /// Cartesian axis of the displacement (1 = y for S, 2 = z for P).
    pub axis: usize,
    /// Amplitude `A`, m.
    pub amplitude: f64,
    /// Angular frequency `w_p`, rad/s.
    pub omega: f64,
}

impl Drive {
    /// The pulse period `T_p = 2 pi / w_p`.
    pub fn period(&self) -> f64 {
        2.0 * std::f64::consts::PI / self.omega
    }

    /// Whether the pulse is on at `t`: `0 <= t < T_p`, the end decided with a tolerance of
    /// `1e-9 T_p`. Time is a sum of steps, so an instant that is `T_p` exactly (with the
    /// default `w_p`, sample 20) lands a few ulps either side of it; without the tolerance the
    /// grip's recorded velocity there would be `A w_p` or 0 by round-off.
    pub fn is_on(&self, t: f64) -> bool {
        t >= 0.0 && t < self.period() * (1.0 - 1e-9)
    }

    /// Displacement at `t` (half-open: on at 0, off at `T_p`).
    pub fn displacement(&self, t: f64) -> f64 {
        if self.is_on(t) {
            self.amplitude * (self.omega * t).sin()
        } else {
            0.0
        }
    }

    /// Velocity at `t` (half-open like the displacement).
    pub fn velocity(&self, t: f64) -> f64 {
        if self.is_on(t) {
            self.amplitude * self.omega * (self.omega * t).cos()
        } else {
            0.0
        }
    }
}

/// What the second half kick needs besides the per-sphere state.
#[derive(Debug, Clone, Copy)]
struct Kick {
    half: f64,
    axis: usize,
    actuator_velocity: f64,
}

/// Spheres, contacts and the box: everything a step needs.
#[derive(Debug, Clone)]
pub struct Assembly {
    pub(super) law: HertzMindlin,
    pub(super) cell: PeriodicCell,
    skin: f64,
    pub(super) dt: f64,
    pub(super) damping: f64,
    pub(super) time: f64,
    pub(super) drive: Option<Drive>,

    pub(super) x_ref: Vec<V3>,
    /// Displacement and half-step velocities, packed: what the contact kernel reads.
    pub(super) kin: Vec<Kin>,
    pub(super) vel: Vec<V3>,
    pub(super) angvel: Vec<V3>,
    pub(super) force: Vec<V3>,
    pub(super) torque: Vec<V3>,
    pub(super) inv_mass: Vec<f64>,
    pub(super) inv_inertia: Vec<f64>,
    pub(super) role: Vec<Role>,
    pub(super) layer: Vec<u32>,

    /// The pairs, in contact order: contact `c` is lane `c % 4` of block `c / 4`.
    pub(super) pairs: Vec<Pair>,
    pub(super) blocks: Vec<ContactBlock>,
    /// Rolling moments, one per block, when rolling resistance is on; empty otherwise.
    pub(super) moments: Vec<MomentBlock>,
    /// What each contact exerts, a block's four lanes together (padded to whole blocks).
    forces: Vec<[ContactForce; LANES]>,
    /// Adjacency in CSR form: sphere `p` is `i` of the contacts `adj[adj_start[p]..adj_mid[p]]`
    /// and `j` of `adj[adj_mid[p]..adj_start[p + 1]]`, each list in contact order.
    pub(super) adj_start: Vec<u32>,
    pub(super) adj_mid: Vec<u32>,
    pub(super) adj: Vec<u32>,
    disp_at_build: Vec<V3>,
    /// Displacements when the drive was set: the actuator moves by the drive from there
    /// (its prepared position, not the bare lattice site).
    drive_origin: Vec<V3>,
    pub(super) rebuilds: usize,
}

/// Energies of the assembly, J.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Energy {
    /// Translational kinetic energy of all spheres.
    pub kinetic: f64,
    /// Rotational kinetic energy.
    pub rotational: f64,
    /// Hertz normal energy `(2/5) F_n u` summed over contacts.
    pub elastic: f64,
}

impl Energy {
    /// The sum of all three.
    pub fn total(&self) -> f64 {
        self.kinetic + self.rotational + self.elastic
    }
}

impl Assembly {
    /// A resting assembly. `masses` per sphere (kg), `layer` its particle layer, `role` its
    /// pulse-time role; contacts are found at once.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        law: HertzMindlin,
        positions: Vec<V3>,
        cell: PeriodicCell,
        masses: &[f64],
        role: Vec<Role>,
        layer: Vec<u32>,
        dt: f64,
    ) -> Assembly {
        let n = positions.len();
        let r = law.radius;
        let inv_mass: Vec<f64> = masses.iter().map(|m| 1.0 / m).collect();
        let inv_inertia: Vec<f64> = masses.iter().map(|m| 1.0 / (0.4 * m * r * r)).collect();
        let mut a = Assembly {
            law,
            cell,
            // Spheres may move 0.05 R before the list is rebuilt; in a lattice the next shell
            // is at 2.83 R, so the list holds exactly the touching pairs.
            skin: 0.1 * r,
            dt,
            damping: 0.0,
            time: 0.0,
            drive: None,
            x_ref: positions,
            kin: vec![Kin::default(); n],
            vel: vec![V3::zeros(); n],
            angvel: vec![V3::zeros(); n],
            force: vec![V3::zeros(); n],
            torque: vec![V3::zeros(); n],
            inv_mass,
            inv_inertia,
            role,
            layer,
            pairs: Vec::new(),
            blocks: Vec::new(),
            moments: Vec::new(),
            forces: Vec::new(),
            adj_start: Vec::new(),
            adj_mid: Vec::new(),
            adj: Vec::new(),
            disp_at_build: vec![V3::zeros(); n],
            drive_origin: vec![V3::zeros(); n],
            rebuilds: 0,
        };
        a.rebuild_contacts();
        a.compute_forces();
        a
    }

    /// Finds the pairs again, keeping the state of pairs that persist.
    fn rebuild_contacts(&mut self) {
        let positions = self.positions();
        let cutoff = 2.0 * self.law.radius + self.skin;
        let pairs = find_pairs(&positions, &self.cell, cutoff);
        let old: HashMap<Pair, ContactState> = self
            .pairs
            .iter()
            .copied()
            .zip(self.contact_states())
            .collect();
        let states: Vec<ContactState> = pairs
            .iter()
            .map(|p| old.get(p).copied().unwrap_or_default())
            .collect();
        self.set_contacts(pairs, &states);
        self.disp_at_build = self.kin.iter().map(|k| k.disp).collect();
        self.rebuilds += 1;
    }

    /// Lays `pairs` with their `states` out in blocks and rebuilds the adjacency.
    fn set_contacts(&mut self, pairs: Vec<Pair>, states: &[ContactState]) {
        let nblocks = pairs.len().div_ceil(LANES);
        self.blocks = vec![ContactBlock::default(); nblocks];
        let rolling = self.law.rolling_stiffness > 0.0;
        self.moments = vec![[[0.0; LANES]; 3]; if rolling { nblocks } else { 0 }];
        self.forces = vec![[ContactForce::default(); LANES]; nblocks];
        for (c, (p, st)) in pairs.iter().zip(states).enumerate() {
            let (b, l) = (&mut self.blocks[c / LANES], c % LANES);
            b.i[l] = p.i;
            b.j[l] = p.j;
            for a in 0..3 {
                b.shear[a][l] = st.shear[a];
                b.normal[a][l] = st.normal[a];
            }
            if let Some(m) = self.moments.get_mut(c / LANES) {
                for (row, value) in m.iter_mut().zip(st.moment.iter()) {
                    row[l] = *value;
                }
            }
        }
        self.pairs = pairs;
        self.refresh_branches();
        self.build_adjacency();
    }

    /// Recomputes the reference branch vectors from the reference positions and the cell.
    fn refresh_branches(&mut self) {
        for (c, p) in self.pairs.iter().enumerate() {
            let img = self.cell.shift(p.shift);
            let br = self.x_ref[p.j as usize] + img - self.x_ref[p.i as usize];
            let (b, lane) = (&mut self.blocks[c / LANES], c % LANES);
            for a in 0..3 {
                b.branch[a][lane] = br[a];
            }
            b.length[lane] = dot(&br, &br).sqrt();
        }
    }

    fn build_adjacency(&mut self) {
        let n = self.x_ref.len();
        let mut as_i = vec![0u32; n];
        let mut count = vec![0u32; n + 1];
        for p in &self.pairs {
            as_i[p.i as usize] += 1;
            count[p.i as usize + 1] += 1;
            count[p.j as usize + 1] += 1;
        }
        for i in 0..n {
            count[i + 1] += count[i];
        }
        let mid: Vec<u32> = (0..n).map(|p| count[p] + as_i[p]).collect();
        let mut fill_i = count.clone();
        let mut fill_j = mid.clone();
        let mut adj = vec![0u32; 2 * self.pairs.len()];
        for (c, p) in self.pairs.iter().enumerate() {
            adj[fill_i[p.i as usize] as usize] = c as u32;
            fill_i[p.i as usize] += 1;
            adj[fill_j[p.j as usize] as usize] = c as u32;
            fill_j[p.j as usize] += 1;
        }
        self.adj_start = count;
        self.adj_mid = mid;
        self.adj = adj;
    }

    /// The state of every contact, in contact order.
    pub fn contact_states(&self) -> Vec<ContactState> {
        (0..self.pairs.len())
            .map(|c| {
                let (b, l) = (&self.blocks[c / LANES], c % LANES);
                let col = |m: &[[f64; LANES]; 3]| V3::new(m[0][l], m[1][l], m[2][l]);
                let u = self.overlap(c);
                ContactState {
                    shear: col(&b.shear),
                    moment: self.moments.get(c / LANES).map_or(V3::zeros(), col),
                    normal: col(&b.normal),
                    overlap: u,
                    normal_force: if u > 0.0 {
                        self.law.normal_force(u)
                    } else {
                        0.0
                    },
                }
            })
            .collect()
    }

    /// Force on `j` of contact `c`.
    fn contact_force(&self, c: usize) -> V3 {
        let f = self.forces[c / LANES][c % LANES].force;
        V3::new(f[0], f[1], f[2])
    }

    /// Reference branch vector of contact `c`, its length, and the relative displacement
    /// since the reference.
    fn branch_parts(&self, c: usize) -> (V3, f64, V3) {
        let p = self.pairs[c];
        let (b, l) = (&self.blocks[c / LANES], c % LANES);
        (
            V3::new(b.branch[0][l], b.branch[1][l], b.branch[2][l]),
            b.length[l],
            self.kin[p.j as usize].disp - self.kin[p.i as usize].disp,
        )
    }

    /// Current branch vector of contact `c`.
    fn branch(&self, c: usize) -> V3 {
        let (reference, _, d) = self.branch_parts(c);
        reference + d
    }

    /// Overlap of contact `c` (<= 0 when apart), m: the kernel's arithmetic, so with the
    /// displacements of the last evaluation it is the overlap that evaluation used.
    fn overlap(&self, c: usize) -> f64 {
        let (reference, length, d) = self.branch_parts(c);
        let l = reference + d;
        let stretch =
            2.0f64.mul_add(dot(&reference, &d), dot(&d, &d)) / (dot(&l, &l).sqrt() + length);
        (2.0 * self.law.radius - length) - stretch
    }

    /// Evaluates every contact with the current displacements and half-step velocities.
    fn compute_contacts(&mut self) {
        let law = self.law;
        let per_thread = chunk(self.blocks.len());
        let input = StepInput {
            kin: &self.kin,
            dt: self.dt,
        };
        let (blocks, forces) = (
            self.blocks.par_chunks_mut(per_thread),
            self.forces.par_chunks_mut(per_thread),
        );
        if self.moments.is_empty() {
            blocks
                .zip(forces)
                .for_each(|(b, o)| evaluate(&law, b, &mut [], o, &input));
        } else {
            blocks
                .zip(self.moments.par_chunks_mut(per_thread))
                .zip(forces)
                .for_each(|((b, m), o)| evaluate(&law, b, m, o, &input));
        }
    }

    /// Evaluates the contacts, then per sphere sums its contacts in adjacency order and, with
    /// `kick`, applies the second half kick (and local damping) in the same pass.
    fn compute_forces_and_kick(&mut self, kick: Option<Kick>) {
        self.compute_contacts();
        let per_thread = chunk(self.x_ref.len());
        let forces = self.forces.as_flattened();
        let moments = &self.moments;
        let rolling = !moments.is_empty();
        let adj = &self.adj;
        let start = &self.adj_start;
        let mid = &self.adj_mid;
        let kin = &self.kin;
        let role = &self.role;
        let inv_mass = &self.inv_mass;
        let inv_inertia = &self.inv_inertia;
        let damping = self.damping;
        self.force
            .par_iter_mut()
            .zip(self.torque.par_iter_mut())
            .zip(self.vel.par_iter_mut().zip(self.angvel.par_iter_mut()))
            .enumerate()
            .with_min_len(per_thread)
            .for_each(|(p, ((f, t), (v, w)))| {
                // Lane a of each register sums component a in adjacency order, exactly as
                // three scalar sums would (the fourth lane adds zeros).
                let mut fs = f64x4::splat(0.0);
                let mut ts = f64x4::splat(0.0);
                let (s, m, e) = (start[p] as usize, mid[p] as usize, start[p + 1] as usize);
                for &c in &adj[s..m] {
                    let o = &forces[c as usize];
                    fs -= f64x4::new(o.force);
                    ts += f64x4::new(o.torque);
                }
                for &c in &adj[m..e] {
                    let o = &forces[c as usize];
                    fs += f64x4::new(o.force);
                    ts += f64x4::new(o.torque);
                }
                let [fx, fy, fz, _] = fs.to_array();
                let [mut tx, mut ty, mut tz, _] = ts.to_array();
                if rolling {
                    let moment = |c: u32| {
                        let (m, l) = (&moments[c as usize / LANES], c as usize % LANES);
                        [m[0][l], m[1][l], m[2][l]]
                    };
                    for &c in &adj[s..m] {
                        let mo = moment(c);
                        tx -= mo[0];
                        ty -= mo[1];
                        tz -= mo[2];
                    }
                    for &c in &adj[m..e] {
                        let mo = moment(c);
                        tx += mo[0];
                        ty += mo[1];
                        tz += mo[2];
                    }
                }
                *f = V3::new(fx, fy, fz);
                *t = V3::new(tx, ty, tz);
                let Some(k) = kick else { return };
                match role[p] {
                    Role::Free => {
                        let vh = kin[p].vel;
                        let wh = kin[p].angvel;
                        if damping > 0.0 {
                            for a in 0..3 {
                                f[a] *= 1.0 - damping * (f[a] * vh[a]).signum();
                                t[a] *= 1.0 - damping * (t[a] * wh[a]).signum();
                            }
                        }
                        *v = vh + *f * (inv_mass[p] * k.half);
                        *w = wh + *t * (inv_inertia[p] * k.half);
                    }
                    Role::Actuator => {
                        let mut vv = V3::zeros();
                        vv[k.axis] = k.actuator_velocity;
                        *v = vv;
                        *w = V3::zeros();
                    }
                    Role::Fixed => {
                        *v = V3::zeros();
                        *w = V3::zeros();
                    }
                }
            });
    }

    fn compute_forces(&mut self) {
        self.compute_forces_and_kick(None);
    }

    /// One velocity Verlet step of `dt`: half kick, drift, forces, half kick. Rigid grips
    /// follow their prescribed motion; with damping on, each force and torque component is
    /// scaled by `1 - c sign(F_i v_i)` (YADE local damping, SPEC section 3).
    pub fn step(&mut self) {
        let dt = self.dt;
        let t0 = self.time;
        let t1 = t0 + dt;
        let drive = self.drive;
        let half = 0.5 * dt;
        let (ua0, ua1) = match drive {
            Some(d) => (d.displacement(t0), d.displacement(t1)),
            None => (0.0, 0.0),
        };
        let drive_axis = drive.map_or(2, |d| d.axis);

        // Half kick and drift.
        let per_thread = chunk(self.x_ref.len());
        let role = &self.role;
        let vel = &self.vel;
        let angvel = &self.angvel;
        let force = &self.force;
        let torque = &self.torque;
        let inv_mass = &self.inv_mass;
        let inv_inertia = &self.inv_inertia;
        let at_build = &self.disp_at_build;
        let origin = &self.drive_origin;
        let max_moved2 = self
            .kin
            .par_iter_mut()
            .enumerate()
            .with_min_len(per_thread)
            .map(|(p, k)| {
                match role[p] {
                    Role::Free => {
                        k.vel = vel[p] + force[p] * (inv_mass[p] * half);
                        k.angvel = angvel[p] + torque[p] * (inv_inertia[p] * half);
                        k.disp += k.vel * dt;
                    }
                    Role::Actuator => {
                        let mut v = V3::zeros();
                        v[drive_axis] = (ua1 - ua0) / dt;
                        k.vel = v;
                        k.angvel = V3::zeros();
                        let mut u = origin[p];
                        u[drive_axis] += ua1;
                        k.disp = u;
                    }
                    Role::Fixed => {
                        k.vel = V3::zeros();
                        k.angvel = V3::zeros();
                    }
                }
                (k.disp - at_build[p]).norm_squared()
            })
            .reduce(|| 0.0, f64::max);
        if 4.0 * max_moved2 > self.skin * self.skin {
            self.rebuild_contacts();
        }

        // Forces, then the second half kick (with local damping when on), in one pass.
        self.compute_forces_and_kick(Some(Kick {
            half,
            axis: drive_axis,
            actuator_velocity: drive.map_or(0.0, |d| d.velocity(t1)),
        }));
        self.time = t1;
    }

    /// Mean of component `axis` of the velocity over each particle layer, summed in sphere
    /// order (deterministic).
    pub fn layer_mean_velocity(&self, axis: usize, layers: usize, out: &mut [f64]) {
        let mut count = vec![0usize; layers];
        out.iter_mut().for_each(|o| *o = 0.0);
        for (p, v) in self.vel.iter().enumerate() {
            let l = self.layer[p] as usize;
            out[l] += v[axis];
            count[l] += 1;
        }
        for (o, c) in out.iter_mut().zip(count) {
            if c > 0 {
                *o /= c as f64;
            }
        }
    }

    /// Kinetic, rotational and Hertz elastic energy.
    pub fn energy(&self) -> Energy {
        let r2 = self.law.radius * self.law.radius;
        let mut kinetic = 0.0;
        let mut rotational = 0.0;
        for p in 0..self.vel.len() {
            let m = 1.0 / self.inv_mass[p];
            kinetic += 0.5 * m * self.vel[p].norm_squared();
            rotational += 0.5 * 0.4 * m * r2 * self.angvel[p].norm_squared();
        }
        let elastic = (0..self.pairs.len())
            .map(|c| self.overlap(c))
            .filter(|&u| u > 0.0)
            .map(|u| self.law.normal_energy(u))
            .sum();
        Energy {
            kinetic,
            rotational,
            elastic,
        }
    }

    /// Diagonal of the mean stress `sigma_aa = (1/V) sum_c F_a l_a` (compression positive), Pa.
    pub fn stress(&self) -> V3 {
        let mut s = V3::zeros();
        for c in 0..self.pairs.len() {
            s += self.contact_force(c).component_mul(&self.branch(c));
        }
        s / self.volume()
    }

    /// `dsigma_aa / d epsilon` for an isotropic strain, from the normal stiffnesses:
    /// `(1/V) sum_c k_n l^2 n_a^2`, Pa. The stress controller's gain.
    pub fn isotropic_modulus(&self) -> V3 {
        let mut s = V3::zeros();
        for c in 0..self.pairs.len() {
            let l = self.branch(c);
            let u = self.overlap(c);
            if u <= 0.0 {
                continue;
            }
            s += l.component_mul(&l) * self.law.normal_stiffness(u);
        }
        s / self.volume()
    }

    /// Mean net force on free spheres over mean contact force (YADE's unbalanced force).
    pub fn unbalanced_force(&self) -> f64 {
        let (mut net, mut n) = (0.0, 0usize);
        for (p, f) in self.force.iter().enumerate() {
            if self.role[p] == Role::Free {
                net += f.norm();
                n += 1;
            }
        }
        let (mut contact, mut m) = (0.0, 0usize);
        for c in 0..self.pairs.len() {
            let f = self.contact_force(c).norm();
            if f > 0.0 {
                contact += f;
                m += 1;
            }
        }
        if n == 0 || m == 0 {
            return 0.0;
        }
        (net / n as f64) / (contact / m as f64)
    }

    /// Cell volume, m^3.
    pub fn volume(&self) -> f64 {
        self.cell.volume()
    }

    /// Scales the cell and every position affinely by `factor` per axis (stress control), and
    /// re-evaluates the forces.
    pub fn scale_box(&mut self, factor: V3) {
        self.cell.scale(factor);
        for x in &mut self.x_ref {
            *x = x.component_mul(&factor);
        }
        for k in &mut self.kin {
            k.disp = k.disp.component_mul(&factor);
        }
        for d in &mut self.disp_at_build {
            *d = d.component_mul(&factor);
        }
        self.refresh_branches();
    }

    /// Turns local damping on (`c > 0`) or off.
    pub fn set_damping(&mut self, c: f64) {
        self.damping = c;
    }

    /// Sets the actuator motion and restarts the clock at 0.
    ///
    /// The actuator is displaced by the drive from where it is now. (Resetting it to the bare
    /// lattice site instead jumped it by its prepared displacement, ~1e-17 m, which launched
    /// a disturbance of ~2e-12 m/s along with every pulse, different on every cell.)
    pub fn set_drive(&mut self, drive: Option<Drive>) {
        self.drive = drive;
        self.time = 0.0;
        self.drive_origin = self.kin.iter().map(|k| k.disp).collect();
    }

    /// Recomputes forces after a change of state made outside `step`.
    pub fn refresh_forces(&mut self) {
        self.compute_forces();
    }

    /// Drops every contact whose periodic image along cell vector `axis` is not the cell
    /// itself and stops treating `axis` as periodic (SPEC section 3, step 2).
    pub fn open_axis(&mut self, axis: usize) {
        self.cell.periodic[axis] = false;
        let (pairs, states): (Vec<Pair>, Vec<ContactState>) = self
            .pairs
            .iter()
            .copied()
            .zip(self.contact_states())
            .filter(|(p, _)| p.shift[axis] == 0)
            .unzip();
        self.set_contacts(pairs, &states);
    }

    /// Current sphere centres, m.
    pub fn positions(&self) -> Vec<V3> {
        self.x_ref
            .iter()
            .zip(&self.kin)
            .map(|(x, k)| x + k.disp)
            .collect()
    }

    /// Mutable velocities (for perturbations in tests and checks).
    pub fn velocities_mut(&mut self) -> &mut [V3] {
        &mut self.vel
    }

    /// Full-step velocities at the current time.
    pub fn velocities(&self) -> &[V3] {
        &self.vel
    }

    /// Full-step angular velocities.
    pub fn angular_velocities(&self) -> &[V3] {
        &self.angvel
    }

    /// The contact pairs, in contact order (see [`Assembly::contact_states`]).
    pub fn contacts(&self) -> &[Pair] {
        &self.pairs
    }

    /// The contact law.
    pub fn law(&self) -> &HertzMindlin {
        &self.law
    }

    /// The periodic cell.
    pub fn cell(&self) -> &PeriodicCell {
        &self.cell
    }

    /// The time step, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Sets the time step.
    pub fn set_dt(&mut self, dt: f64) {
        self.dt = dt;
    }

    /// Simulated time since the drive was set, s.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Number of spheres.
    pub fn len(&self) -> usize {
        self.x_ref.len()
    }

    /// True without spheres.
    pub fn is_empty(&self) -> bool {
        self.x_ref.is_empty()
    }

    /// How often the contact list was built (1 after construction).
    pub fn rebuilds(&self) -> usize {
        self.rebuilds
    }

    /// Sets masses (and moments of inertia `(2/5) M R^2`) per sphere, kg.
    pub fn set_masses(&mut self, masses: &[f64]) {
        let r2 = self.law.radius * self.law.radius;
        self.inv_mass = masses.iter().map(|m| 1.0 / m).collect();
        self.inv_inertia = masses.iter().map(|m| 1.0 / (0.4 * m * r2)).collect();
    }

    /// Sets the pulse-time role of every sphere.
    pub fn set_roles(&mut self, role: Vec<Role>) {
        self.role = role;
    }

    /// Particle layer of every sphere.
    pub fn layers(&self) -> &[u32] {
        &self.layer
    }
}

impl Assembly {
    /// The same spheres repeated on a wider cell, at rest: every sphere once per offset (in
    /// sphere order, then offset order), with its mass, role and layer; contacts found anew.
    /// `cell` must be a supercell of this one with `offsets` its copies of it.
    pub fn tiled(&self, offsets: &[V3], cell: PeriodicCell) -> Assembly {
        let source: Vec<usize> = (0..self.len())
            .flat_map(|p| std::iter::repeat_n(p, offsets.len()))
            .collect();
        let positions: Vec<V3> = self
            .positions()
            .iter()
            .flat_map(|x| offsets.iter().map(move |o| x + o))
            .collect();
        let masses: Vec<f64> = source.iter().map(|&p| 1.0 / self.inv_mass[p]).collect();
        let mut asm = Assembly::new(
            self.law,
            positions,
            cell,
            &masses,
            source.iter().map(|&p| self.role[p]).collect(),
            source.iter().map(|&p| self.layer[p]).collect(),
            self.dt,
        );
        asm.set_damping(self.damping);
        asm
    }

    /// Brings every sphere to rest (velocities and half-step velocities zero) and
    /// re-evaluates the forces.
    pub fn stop(&mut self) {
        for v in self.vel.iter_mut().chain(self.angvel.iter_mut()) {
            *v = V3::zeros();
        }
        for k in &mut self.kin {
            k.vel = V3::zeros();
            k.angvel = V3::zeros();
        }
        self.compute_forces();
    }

    /// Inverse masses and inverse moments of inertia per sphere.
    pub fn inverse_inertia(&self) -> (&[f64], &[f64]) {
        (&self.inv_mass, &self.inv_inertia)
    }

    /// Pulse-time role of every sphere.
    pub fn roles(&self) -> &[Role] {
        &self.role
    }
}
