//! Ad-hoc probe: time per contact update vs column size (is the step memory-bound?).
//! `PROBE_STEPS=n` runs n steps of the default column only (for instruction counting).
use std::time::Instant;
use worker::dem::{self, Drive, Plan};
use worker::experiment::{ColumnShape, Experiment};

fn main() {
    let fixed: Option<usize> = std::env::var("PROBE_STEPS").ok().and_then(|s| s.parse().ok());
    let sizes: &[(usize, usize)] = if fixed.is_some() { &[(3, 50)] } else { &[(2, 10), (2, 25), (3, 50), (4, 100)] };
    for &(k, n) in sizes {
        let mut exp = Experiment::default();
        exp.column = ColumnShape { k, n, buffer: 2, crystal: 2, detector: n - 6 };
        let p = dem::prepare(&exp.column, &exp.material, exp.confining_stress).unwrap();
        let plan = Plan::new(&p, &exp).unwrap();
        let mut asm = p.pulse_assembly(&exp.cell_layer_densities(&[1.0, 1.0]));
        asm.set_dt(plan.dt);
        asm.set_drive(Some(Drive { axis: 2, amplitude: plan.amplitude, omega: plan.w_p }));
        let contacts = asm.contacts().len();
        let steps = fixed.unwrap_or(20_000_000 / contacts);
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let mut best = f64::INFINITY;
        for _ in 0..if fixed.is_some() { 1 } else { 3 } {
            let t = Instant::now();
            pool.install(|| for _ in 0..steps { asm.step() });
            best = best.min(t.elapsed().as_secs_f64());
        }
        println!("K={k} N={n}: {contacts} contacts, {:.1} ns/contact-step, {:.1} us/step", best / steps as f64 / contacts as f64 * 1e9, best / steps as f64 * 1e6);
    }
}
