//! Compares `coordinator::lbfgsb::minimize_lbfgsb` with SciPy's
//! `scipy.optimize.minimize(method="L-BFGS-B", jac=True)`, run by `tests/scipy_lbfgsb.py`.
//!
//! Requires `python3` with NumPy and SciPy (`python3 -m pip install scipy numpy`); without
//! them this test fails, it never passes silently.
//!
//! Every case must match SciPy's status and message, `fun` to 1e-8 relative (1e-12
//! absolute), `x` to 1e-6, and use at most 1.5 times SciPy's evaluations (plus one). The
//! table printed (`cargo test --test lbfgsb_scipy -- --nocapture`) also says whether the
//! run is bit-identical to SciPy's: the same points asked for in the same order, and the
//! same bits in `x`, `fun`, `jac`, `nfev`, `njev`, `nit` (any NaN equal to any NaN). On
//! x86-64 machines where SciPy's OpenBLAS runs its Haswell/SkylakeX kernels (the port
//! mirrors their rounding), every case is bit-identical (26 of 26 with SciPy 1.17.1 and
//! its OpenBLAS 0.3.30 on an AVX-512 Xeon); set `LBFGSB_SCIPY_EXACT=1` to require it. On
//! a machine where they differ, the table shows the first evaluation that differs.

// The objectives keep `s = s + ...` to read like their Python twins line by line.
#![allow(clippy::assign_op_pattern)]

use std::f64::consts::PI;
use std::process::Command;

use coordinator::lbfgsb::{minimize_lbfgsb, LbfgsbOptions, LbfgsbResult};
use serde_json::Value;

// The objectives, written exactly as in scipy_lbfgsb.py (same operations, same order).

fn rosen(x: &[f64]) -> (f64, Vec<f64>) {
    let n = x.len();
    let mut s = 0.0;
    let mut g = vec![0.0; n];
    for i in 0..n - 1 {
        let a = x[i + 1] - x[i] * x[i];
        let b = 1.0 - x[i];
        s = s + 100.0 * a * a + b * b;
        g[i] = g[i] - 400.0 * x[i] * a - 2.0 * b;
        g[i + 1] = g[i + 1] + 200.0 * a;
    }
    (s, g)
}

fn wrong_rosen(x: &[f64]) -> (f64, Vec<f64>) {
    let (s, g) = rosen(x);
    (s, g.iter().map(|v| -v).collect())
}

fn quadc(x: &[f64]) -> (f64, Vec<f64>) {
    let n = x.len();
    let e: Vec<f64> = (0..n)
        .map(|i| x[i] - (2.0 * (1.3 * i as f64).sin() + 0.5))
        .collect();
    let mut s = 0.0;
    let mut g = vec![0.0; n];
    for i in 0..n {
        let c = 1.0 + (i % 5) as f64;
        s = s + 0.5 * c * e[i] * e[i];
        g[i] = g[i] + c * e[i];
    }
    for i in 0..n - 1 {
        s = s + 0.3 * e[i] * e[i + 1];
        g[i] = g[i] + 0.3 * e[i + 1];
        g[i + 1] = g[i + 1] + 0.3 * e[i];
    }
    (s, g)
}

fn cosmap(x: &[f64]) -> (f64, Vec<f64>) {
    let n = x.len();
    let d: Vec<f64> = x.iter().map(|v| 1.0 - 0.6 * v.cos()).collect();
    let mut s = 0.0;
    let mut gd = vec![0.0; n];
    for i in 0..n {
        let t = 0.7 + 0.6 * (i as f64 / (n - 1) as f64);
        let e = d[i] - t;
        s = s + e * e + 0.05 * (e * e) * (e * e);
        gd[i] = gd[i] + 2.0 * e + 0.2 * (e * e) * e;
    }
    for i in 0..n - 1 {
        let e = d[i + 1] - d[i];
        s = s + 0.3 * e * e;
        gd[i + 1] = gd[i + 1] + 0.6 * e;
        gd[i] = gd[i] - 0.6 * e;
    }
    let g = (0..n).map(|i| gd[i] * 0.6 * x[i].sin()).collect();
    (s, g)
}

