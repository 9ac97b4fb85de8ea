//! Physics acceptance tests of the DEM column (issue 2): analytic equilibrium, energy
//! conservation, wave-speed scaling, the linear chain, symmetry and the S-wave speed.
//! Run in release: `cargo test --release`.

use nalgebra::Vector3;
use physics::dem::{self, group_velocity, simulate, simulate_chain, Plan, PreparedColumn};
use physics::experiment::{ColumnShape, Experiment, Wave};

fn prepared(exp: &Experiment) -> PreparedColumn {
    physics::evaluation::prepare_column(exp).expect("prepare")
}

/// A narrower column than the default: wave speeds along z do not depend on K, and K = 2
/// halves the cost.
fn narrow(mut exp: Experiment) -> Experiment {
    exp.column.k = 2;
    exp
}

fn frictionless(mut exp: Experiment) -> Experiment {
    exp.material.friction_angle_deg = 0.0;
    exp
}

/// Deterministic uniform numbers in [-1, 1) (splitmix64).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        2.0 * ((z >> 11) as f64 / (1u64 << 53) as f64) - 1.0
    }
}

#[test]
fn prepared_state_matches_analytic_equilibrium() {
    let exp = Experiment::default();
    let p = prepared(&exp);
    let sigma = exp.confining_stress;
    let l = p.contact_distance;
    let analytic = 2f64.sqrt() * sigma * l * l / 4.0;
    // SPEC 3: both within 1e-4 relative (the controller itself converges to 1e-6).
    let force_err = (p.contact_force / analytic - 1.0).abs();
    assert!(force_err < 1e-4, "contact force error {force_err:e}");
    for a in 0..3 {
        let e = (p.stress[a] / sigma - 1.0).abs();
        assert!(e < 1e-4, "stress axis {a} error {e:e}");
    }
    // The relaxation really ran: it started 20% away from the analytic overlap.
    assert!(p.iterations > 5, "iterations {}", p.iterations);
    let u = dem::HertzMindlin::new(&exp.material).fcc_equilibrium_overlap(sigma);
    assert!(
        (p.overlap / u - 1.0).abs() < 1e-4,
        "overlap {} vs {u}",
        p.overlap
    );
    assert!(p.unbalanced_force < 1e-5);
    // The settling phase brings it to the round-off floor of the net forces.
    assert!(
        p.unbalanced_force < 1e-13,
        "unbalanced {:e}",
        p.unbalanced_force
    );
}

/// Max |E(t) - E(0)| over the perturbation energy, and the drift (mean error over the last
/// tenth minus the mean over the first tenth), for `steps` steps of `dt`.
fn energy_error(p: &PreparedColumn, dt: f64, steps: usize) -> (f64, f64) {
    let mut asm = p.assembly.clone();
    asm.set_dt(dt);
    // A small random velocity field: displacements ~1e-3 u_eq, deep in the linear regime.
    let v0 = 1e-3 * p.overlap * 5e5;
    let mut rng = Rng(7);
    let mut mean = Vector3::zeros();
    for v in asm.velocities_mut() {
        *v = Vector3::new(rng.next(), rng.next(), rng.next()) * v0;
        mean += *v;
    }
    let n = asm.len() as f64;
    for v in asm.velocities_mut() {
        *v -= mean / n;
    }
    let e0 = asm.energy();
    let perturbation = e0.kinetic + e0.rotational;
    let mut errors = Vec::with_capacity(steps);
    for _ in 0..steps {
        asm.step();
        errors.push((asm.energy().total() - e0.total()) / perturbation);
    }
    let max = errors.iter().fold(0.0f64, |a, e| a.max(e.abs()));
    let tenth = steps / 10;
    let first = errors[..tenth].iter().sum::<f64>() / tenth as f64;
    let last = errors[steps - tenth..].iter().sum::<f64>() / tenth as f64;
    (max, last - first)
}

#[test]
fn energy_is_conserved_without_damping_or_friction() {
    let exp = frictionless(Experiment::default());
    let p = prepared(&exp);
    let plan = Plan::new(&p, &exp).expect("plan");
    let (err, drift) = energy_error(&p, plan.dt, 10_000);
    let (err_half, drift_half) = energy_error(&p, plan.dt / 2.0, 20_000);
    println!(
        "energy error {err:.3e} drift {drift:.3e}; half step {err_half:.3e} drift {drift_half:.3e}"
    );
    // Velocity Verlet's energy error oscillates with amplitude ~ (w dt)^2 / 4 of the modal
    // energy and does not drift; at the default step (w_max dt = 0.2 at the lightest density,
    // 0.13 here) it must stay within 1 % of the perturbation (issue 2).
    assert!(err < 0.01, "energy error {err}");
    // No drift: the mean error at the end equals the mean at the start to 10 % of the error.
    assert!(drift.abs() < 0.1 * err, "drift {drift} vs error {err}");
    // Second order: halving the step divides the error by ~4 (3 to 5 allows for the mix of
    // modes the random perturbation excites).
    let ratio = err / err_half;
    assert!((3.0..5.0).contains(&ratio), "error ratio {ratio}");
}

