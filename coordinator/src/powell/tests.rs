//! Unit tests of the Powell driver. Expected counts marked "SciPy 1.17.1" were produced by
//! `scipy.optimize.minimize(..., method="Powell")` on the same function and start.

use super::*;

fn quad(x: &[f64]) -> f64 {
    let a = x[0] - 1.0;
    let b = x[1] + 2.0;
    let c = x[2] - 0.5;
    a * a + 3.0 * b * b + 0.5 * c * c + 0.8 * a * b + 0.3 * b * c
}

#[test]
fn quadratic_minimum_found() {
    let mut f = quad;
    let r = minimize_powell(&mut f, &[0.0, 0.0, 0.0], &PowellOptions::default()).expect("runs");
    assert_eq!(r.status, PowellStatus::Success);
    assert!(r.success());
    assert_eq!(r.message, "Optimization terminated successfully.");
    for (xi, ei) in r.x.iter().zip([1.0, -2.0, 0.5]) {
        assert!((xi - ei).abs() < 1e-3, "{:?}", r.x);
    }
    assert!(r.fun < 1e-8, "{}", r.fun);
    assert!(r.nit >= 1 && r.nfev > r.nit);
    assert_eq!(r.direc.len(), 3);
}

#[test]
fn maxfev_is_respected_with_status_1() {
    for maxfev in [1, 2, 5, 17, 40] {
        let mut calls = 0usize;
        let mut f = |x: &[f64]| {
            calls += 1;
            quad(x)
        };
        let opts = PowellOptions {
            maxfev: Some(maxfev),
            ..Default::default()
        };
        let r = minimize_powell(&mut f, &[0.0, 0.0, 0.0], &opts).expect("runs");
        assert_eq!(r.status, PowellStatus::MaxFev, "maxfev {maxfev}");
        assert_eq!(r.status.code(), 1);
        assert_eq!(
            r.message,
            "Maximum number of function evaluations has been exceeded."
        );
        assert_eq!(r.nfev, maxfev);
        assert_eq!(calls, maxfev);
        // The returned value belongs to the returned point.
        assert_eq!(r.fun.to_bits(), quad(&r.x).to_bits());
    }
}

#[test]
fn maxiter_gives_status_2() {
    let mut f = quad;
    let opts = PowellOptions {
        maxiter: Some(1),
        ..Default::default()
    };
    let r = minimize_powell(&mut f, &[0.0, 0.0, 0.0], &opts).expect("runs");
    assert_eq!((r.status, r.nit), (PowellStatus::MaxIter, 1));
    assert_eq!(r.message, "Maximum number of iterations has been exceeded.");
    // maxiter = 0 still makes one iteration, as SciPy (the test follows the sweep).
    let opts = PowellOptions {
        maxiter: Some(0),
        ..Default::default()
    };
    let r = minimize_powell(&mut f, &[0.0, 0.0, 0.0], &opts).expect("runs");
    assert_eq!((r.status, r.nit), (PowellStatus::MaxIter, 1));
}

#[test]
fn invalid_options_are_errors_before_any_evaluation() {
    let mut calls = 0usize;
    let mut f = |_: &[f64]| {
        calls += 1;
        0.0
    };
    let bad = PowellOptions {
        xtol: f64::NAN,
        ..Default::default()
    };
    let e = minimize_powell(&mut f, &[0.0], &bad).expect_err("invalid");
    assert!(matches!(
        e,
        PowellError::InvalidOption { field: "xtol", .. }
    ));
    assert!(e.to_string().contains("xtol"), "{e}");
    let bad = PowellOptions {
        direc: Some(vec![vec![1.0, 1.0], vec![1.0, 1.0]]),
        ..Default::default()
    };
    let e = minimize_powell(&mut f, &[0.0, 0.0], &bad).expect_err("singular");
    assert!(matches!(
        e,
        PowellError::InvalidOption { field: "direc", .. }
    ));
    let e = minimize_powell(&mut f, &[], &PowellOptions::default()).expect_err("empty");
    assert_eq!(e, PowellError::EmptyX0);
    assert_eq!(calls, 0);
}

#[test]
fn nan_everywhere_matches_scipy() {
    // SciPy 1.17.1, x0 = [1, 2]: status 3, nit 1, nfev 7, x = [nan, nan], fun nan.
    let mut f = |_: &[f64]| f64::NAN;
    let r = minimize_powell(&mut f, &[1.0, 2.0], &PowellOptions::default()).expect("runs");
    assert_eq!(r.status, PowellStatus::Nan);
    assert_eq!(r.status.code(), 3);
    assert_eq!(r.message, "NaN result encountered.");
    assert_eq!((r.nit, r.nfev), (1, 7));
    assert!(r.fun.is_nan() && r.x.iter().all(|v| v.is_nan()));
    assert_eq!(r.direc, vec![vec![1.0, 0.0], vec![0.0, 1.0]]);
}

#[test]
fn infinite_everywhere_matches_scipy() {
    // SciPy 1.17.1, x0 = [1, 2]: status 1, nit 285, nfev 2000, x = x0, fun inf.
    let mut f = |_: &[f64]| f64::INFINITY;
    let r = minimize_powell(&mut f, &[1.0, 2.0], &PowellOptions::default()).expect("runs");
    assert_eq!(r.status, PowellStatus::MaxFev);
    assert_eq!((r.nit, r.nfev), (285, 2000));
    assert_eq!(r.x, vec![1.0, 2.0]);
    assert_eq!(r.fun, f64::INFINITY);
}