fn nan_far(x: &[f64]) -> (f64, Vec<f64>) {
    let n = x.len();
    if x.iter().any(|v| v.abs() > 2.0) {
        return (f64::NAN, vec![f64::NAN; n]);
    }
    let mut s = 0.0;
    let mut g = vec![0.0; n];
    for i in 0..n {
        let e = x[i] - 1.5;
        s = s + 10.0 * e * e;
        g[i] = 20.0 * e;
    }
    (s, g)
}

const ROSEN5_X0: [f64; 5] = [-1.2, 1.0, -0.5, 0.8, 1.3];
const ROSEN10_X0: [f64; 10] = [-1.2, 1.0, -0.5, 0.8, 1.3, -0.7, 0.2, 0.9, 1.1, -0.3];
const INF: f64 = f64::INFINITY;

type Objective = fn(&[f64]) -> (f64, Vec<f64>);

struct Case {
    name: &'static str,
    f: Objective,
    x0: Vec<f64>,
    bounds: Vec<(f64, f64)>,
    opts: LbfgsbOptions,
}

fn cases() -> Vec<Case> {
    let d = LbfgsbOptions::default;
    let case = |name, f: Objective, x0: &[f64], bounds: Vec<(f64, f64)>, opts| Case {
        name,
        f,
        x0: x0.to_vec(),
        bounds,
        opts,
    };
    let box5 = |n: usize| vec![(-5.0, 5.0); n];
    let unit = |n: usize| vec![(-1.0, 1.0); n];
    let mut alternating = Vec::new();
    for _ in 0..5 {
        alternating.push((-2.0, 0.7));
        alternating.push((0.2, 2.0));
    }
    let mut fixed = unit(8);
    fixed[2] = (0.25, 0.25);
    vec![
        case("rosen2", rosen, &[-1.2, 1.0], box5(2), d()),
        case("rosen5", rosen, &ROSEN5_X0, box5(5), d()),
        case("rosen10", rosen, &ROSEN10_X0, box5(10), d()),
        case(
            "rosen2_active",
            rosen,
            &[-1.2, 1.0],
            vec![(-2.0, 0.5), (-2.0, 2.0)],
            d(),
        ),
        case(
            "rosen5_active",
            rosen,
            &ROSEN5_X0,
            vec![(-2.0, 0.8); 5],
            d(),
        ),
        case("rosen10_active", rosen, &ROSEN10_X0, alternating, d()),
        case(
            "rosen5_unbounded",
            rosen,
            &ROSEN5_X0,
            vec![(-INF, INF); 5],
            d(),
        ),
        case(
            "rosen5_half_bounded",
            rosen,
            &ROSEN5_X0,
            vec![
                (-INF, 0.9),
                (0.3, INF),
                (-INF, INF),
                (-1.0, INF),
                (-INF, 0.95),
            ],
            d(),
        ),
        case("quadc8", quadc, &[0.0; 8], unit(8), d()),
        case("quadc64", quadc, &[0.0; 64], unit(64), d()),
        case(
            "quadc64_maxcor3",
            quadc,
            &[0.0; 64],
            unit(64),
            LbfgsbOptions { maxcor: 3, ..d() },
        ),
        case(
            "quadc64_unbounded",
            quadc,
            &[0.0; 64],
            vec![(-INF, INF); 64],
            d(),
        ),
        case("cosmap8", cosmap, &[PI / 2.0; 8], vec![(0.0, PI); 8], d()),
        case(
            "cosmap8_tight",
            cosmap,
            &[PI / 2.0; 8],
            vec![(1.2, 2.0); 8],
            d(),
        ),
        case(
            "cosmap16_maxcor5",
            cosmap,
            &[0.3; 16],
            vec![(0.0, PI); 16],
            LbfgsbOptions { maxcor: 5, ..d() },
        ),
        case(
            "rosen10_maxiter",
            rosen,
            &ROSEN10_X0,
            box5(10),
            LbfgsbOptions { maxiter: 5, ..d() },
        ),
        case(
            "rosen10_maxfun",
            rosen,
            &ROSEN10_X0,
            box5(10),
            LbfgsbOptions { maxfun: 10, ..d() },
        ),
        case(
            "quadc8_x0_at_bound",
            quadc,
            &[1.0, -1.0, 1.0, 0.0, -1.0, 1.0, 0.5, -1.0],
            unit(8),
            d(),
        ),
        case(
            "rosen5_x0_outside",
            rosen,
            &[-3.0, 4.0, 0.1, -2.5, 9.0],
            vec![
                (-2.0, 2.0),
                (-1.0, 1.5),
                (0.5, 2.0),
                (-2.0, 2.0),
                (-2.0, 2.0),
            ],
            d(),
        ),
        case("quadc8_fixed", quadc, &[0.0; 8], fixed, d()),
        case(
            "rosen10_tight",
            rosen,
            &ROSEN10_X0,
            box5(10),
            LbfgsbOptions {
                ftol: 0.0,
                gtol: 0.0,
                ..d()
            },
        ),
        case(
            "rosen10_maxls2",
            rosen,
            &ROSEN10_X0,
            box5(10),
            LbfgsbOptions { maxls: 2, ..d() },
        ),
        case("wrong_gradient", wrong_rosen, &[-1.2, 1.0], box5(2), d()),
        case(
            "nan_far",
            nan_far,
            &[-1.0, 0.0, 0.5],
            vec![(-10.0, 10.0); 3],
            d(),
        ),
        case(
            "nan_at_x0",
            nan_far,
            &[0.5, 2.5, -1.0],
            vec![(-10.0, 10.0); 3],
            d(),
        ),
        case(
            "converged_at_x0",
            quadc,
            &[1.0, 0.5],
            vec![(1.0, 2.0), (0.0, 0.5)],
            d(),
        ),
    ]
}