/// Group velocity in m/s of a homogeneous column.
fn speed(exp: &Experiment) -> f64 {
    let p = prepared(exp);
    let plan = Plan::new(&p, exp).expect("plan");
    let rec = simulate(&p, exp, &plan, &vec![1.0; exp.column.crystal]).expect("simulate");
    group_velocity(&rec).expect("group velocity") * p.layer_spacing()
}

fn fitted_exponent(xs: &[f64], vs: &[f64]) -> f64 {
    let lx: Vec<f64> = xs.iter().map(|x| x.ln()).collect();
    let lv: Vec<f64> = vs.iter().map(|v| v.ln()).collect();
    let n = lx.len() as f64;
    let mx = lx.iter().sum::<f64>() / n;
    let mv = lv.iter().sum::<f64>() / n;
    let sxy: f64 = lx.iter().zip(&lv).map(|(a, b)| (a - mx) * (b - mv)).sum();
    let sxx: f64 = lx.iter().map(|a| (a - mx) * (a - mx)).sum();
    sxy / sxx
}

#[test]
fn wave_speed_scales_as_hertz_theory() {
    // Paper eq. 6 / SPEC 8: v ~ sigma^(1/6) d^(-1/2) (E / (2 (1 - nu^2)))^(1/3), zero friction.
    // Tolerance 0.01 on each exponent (issue 2); deviations come only from the (2R - u)^2
    // factor of the equilibrium and the layer spacing, both O(u/R) = 1e-4.
    let base = narrow(frictionless(Experiment::default()));
    let e_star = |e: &Experiment| e.material.young / (2.0 * (1.0 - e.material.poisson.powi(2)));

    let (mut xs, mut vs) = (vec![], vec![]);
    for s in [0.5e5, 1.0e5, 2.0e5] {
        let mut e = base.clone();
        e.confining_stress = s;
        xs.push(s);
        vs.push(speed(&e));
    }
    let sigma_exp = fitted_exponent(&xs, &vs);

    let (mut xs, mut vs) = (vec![], vec![]);
    for d in [1300.0, 2600.0, 5200.0] {
        let mut e = base.clone();
        e.material.density = d;
        xs.push(d);
        vs.push(speed(&e));
    }
    let density_exp = fitted_exponent(&xs, &vs);

    let (mut xs, mut vs) = (vec![], vec![]);
    for y in [3.5e10, 7.0e10, 1.4e11] {
        let mut e = base.clone();
        e.material.young = y;
        xs.push(e_star(&e));
        vs.push(speed(&e));
    }
    let young_exp = fitted_exponent(&xs, &vs);

    let (mut xs, mut vs) = (vec![], vec![]);
    for nu in [0.1, 0.25, 0.4] {
        let mut e = base.clone();
        e.material.poisson = nu;
        xs.push(e_star(&e));
        vs.push(speed(&e));
    }
    let poisson_exp = fitted_exponent(&xs, &vs);
    println!("exponents: sigma {sigma_exp} density {density_exp} E* (E) {young_exp} E* (nu) {poisson_exp}");
    assert!(
        (sigma_exp - 1.0 / 6.0).abs() < 0.01,
        "sigma exponent {sigma_exp}"
    );
    assert!(
        (density_exp + 0.5).abs() < 0.01,
        "density exponent {density_exp}"
    );
    assert!(
        (young_exp - 1.0 / 3.0).abs() < 0.01,
        "E exponent {young_exp}"
    );
    assert!(
        (poisson_exp - 1.0 / 3.0).abs() < 0.01,
        "nu exponent {poisson_exp}"
    );
}

#[test]
fn p_pulse_travels_like_the_linear_chain() {
    // The frictionless P column is the chain of SPEC 4 with k_P = 2 k_n per sphere; the same
    // pulse (same step and samples) must arrive at the same speed within 1 % (issue 2).
    let exp = frictionless(Experiment::default());
    let p = prepared(&exp);
    let plan = Plan::new(&p, &exp).expect("plan");
    let densities = vec![1.0; exp.column.crystal];
    let dem_rec = simulate(&p, &exp, &plan, &densities).expect("simulate");
    let chain_rec = simulate_chain(&exp, &plan, &densities);
    let v_dem = group_velocity(&dem_rec).expect("dem speed");
    let v_chain = group_velocity(&chain_rec).expect("chain speed");
    println!(
        "group velocity: dem {v_dem:.6e} chain {v_chain:.6e} w_ref {:.6e}",
        plan.w_ref
    );
    assert!(
        (v_dem / v_chain - 1.0).abs() < 0.01,
        "dem {v_dem} chain {v_chain}"
    );
}

