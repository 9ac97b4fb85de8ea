//! The discrete adjoint of the pulse (SPEC section 6, "Gradient"): `dL / dd_i` of every band
//! for every crystal layer from one reverse pass through the same velocity Verlet steps.
//!
//! # What is differentiated
//!
//! The densities enter the pulse only through each sphere's inverse mass and inverse moment
//! of inertia (the equilibrium and the time step do not depend on them, SPEC sections 2-3).
//! One step of [`Assembly::step`] is, for a free sphere `p` (`a_p = half / m_p`,
//! `b_p = half / I_p`):
//!
//! ```text
//! vh = v + a F          wh = w + b T          (first half kick)
//! d' = d + dt vh                              (drift)
//! F', T', contact state' = contacts(d', vh, wh, contact state)   (kernel.rs, SPEC 2)
//! v' = vh + a F'        w' = wh + b T'        (second half kick)
//! ```
//!
//! and the recording reads layer means of `v'` every `steps_per_sample` steps. The reverse
//! pass runs these statements backwards with their transposed Jacobians (the adjoint
//! variables `lam_*`), from seeds `dL / dv[k][l]` that the spectrum's own adjoint gives
//! (`spectrum::gradient`), and accumulates `dL / da_p` and `dL / db_p`; then
//! `dL / dd_i = - sum_p (a_p dL/da_p + b_p dL/db_p) / d_i` over the spheres of crystal layer
//! `i`, since `a_p` and `b_p` are proportional to `1 / d_i`.
//!
//! The contact's transposed Jacobian ([`contact_vjp`]) recomputes the kernel's intermediates
//! from the stored step inputs (displacements, half-step velocities and spins, the stored
//! shear, normal and rolling moment) and differentiates every statement of
//! `HertzMindlin::interact_block`: the overlap and normal, the Hertz force, the frame
//! rotation of the stored shear (`n_prev x n` plus the twist), the incremental shear from the
//! contact-point velocity, the Coulomb cap, the torque arm, and the rolling moment with its
//! cap. It is the derivative of the real-arithmetic function the forward code rounds, along
//! the trajectory the forward code computed (the overlap is differentiated as `2R - |l|`,
//! which the kernel's cancellation-free formula equals in exact arithmetic).
//!
//! Where the function is not differentiable the answer says so ([`Gradient::smooth`] false):
//! a shear or rolling moment at its cap (the gradient is that of the capped branch) or a
//! contact that opens or closes during the pulse (that of the branch taken).
//!
//! # Memory: checkpoints
//!
//! The forward run keeps a [`Snapshot`] of the assembly's changing state before every
//! `segment`-th step (`segment ~ sqrt(steps)`). The reverse pass restores the last
//! checkpoint, re-runs its segment keeping every step's state, walks the segment backwards,
//! and goes on with the previous one: memory `~ 2 sqrt(steps)` states instead of `steps`,
//! for one more forward run. The re-run is the forward code itself, so its states are the
//! forward states bit for bit.
//!
//! # Determinism
//!
//! As the forward step: each contact's reverse writes only its own outputs, and each sphere
//! sums its contacts' in adjacency order, so the bits do not depend on the thread count.

use std::sync::atomic::{AtomicBool, Ordering};

use nalgebra::Vector3;
use rayon::prelude::*;

use super::assembly::{chunk, Assembly};
use super::column::{Column, Role};
use super::contact::HertzMindlin;
use super::kernel::{Kin, MomentBlock, LANES};
use super::pulse::{pulse_assembly, run, Plan};
use super::prepare::PreparedColumn;
use super::recording::Recording;
use crate::cancel::{Cancel, CHECK_EVERY};
use crate::error::{Error, Result};
use crate::experiment::{Experiment, Region};

type V3 = Vector3<f64>;
type Rows = [[f64; LANES]; 3];

/// `dL_b / dd_i` for every band `b` and crystal layer `i`, and whether the computation was
/// differentiable along the way.
#[derive(Debug, Clone, PartialEq)]
pub struct Gradient {
    /// One row per band (in the order of the seeds), one entry per crystal layer.
    pub band_gradient: Vec<Vec<f64>>,
    /// False when a contact reached its tangential or rolling cap, or opened or closed,
    /// during the pulse (SPEC section 6); the gradient is then that of the branch taken.
    pub smooth: bool,
}

/// The changing state of an [`Assembly`] between two steps: what a step reads and writes.
#[derive(Debug, Clone, Default)]
pub(super) struct Snapshot {
    time: f64,
    kin: Vec<Kin>,
    vel: Vec<V3>,
    angvel: Vec<V3>,
    force: Vec<V3>,
    torque: Vec<V3>,
    shear: Vec<Rows>,
    normal: Vec<Rows>,
    moments: Vec<MomentBlock>,
}