/// SciPy's result for one case, floats decoded from their bit patterns.
struct Reference {
    x: Vec<f64>,
    fun: f64,
    jac: Vec<f64>,
    nfev: u64,
    njev: u64,
    nit: u64,
    status: i64,
    message: String,
    trace: Vec<Vec<u64>>,
}

fn f64_from_bits(v: &Value) -> f64 {
    f64::from_bits(v.as_u64().expect("bit pattern as u64"))
}

fn parse_reference(c: &Value) -> Reference {
    let floats = |k: &str| -> Vec<f64> {
        c[k].as_array()
            .unwrap_or_else(|| panic!("field {k}"))
            .iter()
            .map(f64_from_bits)
            .collect()
    };
    let uint = |k: &str| c[k].as_u64().unwrap_or_else(|| panic!("field {k}"));
    Reference {
        x: floats("x_bits"),
        fun: f64_from_bits(&c["fun_bits"]),
        jac: floats("jac_bits"),
        nfev: uint("nfev"),
        njev: uint("njev"),
        nit: uint("nit"),
        status: c["status"].as_i64().expect("status"),
        message: c["message"].as_str().expect("message").to_owned(),
        trace: c["trace"]
            .as_array()
            .expect("trace")
            .iter()
            .map(|p| {
                p.as_array()
                    .expect("trace point")
                    .iter()
                    .map(|b| bits(f64::from_bits(b.as_u64().expect("bits"))))
                    .collect()
            })
            .collect(),
    }
}

fn run_scipy() -> Value {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/scipy_lbfgsb.py");
    let out = Command::new("python3")
        .arg(script)
        .output()
        .unwrap_or_else(|e| {
            panic!(
                "cannot run python3 ({e}). This test needs python3 with SciPy and NumPy: \
             install them with `python3 -m pip install scipy numpy`"
            )
        });
    if !out.status.success() {
        panic!(
            "{script} failed ({}). This test needs python3 with SciPy and NumPy: install \
             them with `python3 -m pip install scipy numpy`.\nstderr:\n{}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
    }
    serde_json::from_slice(&out.stdout).expect("scipy_lbfgsb.py prints JSON")
}

/// The bits of `v`, every NaN mapped to one pattern: NaN signs and payloads are not part of
/// the contract (x86 and the order of operands decide them; SciPy hands out `-NaN` where
/// the port may hand out `+NaN`).
fn bits(v: f64) -> u64 {
    if v.is_nan() {
        f64::NAN.to_bits()
    } else {
        v.to_bits()
    }
}

fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| bits(*x) == bits(*y))
}

/// `fun` agrees: equal, both NaN, within 1e-8 relative or 1e-12 absolute.
fn close_fun(a: f64, b: f64) -> bool {
    a == b || (a.is_nan() && b.is_nan()) || (a - b).abs() <= (1e-8 * b.abs()).max(1e-12)
}

/// An `x` component agrees: equal, both NaN, or within 1e-6.
fn close_x(a: f64, b: f64) -> bool {
    a == b || (a.is_nan() && b.is_nan()) || (a - b).abs() <= 1e-6
}

