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
//! which the kernel's cancellation-free formula equals in exact arithmetic). The four-lane
//! version the pass runs (`contact::block_vjp`) takes the normals themselves, before and
//! after the step, from the re-run's record: they are the kernel's own, so whether a
//! contact touched is the kernel's decision bit for bit; it writes each contact's bars as
//! padded vectors that the per-sphere sums read whole.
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
//! forward states bit for bit. With a second thread the re-run of the previous segment (on
//! a copy of the assembly, into a second segment of states) runs while this one is walked
//! back: `~ 3 sqrt(steps)` states, and the re-run's time hidden behind the reverse's.
//!
//! # Determinism
//!
//! As the forward step: each contact's reverse writes only its own outputs, and each sphere
//! sums its contacts' in adjacency order, so the bits do not depend on the thread count.

use std::sync::atomic::{AtomicBool, Ordering};

use nalgebra::Vector3;
use rayon::prelude::*;
use wide::f64x4;

mod contact;

use contact::{blocks_vjp, BlockBar, ContactBars, Load, SphereAdjoint};

use super::assembly::{chunk, Assembly};
use super::column::{Column, Role};
use super::kernel::{Kin, MomentBlock, LANES};
use super::prepare::PreparedColumn;
use super::pulse::{pulse_assembly, run, Plan};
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
    /// Copies what the reverse pass reads of a step's state into `self` (not the
    /// full-step velocities, which it does not read), reusing its buffers: a record, which
    /// cannot be restored.
    fn take_record(&mut self, asm: &Assembly) {
        copy(&mut self.kin, &asm.kin);
        copy(&mut self.force, &asm.force);
        copy(&mut self.torque, &asm.torque);
        self.shear.clear();
        self.shear.extend(asm.blocks.iter().map(|b| b.shear));
        self.normal.clear();
        self.normal.extend(asm.blocks.iter().map(|b| b.normal));
        copy(&mut self.moments, &asm.moments);
    }

    /// Copies `asm`'s changing state into `self`, reusing its buffers: a checkpoint.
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

/// The adjoint variables of one band: the bars of every sphere's state (with the
/// accumulated `dL/da_p`, `dL/db_p`) and of the force and torque on it, and of every
/// contact's stored state (by block: shear, normal, rolling moment).
struct Adjoint {
    spheres: Vec<SphereAdjoint>,
    loads: Vec<Load>,
    state: Vec<[Rows; 3]>,
}

impl Adjoint {
    fn new(spheres: usize, blocks: usize) -> Adjoint {
        Adjoint {
            spheres: vec![SphereAdjoint::default(); spheres],
            loads: vec![Load::default(); spheres],
            state: vec![[[[0.0; LANES]; 3]; 3]; blocks],
        }
    }
}