impl Snapshot {
    /// Copies `asm`'s changing state into `self`, reusing its buffers.
    fn take(&mut self, asm: &Assembly) {
        self.time = asm.time;
        copy(&mut self.kin, &asm.kin);
        copy(&mut self.vel, &asm.vel);
        copy(&mut self.angvel, &asm.angvel);
        copy(&mut self.force, &asm.force);
        copy(&mut self.torque, &asm.torque);
        self.shear.clear();
        self.shear.extend(asm.blocks.iter().map(|b| b.shear));
        self.normal.clear();
        self.normal.extend(asm.blocks.iter().map(|b| b.normal));
        copy(&mut self.moments, &asm.moments);
    }

    /// Puts the state back into `asm` (the assembly it was taken from, or its clone).
    fn restore(&self, asm: &mut Assembly) {
        asm.time = self.time;
        asm.kin.copy_from_slice(&self.kin);
        asm.vel.copy_from_slice(&self.vel);
        asm.angvel.copy_from_slice(&self.angvel);
        asm.force.copy_from_slice(&self.force);
        asm.torque.copy_from_slice(&self.torque);
        for ((b, s), n) in asm.blocks.iter_mut().zip(&self.shear).zip(&self.normal) {
            b.shear = *s;
            b.normal = *n;
        }
        asm.moments.copy_from_slice(&self.moments);
    }

    /// Bytes held.
    fn bytes(&self) -> usize {
        let spheres = self.kin.len() * std::mem::size_of::<Kin>() + self.vel.len() * 4 * 24;
        let contacts = (self.shear.len() + self.normal.len() + self.moments.len()) * 96;
        spheres + contacts
    }
}

fn copy<T: Copy>(dst: &mut Vec<T>, src: &[T]) {
    dst.clear();
    dst.extend_from_slice(src);
}

/// Steps between checkpoints for a pulse of `steps` steps: `ceil(sqrt(steps))`, which keeps
/// the checkpoints and one segment's states about equal in number.
pub fn segment_length(steps: usize) -> usize {
    ((steps as f64).sqrt().ceil() as usize).max(1)
}

/// A forward pulse run kept for its reverse pass.
pub struct Tape {
    asm: Assembly,
    checkpoints: Vec<Snapshot>,
    segment: usize,
    steps: usize,
    steps_per_sample: usize,
    samples: usize,
    axis: usize,
    /// Crystal layer of every sphere (None outside the crystal).
    crystal: Vec<Option<usize>>,
    densities: Vec<f64>,
    /// Spheres of every particle layer (the recording's divisor).
    layer_count: Vec<usize>,
}

/// [`super::simulate_cancellable`] that also keeps what the reverse pass needs: the same
/// recording, bit for bit, and a [`Tape`].
pub fn simulate_taped(
    prepared: &PreparedColumn,
    exp: &Experiment,
    plan: &Plan,
    densities: &[f64],
    cancel: &Cancel,
) -> Result<(Recording, Tape)> {
    let mut asm = pulse_assembly(prepared, exp, plan, densities)?;
    if asm.damping != 0.0 {
        return Err(Error::Simulation(
            "gradient: the pulse must run undamped".into(),
        ));
    }
    let segment = segment_length(plan.steps);
    let rebuilds = asm.rebuilds;
    let mut checkpoints: Vec<Snapshot> = Vec::with_capacity(plan.steps.div_ceil(segment));
    let layers = exp.column.particle_layers();
    let velocity = super::team::run_hot(|| {
        run(&mut asm, exp, plan, cancel, |g, a| {
            if g % segment == 0 {
                let mut s = Snapshot::default();
                s.take(a);
                checkpoints.push(s);
            }
        })
    })?;
    if asm.rebuilds != rebuilds {
        return Err(Error::Simulation(format!(
            "gradient: the contact list was rebuilt during the pulse ({} times); the reverse \
             pass needs the same contacts throughout",
            asm.rebuilds - rebuilds
        )));
    }
    let crystal = asm
        .layer
        .iter()
        .map(|&l| match exp.column.region(Column::cell_layer(l)) {
            Region::Crystal(i) => Some(i),
            _ => None,
        })
        .collect();
    let mut layer_count = vec![0usize; layers];
    for &l in &asm.layer {
        layer_count[l as usize] += 1;
    }
    let tape = Tape {
        asm,
        checkpoints,
        segment,
        steps: plan.steps,
        steps_per_sample: plan.steps_per_sample,
        samples: plan.samples,
        axis: exp.wave.axis(),
        crystal,
        densities: densities.to_vec(),
        layer_count,
    };
    Ok((Recording::of_plan(plan, layers, velocity), tape))
}

