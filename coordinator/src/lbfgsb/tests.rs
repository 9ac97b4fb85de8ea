//! Unit tests of the L-BFGS-B port on small problems with known answers. The comparison
//! with SciPy itself is the integration test `tests/lbfgsb_scipy.rs`.

use super::bounds::{active, clip, projgr, Bounds};
use super::cauchy::{cauchy, hpsolb, CauchyArrays, CauchyWork, Model};
use super::*;

fn quad1(x: &[f64]) -> (f64, Vec<f64>) {
    let e = x[0] - 3.0;
    (e * e, vec![2.0 * e])
}

/// `sum_i (i + 1) (x_i - c_i)^2` with `c = [2, -3, 0.5, ...]`.
fn sep_quad(x: &[f64]) -> (f64, Vec<f64>) {
    let c = [2.0, -3.0, 0.5, 1.5, -0.25];
    let mut s = 0.0;
    let mut g = vec![0.0; x.len()];
    for i in 0..x.len() {
        let w = (i + 1) as f64;
        let e = x[i] - c[i % c.len()];
        s += w * e * e;
        g[i] = 2.0 * w * e;
    }
    (s, g)
}

/// A closure objective behind a pointer.
type DynObjective = dyn FnMut(&[f64]) -> (f64, Vec<f64>);

fn opts() -> LbfgsbOptions {
    LbfgsbOptions::default()
}