/// Bytes the reverse pass holds for a pulse of `steps` steps on `spheres` spheres and
/// `contacts` contacts with `bands` bands (checkpoints, one segment of states, the adjoint
/// variables; with a second thread two segments and a copy of the assembly, which the
/// re-run of the next segment uses beside the reverse of this one): what [`crate::cost`]
/// charges for a gradient, whatever the threads.
pub fn memory_bytes(spheres: usize, contacts: usize, steps: usize, bands: usize) -> f64 {
    let segment = segment_length(steps) as f64;
    let checkpoints = (steps as f64 / segment).ceil();
    let state = spheres as f64 * 21.0 * 8.0 + contacts as f64 * 9.0 * 8.0;
    // Per band a SphereAdjoint (11 f64) and a Load (8) a sphere, the bars of the stored
    // state (9) a contact; the contacts' ContactBars (16 f64) once.
    let adjoint = bands as f64 * (spheres as f64 * 19.0 * 8.0 + contacts as f64 * 9.0 * 8.0)
        + contacts as f64 * 16.0 * 8.0;
    let runner = spheres as f64 * crate::cost::ASSEMBLY_BYTES_PER_SPHERE as f64;
    (checkpoints + 2.0 * segment) * state + adjoint + runner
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
        let blocks = self.asm.blocks.len();
        let mut adjoints: Vec<Adjoint> = seeds.iter().map(|_| Adjoint::new(n, blocks)).collect();
        let mut bars: Vec<BlockBar> = vec![[ContactBars::default(); LANES]; blocks];
        let smooth = AtomicBool::new(true);
        let segments = self.checkpoints.len();
        let mut states: Vec<Snapshot> = Vec::with_capacity(self.segment + 1);
        // With a second thread the re-run of segment k - 1 (on a copy of the assembly, into
        // a second set of records) runs beside the reverse of segment k: it does not depend
        // on it, and each is the same code as on one thread, so the bits are the same.
        let mut runner = (rayon::current_num_threads() > 1 && segments > 1).then(|| {
            let asm = self.asm.clone();
            (asm, Vec::<Snapshot>::with_capacity(self.segment + 1))
        });
        let this = &mut *self;
        super::team::run_hot(|| -> Result<()> {
            match runner.as_mut() {
                None => {
                    for seg in (0..segments).rev() {
                        let span = this.span(seg);
                        let from = &this.checkpoints[seg];
                        rerun(&mut this.asm, from, span, this.steps, &mut states, cancel)?;
                        this.reverse_segment(
                            seg,
                            &states,
                            seeds,
                            &mut adjoints,
                            &mut bars,
                            &smooth,
                            cancel,
                        )?;
                    }
                }
                Some((asm, next)) => {
                    let this = &*this;
                    let rerun_into =
                        |asm: &mut Assembly, seg: usize, states: &mut Vec<Snapshot>| {
                            let from = &this.checkpoints[seg];
                            rerun(asm, from, this.span(seg), this.steps, states, cancel)
                        };
                    rerun_into(asm, segments - 1, &mut states)?;
                    for seg in (0..segments).rev() {
                        let (back, ahead) = rayon::join(
                            || {
                                this.reverse_segment(
                                    seg,
                                    &states,
                                    seeds,
                                    &mut adjoints,
                                    &mut bars,
                                    &smooth,
                                    cancel,
                                )
                            },
                            || match seg {
                                0 => Ok(()),
                                _ => rerun_into(asm, seg - 1, next),
                            },
                        );
                        back?;
                        ahead?;
                        std::mem::swap(&mut states, next);
                    }
                }
            }
            Ok(())
        })?;
        let rows = adjoints
            .iter()
            .map(|adj| self.layer_gradient(adj))
            .collect();
        Ok(Gradient {
            band_gradient: rows,
            smooth: smooth.load(Ordering::Relaxed),
        })
    }

    /// Steps `[first, last)` of segment `seg`.
    fn span(&self, seg: usize) -> (usize, usize) {
        let first = seg * self.segment;
        (first, (first + self.segment).min(self.steps))
    }

    /// Walks segment `seg` backwards for every band, from `states` (its re-run's records).
    #[allow(clippy::too_many_arguments)]
    fn reverse_segment(
        &self,
        seg: usize,
        states: &[Snapshot],
        seeds: &[Vec<f64>],
        adjoints: &mut [Adjoint],
        bars: &mut [BlockBar],
        smooth: &AtomicBool,
        cancel: &Cancel,
    ) -> Result<()> {
        let (first, last) = self.span(seg);
        for g in (first..last).rev() {
            if (g - first).is_multiple_of(CHECK_EVERY) {
                cancel.check(|| {
                    format!("gradient stopped at step {g} of {} going back", self.steps)
                })?;
            }
            let (pre, post) = (&states[g - first], &states[g - first + 1]);
            for (b, adj) in adjoints.iter_mut().enumerate() {
                if g + 1 == self.steps {
                    self.seed_and_kick(g, post, &seeds[b], adj);
                }
                self.reverse_step(g, pre, post, &seeds[b], adj, bars, smooth, b == 0);
            }
        }
        Ok(())
    }

    /// `dL / dd_i` from the accumulated `dL/da_p`, `dL/db_p` (summed in sphere order).
    fn layer_gradient(&self, adj: &Adjoint) -> Vec<f64> {
        let half = 0.5 * self.asm.dt;
        let mut g = vec![0.0; self.densities.len()];
        for (p, s) in adj.spheres.iter().enumerate() {
            if let (Some(i), Role::Free) = (self.crystal[p], self.asm.role[p]) {
                let a = self.asm.inv_mass[p] * half;
                let b = self.asm.inv_inertia[p] * half;
                g[i] -= (a * s.ga + b * s.gb) / self.densities[i];
            }
        }
        g
    }

    /// The seed of the velocities recorded after step `g` (if it ended a sample), then the
    /// reverse of that step's second half kick, `v' = vh + a F'`, `w' = wh + b T'`, with
    /// `F'`, `T'` of `post`: afterwards `v`, `w` hold the bars of `vh`, `wh`, and `f`, `t`
    /// those of `F'`, `T'`.
    fn seed_and_kick(&self, g: usize, post: &Snapshot, seed: &[f64], adj: &mut Adjoint) {
        let asm = &self.asm;
        let half = 0.5 * asm.dt;
        let sample = self.sample_after(g);
        for (p, (s, l)) in adj.spheres.iter_mut().zip(&mut adj.loads).enumerate() {
            self.seed_sphere(sample, p, seed, s);
            kick_back(
                s,
                l,
                asm.role[p],
                asm.inv_mass[p] * half,
                asm.inv_inertia[p] * half,
                &post.force[p],
                &post.torque[p],
            );
        }
    }

    /// Adds the seed of sphere `p`'s velocity recorded as `sample` (if a step ended one).
    #[inline(always)]
    fn seed_sphere(&self, sample: Option<usize>, p: usize, seed: &[f64], s: &mut SphereAdjoint) {
        if let Some(l) = sample {
            let k = self.asm.layer[p] as usize;
            s.v[self.axis] += seed[k * self.samples + l] / self.layer_count[k] as f64;
        }
    }

    /// The sample recorded after step `g`, if it ended one (worked out once a step, not
    /// once a sphere: it is an integer division).
    fn sample_after(&self, g: usize) -> Option<usize> {
        let done = g + 1;
        done.is_multiple_of(self.steps_per_sample)
            .then(|| done / self.steps_per_sample)
    }

    /// Runs step `g` (0-based; `pre` the state before it, `post` after it) backwards for one
    /// band's adjoint, whose `f`, `t`, `v`, `w` hold the bars of `F'`, `T'`, `vh`, `wh` (its
    /// second half kick is undone); on return step `g - 1`'s second half kick is undone too.
    #[allow(clippy::too_many_arguments)]
    fn reverse_step(
        &self,
        g: usize,
        pre: &Snapshot,
        post: &Snapshot,
        seed: &[f64],
        adj: &mut Adjoint,
        bars: &mut [BlockBar],
        smooth: &AtomicBool,
        check_smooth: bool,
    ) {
        let asm = &self.asm;
        let half = 0.5 * asm.dt;
        let dt = asm.dt;
        // The contacts, a block of four at a time.
        {
            let law = asm.law;
            let blocks = &asm.blocks;
            let rolling = !pre.moments.is_empty();
            let loads = &adj.loads;
            let per = chunk(bars.len());
            bars.par_chunks_mut(per)
                .zip(adj.state.par_chunks_mut(per))
                .enumerate()
                .for_each(|(k, (bar, st))| {
                    let (from, to) = (k * per, k * per + bar.len());
                    let moments = if rolling { &pre.moments[from..to] } else { &[] };
                    let ok = blocks_vjp(
                        &law,
                        &blocks[from..to],
                        &post.kin,
                        (&pre.normal[from..to], &post.normal[from..to]),
                        (&pre.shear[from..to], moments),
                        loads,
                        st,
                        bar,
                        dt,
                    );
                    if check_smooth && !ok {
                        smooth.store(false, Ordering::Relaxed);
                    }
                });
        }
        // Per sphere: its contacts' bars, the drift d' = d + dt vh, the first half kick
        // vh = v + a F, wh = w + b T; then step g - 1's seed and second half kick.
        let (start, mid, list) = (&asm.adj_start, &asm.adj_mid, &asm.adj);
        let bars = bars.as_flattened();
        let sample = g.checked_sub(1).and_then(|g| self.sample_after(g));
        let per = chunk(adj.spheres.len());
        adj.spheres
            .par_chunks_mut(per)
            .zip(adj.loads.par_chunks_mut(per))
            .enumerate()
            .for_each(|(k, (chunk, loads))| {
                for (o, (s, load)) in chunk.iter_mut().zip(loads).enumerate() {
                    let p = k * per + o;
                    let role = asm.role[p];
                    if role != Role::Free {
                        clear(s, load);
                        continue;
                    }
                    let (b0, m, e) = (start[p] as usize, mid[p] as usize, start[p + 1] as usize);
                    // Lane a of each register sums component a in adjacency order, as three
                    // scalar sums would (the fourth lane adds zeros).
                    let (mut bd, mut bv, mut bw) = (wide3(&s.d), wide3(&s.v), wide3(&s.w));
                    for &c in &list[b0..m] {
                        let o = &bars[c as usize];
                        bd -= f64x4::new(o.d);
                        bv -= f64x4::new(o.v);
                        bw += f64x4::new(o.wi);
                    }
                    for &c in &list[m..e] {
                        let o = &bars[c as usize];
                        bd += f64x4::new(o.d);
                        bv += f64x4::new(o.v);
                        bw += f64x4::new(o.wj);
                    }
                    let bd = narrow(bd);
                    let bv = narrow(bv) + bd * dt;
                    let bw = narrow(bw);
                    let a = asm.inv_mass[p] * half;
                    let b = asm.inv_inertia[p] * half;
                    let (force, torque) = (&pre.force[p], &pre.torque[p]);
                    s.d = bd;
                    s.v = bv;
                    s.w = bw;
                    load.f = pad(bv * a);
                    load.t = pad(bw * b);
                    s.ga += force.dot(&bv);
                    s.gb += torque.dot(&bw);
                    if g > 0 {
                        self.seed_sphere(sample, p, seed, s);
                        kick_back(s, load, role, a, b, force, torque);
                    }
                }
            });
    }
}