#[test]
fn lbfgsb_matches_scipy() {
    let json = run_scipy();
    let version = json["scipy"].as_str().unwrap_or("?").to_owned();
    let refs = json["cases"].as_array().expect("cases");
    let cases = cases();
    let ref_names: Vec<&str> = refs
        .iter()
        .map(|c| c["name"].as_str().expect("name"))
        .collect();
    let our_names: Vec<&str> = cases.iter().map(|c| c.name).collect();
    assert_eq!(our_names, ref_names, "case lists of the two files differ");
    let exact_required = std::env::var("LBFGSB_SCIPY_EXACT").is_ok_and(|v| v == "1");

    println!(
        "SciPy {version}, NumPy {}",
        json["numpy"].as_str().unwrap_or("?")
    );
    println!(
        "{:<20} {:>5} {:>5} {:>5} {:>5} {:>2} {:>2} {:>10}  bit-identical",
        "case", "nfev", "scipy", "nit", "scipy", "st", "sc", "max|dx|"
    );
    let mut failures = Vec::new();
    let mut n_exact = 0;
    let mut worst_ratio = 0.0f64;
    for (case, rj) in cases.iter().zip(refs) {
        let r = parse_reference(rj);
        let mut trace: Vec<Vec<u64>> = Vec::new();
        let mut f = |x: &[f64]| {
            trace.push(x.iter().map(|v| bits(*v)).collect());
            (case.f)(x)
        };
        let ours: LbfgsbResult =
            minimize_lbfgsb(&mut f, &case.x0, &case.bounds, &case.opts).expect("valid input");
        let max_dx = ours
            .x
            .iter()
            .zip(&r.x)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f64, |m, v| if v.is_nan() { m } else { m.max(v) });
        let first_divergence = trace
            .iter()
            .zip(&r.trace)
            .position(|(a, b)| a != b)
            .or_else(|| (trace.len() != r.trace.len()).then(|| trace.len().min(r.trace.len())));
        let exact = first_divergence.is_none()
            && same_bits(&ours.x, &r.x)
            && bits(ours.fun) == bits(r.fun)
            && same_bits(&ours.jac, &r.jac)
            && ours.nfev == r.nfev
            && ours.njev == r.njev
            && ours.nit == r.nit;
        n_exact += usize::from(exact);
        worst_ratio = worst_ratio.max(ours.nfev as f64 / r.nfev as f64);
        println!(
            "{:<20} {:>5} {:>5} {:>5} {:>5} {:>2} {:>2} {:>10.3e}  {}",
            case.name,
            ours.nfev,
            r.nfev,
            ours.nit,
            r.nit,
            ours.status.code(),
            r.status,
            max_dx,
            match first_divergence {
                None if exact => "yes".to_owned(),
                None => "NO (same points, different result)".to_owned(),
                Some(k) => format!("NO (points differ from evaluation {})", k + 1),
            }
        );

        let mut fail = |what: String| failures.push(format!("{}: {what}", case.name));
        if ours.status.code() != r.status || ours.message != r.message {
            fail(format!(
                "status {} {:?} vs SciPy {} {:?}",
                ours.status.code(),
                ours.message,
                r.status,
                r.message
            ));
        }
        if ours.x.len() != r.x.len() || !ours.x.iter().zip(&r.x).all(|(a, b)| close_x(*a, *b)) {
            fail(format!("x {:?} vs SciPy {:?}", ours.x, r.x));
        }
        if !close_fun(ours.fun, r.fun) {
            fail(format!("fun {} vs SciPy {}", ours.fun, r.fun));
        }
        if ours.nfev as f64 > 1.5 * r.nfev as f64 + 1.0 {
            fail(format!(
                "nfev {} vs SciPy {} (more than 1.5x + 1)",
                ours.nfev, r.nfev
            ));
        }
        if ours.njev != ours.nfev {
            fail(format!("njev {} != nfev {}", ours.njev, ours.nfev));
        }
        if exact_required && !exact {
            fail("not bit-identical (LBFGSB_SCIPY_EXACT=1)".to_owned());
        }
    }
    println!(
        "{n_exact} of {} cases bit-identical to SciPy {version}; worst nfev ratio {worst_ratio:.3}",
        cases.len()
    );
    assert!(
        failures.is_empty(),
        "differences from SciPy:\n{}",
        failures.join("\n")
    );
}
