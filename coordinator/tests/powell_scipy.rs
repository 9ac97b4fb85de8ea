//! Compares `coordinator::powell::minimize_powell` with SciPy's
//! `scipy.optimize.minimize(method="Powell")`, run by `tests/scipy_powell.py`.
//!
//! Requires `python3` with NumPy and SciPy (`python3 -m pip install scipy numpy`); without
//! them this test fails, it never passes silently. Set `POWELL_SCIPY_EXACT=1` to also
//! require bit-identical results (x, fun, direc) and equal nfev/nit.

use std::f64::consts::PI;
use std::process::Command;

use coordinator::powell::{minimize_powell, PowellOptions, PowellResult};
use serde_json::Value;

// The objectives, written exactly as in scipy_powell.py (same operations, same order).

fn rosen(x: &[f64]) -> f64 {
    let mut s = 0.0;
    for i in 0..x.len() - 1 {
        let a = x[i + 1] - x[i] * x[i];
        let b = 1.0 - x[i];
        s = s + 100.0 * a * a + b * b;
    }
    s
}

fn quad(x: &[f64]) -> f64 {
    let e: Vec<f64> = x
        .iter()
        .enumerate()
        .map(|(i, xi)| xi - (0.3 * i as f64 - 0.5))
        .collect();
    let mut s = 0.0;
    for (i, ei) in e.iter().enumerate() {
        s += (i as f64 + 1.0) * ei * ei;
    }
    for w in e.windows(2) {
        s += 0.4 * w[0] * w[1];
    }
    s
}

fn cosmap(x: &[f64]) -> f64 {
    let n = x.len();
    let d: Vec<f64> = x.iter().map(|v| 1.0 - 0.6 * v.cos()).collect();
    let mut s = 0.0;
    for (i, di) in d.iter().enumerate() {
        let t = 0.7 + 0.6 * (i as f64 / (n - 1) as f64);
        let e = di - t;
        s = s + e * e + 0.05 * (e * e) * (e * e);
    }
    for w in d.windows(2) {
        let e = w[1] - w[0];
        s += 0.3 * e * e;
    }
    s
}

fn nan_region(x: &[f64]) -> f64 {
    if x[0].abs() > 3.0 || x[1].abs() > 3.0 {
        return f64::NAN;
    }
    let a = x[0] - 1.0;
    let b = x[1] - 0.5;
    a * a + b * b
}

const ROSEN8_X0: [f64; 8] = [-1.2, 1.0, -0.5, 0.8, 1.3, -0.7, 0.2, 0.9];

fn quad_direc() -> Vec<Vec<f64>> {
    vec![
        vec![0.0, 0.0, 2.0, 0.0, 0.0],
        vec![1.0, 1.0, 0.0, 0.0, 0.0],
        vec![0.0, 1.0, 0.0, 0.0, 0.0],
        vec![0.0, 0.0, 0.0, 1.0, -1.0],
        vec![0.0, 0.0, 0.0, 0.5, 0.5],
    ]
}

struct Case {
    name: &'static str,
    f: fn(&[f64]) -> f64,
    x0: Vec<f64>,
    opts: PowellOptions,
}

fn cases() -> Vec<Case> {
    let half_pi = PI / 2.0;
    let d = PowellOptions::default;
    let case = |name, f, x0: Vec<f64>, opts| Case { name, f, x0, opts };
    vec![
        case("rosen2", rosen, vec![-1.2, 1.0], d()),
        case("rosen8", rosen, ROSEN8_X0.to_vec(), d()),
        case("quad5", quad, vec![0.0; 5], d()),
        case("cosmap4", cosmap, vec![half_pi; 4], d()),
        case("cosmap6", cosmap, vec![half_pi; 6], d()),
        case("cosmap8", cosmap, vec![half_pi; 8], d()),
        case(
            "rosen2_tight",
            rosen,
            vec![-1.2, 1.0],
            PowellOptions {
                xtol: 1e-8,
                ftol: 1e-12,
                ..d()
            },
        ),
        case(
            "cosmap8_loose",
            cosmap,
            vec![half_pi; 8],
            PowellOptions {
                xtol: 1e-2,
                ftol: 1e-3,
                ..d()
            },
        ),
        case(
            "quad5_direc",
            quad,
            vec![0.0; 5],
            PowellOptions {
                direc: Some(quad_direc()),
                ..d()
            },
        ),
        case(
            "quad5_maxfev",
            quad,
            vec![0.0; 5],
            PowellOptions {
                maxfev: Some(37),
                ..d()
            },
        ),
        case(
            "rosen2_maxiter",
            rosen,
            vec![-1.2, 1.0],
            PowellOptions {
                maxiter: Some(3),
                ..d()
            },
        ),
        case(
            "rosen8_maxfev_maxiter",
            rosen,
            ROSEN8_X0.to_vec(),
            PowellOptions {
                maxfev: Some(5000),
                maxiter: Some(10),
                ..d()
            },
        ),
        case("nan_region", nan_region, vec![0.0, 0.0], d()),
        case("nan_everywhere", |_| f64::NAN, vec![1.0, 2.0], d()),
        case("inf_everywhere", |_| f64::INFINITY, vec![1.0, 2.0], d()),
    ]
}

