//! The fixed time step (SPEC section 2): a fraction of the critical step `2 / w_max` of the
//! stiffest linearised mode (translations and rotations) of the pulse-time column with every
//! sphere at the lightest admissible density.
//!
//! `w_max^2` is the largest eigenvalue of `M^-1/2 K M^-1/2`, `K` the contact stiffness matrix
//! linearised at the prepared state. It is found by Lanczos iteration with full
//! reorthogonalisation from a fixed start vector, so it is a deterministic function of the
//! experiment, and it needs no assumption about the lattice.

use nalgebra::{DMatrix, Vector3};

use super::assembly::Assembly;
use super::column::Role;
use crate::cancel::Cancel;
use crate::error::Result;

type V3 = Vector3<f64>;

/// Lanczos steps. Ritz values converge fastest at the ends of the spectrum; 80 steps put the
/// largest within ~1e-4 of `w_max^2` for the default column, far finer than the step needs.
pub(crate) const LANCZOS_STEPS: usize = 80;

/// `w_max`, rad/s, of the assembly's free spheres with its current masses; grips are rigid
/// (their contacts act as springs to ground). [`LANCZOS_STEPS`] steps: an estimate from
/// below, within ~1e-4 (measured: 2.59624e6 against 2.59647e6 rad/s converged, default
/// column at the lightest density).
pub fn stiffest_mode(asm: &Assembly) -> f64 {
    stiffest_mode_with(asm, LANCZOS_STEPS)
}

/// [`stiffest_mode`] with `lanczos_steps` steps (400 converge it to 1e-12 on the default
/// column, at 5x to 25x the cost).
pub fn stiffest_mode_with(asm: &Assembly, lanczos_steps: usize) -> f64 {
    // Never an error: nobody else holds the token.
    stiffest_mode_cancellable(asm, lanczos_steps, &Cancel::new()).unwrap_or(f64::NAN)
}

/// [`stiffest_mode_with`], stopping with [`crate::Error::Cancelled`] once `cancel` is
/// cancelled (checked every Lanczos step, each a matrix-vector product and a
/// reorthogonalisation); the same bits when it is not.
pub(crate) fn stiffest_mode_cancellable(
    asm: &Assembly,
    lanczos_steps: usize,
    cancel: &Cancel,
) -> Result<f64> {
    let pairs = asm.contacts();
    let states = asm.contact_states();
    let (inv_mass, inv_inertia) = asm.inverse_inertia();
    let roles = asm.roles();
    let law = asm.law();
    let r = law.radius;
    let n = asm.len();
    // Free sphere index -> DOF block.
    let mut block = vec![usize::MAX; n];
    let mut dim = 0;
    for p in 0..n {
        if roles[p] == Role::Free {
            block[p] = dim;
            dim += 6;
        }
    }
    if dim == 0 {
        return Ok(0.0);
    }
    let sm: Vec<f64> = inv_mass.iter().map(|m| m.sqrt()).collect();
    let si: Vec<f64> = inv_inertia.iter().map(|m| m.sqrt()).collect();
    let contacts: Vec<(usize, usize, V3, f64, f64)> = pairs
        .iter()
        .zip(&states)
        .filter(|(_, s)| s.overlap > 0.0)
        .map(|(p, s)| {
            (
                p.i as usize,
                p.j as usize,
                s.normal,
                law.normal_stiffness(s.overlap),
                law.shear_stiffness(s.overlap),
            )
        })
        .collect();
    let km = law.rolling_stiffness;

    let get = |z: &[f64], p: usize| -> (V3, V3) {
        let b = block[p];
        if b == usize::MAX {
            return (V3::zeros(), V3::zeros());
        }
        (
            V3::new(z[b], z[b + 1], z[b + 2]) * sm[p],
            V3::new(z[b + 3], z[b + 4], z[b + 5]) * si[p],
        )
    };
    let matvec = |z: &[f64], y: &mut [f64]| {
        y.iter_mut().for_each(|v| *v = 0.0);
        let add = |y: &mut [f64], p: usize, f: V3, t: V3| {
            let b = block[p];
            if b == usize::MAX {
                return;
            }
            // y = M^-1/2 K x, and K x is minus the restoring force.
            for a in 0..3 {
                y[b + a] -= f[a] * sm[p];
                y[b + 3 + a] -= t[a] * si[p];
            }
        };
        for &(i, j, nrm, kn, ks) in &contacts {
            let (ui, ti) = get(z, i);
            let (uj, tj) = get(z, j);
            let delta = (uj - tj.cross(&nrm) * r) - (ui + ti.cross(&nrm) * r);
            let dn = nrm * delta.dot(&nrm);
            let fj = -(dn * kn + (delta - dn) * ks);
            let fi = -fj;
            let tq = (nrm * r).cross(&fi);
            let mj = -(tj - ti) * km;
            add(y, i, fi, tq - mj);
            add(y, j, fj, tq + mj);
        }
    };

    let m = lanczos_steps.clamp(1, dim);
    let mut basis: Vec<Vec<f64>> = Vec::with_capacity(m);
    // A fixed, dense, sign-alternating start vector (splitmix64), so every mode is present.
    let mut seed = 0x9E37_79B9_7F4A_7C15u64;
    let mut q: Vec<f64> = (0..dim)
        .map(|_| {
            seed = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = seed;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            (z >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        })
        .collect();
    normalise(&mut q);
    let mut alpha = Vec::with_capacity(m);
    let mut beta: Vec<f64> = Vec::with_capacity(m);
    let mut w = vec![0.0; dim];
    for k in 0..m {
        cancel.check(|| format!("time-step estimate stopped at Lanczos step {k} of {m}"))?;
        matvec(&q, &mut w);
        let a = dot(&w, &q);
        alpha.push(a);
        basis.push(q.clone());
        // Full reorthogonalisation, twice: keeps the Ritz values free of ghosts.
        for _ in 0..2 {
            for b in &basis {
                let c = dot(&w, b);
                w.iter_mut().zip(b).for_each(|(x, y)| *x -= c * y);
            }
        }
        let nb = dot(&w, &w).sqrt();
        if k + 1 == m || nb <= 1e-12 * a.abs() {
            break;
        }
        beta.push(nb);
        q = w.iter().map(|x| x / nb).collect();
    }
    let size = alpha.len();
    let t = DMatrix::from_fn(size, size, |i, j| {
        if i == j {
            alpha[i]
        } else if i + 1 == j {
            beta[i]
        } else if j + 1 == i {
            beta[j]
        } else {
            0.0
        }
    });
    let lambda = t
        .symmetric_eigenvalues()
        .iter()
        .fold(0.0f64, |a, &b| a.max(b));
    Ok(lambda.sqrt())
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn normalise(v: &mut [f64]) {
    let n = dot(v, v).sqrt();
    v.iter_mut().for_each(|x| *x /= n);
}
