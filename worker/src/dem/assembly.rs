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

use super::column::Role;
use super::contact::{ContactOutput, ContactState, HertzMindlin, Kinematics};
use super::neighbours::{find_pairs, Pair};

type V3 = Vector3<f64>;

/// Rayon work items smaller than this are not split further: a step is ~100 us, and a split
/// costs ~1 us, so a few large chunks per thread are enough.
const MIN_CHUNK: usize = 256;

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

    /// Displacement at `t` (half-open: on at 0, off at `T_p`).
    pub fn displacement(&self, t: f64) -> f64 {
        if (0.0..self.period()).contains(&t) {
            self.amplitude * (self.omega * t).sin()
        } else {
            0.0
        }
    }

    /// Velocity at `t` (half-open like the displacement).
    pub fn velocity(&self, t: f64) -> f64 {
        if (0.0..self.period()).contains(&t) {
            self.amplitude * self.omega * (self.omega * t).cos()
        } else {
            0.0
        }
    }
}

/// Spheres, contacts and the box: everything a step needs.
#[derive(Debug, Clone)]
pub struct Assembly {
    law: HertzMindlin,
    box_size: V3,
    periodic: [bool; 3],
    skin: f64,
    dt: f64,
    damping: f64,
    time: f64,
    drive: Option<Drive>,

    x_ref: Vec<V3>,
    disp: Vec<V3>,
    vel: Vec<V3>,
    angvel: Vec<V3>,
    vel_half: Vec<V3>,
    angvel_half: Vec<V3>,
    force: Vec<V3>,
    torque: Vec<V3>,
    inv_mass: Vec<f64>,
    inv_inertia: Vec<f64>,
    role: Vec<Role>,
    layer: Vec<u32>,