/// The GCP for `B = I` (no correction pairs): the minimiser of
/// `g's + |s|^2 / 2` along the projected path `P(x - t g)`.
fn gcp_identity(x: &[f64], g: &[f64], bounds: &[(f64, f64)]) -> Vec<f64> {
    let n = x.len();
    let b = Bounds::new(bounds, n).expect("bounds");
    let mut xs = x.to_vec();
    let mut iwhere = vec![0i32; n];
    active(&b, &mut xs, &mut iwhere);
    let sbgnrm = projgr(&b, &xs, g);
    let (mut iorder, mut t, mut d, mut xcp) =
        (vec![0usize; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let m = 2;
    let mut wa = vec![0.0; 8 * m];
    let (p, rest) = wa.split_at_mut(2 * m);
    let (c, rest) = rest.split_at_mut(2 * m);
    let (wbp, v) = rest.split_at_mut(2 * m);
    let empty = vec![0.0; m * n];
    let small = vec![0.0; m * m];
    let nseg = cauchy(
        &b,
        &xs,
        g,
        CauchyArrays {
            iorder: &mut iorder,
            iwhere: &mut iwhere,
            t: &mut t,
            d: &mut d,
            xcp: &mut xcp,
        },
        &Model {
            m,
            ws: &empty,
            wy: &empty,
            sy: &small,
            wt: &small,
            theta: 1.0,
            col: 0,
            head: 0,
        },
        CauchyWork { p, c, wbp, v },
        sbgnrm,
    );
    assert!(nseg.is_some());
    xcp
}

#[test]
fn cauchy_point_inside_the_box_is_the_steepest_descent_minimiser() {
    // No bound is reached before t = 1: xcp = x - g.
    let xcp = gcp_identity(&[0.0, 0.0], &[1.0, -0.5], &[(-2.0, 2.0), (-2.0, 2.0)]);
    assert_eq!(xcp, vec![-1.0, 0.5]);
}

#[test]
fn cauchy_point_stops_at_breakpoints() {
    // x0 reaches its bound at t = 0.5, x1 at t = 0.25; the model keeps decreasing
    // until t = 1 along the remaining free direction, which is then cut by the box.
    let xcp = gcp_identity(&[0.0, 0.0], &[1.0, -4.0], &[(-0.5, 1.0), (-1.0, 1.0)]);
    assert_eq!(xcp, vec![-0.5, 1.0]);
    // Only x1 hits its bound (t = 0.25); x0 then moves on to t = 1.
    let xcp = gcp_identity(&[0.0, 0.0], &[1.0, -4.0], &[(-5.0, 5.0), (-1.0, 1.0)]);
    assert_eq!(xcp, vec![-1.0, 1.0]);
}

#[test]
fn cauchy_point_of_a_variable_at_its_bound_with_outward_gradient() {
    // x0 = l and the gradient pushes it out: it stays, x1 moves.
    let xcp = gcp_identity(&[-1.0, 0.0], &[2.0, 1.0], &[(-1.0, 1.0), (-3.0, 3.0)]);
    assert_eq!(xcp, vec![-1.0, -1.0]);
}

#[test]
fn heap_yields_breakpoints_in_increasing_order() {
    let mut t = vec![0.7, 0.1, 0.9, 0.3, 0.5, 0.2];
    let mut order: Vec<usize> = (0..t.len()).collect();
    let mut got = Vec::new();
    let mut nleft = t.len() - 1;
    let mut iter = 0;
    loop {
        hpsolb(nleft, &mut t, &mut order, iter);
        got.push(t[nleft]);
        assert_eq!(t[nleft], [0.7, 0.1, 0.9, 0.3, 0.5, 0.2][order[nleft]]);
        if nleft == 0 {
            break;
        }
        nleft -= 1;
        iter += 1;
    }
    assert_eq!(got, vec![0.1, 0.2, 0.3, 0.5, 0.7, 0.9]);
}

#[test]
fn projection_and_projected_gradient() {
    assert_eq!(clip(5.0, -1.0, 2.0), 2.0);
    assert_eq!(clip(-5.0, -1.0, 2.0), -1.0);
    assert_eq!(clip(0.5, -1.0, 2.0), 0.5);
    assert_eq!(clip(7.0, f64::NEG_INFINITY, f64::INFINITY), 7.0);
    // NumPy's clip returns the bound, not x, when they compare equal (+0.0 for -0.0).
    assert_eq!(clip(-0.0, 0.0, 1.0).to_bits(), 0.0f64.to_bits());

    let bounds = [(0.0, 1.0), (f64::NEG_INFINITY, 2.0), (-1.0, f64::INFINITY)];
    let b = Bounds::new(&bounds, 3).expect("bounds");
    let mut x = vec![3.0, 5.0, -4.0];
    let mut iwhere = vec![0; 3];
    let shape = active(&b, &mut x, &mut iwhere);
    assert_eq!(x, vec![1.0, 2.0, -1.0]);
    assert!(shape.constrained && !shape.boxed);
    // At the bounds with gradients pointing out of the box: projected gradient 0.
    assert_eq!(projgr(&b, &x, &[-1.0, -3.0, 2.0]), 0.0);
    // Pointing inwards: the full component counts.
    assert_eq!(projgr(&b, &x, &[0.5, 3.0, -0.25]), 3.0);
    assert!(projgr(&b, &x, &[0.0, f64::NAN, 0.0]).is_nan());
}

#[test]
fn one_d_quadratic() {
    let r = minimize_lbfgsb(&mut quad1, &[0.0], &[(-10.0, 10.0)], &opts()).expect("valid");
    assert_eq!(r.status, LbfgsbStatus::Converged);
    assert_eq!(r.message, MSG_CONV_GRAD);
    // SciPy 1.17.1: x = [3.0], nit 2, nfev 4.
    assert_eq!(r.x, vec![3.0]);
    assert_eq!((r.nit, r.nfev, r.njev), (2, 4, 4));
    assert!(r.success());
}

#[test]
fn bounds_active_at_the_solution() {
    // Unconstrained minimiser (2, -3, 0.5, 1.5, -0.25); the box cuts x0 and x1.
    let bounds = [
        (-1.0, 1.0),
        (-2.0, 2.0),
        (-1.0, 1.0),
        (-1.0, 2.0),
        (-1.0, 1.0),
    ];
    let r = minimize_lbfgsb(&mut sep_quad, &[0.0; 5], &bounds, &opts()).expect("valid");
    assert_eq!(r.status, LbfgsbStatus::Converged);
    assert_eq!(r.x[0], 1.0);
    assert_eq!(r.x[1], -2.0);
    for (xi, ci) in r.x[2..].iter().zip([0.5, 1.5, -0.25]) {
        assert!((xi - ci).abs() < 1e-6, "{:?}", r.x);
    }
    // The gradient at the active bounds points out of the box.
    assert!(r.jac[0] < 0.0 && r.jac[1] > 0.0);
}

#[test]
fn x0_outside_the_bounds_is_clipped_before_the_first_evaluation() {
    let mut first: Option<Vec<f64>> = None;
    let mut f = |x: &[f64]| {
        first.get_or_insert_with(|| x.to_vec());
        sep_quad(x)
    };
    let bounds = [(-1.0, 1.0), (-2.0, 2.0)];
    let r = minimize_lbfgsb(&mut f, &[9.0, -9.0], &bounds, &opts()).expect("valid");
    assert_eq!(first, Some(vec![1.0, -2.0]));
    assert_eq!(r.x, vec![1.0, -2.0]);
    assert_eq!(r.status, LbfgsbStatus::Converged);
}

#[test]
fn fixed_and_unbounded_variables() {
    let bounds = [
        (0.25, 0.25),
        (f64::NEG_INFINITY, f64::INFINITY),
        (f64::NEG_INFINITY, 0.0),
    ];
    let r = minimize_lbfgsb(&mut sep_quad, &[0.25, 10.0, -5.0], &bounds, &opts()).expect("valid");
    assert_eq!(r.status, LbfgsbStatus::Converged);
    assert_eq!(r.x[0], 0.25);
    assert!((r.x[1] + 3.0).abs() < 1e-6);
    assert_eq!(r.x[2], 0.0);
}

#[test]
fn iteration_and_evaluation_limits() {
    let rosen = |x: &[f64]| {
        let (a, b) = (x[1] - x[0] * x[0], 1.0 - x[0]);
        (
            100.0 * a * a + b * b,
            vec![-400.0 * x[0] * a - 2.0 * b, 200.0 * a],
        )
    };
    let bounds = [(-5.0, 5.0); 2];
    let mut f = rosen;
    let r = minimize_lbfgsb(
        &mut f,
        &[-1.2, 1.0],
        &bounds,
        &LbfgsbOptions {
            maxiter: 3,
            ..opts()
        },
    )
    .expect("valid");
    assert_eq!(
        (r.status, r.message.as_str(), r.nit),
        (LbfgsbStatus::Limit, MSG_MAXITER, 3)
    );
    // maxiter = 0 stops after the first iteration, as in SciPy.
    let r = minimize_lbfgsb(
        &mut f,
        &[-1.2, 1.0],
        &bounds,
        &LbfgsbOptions {
            maxiter: 0,
            ..opts()
        },
    )
    .expect("valid");
    assert_eq!((r.status, r.nit), (LbfgsbStatus::Limit, 1));
    let r = minimize_lbfgsb(
        &mut f,
        &[-1.2, 1.0],
        &bounds,
        &LbfgsbOptions {
            maxfun: 5,
            ..opts()
        },
    )
    .expect("valid");
    assert_eq!(
        (r.status, r.message.as_str()),
        (LbfgsbStatus::Limit, MSG_MAXFUN)
    );
    assert!(r.nfev > 5);
}

#[test]
fn nan_and_infinite_objectives_end_as_in_scipy() {
    // Expected (status, nfev, nit) are SciPy 1.17.1's for the same objectives.
    let bounds = [(-1.0, 1.0); 3];
    let run = |f: &mut DynObjective, bounds: &[(f64, f64)]| {
        let r = minimize_lbfgsb(f, &[0.0; 3], bounds, &opts()).expect("valid");
        (r.status, r.nfev, r.nit, r)
    };
    let (st, nfev, nit, r) = run(&mut |x| (f64::NAN, vec![f64::NAN; x.len()]), &bounds);
    assert_eq!((st, nfev, nit), (LbfgsbStatus::Abnormal, 21, 0));
    assert_eq!(r.message, MSG_ABNORMAL);
    assert_eq!(r.x, vec![0.0; 3]);
    let (st, nfev, nit, _) = run(&mut |x| (f64::NAN, vec![1.0; x.len()]), &bounds);
    assert_eq!((st, nfev, nit), (LbfgsbStatus::Abnormal, 2, 0));
    let (st, nfev, nit, _) = run(
        &mut |x| (f64::INFINITY, vec![f64::INFINITY; x.len()]),
        &bounds,
    );
    assert_eq!((st, nfev, nit), (LbfgsbStatus::Abnormal, 2, 0));
    let (st, nfev, nit, r) = run(&mut |x| (f64::NEG_INFINITY, vec![-1.0; x.len()]), &bounds);
    assert_eq!((st, nfev, nit), (LbfgsbStatus::Converged, 2, 1));
    assert_eq!(r.x, vec![1.0; 3]);
    // A gradient that lies: the line search fails with an empty memory, ABNORMAL.
    let mut liar = |x: &[f64]| {
        let (f, g) = sep_quad(x);
        (f, g.iter().map(|v| -v).collect())
    };
    let (st, nfev, nit, _) = run(&mut liar, &[(-5.0, 5.0); 3]);
    assert_eq!((st, nfev, nit), (LbfgsbStatus::Abnormal, 21, 0));
}

#[test]
fn invalid_inputs_are_errors_naming_the_culprit() {
    let ok = [(-1.0, 1.0)];
    let run = |x0: &[f64], bounds: &[(f64, f64)], o: LbfgsbOptions| {
        minimize_lbfgsb(&mut quad1, x0, bounds, &o)
            .expect_err("invalid")
            .to_string()
    };
    let with = |f: fn(&mut LbfgsbOptions)| {
        let mut o = opts();
        f(&mut o);
        o
    };
    assert!(run(&[0.0], &ok, with(|o| o.maxcor = 0)).contains("maxcor: must be at least 1"));
    assert!(run(&[0.0], &ok, with(|o| o.maxls = 0)).contains("maxls: must be at least 1"));
    assert!(run(&[0.0], &ok, with(|o| o.ftol = f64::NAN)).contains("ftol: must be finite"));
    assert!(run(&[0.0], &ok, with(|o| o.gtol = -1.0)).contains("gtol: must be finite and >= 0"));
    assert!(run(&[0.0], &[], opts()).contains("bounds"));
    assert!(run(&[0.0], &[(f64::NAN, 1.0)], opts()).contains("bounds"));
    assert!(run(&[0.0], &[(2.0, 1.0)], opts()).contains("bounds"));
    assert!(run(&[0.0], &[(f64::INFINITY, f64::INFINITY)], opts()).contains("bounds"));
    assert!(run(&[], &[], opts()).contains("x0"));
    assert!(run(&[f64::NAN], &ok, opts()).contains("x0"));
    assert!(run(&[f64::INFINITY], &[(0.0, f64::INFINITY)], opts()).contains("x0"));
    // An infinite x0 entry with a finite bound on that side is clipped, as in SciPy.
    assert!(minimize_lbfgsb(&mut quad1, &[f64::INFINITY], &ok, &opts()).is_ok());
    assert_eq!(opts().validate(), Ok(()));

    let mut short = |_: &[f64]| (0.0, vec![]);
    let e = minimize_lbfgsb(&mut short, &[0.0, 0.0], &[(-1.0, 1.0); 2], &opts())
        .expect_err("short gradient");
    assert_eq!(
        e,
        LbfgsbError::GradientLength {
            expected: 2,
            got: 0,
            nfev: 1
        }
    );
}

#[test]
fn objective_errors_abort_the_search() {
    let mut calls = 0;
    let mut f = |x: &[f64]| -> Result<(f64, Vec<f64>), String> {
        calls += 1;
        if calls == 3 {
            Err("worker gone".to_owned())
        } else {
            Ok(sep_quad(x))
        }
    };
    let e = try_minimize_lbfgsb(&mut f, &[0.0; 2], &[(-5.0, 5.0); 2], &opts())
        .expect_err("objective error");
    assert_eq!(
        e,
        TryLbfgsbError::Objective {
            error: "worker gone".to_owned(),
            nfev: 3
        }
    );
    assert!(e.to_string().contains("worker gone"));
}

#[test]
fn replaying_stored_evaluations_asks_for_the_same_points() {
    let bounds = [(-2.0, 2.0), (-1.0, 3.0), (-3.0, 0.5), (0.0, 4.0)];
    let x0 = [0.3, -0.2, 0.1, 2.0];
    let cos_quad = |x: &[f64]| {
        let mut s = 0.0;
        let mut g = vec![0.0; x.len()];
        for i in 0..x.len() {
            let d = 1.0 - 0.6 * x[i].cos() - 0.3 * i as f64;
            s += d * d + 0.1 * x[i] * x[i];
            g[i] = 2.0 * d * 0.6 * x[i].sin() + 0.2 * x[i];
        }
        (s, g)
    };
    let mut log: Vec<(Vec<f64>, f64, Vec<f64>)> = Vec::new();
    let mut f = |x: &[f64]| {
        let (v, g) = cos_quad(x);
        log.push((x.to_vec(), v, g.clone()));
        (v, g)
    };
    let first = minimize_lbfgsb(&mut f, &x0, &bounds, &opts()).expect("valid");
    assert!(log.len() > 3);

    // Replay from the log only: every requested point must be the stored one, bit for bit.
    let mut k = 0;
    let mut replay = |x: &[f64]| -> Result<(f64, Vec<f64>), String> {
        let (sx, v, g) = log.get(k).ok_or("log exhausted")?;
        if sx.iter().zip(x).any(|(a, b)| a.to_bits() != b.to_bits()) {
            return Err(format!("point {k} differs"));
        }
        k += 1;
        Ok((*v, g.clone()))
    };
    let second = try_minimize_lbfgsb(&mut replay, &x0, &bounds, &opts()).expect("replay");
    assert_eq!(k, log.len());
    assert_eq!(first, second);
}
