//! The cost of the spectrum against the whole evaluation (issue 3: FFT and band integration
//! under 5 % of an evaluation). Default experiment (K = 3, N = 50, P wave, detector window,
//! no taper), the five stripes Gamma_1..5:
//!
//! - `spectrum/detector_bands`: `Spectrum::compute` (window, 2D DFT, `|V|^2`) plus the band
//!   integrals, on a recording simulated once in setup;
//! - `spectrum/full_hann_bands`: the same on the full window with the Hann taper (the largest
//!   array a default experiment transforms);
//! - `evaluation/default`: `evaluation::evaluate`, pulse simulation included (preparation and
//!   plan excluded: a worker caches them per experiment).
//!
//! `cargo bench -p worker --bench spectrum`; the share is the ratio of the medians.
#![allow(missing_docs)]

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use physics::evaluation::{evaluate, PreparedExperiment};
use physics::experiment::{Experiment, Taper, Window};
use physics::spectrum::{Band, Spectrum};

fn bench_spectrum(c: &mut Criterion) {
    let exp = Experiment::default();
    let prep = PreparedExperiment::new(&exp).expect("prepare");
    let densities = [0.4, 1.6, 0.7, 1.3, 1.0, 0.5, 1.5, 0.9];
    let bands: Vec<Band> = (1..=5).map(Band::stripe).collect();
    let rec = evaluate(&prep, &densities, &bands)
        .expect("evaluate")
        .recording;

    let mut g = c.benchmark_group("spectrum");
    g.bench_function("detector_bands", |b| {
        b.iter(|| {
            let s = Spectrum::compute(black_box(&rec), &exp.column, exp.window, exp.taper)
                .expect("spectrum");
            black_box(s.band_energies(&bands, exp.direction))
        })
    });
    g.bench_function("full_hann_bands", |b| {
        b.iter(|| {
            let s = Spectrum::compute(black_box(&rec), &exp.column, Window::Full, Taper::Hann)
                .expect("spectrum");
            black_box(s.band_energies(&bands, exp.direction))
        })
    });
    g.finish();

    let mut g = c.benchmark_group("evaluation");
    g.sample_size(10)
        .measurement_time(Duration::from_secs(30))
        .warm_up_time(Duration::from_secs(3));
    g.bench_function("default", |b| {
        b.iter(|| black_box(evaluate(&prep, black_box(&densities), &bands).expect("evaluate")))
    });
    g.finish();
}

criterion_group!(benches, bench_spectrum);
criterion_main!(benches);
