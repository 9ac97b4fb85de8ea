//! The screen of binary layouts (SPEC section 7): every crystal layer at `dmin` (`X = 0`)
//! or `dmax` (`X = pi`); a layout is a bit mask, bit `i` set when layer `i` is dense.
//!
//! The screen is a state machine that hands out batches of layouts and takes their values
//! back; it never looks at a clock or at the order values arrive in, so the layouts it asks
//! for are a function of the job and the values alone, and a batch can go to the whole pool
//! at once.
//!
//! - Exhaustive (`2^Nc <= budget`): one batch, every layout in increasing mask order.
//! - Seeded (else): bit-flip steepest descent by [`WALKERS`] walkers at once. Each round
//!   asks, for every walker in order, for its layout (when new) and its `Nc` neighbours
//!   not evaluated yet (bit `0` to `Nc - 1`); a walker then moves to its best neighbour if
//!   that is strictly lower than where it stands, else it stands on a local minimum and
//!   restarts from a fresh seeded layout. The screen ends when the budget of distinct
//!   layouts is spent (the last round cut to fit) or no walker can go on.
//!
//! Ties go to the earlier layout in the screen's order; NaN (a failed simulation) is never
//! lower than anything.

use std::collections::HashMap;

use super::seeds::SplitMix64;

/// Walkers of the seeded screen. A constant, not the pool's size: the layouts asked for
/// must not depend on the pool.
pub const WALKERS: usize = 8;

/// Largest `Nc` a screen handles (a layout is a `u64` mask).
pub const MAX_LAYERS: usize = 64;

/// Attempts to draw a layout not yet evaluated before a walker gives up.
const DRAWS: usize = 64;

/// The unknowns of a layout: `0` for a light layer, `pi` for a dense one.
pub fn layout_x(layout: u64, nc: usize) -> Vec<f64> {
    (0..nc)
        .map(|i| {
            if layout >> i & 1 == 1 {
                std::f64::consts::PI
            } else {
                0.0
            }
        })
        .collect()
}

#[derive(Debug, Clone)]
struct Walker {
    at: u64,
    retired: bool,
}

/// The screen's state.
#[derive(Debug, Clone)]
pub struct Screen {
    nc: usize,
    budget: u64,
    exhaustive: bool,
    rng: SplitMix64,
    walkers: Vec<Walker>,
    /// Layouts asked for, in the screen's order (a layout's rank is its `step`).
    order: Vec<u64>,
    /// Values handed back, by layout.
    values: HashMap<u64, f64>,
    /// The batch handed out and not yet answered.
    pending: Vec<u64>,
    started: bool,
}

/// `a` is strictly better than `b` (NaN never is).
fn better(a: f64, b: f64) -> bool {
    a < b || (!a.is_nan() && b.is_nan())
}

impl Screen {
    /// A screen of `nc` layers within `budget` layouts (`2 <= budget`, `1 <= nc <=
    /// MAX_LAYERS`; checked by the job's validation).
    pub fn new(nc: usize, budget: u64, seed: u64) -> Screen {
        let exhaustive = nc < 64 && (1u64 << nc) <= budget;
        Screen {
            nc,
            budget,
            exhaustive,
            rng: SplitMix64::new(seed),
            walkers: Vec::new(),
            order: Vec::new(),
            values: HashMap::new(),
            pending: Vec::new(),
            started: false,
        }
    }

    /// Whether every layout is screened.
    pub fn is_exhaustive(&self) -> bool {
        self.exhaustive
    }

    /// Most layouts the screen asks for.
    pub fn total(&self) -> u64 {
        if self.exhaustive {
            1u64 << self.nc
        } else {
            self.budget
        }
    }

    /// Layouts asked for so far.
    pub fn asked(&self) -> u64 {
        self.order.len() as u64
    }

    fn mask(&self) -> u64 {
        if self.nc == 64 {
            u64::MAX
        } else {
            (1u64 << self.nc) - 1
        }
    }

    fn left(&self) -> usize {
        usize::try_from(self.budget.saturating_sub(self.asked())).unwrap_or(usize::MAX)
    }

