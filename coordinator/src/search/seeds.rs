//! Seeded points: SplitMix64 (Steele, Lea and Flood 2014), written out because its output
//! is fixed by its definition: a stored job's seeded starts and screen restarts are the same
//! points whatever crate versions the coordinator is built with.

use std::f64::consts::PI;

/// The SplitMix64 generator.
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator seeded with `seed`.
    pub fn new(seed: u64) -> Self {
        SplitMix64(seed)
    }

    /// The next 64 bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// A uniform value in `[0, 1)` with 53 random bits.
    pub fn next_unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

/// The seeded starting points of a multi-start Powell job: `count` points of dimension `n`,
/// each coordinate uniform in `[0, pi)` (the whole density range once, SPEC section 7's
/// map being even and `2 pi`-periodic).
pub fn seeded_points(seed: u64, count: usize, n: usize) -> Vec<Vec<f64>> {
    let mut rng = SplitMix64::new(seed);
    (0..count)
        .map(|_| (0..n).map(|_| rng.next_unit() * PI).collect())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix64_reference_values() {
        // The commonly published first outputs for seed 1234567 (also what a transcription
        // of Vigna's splitmix64.c into Python gives).
        let mut r = SplitMix64::new(1234567);
        let got: Vec<u64> = (0..3).map(|_| r.next_u64()).collect();
        assert_eq!(
            got,
            [
                6457827717110365317,
                3203168211198807973,
                9817491932198370423
            ]
        );
    }

    #[test]
    fn points_are_in_range_and_seeded() {
        let a = seeded_points(7, 5, 8);
        assert_eq!(a.len(), 5);
        assert!(a.iter().flatten().all(|&v| (0.0..PI).contains(&v)));
        assert_eq!(a, seeded_points(7, 5, 8));
        assert_ne!(a, seeded_points(8, 5, 8));
    }
}