    pairs: Vec<Pair>,
    branch_ref: Vec<V3>,
    state: Vec<ContactState>,
    out: Vec<ContactOutput>,
    /// Adjacency in CSR form: `adj[adj_start[p]..adj_start[p+1]]` are `contact << 1 | is_j`.
    adj_start: Vec<u32>,
    adj: Vec<u32>,
    disp_at_build: Vec<V3>,
    rebuilds: usize,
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
        box_size: V3,
        periodic: [bool; 3],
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
            box_size,
            periodic,
            // Spheres may move 0.05 R before the list is rebuilt; in a lattice the next shell
            // is at 2.83 R, so the list holds exactly the touching pairs.
            skin: 0.1 * r,
            dt,
            damping: 0.0,
            time: 0.0,
            drive: None,
            x_ref: positions,
            disp: vec![V3::zeros(); n],
            vel: vec![V3::zeros(); n],
            angvel: vec![V3::zeros(); n],
            vel_half: vec![V3::zeros(); n],
            angvel_half: vec![V3::zeros(); n],
            force: vec![V3::zeros(); n],
            torque: vec![V3::zeros(); n],
            inv_mass,
            inv_inertia,
            role,
            layer,
            pairs: Vec::new(),
            branch_ref: Vec::new(),
            state: Vec::new(),
            out: Vec::new(),
            adj_start: Vec::new(),
            adj: Vec::new(),
            disp_at_build: vec![V3::zeros(); n],
            rebuilds: 0,
        };
        a.rebuild_contacts();
        a.compute_forces();
        a
    }

    /// Finds the pairs again, keeping the state of pairs that persist.
    fn rebuild_contacts(&mut self) {
        let positions: Vec<V3> = self
            .x_ref
            .iter()
            .zip(&self.disp)
            .map(|(x, d)| x + d)
            .collect();
        let cutoff = 2.0 * self.law.radius + self.skin;
        let pairs = find_pairs(&positions, self.box_size, self.periodic, cutoff);
        let old: HashMap<Pair, ContactState> = self
            .pairs
            .iter()
            .copied()
            .zip(self.state.iter().copied())
            .collect();
        self.state = pairs
            .iter()
            .map(|p| old.get(p).copied().unwrap_or_default())
            .collect();
        self.pairs = pairs;
        self.refresh_branches();
        self.out = vec![ContactOutput::default(); self.pairs.len()];
        self.build_adjacency();
        self.disp_at_build.clone_from(&self.disp);
        self.rebuilds += 1;
    }

    fn refresh_branches(&mut self) {
        let l = self.box_size;
        self.branch_ref = self
            .pairs
            .iter()
            .map(|p| {
                let img = V3::new(
                    p.image[0] as f64 * l.x,
                    p.image[1] as f64 * l.y,
                    p.image[2] as f64 * l.z,
                );
                self.x_ref[p.j as usize] + img - self.x_ref[p.i as usize]
            })
            .collect();
    }

    fn build_adjacency(&mut self) {
        let n = self.x_ref.len();
        let mut count = vec![0u32; n + 1];
        for p in &self.pairs {
            count[p.i as usize + 1] += 1;
            count[p.j as usize + 1] += 1;
        }
        for i in 0..n {
            count[i + 1] += count[i];
        }
        let mut fill = count.clone();
        let mut adj = vec![0u32; 2 * self.pairs.len()];
        for (c, p) in self.pairs.iter().enumerate() {
            let c = c as u32;
            adj[fill[p.i as usize] as usize] = c << 1;
            fill[p.i as usize] += 1;
            adj[fill[p.j as usize] as usize] = (c << 1) | 1;
            fill[p.j as usize] += 1;
        }
        self.adj_start = count;
        self.adj = adj;
    }

    /// Evaluates every contact with the current displacements and half-step velocities, then
    /// sums forces and torques per sphere.
    fn compute_forces(&mut self) {
        let law = self.law;
        let dt = self.dt;
        let disp = &self.disp;
        let vh = &self.vel_half;
        let wh = &self.angvel_half;
        let pairs = &self.pairs;
        let branch_ref = &self.branch_ref;
        self.state
            .par_iter_mut()
            .zip(self.out.par_iter_mut())
            .enumerate()
            .with_min_len(MIN_CHUNK)
            .for_each(|(c, (s, o))| {
                let p = pairs[c];
                let (i, j) = (p.i as usize, p.j as usize);
                let k = Kinematics {
                    branch: branch_ref[c] + (disp[j] - disp[i]),
                    dv: vh[j] - vh[i],
                    wi: wh[i],
                    wj: wh[j],
                };
                *o = law.interact(s, &k, dt);
            });
        let out = &self.out;
        let state = &self.state;
        let adj = &self.adj;
        let start = &self.adj_start;
        let rolling = law.rolling_stiffness > 0.0;
        self.force
            .par_iter_mut()
            .zip(self.torque.par_iter_mut())
            .enumerate()
            .with_min_len(MIN_CHUNK)
            .for_each(|(p, (f, t))| {
                let mut fsum = V3::zeros();
                let mut tsum = V3::zeros();
                for &e in &adj[start[p] as usize..start[p + 1] as usize] {
                    let c = (e >> 1) as usize;
                    let o = &out[c];
                    tsum += o.torque;
                    if e & 1 == 1 {
                        fsum += o.force_j;
                        if rolling {
                            tsum += state[c].moment;
                        }
                    } else {
                        fsum -= o.force_j;
                        if rolling {
                            tsum -= state[c].moment;
                        }
                    }
                }
                *f = fsum;
                *t = tsum;
            });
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
        let max_moved2 = self
            .disp
            .par_iter_mut()
            .zip(self.vel_half.par_iter_mut())
            .zip(self.angvel_half.par_iter_mut())
            .enumerate()
            .with_min_len(MIN_CHUNK)
            .map(|(p, ((d, vh), wh))| {
                match self.role[p] {
                    Role::Free => {
                        *vh = self.vel[p] + self.force[p] * (self.inv_mass[p] * half);
                        *wh = self.angvel[p] + self.torque[p] * (self.inv_inertia[p] * half);
                        *d += *vh * dt;
                    }
                    Role::Actuator => {
                        let mut v = V3::zeros();
                        v[drive_axis] = (ua1 - ua0) / dt;
                        *vh = v;
                        *wh = V3::zeros();
                        let mut u = V3::zeros();
                        u[drive_axis] = ua1;
                        *d = u;
                    }
                    Role::Fixed => {
                        *vh = V3::zeros();
                        *wh = V3::zeros();
                    }
                }
                (*d - self.disp_at_build[p]).norm_squared()
            })
            .reduce(|| 0.0, f64::max);
        if 4.0 * max_moved2 > self.skin * self.skin {
            self.rebuild_contacts();
        }

        self.compute_forces();

        // Second half kick (with local damping when on).
        let damping = self.damping;
        let va1 = drive.map_or(0.0, |d| d.velocity(t1));
        self.vel
            .par_iter_mut()
            .zip(self.angvel.par_iter_mut())
            .zip(self.force.par_iter_mut().zip(self.torque.par_iter_mut()))
            .enumerate()
            .with_min_len(MIN_CHUNK)
            .for_each(|(p, ((v, w), (f, t)))| match self.role[p] {
                Role::Free => {
                    let vh = self.vel_half[p];
                    let wh = self.angvel_half[p];
                    if damping > 0.0 {
                        for a in 0..3 {
                            f[a] *= 1.0 - damping * (f[a] * vh[a]).signum();
                            t[a] *= 1.0 - damping * (t[a] * wh[a]).signum();
                        }
                    }
                    *v = vh + *f * (self.inv_mass[p] * half);
                    *w = wh + *t * (self.inv_inertia[p] * half);
                }
                Role::Actuator => {
                    let mut vv = V3::zeros();
                    vv[drive_axis] = va1;
                    *v = vv;
                    *w = V3::zeros();
                }
                Role::Fixed => {
                    *v = V3::zeros();
                    *w = V3::zeros();
                }
            });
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
        let elastic = self
            .state
            .iter()
            .filter(|s| s.overlap > 0.0)
            .map(|s| self.law.normal_energy(s.overlap))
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
        for (c, p) in self.pairs.iter().enumerate() {
            let l = self.branch_ref[c] + (self.disp[p.j as usize] - self.disp[p.i as usize]);
            s += self.out[c].force_j.component_mul(&l);
        }
        s / self.volume()
    }

    /// `dsigma_aa / d epsilon` for an isotropic strain, from the normal stiffnesses:
    /// `(1/V) sum_c k_n l^2 n_a^2`, Pa. The stress controller's gain.
    pub fn isotropic_modulus(&self) -> V3 {
        let mut s = V3::zeros();
        for (c, p) in self.pairs.iter().enumerate() {
            let st = &self.state[c];
            if st.overlap <= 0.0 {
                continue;
            }
            let l = self.branch_ref[c] + (self.disp[p.j as usize] - self.disp[p.i as usize]);
            let kn = self.law.normal_stiffness(st.overlap);
            s += l.component_mul(&l) * kn;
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
        for o in &self.out {
            let f = o.force_j.norm();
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

    /// Box volume, m^3.
    pub fn volume(&self) -> f64 {
        self.box_size.x * self.box_size.y * self.box_size.z
    }

    /// Scales the box and every position affinely by `factor` per axis (stress control), and
    /// re-evaluates the forces.
    pub fn scale_box(&mut self, factor: V3) {
        self.box_size = self.box_size.component_mul(&factor);
        for x in &mut self.x_ref {
            *x = x.component_mul(&factor);
        }
        for d in &mut self.disp {
            *d = d.component_mul(&factor);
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
    pub fn set_drive(&mut self, drive: Option<Drive>) {
        self.drive = drive;
        self.time = 0.0;
    }

    /// Recomputes forces after a change of state made outside `step`.
    pub fn refresh_forces(&mut self) {
        self.compute_forces();
    }

    /// Drops every contact whose periodic image along `axis` is not the box itself and stops
    /// treating `axis` as periodic (SPEC section 3, step 2).
    pub fn open_axis(&mut self, axis: usize) {
        self.periodic[axis] = false;
        let keep: Vec<bool> = self.pairs.iter().map(|p| p.image[axis] == 0).collect();
        let mut k = keep.iter();
        self.pairs.retain(|_| *k.next().unwrap_or(&false));
        let mut k = keep.iter();
        self.state.retain(|_| *k.next().unwrap_or(&false));
        self.refresh_branches();
        self.out = vec![ContactOutput::default(); self.pairs.len()];
        self.build_adjacency();
    }

    /// Current sphere centres, m.
    pub fn positions(&self) -> Vec<V3> {
        self.x_ref
            .iter()
            .zip(&self.disp)
            .map(|(x, d)| x + d)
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

    /// The contact list and its states, in the same order.
    pub fn contacts(&self) -> (&[Pair], &[ContactState]) {
        (&self.pairs, &self.state)
    }

    /// The contact law.
    pub fn law(&self) -> &HertzMindlin {
        &self.law
    }

    /// Box edge lengths.
    pub fn box_size(&self) -> V3 {
        self.box_size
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
    /// Brings every sphere to rest (velocities and half-step velocities zero) and
    /// re-evaluates the forces.
    pub fn stop(&mut self) {
        for v in self
            .vel
            .iter_mut()
            .chain(self.angvel.iter_mut())
            .chain(self.vel_half.iter_mut())
            .chain(self.angvel_half.iter_mut())
        {
            *v = V3::zeros();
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
