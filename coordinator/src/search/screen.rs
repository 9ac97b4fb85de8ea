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
//! - Ranked (seeded, [`Screen::ranked`]): the same descent where `Nc` neighbours a round
//!   are too many (at `Nc = 64`, 64 evaluations a move). A walker's layout is asked with
//!   its gradient ([`Screen::wants_gradient`]); its flips are ranked by their first-order
//!   change `g_i (d_flipped - d_i)`, most negative first, and each round asks only the next
//!   `flips` of them not evaluated yet. The walker moves to its best evaluated neighbour
//!   once one is strictly lower, then asks the new layout again with its gradient (a
//!   layout screened without one); with every neighbour evaluated and none lower it
//!   stands on a local minimum and restarts.
//!
//! Ties go to the earlier layout in the screen's order (ranked flips: the lower layer);
//! NaN (a failed simulation) is never lower than anything, and a NaN gradient component
//! ranks its flip last.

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

/// Default flips a ranked round asks per walker.
pub const DEFAULT_FLIPS: usize = 8;

/// Walkers of the ranked descent: fewer than the plain one's, since each goes much
/// further within a budget (a move costs `flips + 1` evaluations, not `Nc`), and two
/// walkers of eight flips still give a pool sixteen evaluations a round.
pub const RANKED_WALKERS: usize = 2;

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
    /// Flips asked per walker and round in the ranked descent; `None` for the plain one.
    flips: Option<usize>,
    /// Gradients handed back (ranked descent), by layout.
    gradients: HashMap<u64, Vec<f64>>,
    /// Layouts of the current batch asked with their gradient.
    want: Vec<u64>,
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
            flips: None,
            gradients: HashMap::new(),
            want: Vec::new(),
        }
    }

    /// A seeded screen whose descent ranks each walker's flips by the gradient at its
    /// layout and asks `flips` (at least 1) of them a round (module docs). Exhaustive when
    /// `2^Nc <= budget`, as [`Screen::new`].
    pub fn ranked(nc: usize, budget: u64, seed: u64, flips: usize) -> Screen {
        let mut s = Screen::new(nc, budget, seed);
        s.flips = Some(flips.max(1));
        s
    }

    /// Whether the screen ranks flips by the gradient (and so asks for some).
    pub fn is_ranked(&self) -> bool {
        self.flips.is_some() && !self.exhaustive
    }

    /// Whether `layout` of the current batch is asked with its gradient.
    pub fn wants_gradient(&self, layout: u64) -> bool {
        self.want.contains(&layout)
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
                let walkers = if self.is_ranked() {
                    RANKED_WALKERS
                } else {
                    WALKERS
                };
                for _ in 0..walkers {
                    match self.draw(&starts) {
                        Some(l) => starts.push(l),
                        None => break,
                    }
                }
                self.walkers = starts
                    .into_iter()
                    .map(|at| Walker { at, retired: false })
                    .collect();
            } else if !self.is_ranked() {
                self.advance();
            }
            if self.is_ranked() {
                // A walker may stand where nothing is left to ask (it moved onto a layout
                // whose neighbours are all evaluated): advance again until a round asks
                // something, the budget is spent or every walker retired. Each advance
                // restarts such a walker, so this ends.
                let mut round = Vec::new();
                for _ in 0..=DRAWS * RANKED_WALKERS {
                    if self.started {
                        self.advance_ranked();
                    }
                    round = self.round_ranked();
                    if !round.is_empty()
                        || self.left() == 0
                        || self.walkers.iter().all(|w| w.retired)
                        || !self.started
                    {
                        break;
                    }
                }
                round
            } else {
                self.round()
            }
        };
        self.want = if self.is_ranked() {
            batch
                .iter()
                .copied()
                .filter(|l| self.walkers.iter().any(|w| !w.retired && w.at == *l))
                .filter(|l| !self.gradients.contains_key(l))
                .collect()
        } else {
            Vec::new()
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

    /// A walker's flips, best first by their first-order change at its layout (NaN last,
    /// ties by layer).
    fn ranked_flips(&self, at: u64) -> Vec<u64> {
        let Some(g) = self.gradients.get(&at) else {
            return Vec::new();
        };
        let change = |i: usize| {
            let sign = if at >> i & 1 == 1 { -1.0 } else { 1.0 };
            let c = g.get(i).copied().unwrap_or(f64::NAN) * sign;
            if c.is_nan() {
                f64::INFINITY
            } else {
                c
            }
        };
        let mut layers: Vec<usize> = (0..self.nc).collect();
        layers.sort_by(|&a, &b| change(a).total_cmp(&change(b)).then(a.cmp(&b)));
        layers.into_iter().map(|i| at ^ (1 << i)).collect()
    }

    /// The layouts of a ranked round: a walker without the gradient at its layout asks for
    /// it (once per round, whether or not its value is known); one with it asks its next
    /// `flips` ranked neighbours not evaluated yet. Without repeats, cut to the budget.
    fn round_ranked(&self) -> Vec<u64> {
        let flips = self.flips.unwrap_or(DEFAULT_FLIPS);
        let mut batch: Vec<u64> = Vec::new();
        for w in self.walkers.iter().filter(|w| !w.retired) {
            if !self.gradients.contains_key(&w.at) {
                if !batch.contains(&w.at) {
                    batch.push(w.at);
                }
                continue;
            }
            let mut asked = 0;
            for l in self.ranked_flips(w.at) {
                if asked == flips {
                    break;
                }
                if !self.values.contains_key(&l) && !batch.contains(&l) {
                    batch.push(l);
                    asked += 1;
                }
            }
        }
        batch.truncate(self.left());
        batch
    }

    /// Moves every walker after a ranked round: to its best evaluated neighbour if that is
    /// lower; else it stays while neighbours are left to ask; else (a local minimum) to a
    /// fresh layout, else it retires.
    fn advance_ranked(&mut self) {
        let mut fresh = Vec::new();
        for k in 0..self.walkers.len() {
            if self.walkers[k].retired {
                continue;
            }
            let at = self.walkers[k].at;
            if !self.gradients.contains_key(&at) {
                // Its gradient was asked this round (a failed one leaves it at a minimum).
                if self.values.get(&at).is_some_and(|v| !v.is_nan()) {
                    continue;
                }
            }
            let here = self.values.get(&at).copied().unwrap_or(f64::NAN);
            let mut best: Option<(u64, f64)> = None;
            let mut left = false;
            for i in 0..self.nc {
                let n = at ^ (1 << i);
                match self.values.get(&n) {
                    Some(&v) => {
                        if best.is_none_or(|(_, b)| better(v, b)) {
                            best = Some((n, v));
                        }
                    }
                    None => left = true,
                }
            }
            match best {
                Some((n, v)) if better(v, here) => self.walkers[k].at = n,
                _ if left && self.gradients.contains_key(&at) => {}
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

    /// Hands back the value of a layout of the current batch with its gradient `d value /
    /// d densities`, one entry per layer (for a layout [`Screen::wants_gradient`] names; a
    /// missing one leaves the walker at a minimum).
    pub fn record_with_gradient(&mut self, layout: u64, value: f64, gradient: Option<Vec<f64>>) {
        if let Some(g) = gradient {
            self.gradients.insert(layout, g);
        }
        self.record(layout, value);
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

    /// Runs a ranked screen against `f` with gradient `grad`, answering in reverse order.
    fn run_ranked(
        screen: &mut Screen,
        f: impl Fn(u64) -> f64,
        grad: impl Fn(u64) -> Vec<f64>,
    ) -> Vec<(u64, bool)> {
        let mut asked = Vec::new();
        loop {
            let batch = screen.next_batch();
            if batch.is_empty() {
                return asked;
            }
            let wants: Vec<bool> = batch
                .iter()
                .map(|&(_, l)| screen.wants_gradient(l))
                .collect();
            for (&(_, l), &w) in batch.iter().zip(&wants).rev() {
                screen.record_with_gradient(l, f(l), w.then(|| grad(l)));
            }
            asked.extend(batch.into_iter().map(|(_, l)| l).zip(wants));
        }
    }

    /// A separable landscape over 64 bits: `sum_i w_i b_i` with weights of both signs, whose
    /// gradient (the weights, per unit density) ranks every flip exactly.
    fn weights() -> Vec<f64> {
        let mut rng = SplitMix64::new(9);
        (0..64)
            .map(|_| (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64 - 0.3)
            .collect()
    }

    #[test]
    fn ranked_descent_reaches_the_minimum_with_a_few_flips_a_move() {
        let w = weights();
        let f = |l: u64| {
            (0..64)
                .map(|i| if l >> i & 1 == 1 { w[i] } else { 0.0 })
                .sum::<f64>()
        };
        let target: u64 = (0..64).filter(|&i| w[i] < 0.0).fold(0, |m, i| m | 1 << i);
        let mut s = Screen::ranked(64, 2000, 1, 4);
        assert!(s.is_ranked());
        let asked = run_ranked(&mut s, f, |_| w.clone());
        assert_eq!(s.best(1)[0].0, target, "the separable minimum");
        // About 32 moves from a random layout: ranked, `flips` (4) plus the gradient at each
        // layout moved to, for each of the two walkers; the plain descent asks 64 a move.
        let first_hit = asked
            .iter()
            .position(|&(l, _)| l == target)
            .expect("reached");
        assert!(
            first_hit < 2 * 40 * 5,
            "ranked reached it after {first_hit} asks"
        );
        let mut plain = Screen::new(64, 20_000, 1);
        let plain_asked = run(&mut plain, f);
        let plain_hit = plain_asked
            .iter()
            .position(|&l| l == target)
            .expect("plain reached");
        assert!(
            plain_hit > 5 * first_hit,
            "plain {plain_hit} asks, ranked {first_hit}"
        );
        // Gradients were asked at walker layouts only, each once.
        let with: Vec<u64> = asked.iter().filter(|a| a.1).map(|a| a.0).collect();
        let mut unique = with.clone();
        unique.sort_unstable();
        unique.dedup();
        assert_eq!(unique.len(), with.len(), "a gradient was asked twice");
    }

    #[test]
    fn ranked_screen_is_reproducible_and_within_budget() {
        let w = weights();
        let f = |l: u64| {
            (0..64)
                .map(|i| if l >> i & 1 == 1 { w[i] } else { 0.0 })
                .sum::<f64>()
                + ((l.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 60) as f64) * 0.05
        };
        let g = |l: u64| {
            (0..64)
                .map(|i| w[i] + ((l >> i & 1) as f64) * 0.01)
                .collect()
        };
        let mut a = Screen::ranked(64, 300, 5, 8);
        let asked = run_ranked(&mut a, f, g);
        assert_eq!(asked.len(), 300);
        let mut b = Screen::ranked(64, 300, 5, 8);
        assert_eq!(run_ranked(&mut b, f, g), asked, "same job, same layouts");
    }

    #[test]
    fn a_ranked_screen_of_few_layers_is_exhaustive() {
        let s = Screen::ranked(8, 4096, 0, 8);
        assert!(s.is_exhaustive() && !s.is_ranked());
    }
}