/// The adjoint variables of one band: the bars of every sphere's state and of every
/// contact's stored state, and the accumulated `dL/da_p`, `dL/db_p`.
struct Adjoint {
    d: Vec<V3>,
    v: Vec<V3>,
    w: Vec<V3>,
    f: Vec<V3>,
    t: Vec<V3>,
    /// Bars of the stored shear, normal and rolling moment of every contact.
    state: Vec<[V3; 3]>,
    ga: Vec<f64>,
    gb: Vec<f64>,
}

impl Adjoint {
    fn new(spheres: usize, contacts: usize) -> Adjoint {
        let z = vec![V3::zeros(); spheres];
        Adjoint {
            d: z.clone(),
            v: z.clone(),
            w: z.clone(),
            f: z.clone(),
            t: z,
            state: vec![[V3::zeros(); 3]; contacts],
            ga: vec![0.0; spheres],
            gb: vec![0.0; spheres],
        }
    }
}

/// What one contact's reverse hands to its two spheres: bars of `d = d_j - d_i`,
/// `dv = vh_j - vh_i`, `ws = wh_i + wh_j` and `wr = wh_j - wh_i`.
#[derive(Debug, Clone, Copy, Default)]
struct ContactBar {
    d: V3,
    dv: V3,
    ws: V3,
    wr: V3,
}

/// Bytes the reverse pass holds for a pulse of `steps` steps on `spheres` spheres and
/// `contacts` contacts with `bands` bands (checkpoints, one segment of states, the adjoint
/// variables): what [`crate::cost`] charges for a gradient.
pub fn memory_bytes(spheres: usize, contacts: usize, steps: usize, bands: usize) -> f64 {
    let segment = segment_length(steps) as f64;
    let checkpoints = (steps as f64 / segment).ceil();
    let state = spheres as f64 * 21.0 * 8.0 + contacts as f64 * 9.0 * 8.0;
    let adjoint = bands as f64 * (spheres as f64 * 17.0 * 8.0 + contacts as f64 * 9.0 * 8.0)
        + contacts as f64 * 12.0 * 8.0;
    (checkpoints + segment) * state + adjoint
}

impl Tape {
    /// Bytes the tape holds now (its checkpoints).
    pub fn bytes(&self) -> usize {
        self.checkpoints.iter().map(Snapshot::bytes).sum()
    }

    /// The reverse pass: `seeds[b]` is `dL_b / dv[k][l]`, row-major `[layer][sample]` like
    /// the recording; returns `dL_b / dd_i` for every band and crystal layer.
    pub fn backward(&mut self, seeds: &[Vec<f64>], cancel: &Cancel) -> Result<Gradient> {
        let n = self.asm.len();
        let layers = self.layer_count.len();
        for (b, s) in seeds.iter().enumerate() {
            if s.len() != layers * self.samples {
                return Err(Error::Simulation(format!(
                    "gradient: seed {b} has {} values, the recording {} x {}",
                    s.len(),
                    layers,
                    self.samples
                )));
            }
        }
        let contacts = self.asm.pairs.len();
        let mut adjoints: Vec<Adjoint> = seeds.iter().map(|_| Adjoint::new(n, contacts)).collect();
        let mut bars = vec![ContactBar::default(); contacts];
        let smooth = AtomicBool::new(true);
        let mut states: Vec<Snapshot> = Vec::with_capacity(self.segment + 1);
        let segments = self.checkpoints.len();
        let this = &mut *self;
        super::team::run_hot(|| -> Result<()> {
            for seg in (0..segments).rev() {
                let first = seg * this.segment;
                let last = (first + this.segment).min(this.steps);
                // Re-run the segment, keeping the state before every step and after the last.
                this.checkpoints[seg].restore(&mut this.asm);
                states.resize_with(last - first + 1, Snapshot::default);
                for (i, g) in (first..last).enumerate() {
                    if (g - first) % CHECK_EVERY == 0 {
                        cancel.check(|| {
                            format!("gradient stopped re-running step {g} of {}", this.steps)
                        })?;
                    }
                    states[i].take(&this.asm);
                    this.asm.step();
                }
                states[last - first].take(&this.asm);
                for g in (first..last).rev() {
                    if (g - first) % CHECK_EVERY == 0 {
                        cancel.check(|| {
                            format!("gradient stopped at step {g} of {} going back", this.steps)
                        })?;
                    }
                    let (pre, post) = (&states[g - first], &states[g - first + 1]);
                    for (b, adj) in adjoints.iter_mut().enumerate() {
                        this.reverse_step(g, pre, post, &seeds[b], adj, &mut bars, &smooth, b == 0);
                    }
                }
            }
            Ok(())
        })?;
        let rows = adjoints.iter().map(|adj| self.layer_gradient(adj)).collect();
        Ok(Gradient {
            band_gradient: rows,
            smooth: smooth.load(Ordering::Relaxed),
        })
    }