    /// A seeded layout not asked for yet, or `None` after [`DRAWS`] tries. Only called with
    /// every asked layout answered (before the first batch, or between batches), so `values`
    /// holds them all: the check is O(1) whatever the budget.
    fn draw(&mut self, also_taken: &[u64]) -> Option<u64> {
        debug_assert!(self.pending.is_empty());
        for _ in 0..DRAWS {
            let l = self.rng.next_u64() & self.mask();
            if !self.values.contains_key(&l) && !also_taken.contains(&l) {
                return Some(l);
            }
        }
        None
    }

    /// The next batch: `(step, layout)` in the screen's order; empty when the screen is
    /// over. Every layout of a batch must be answered ([`Screen::record`]) before the next
    /// batch is asked for.
    pub fn next_batch(&mut self) -> Vec<(u64, u64)> {
        debug_assert!(self.pending.is_empty(), "previous batch not answered");
        let batch = if self.exhaustive {
            if self.started {
                Vec::new()
            } else {
                (0..1u64 << self.nc).collect()
            }
        } else {
            if !self.started {
                let mut starts = Vec::new();
                for _ in 0..WALKERS {
                    match self.draw(&starts) {
                        Some(l) => starts.push(l),
                        None => break,
                    }
                }
                self.walkers = starts
                    .into_iter()
                    .map(|at| Walker { at, retired: false })
                    .collect();
            } else {
                self.advance();
            }
            self.round()
        };
        self.started = true;
        let first = self.asked();
        self.order.extend_from_slice(&batch);
        self.pending.clone_from(&batch);
        (first..).zip(batch).collect()
    }

    /// The layouts of a seeded round: every live walker's layout (when new) and new
    /// neighbours, without repeats, cut to the budget.
    fn round(&self) -> Vec<u64> {
        let mut batch: Vec<u64> = Vec::new();
        for w in self.walkers.iter().filter(|w| !w.retired) {
            let candidates = std::iter::once(w.at).chain((0..self.nc).map(|i| w.at ^ (1 << i)));
            for l in candidates {
                if !self.values.contains_key(&l) && !batch.contains(&l) {
                    batch.push(l);
                }
            }
        }
        batch.truncate(self.left());
        batch
    }

    /// Moves every walker after a round: to its best neighbour if that is lower, else to a
    /// fresh layout (a local minimum was reached), else it retires.
    fn advance(&mut self) {
        let mut fresh = Vec::new();
        for k in 0..self.walkers.len() {
            if self.walkers[k].retired {
                continue;
            }
            let at = self.walkers[k].at;
            let here = self.values.get(&at).copied().unwrap_or(f64::NAN);
            let mut best: Option<(u64, f64)> = None;
            for i in 0..self.nc {
                let n = at ^ (1 << i);
                if let Some(&v) = self.values.get(&n) {
                    if best.is_none_or(|(_, b)| better(v, b)) {
                        best = Some((n, v));
                    }
                }
            }
            match best {
                Some((n, v)) if better(v, here) => self.walkers[k].at = n,
                _ => match self.draw(&fresh) {
                    Some(l) => {
                        fresh.push(l);
                        self.walkers[k].at = l;
                    }
                    None => self.walkers[k].retired = true,
                },
            }
        }
    }

    /// Hands back the value of a layout of the current batch (in any order).
    pub fn record(&mut self, layout: u64, value: f64) {
        self.values.insert(layout, value);
        self.pending.retain(|&l| l != layout);
    }

    /// Whether the batch handed out is fully answered.
    pub fn batch_done(&self) -> bool {
        self.pending.is_empty()
    }