#[test]
fn nan_region_matches_scipy() {
    // SciPy 1.17.1, x0 = [0, 0]: status 0, nit 2, nfev 31, x ~ [1, 0.5].
    let mut f = |x: &[f64]| {
        if x[0].abs() > 3.0 || x[1].abs() > 3.0 {
            f64::NAN
        } else {
            (x[0] - 1.0) * (x[0] - 1.0) + (x[1] - 0.5) * (x[1] - 0.5)
        }
    };
    let r = minimize_powell(&mut f, &[0.0, 0.0], &PowellOptions::default()).expect("runs");
    assert_eq!(r.status, PowellStatus::Success);
    assert_eq!((r.nit, r.nfev), (2, 31));
    assert!((r.x[0] - 1.0).abs() < 1e-6 && (r.x[1] - 0.5).abs() < 1e-6);
}

#[test]
fn ever_decreasing_objective_is_scipys_bracket_runtime_error() {
    // SciPy 1.17.1 with maxfev = 100000 raises RuntimeError("No valid bracket ...") after
    // 2006 evaluations of f(x) = -(number of calls so far).
    let mut calls = 0.0f64;
    let mut f = |_: &[f64]| {
        calls += 1.0;
        -calls
    };
    let opts = PowellOptions {
        maxfev: Some(100_000),
        ..Default::default()
    };
    let e = minimize_powell(&mut f, &[1.0, 2.0], &opts).expect_err("bracket error");
    assert_eq!(e, PowellError::BracketIterationLimit { nfev: 2006 });
    assert!(e.to_string().starts_with(MSG_BRACKET_LIMIT));
    // With the default budget SciPy stops on maxfev first.
    calls = 0.0;
    let mut f = |_: &[f64]| {
        calls += 1.0;
        -calls
    };
    let r = minimize_powell(&mut f, &[1.0, 2.0], &PowellOptions::default()).expect("runs");
    assert_eq!((r.status, r.nfev), (PowellStatus::MaxFev, 2000));
}

#[test]
fn trajectory_is_bit_identical_across_runs() {
    let run = || {
        let mut seen: Vec<Vec<u64>> = Vec::new();
        let mut f = |x: &[f64]| {
            seen.push(x.iter().map(|v| v.to_bits()).collect());
            let s: f64 = x.iter().map(|v| (1.0 - 0.6 * v.cos() - 0.9).powi(2)).sum();
            s + 0.1 * (x[0] - x[1]).sin()
        };
        let r = minimize_powell(&mut f, &[1.5, 1.5, 1.5], &PowellOptions::default()).expect("runs");
        (
            seen,
            r.x.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            r.nfev,
        )
    };
    let a = run();
    let b = run();
    assert_eq!(a, b);
    assert_eq!(a.0.len(), a.2);
}

#[test]
fn fallible_objective_aborts_with_its_error() {
    #[derive(Debug, PartialEq)]
    struct WorkerDown;
    let mut calls = 0usize;
    let mut f = |x: &[f64]| {
        calls += 1;
        if calls == 10 {
            Err(WorkerDown)
        } else {
            Ok(quad(x))
        }
    };
    let e = try_minimize_powell(&mut f, &[0.0, 0.0, 0.0], &PowellOptions::default())
        .expect_err("aborts");
    assert_eq!(
        e,
        TryPowellError::Objective {
            error: WorkerDown,
            nfev: 10
        }
    );
    assert_eq!(calls, 10);

    // A never-failing fallible objective makes exactly the infallible search.
    let mut g = |x: &[f64]| Ok::<f64, WorkerDown>(quad(x));
    let a = try_minimize_powell(&mut g, &[0.0, 0.0, 0.0], &PowellOptions::default()).expect("runs");
    let mut h = quad;
    let b = minimize_powell(&mut h, &[0.0, 0.0, 0.0], &PowellOptions::default()).expect("runs");
    assert_eq!(a, b);
}

#[test]
fn option_errors_pass_through_the_fallible_api() {
    let mut g = |x: &[f64]| Ok::<f64, String>(x[0]);
    let e = try_minimize_powell(
        &mut g,
        &[0.0],
        &PowellOptions {
            maxfev: Some(0),
            ..Default::default()
        },
    )
    .expect_err("invalid");
    assert!(matches!(
        e,
        TryPowellError::Powell(PowellError::InvalidOption {
            field: "maxfev",
            ..
        })
    ));
}

#[test]
fn custom_direc_is_used_and_updated() {
    let mut f = quad;
    let d = vec![
        vec![0.0, 0.0, 2.0],
        vec![1.0, 1.0, 0.0],
        vec![0.0, 1.0, 0.0],
    ];
    let opts = PowellOptions {
        direc: Some(d.clone()),
        ..Default::default()
    };
    let r = minimize_powell(&mut f, &[0.0, 0.0, 0.0], &opts).expect("runs");
    assert_eq!(r.status, PowellStatus::Success);
    assert!(r.fun < 1e-8);
    assert_ne!(r.direc, d);
}

#[test]
fn dyn_objective_works() {
    struct Counter(usize);
    impl Objective for Counter {
        fn evaluate(&mut self, x: &[f64]) -> f64 {
            self.0 += 1;
            (x[0] - 2.0) * (x[0] - 2.0)
        }
    }
    let mut c = Counter(0);
    let obj: &mut dyn Objective = &mut c;
    let r = minimize_powell(obj, &[0.0], &PowellOptions::default()).expect("runs");
    assert!((r.x[0] - 2.0).abs() < 1e-4);
    assert_eq!(c.0, r.nfev);
}