    /// `dL / dd_i` from the accumulated `dL/da_p`, `dL/db_p` (summed in sphere order).
    fn layer_gradient(&self, adj: &Adjoint) -> Vec<f64> {
        let half = 0.5 * self.asm.dt;
        let mut g = vec![0.0; self.densities.len()];
        for p in 0..self.asm.len() {
            if let (Some(i), Role::Free) = (self.crystal[p], self.asm.role[p]) {
                let a = self.asm.inv_mass[p] * half;
                let b = self.asm.inv_inertia[p] * half;
                g[i] -= (a * adj.ga[p] + b * adj.gb[p]) / self.densities[i];
            }
        }
        g
    }

    /// Runs step `g` (0-based; `pre` the state before it, `post` after it) backwards for one
    /// band's adjoint.
    #[allow(clippy::too_many_arguments)]
    fn reverse_step(
        &self,
        g: usize,
        pre: &Snapshot,
        post: &Snapshot,
        seed: &[f64],
        adj: &mut Adjoint,
        bars: &mut [ContactBar],
        smooth: &AtomicBool,
        check_smooth: bool,
    ) {
        let asm = &self.asm;
        let half = 0.5 * asm.dt;
        let dt = asm.dt;
        let n = asm.len();
        let per_sphere = chunk(n);
        // The recording read the layer means of v' after this step.
        let done = g + 1;
        if done % self.steps_per_sample == 0 {
            let l = done / self.steps_per_sample;
            for p in 0..n {
                let k = asm.layer[p] as usize;
                adj.v[p][self.axis] += seed[k * self.samples + l] / self.layer_count[k] as f64;
            }
        }
        // Second half kick: v' = vh + a F', w' = wh + b T'. Afterwards adj.v and adj.w hold
        // the bars of vh and wh, adj.f and adj.t those of F' and T'.
        {
            let role = &asm.role;
            let inv_mass = &asm.inv_mass;
            let inv_inertia = &asm.inv_inertia;
            adj.v
                .par_iter_mut()
                .zip(adj.w.par_iter_mut())
                .zip(adj.f.par_iter_mut().zip(adj.t.par_iter_mut()))
                .zip(adj.ga.par_iter_mut().zip(adj.gb.par_iter_mut()))
                .enumerate()
                .with_min_len(per_sphere)
                .for_each(|(p, (((lv, lw), (lf, lt)), (ga, gb)))| {
                    if role[p] == Role::Free {
                        let a = inv_mass[p] * half;
                        let b = inv_inertia[p] * half;
                        *lf += *lv * a;
                        *ga += post.force[p].dot(lv);
                        *lt += *lw * b;
                        *gb += post.torque[p].dot(lw);
                    } else {
                        *lv = V3::zeros();
                        *lw = V3::zeros();
                        *lf = V3::zeros();
                        *lt = V3::zeros();
                    }
                });
        }
        // The contacts.
        {
            let law = asm.law;
            let blocks = &asm.blocks;
            let moments = &pre.moments;
            let rolling = !moments.is_empty();
            let (lf, lt) = (&adj.f, &adj.t);
            let per_contact = chunk(bars.len());
            bars.par_iter_mut()
                .zip(adj.state.par_iter_mut())
                .enumerate()
                .with_min_len(per_contact)
                .for_each(|(c, (bar, st))| {
                    let (blk, l) = (&blocks[c / LANES], c % LANES);
                    let col = |m: &Rows| V3::new(m[0][l], m[1][l], m[2][l]);
                    let (i, j) = (blk.i[l] as usize, blk.j[l] as usize);
                    let input = ContactInput {
                        branch: col(&blk.branch),
                        length: blk.length[l],
                        ki: &post.kin[i],
                        kj: &post.kin[j],
                        shear: col(&pre.shear[c / LANES]),
                        normal: col(&pre.normal[c / LANES]),
                        moment: rolling.then(|| col(&moments[c / LANES])),
                        dt,
                    };
                    let out = OutputBar {
                        force: lf[j] - lf[i],
                        torque: lt[i] + lt[j],
                        moment: st[2] + (lt[j] - lt[i]),
                        shear: st[0],
                        normal: st[1],
                    };
                    let (b, pre_bar, ok) = contact_vjp(&law, &input, &out);
                    *bar = b;
                    *st = pre_bar;
                    if check_smooth && !ok {
                        smooth.store(false, Ordering::Relaxed);
                    }
                });
        }
        // Gather per sphere, then the drift and the first half kick.
        {
            let role = &asm.role;
            let inv_mass = &asm.inv_mass;
            let inv_inertia = &asm.inv_inertia;
            let (start, mid, list) = (&asm.adj_start, &asm.adj_mid, &asm.adj);
            let bars = &*bars;
            adj.d
                .par_iter_mut()
                .zip(adj.v.par_iter_mut().zip(adj.w.par_iter_mut()))
                .zip(adj.f.par_iter_mut().zip(adj.t.par_iter_mut()))
                .zip(adj.ga.par_iter_mut().zip(adj.gb.par_iter_mut()))
                .enumerate()
                .with_min_len(per_sphere)
                .for_each(|(p, (((ld, (lv, lw)), (lf, lt)), (ga, gb)))| {
                    if role[p] != Role::Free {
                        *ld = V3::zeros();
                        *lf = V3::zeros();
                        *lt = V3::zeros();
                        return;
                    }
                    let (s, m, e) = (start[p] as usize, mid[p] as usize, start[p + 1] as usize);
                    let (mut bd, mut bv, mut bw) = (*ld, *lv, *lw);
                    for &c in &list[s..m] {
                        let b = &bars[c as usize];
                        bd -= b.d;
                        bv -= b.dv;
                        bw += b.ws - b.wr;
                    }
                    for &c in &list[m..e] {
                        let b = &bars[c as usize];
                        bd += b.d;
                        bv += b.dv;
                        bw += b.ws + b.wr;
                    }
                    // d' = d + dt vh.
                    bv += bd * dt;
                    *ld = bd;
                    // vh = v + a F, wh = w + b T.
                    let a = inv_mass[p] * half;
                    let b = inv_inertia[p] * half;
                    *lv = bv;
                    *lw = bw;
                    *lf = bv * a;
                    *lt = bw * b;
                    *ga += pre.force[p].dot(&bv);
                    *gb += pre.torque[p].dot(&bw);
                });
        }
    }
}

