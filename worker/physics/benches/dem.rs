//! Criterion kernels of the DEM (issue 2): one velocity Verlet step of the default column
//! (K=3, N=50, P-wave, SPEC defaults) on one and two threads, and one whole pulse.
#![allow(missing_docs)]

use criterion::{criterion_group, criterion_main, Criterion};
use physics::dem::{self, Drive, Plan};
use physics::experiment::Experiment;

fn bench_step(c: &mut Criterion) {
    let exp = Experiment::default();
    let prepared = dem::prepare(
        &exp.column,
        &exp.material,
        exp.confining_stress,
        exp.lateral,
    )
    .expect("prepare");
    let plan = Plan::new(&prepared, &exp).expect("plan");
    let densities = vec![1.0; exp.column.crystal];
    for threads in [1usize, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        let mut asm = prepared.pulse_assembly(&exp.cell_layer_densities(&densities));
        asm.set_dt(plan.dt);
        asm.set_drive(Some(Drive {
            axis: 2,
            amplitude: plan.amplitude,
            omega: plan.w_p,
        }));
        c.bench_function(&format!("dem::step/default/threads={threads}"), |b| {
            pool.install(|| b.iter(|| asm.step()))
        });
    }
    let mut group = c.benchmark_group("dem::simulate");
    group.sample_size(10);
    for threads in [1usize, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        group.bench_function(format!("default/threads={threads}"), |b| {
            pool.install(|| {
                b.iter(|| dem::simulate(&prepared, &exp, &plan, &densities).expect("run"))
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_step);
criterion_main!(benches);