    /// Up to `k` best distinct layouts with a finite value, best first (ties: earlier in
    /// the screen's order).
    pub fn best(&self, k: usize) -> Vec<(u64, f64)> {
        let mut ranked: Vec<(usize, u64, f64)> = self
            .order
            .iter()
            .enumerate()
            .filter_map(|(rank, l)| {
                let v = *self.values.get(l)?;
                v.is_finite().then_some((rank, *l, v))
            })
            .collect();
        ranked.sort_by(|a, b| a.2.total_cmp(&b.2).then(a.0.cmp(&b.0)));
        ranked.into_iter().take(k).map(|(_, l, v)| (l, v)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs a screen to its end against `f`, answering each batch in reverse order (the
    /// order must not matter). Returns every layout asked for.
    fn run(screen: &mut Screen, f: impl Fn(u64) -> f64) -> Vec<u64> {
        let mut asked = Vec::new();
        loop {
            let batch = screen.next_batch();
            if batch.is_empty() {
                return asked;
            }
            for (i, (step, _)) in batch.iter().enumerate() {
                assert_eq!(*step as usize, asked.len() + i, "steps are ranks");
            }
            for &(_, l) in batch.iter().rev() {
                screen.record(l, f(l));
            }
            assert!(screen.batch_done());
            asked.extend(batch.into_iter().map(|(_, l)| l));
        }
    }

    /// A rugged landscape over 16 bits with many local minima and one global minimum.
    fn rugged(l: u64) -> f64 {
        let target: u64 = 0b1011_0010_1110_0101;
        let d = (l ^ target).count_ones() as f64;
        let bumps = ((l.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 58) as f64) / 64.0;
        d + 3.0 * bumps
    }

    #[test]
    fn exhaustive_asks_every_layout_once_in_mask_order() {
        let mut s = Screen::new(8, 4096, 0);
        assert!(s.is_exhaustive());
        assert_eq!(s.total(), 256);
        let asked = run(&mut s, |l| l as f64);
        assert_eq!(asked, (0..256).collect::<Vec<_>>());
        assert_eq!(s.best(3), vec![(0, 0.0), (1, 1.0), (2, 2.0)]);
        assert_eq!(
            layout_x(0b101, 3),
            vec![std::f64::consts::PI, 0.0, std::f64::consts::PI]
        );
    }

    #[test]
    fn seeded_stays_in_budget_never_repeats_and_is_reproducible() {
        let mut a = Screen::new(16, 600, 3);
        assert!(!a.is_exhaustive());
        let asked = run(&mut a, rugged);
        assert_eq!(asked.len(), 600);
        let mut sorted = asked.clone();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted.len(), asked.len(), "a layout was asked twice");
        assert!(asked.iter().all(|&l| l < 1 << 16));
        let mut b = Screen::new(16, 600, 3);
        assert_eq!(run(&mut b, rugged), asked, "same job, same layouts");
        let mut c = Screen::new(16, 600, 4);
        assert_ne!(run(&mut c, rugged), asked, "the seed matters");
    }

    #[test]
    fn seeded_descent_finds_the_minimum_of_a_smooth_landscape() {
        // Hamming distance to a target: one basin, reached by any walker's descent.
        let target = 0b0110_1001_0011_1100u64;
        let mut s = Screen::new(16, 400, 0);
        run(&mut s, |l| (l ^ target).count_ones() as f64);
        assert_eq!(s.best(1), vec![(target, 0.0)]);
    }

    #[test]
    fn seeded_beats_random_sampling_on_a_rugged_landscape() {
        // Same budget, same landscape: the descent's best against the best of as many
        // seeded random layouts. Over 20 seeds the descent must win clearly more often.
        let budget = 1024;
        let (mut wins, mut losses) = (0, 0);
        for seed in 0..20 {
            let mut s = Screen::new(16, budget, seed);
            run(&mut s, rugged);
            let descent = s.best(1)[0].1;
            let mut rng = SplitMix64::new(seed ^ 0xABCD);
            let random = (0..budget)
                .map(|_| rugged(rng.next_u64() & 0xFFFF))
                .fold(f64::INFINITY, f64::min);
            if descent < random {
                wins += 1;
            } else if descent > random {
                losses += 1;
            }
        }
        assert!(wins > 2 * losses, "descent {wins} wins, {losses} losses");
    }

    #[test]
    fn nan_is_never_best_and_best_breaks_ties_by_order() {
        let mut s = Screen::new(2, 4, 0);
        run(&mut s, |l| if l == 0 { f64::NAN } else { 1.0 });
        assert_eq!(s.best(4), vec![(1, 1.0), (2, 1.0), (3, 1.0)]);
    }
}