/// What a contact's step read: its fixed geometry, the two spheres' kinematics and its
/// stored state before the step.
struct ContactInput<'a> {
    branch: V3,
    length: f64,
    ki: &'a Kin,
    kj: &'a Kin,
    shear: V3,
    normal: V3,
    moment: Option<V3>,
    dt: f64,
}

/// The bars of what a contact's step produced: the force on `j`, the torque on both, the
/// rolling moment (as exerted and as stored), the stored shear and normal.
struct OutputBar {
    force: V3,
    torque: V3,
    moment: V3,
    shear: V3,
    normal: V3,
}

/// `a . b` as the kernel computes it (fused), for the overlap's sign.
fn dot_fused(a: &V3, b: &V3) -> f64 {
    a.z.mul_add(b.z, a.y.mul_add(b.y, a.x * b.x))
}

/// The bar of a vector `x` capped to length `cap` (`x cap / |x|` when `|x|^2 > cap^2`):
/// returns the bar of `x` and of `cap`.
fn cap_bar(x: V3, mag2: f64, cap: f64, bar: V3) -> (V3, f64) {
    let r = mag2.sqrt();
    let k = cap / r;
    let along = x.dot(&bar);
    (bar * k - x * (k * along / mag2), along / r)
}

/// The transposed Jacobian of one contact's step (`HertzMindlin::interact_block`, one
/// lane): given the bars of its outputs, the bars of its inputs (the spheres' part as a
/// [`ContactBar`], the stored state's as `[shear, normal, moment]`), and whether the step
/// was differentiable (no cap reached, no contact opened or closed).
fn contact_vjp(law: &HertzMindlin, c: &ContactInput, out: &OutputBar) -> (ContactBar, [V3; 3], bool) {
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
        use super::super::kernel::{ContactBlock, ContactForce, StepInput};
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
            &StepInput { kin: &kin, dt: 7e-8 },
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
                    let tol = 1e-5 * analytic[k].abs().max(numeric.abs()) + 1e-9 * (f(0.0).abs() / scale);
                    assert!(
                        err <= tol,
                        "rolling {rolling} capped {capped} input {k}: analytic {} numeric {numeric}",
                        analytic[k]
                    );
                }
            }
        }
    }
}