#[test]
fn p_wave_keeps_transverse_layer_velocities_at_round_off() {
    let exp = Experiment::default();
    let p = prepared(&exp);
    let plan = Plan::new(&p, &exp).expect("plan");
    let mut asm = p.pulse_assembly(&exp.cell_layer_densities(&[1.0; 8]));
    asm.set_dt(plan.dt);
    asm.set_drive(Some(plan.drive(Wave::P)));
    let layers = exp.column.particle_layers();
    let mut m = vec![0.0; layers];
    let (mut vz, mut vxy) = (0.0f64, 0.0f64);
    for _ in 0..plan.samples / 2 {
        for _ in 0..plan.steps_per_sample {
            asm.step();
        }
        asm.layer_mean_velocity(2, layers, &mut m);
        vz = m.iter().fold(vz, |a, v| a.max(v.abs()));
        for axis in [0, 1] {
            asm.layer_mean_velocity(axis, layers, &mut m);
            vxy = m.iter().fold(vxy, |a, v| a.max(v.abs()));
        }
    }
    println!("max |v_z| {vz:e}, max |v_x|, |v_y| {vxy:e}");
    // Round-off level: the lattice is symmetric, so x and y means stay at the 1e-16 relative
    // noise of the arithmetic, amplified at most by a few orders over the run.
    assert!(vz > 0.0);
    assert!(vxy < 1e-10 * vz, "transverse {vxy:e} vs axial {vz:e}");
}

#[test]
fn long_s_waves_travel_at_the_rolling_speed() {
    // SPEC 4: with friction, long S waves make the spheres roll and travel at
    // sqrt((k_n + k_s) / M0) layers/s, not the rotation-free sqrt((k_n + 3 k_s) / M0).
    // A slow pulse (w_p = 0.05 w0) on a long column keeps the dispersion correction of the
    // group velocity well under the 2 % tolerance (issue 2).
    let mut exp = narrow(Experiment::default());
    exp.wave = Wave::S;
    exp.pulse.frequency_ratio = 0.05;
    exp.column = ColumnShape {
        k: 2,
        n: 100,
        buffer: 2,
        crystal: 8,
        detector: 88,
    };
    let p = prepared(&exp);
    let plan = Plan::new(&p, &exp).expect("plan");
    let rec = simulate(&p, &exp, &plan, &[1.0; 8]).expect("simulate");
    let v = group_velocity(&rec).expect("speed");
    let rolling = ((plan.k_n + plan.k_s) / plan.m0).sqrt();
    let sliding = ((plan.k_n + 3.0 * plan.k_s) / plan.m0).sqrt();
    println!("S speed {v:.5e} layers/s; rolling {rolling:.5e}, rotation-free {sliding:.5e}");
    assert!(
        (v / rolling - 1.0).abs() < 0.02,
        "measured {v}, rolling {rolling}"
    );
}

#[test]
fn layer_velocities_are_bit_identical_with_one_and_two_threads() {
    let exp = Experiment::default();
    let p = prepared(&exp);
    let plan = Plan::new(&p, &exp).expect("plan");
    let d = [0.4, 1.6, 1.0, 0.7, 1.3, 0.5, 1.5, 1.1];
    let run = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool")
            .install(|| simulate(&p, &exp, &plan, &d).expect("simulate"))
    };
    let one = run(1);
    let two = run(2);
    let bits = |r: &dem::Recording| r.velocity.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&one), bits(&two));
    assert!(one.velocity.iter().any(|&v| v != 0.0));
}

#[test]
fn invalid_input_is_a_typed_error_naming_the_field() {
    let mut exp = Experiment::default();
    exp.column.k = 1;
    let err = dem::prepare(&exp.column, &exp.material, 1e5, exp.lateral).expect_err("k = 1");
    assert_eq!(err.field(), Some("column.k"));

    let exp = Experiment::default();
    let err = dem::prepare(&exp.column, &exp.material, -1.0, exp.lateral).expect_err("sigma");
    assert_eq!(err.field(), Some("confining_stress"));

    let small = Experiment {
        column: ColumnShape {
            k: 2,
            n: 6,
            buffer: 1,
            crystal: 2,
            detector: 1,
        },
        ..Experiment::default()
    };
    let p = prepared(&small);
    let plan = Plan::new(&p, &small).expect("plan");
    let err = simulate(&p, &small, &plan, &[1.0]).expect_err("count");
    assert_eq!(err.field(), Some("densities"));
    let err = simulate(&p, &small, &plan, &[1.0, 2.0]).expect_err("range");
    assert_eq!(err.field(), Some("densities[1]"));
    let err = simulate(&p, &small, &plan, &[f64::INFINITY, 1.0]).expect_err("inf");
    assert_eq!(err.field(), Some("densities[0]"));
}
