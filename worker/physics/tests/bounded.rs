//! Bounded work (issue 17): a cancelled preparation, time-step estimate or pulse stops within
//! a fraction of a second, an uncancelled token changes no bit, and a plan whose counts do
//! not fit is refused naming the field instead of wrapping. Run in release:
//! `cargo test --release -p physics --test bounded -- --nocapture` prints the latencies.

use std::sync::Arc;
use std::time::{Duration, Instant};

use physics::dem::{self, Plan};
use physics::evaluation::{self, PreparedExperiment};
use physics::experiment::{ColumnShape, Experiment, Lateral};
use physics::spectrum::Band;
use physics::{Cancel, Error};

/// A column whose preparation takes seconds: the full lateral cell of a long column.
fn slow_column() -> Experiment {
    Experiment {
        column: ColumnShape {
            k: 3,
            n: 400,
            buffer: 2,
            crystal: 8,
            detector: 388,
        },
        lateral: Lateral::Full,
        ..Experiment::default()
    }
}

/// Runs `work` on a thread, cancels its token after `after`, and returns its result and the
/// time from the cancellation to its end.
fn cancel_after<T: Send + 'static>(
    after: Duration,
    work: impl FnOnce(Cancel) -> T + Send + 'static,
) -> (T, Duration) {
    let cancel = Cancel::new();
    let handle = std::thread::spawn({
        let cancel = cancel.clone();
        move || {
            let out = work(cancel);
            (out, Instant::now())
        }
    });
    std::thread::sleep(after);
    let at = Instant::now();
    cancel.cancel();
    let (out, ended) = handle.join().expect("join");
    (out, ended.saturating_duration_since(at))
}

#[test]
fn a_cancelled_preparation_stops_at_once() {
    let exp = slow_column();
    // Cancelled before it starts: no step is taken.
    let cancel = Cancel::new();
    cancel.cancel();
    let t = Instant::now();
    let err = evaluation::prepare_column_cancellable(&exp, &cancel).expect_err("cancelled");
    assert!(matches!(err, Error::Cancelled(_)), "{err}");
    assert!(
        err.to_string().contains("preparation stopped after 0"),
        "{err}"
    );
    assert!(t.elapsed() < Duration::from_secs(5), "{:?}", t.elapsed());

    // Cancelled while it runs.
    let (result, latency) = cancel_after(Duration::from_millis(300), move |c| {
        evaluation::prepare_column_cancellable(&exp, &c)
    });
    let err = result.expect_err("cancelled");
    assert!(matches!(err, Error::Cancelled(_)), "{err}");
    println!(
        "preparation of 14,400 spheres stopped {:.1} ms after the cancellation ({err})",
        latency.as_secs_f64() * 1e3
    );
    assert!(latency < Duration::from_secs(2), "{latency:?}");
}

#[test]
fn a_cancelled_pulse_stops_at_once_and_an_uncancelled_token_changes_no_bit() {
    // A long reduced column: cheap to prepare, a pulse of ~60,000 steps.
    let exp = Experiment {
        column: ColumnShape {
            k: 3,
            n: 1000,
            buffer: 2,
            crystal: 8,
            detector: 988,
        },
        ..Experiment::default()
    };
    let prep = Arc::new(PreparedExperiment::new(&exp).expect("prepare"));
    let densities = [1.0, 0.4, 1.6, 1.0, 1.0, 1.0, 1.0, 0.7];
    let (result, latency) = cancel_after(Duration::from_millis(300), {
        let prep = prep.clone();
        move |c| evaluation::evaluate_cancellable(&prep, &densities, &[Band::stripe(1)], &c)
    });
    let err = result.expect_err("cancelled");
    assert!(matches!(err, Error::Cancelled(_)), "{err}");
    assert!(err.to_string().contains("pulse stopped at sample"), "{err}");
    println!(
        "pulse of {} steps stopped {:.1} ms after the cancellation ({err})",
        prep.plan.steps,
        latency.as_secs_f64() * 1e3
    );
    assert!(latency < Duration::from_secs(1), "{latency:?}");

    // The default column with and without a (live) token: the same bits.
    let exp = Experiment::default();
    let bands: Vec<Band> = (1..=5).map(Band::stripe).collect();
    let plain = PreparedExperiment::new(&exp).expect("prepare");
    let a = evaluation::evaluate(&plain, &densities, &bands).expect("evaluate");
    let token = Cancel::new();
    let tokened = PreparedExperiment::new_cancellable(&exp, &token).expect("prepare");
    let b =
        evaluation::evaluate_cancellable(&tokened, &densities, &bands, &token).expect("evaluate");
    assert_eq!(plain.plan, tokened.plan);
    assert_eq!(
        plain.column.overlap.to_bits(),
        tokened.column.overlap.to_bits()
    );
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&a.band_energy), bits(&b.band_energy));
    assert_eq!(bits(&a.recording.velocity), bits(&b.recording.velocity));
}

#[test]
fn a_cancelled_time_step_estimate_stops() {
    let exp = Experiment::default();
    let column = evaluation::prepare_column(&exp).expect("prepare");
    let cancel = Cancel::new();
    cancel.cancel();
    let err = Plan::new_cancellable(&column, &exp, &cancel).expect_err("cancelled");
    assert!(
        err.to_string()
            .contains("time-step estimate stopped at Lanczos step 0"),
        "{err}"
    );
    // A child token stops with its parent.
    let parent = Cancel::new();
    let child = parent.child();
    parent.cancel();
    let err = dem::prepare_cancellable(
        &exp.column,
        &exp.material,
        exp.confining_stress,
        exp.lateral,
        &child,
    )
    .expect_err("cancelled");
    assert!(matches!(err, Error::Cancelled(_)), "{err}");
}

#[test]
fn plans_too_large_to_count_name_their_field() {
    let exp = Experiment::default();
    let column = evaluation::prepare_column(&exp).expect("prepare");
    for (f, field) in [
        (
            &(|e: &mut Experiment| e.pulse.frequency_ratio = 5e-324) as &dyn Fn(&mut Experiment),
            "pulse.frequency_ratio",
        ),
        (
            &|e: &mut Experiment| e.time_step_safety = 1e-300,
            "time_step_safety",
        ),
        (
            &|e: &mut Experiment| e.material.rolling_stiffness = 1e300,
            "material.rolling_stiffness",
        ),
    ] {
        let mut e = exp.clone();
        f(&mut e);
        e.validate().expect("valid physics");
        // The rolling stiffness is part of the column: plan it on its own preparation.
        let col = if e.material != exp.material {
            evaluation::prepare_column(&e).expect("prepare")
        } else {
            column.clone()
        };
        let err = Plan::new(&col, &e).expect_err("too large");
        assert!(matches!(err, Error::TooLarge { .. }), "{err}");
        assert_eq!(err.field(), Some(field), "{err}");
    }
}