/// `v` as a register `[x, y, z, 0]`.
#[inline(always)]
fn wide3(v: &V3) -> f64x4 {
    f64x4::new([v.x, v.y, v.z, 0.0])
}

/// The first three lanes of `r`.
#[inline(always)]
fn narrow(r: f64x4) -> V3 {
    let [x, y, z, _] = r.to_array();
    V3::new(x, y, z)
}

/// `v` padded to four values.
#[inline(always)]
fn pad(v: V3) -> [f64; 4] {
    [v.x, v.y, v.z, 0.0]
}

/// A grip's prescribed motion has no bars: all but the accumulated `dL/da`, `dL/db` zero.
#[inline(always)]
fn clear(s: &mut SphereAdjoint, load: &mut Load) {
    *s = SphereAdjoint {
        ga: s.ga,
        gb: s.gb,
        ..SphereAdjoint::default()
    };
    *load = Load::default();
}

/// Re-runs steps `[first, last)` on `asm` from their segment's checkpoint `from`, keeping
/// in `states` the state before every step and after the last (of a pulse of `steps`).
fn rerun(
    asm: &mut Assembly,
    from: &Snapshot,
    (first, last): (usize, usize),
    steps: usize,
    states: &mut Vec<Snapshot>,
    cancel: &Cancel,
) -> Result<()> {
    from.restore(asm);
    states.resize_with(last - first + 1, Snapshot::default);
    for (i, g) in (first..last).enumerate() {
        if (g - first).is_multiple_of(CHECK_EVERY) {
            cancel.check(|| format!("gradient stopped re-running step {g} of {steps}"))?;
        }
        states[i].take_record(asm);
        asm.step();
    }
    states[last - first].take_record(asm);
    Ok(())
}

/// The reverse of a second half kick `v' = vh + a F'`, `w' = wh + b T'` for one sphere
/// (`s.v`, `s.w` the bars of `v'`, `w'`, which become those of `vh`, `wh`); a grip's
/// prescribed motion has no bars.
#[inline(always)]
fn kick_back(
    s: &mut SphereAdjoint,
    load: &mut Load,
    role: Role,
    a: f64,
    b: f64,
    force: &V3,
    torque: &V3,
) {
    if role == Role::Free {
        load.f = (f64x4::new(load.f) + wide3(&(s.v * a))).to_array();
        s.ga += force.dot(&s.v);
        load.t = (f64x4::new(load.t) + wide3(&(s.w * b))).to_array();
        s.gb += torque.dot(&s.w);
    } else {
        clear(s, load);
    }
}