/// SciPy's result for one case, floats decoded from their bit patterns.
struct Reference {
    x: Vec<f64>,
    fun: f64,
    nfev: usize,
    nit: usize,
    status: i32,
    message: String,
    direc: Vec<Vec<f64>>,
}

fn f64_from_bits(v: &Value) -> f64 {
    f64::from_bits(v.as_u64().expect("bit pattern as u64"))
}

fn parse_reference(c: &Value) -> Reference {
    let arr = |k: &str| {
        c[k].as_array()
            .unwrap_or_else(|| panic!("field {k}"))
            .clone()
    };
    Reference {
        x: arr("x_bits").iter().map(f64_from_bits).collect(),
        fun: f64_from_bits(&c["fun_bits"]),
        nfev: c["nfev"].as_u64().expect("nfev") as usize,
        nit: c["nit"].as_u64().expect("nit") as usize,
        status: c["status"].as_i64().expect("status") as i32,
        message: c["message"].as_str().expect("message").to_owned(),
        direc: arr("direc_bits")
            .iter()
            .map(|row| {
                row.as_array()
                    .expect("direc row")
                    .iter()
                    .map(f64_from_bits)
                    .collect()
            })
            .collect(),
    }
}

fn run_scipy() -> Value {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/scipy_powell.py");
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
    serde_json::from_slice(&out.stdout).expect("scipy_powell.py prints JSON")
}

fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// Equal, or both NaN, or within `tol * (1 + |b|)`.
fn close(a: f64, b: f64, tol: f64) -> bool {
    a == b || (a.is_nan() && b.is_nan()) || (a - b).abs() <= tol * (1.0 + b.abs())
}

#[test]
fn powell_matches_scipy() {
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
    let exact_required = std::env::var("POWELL_SCIPY_EXACT").is_ok_and(|v| v == "1");

    println!(
        "SciPy {version}, NumPy {}",
        json["numpy"].as_str().unwrap_or("?")
    );
    println!(
        "{:<22} {:>6} {:>6} {:>5} {:>5} {:>3} {:>3}  {:>12}  bit-identical",
        "case", "nfev", "scipy", "nit", "scipy", "st", "sc", "max|dx|"
    );
    let mut failures = Vec::new();
    let mut all_exact = true;
    for (case, rj) in cases.iter().zip(refs) {
        let r = parse_reference(rj);
        let mut f = case.f;
        let ours: PowellResult =
            minimize_powell(&mut f, &case.x0, &case.opts).expect("valid options");
        let max_dx = ours
            .x
            .iter()
            .zip(&r.x)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f64, |m, v| if v.is_nan() { m } else { m.max(v) });
        let exact = same_bits(&ours.x, &r.x)
            && ours.fun.to_bits() == r.fun.to_bits()
            && ours.nfev == r.nfev
            && ours.nit == r.nit
            && ours.direc.len() == r.direc.len()
            && ours
                .direc
                .iter()
                .zip(&r.direc)
                .all(|(a, b)| same_bits(a, b));
        all_exact &= exact;
        println!(
            "{:<22} {:>6} {:>6} {:>5} {:>5} {:>3} {:>3}  {:>12.3e}  {}",
            case.name,
            ours.nfev,
            r.nfev,
            ours.nit,
            r.nit,
            ours.status.code(),
            r.status,
            max_dx,
            if exact { "yes" } else { "NO" }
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
        // Tolerances consistent with the options: 10 xtol on x, 10 ftol on fun (relative).
        let xtol = 10.0 * case.opts.xtol;
        let ftol = 10.0 * case.opts.ftol;
        if ours.x.len() != r.x.len() || !ours.x.iter().zip(&r.x).all(|(a, b)| close(*a, *b, xtol)) {
            fail(format!("x {:?} vs SciPy {:?}", ours.x, r.x));
        }
        if !close(ours.fun, r.fun, ftol) {
            fail(format!("fun {} vs SciPy {}", ours.fun, r.fun));
        }
        let slack = (r.nfev as f64 * 0.1).ceil() as usize;
        if ours.nfev.abs_diff(r.nfev) > slack {
            fail(format!(
                "nfev {} vs SciPy {} (more than 10%)",
                ours.nfev, r.nfev
            ));
        }
        if exact_required && !exact {
            fail("not bit-identical (POWELL_SCIPY_EXACT=1)".to_owned());
        }
    }
    println!(
        "all cases bit-identical to SciPy {version}: {}",
        if all_exact { "yes" } else { "no" }
    );
    assert!(
        failures.is_empty(),
        "differences from SciPy:\n{}",
        failures.join("\n")
    );
}
