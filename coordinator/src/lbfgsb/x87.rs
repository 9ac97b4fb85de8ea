//! Software x87 extended precision (64-bit significand), just enough for OpenBLAS's
//! x86-64 `dnrm2` kernel (`kernel/x86_64/nrm2.S`), which SciPy's wheels run.
//!
//! That kernel squares and sums in the x87 registers at the default extended precision
//! (round to nearest even on a 64-bit significand), takes the square root there, and
//! rounds the result once to a double. Rust has no 80-bit type, so the three operations
//! it needs (square of a double, sum of two non-negative values, square root) are done
//! on integers here, exactly as the FPU rounds them. All values are non-negative and far
//! from the extended exponent limits (squares of doubles lie in `[2^-2148, 2^2048]`), so
//! neither overflow nor extended subnormals can occur; only the final conversion to a
//! double needs the subnormal and overflow cases.

/// A finite, non-negative extended-precision value `mant * 2^exp`; `mant` is either 0
/// (the value zero) or normalised with its top bit set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Ext {
    mant: u64,
    exp: i32,
}

impl Ext {
    /// Zero (what `fldz` loads).
    pub(crate) const ZERO: Ext = Ext { mant: 0, exp: 0 };

    /// Rounds `v * 2^exp` (a 128-bit integer, plus a sticky bit for anything already
    /// shifted out below it) to a 64-bit significand, ties to even.
    fn round_u128(v: u128, exp: i32, sticky: bool) -> Ext {
        if v == 0 {
            return Ext::ZERO;
        }
        let lz = v.leading_zeros() as i32;
        // Bring the top bit to position 127.
        let v = v << lz;
        let exp = exp - lz;
        let hi = (v >> 64) as u64;
        let lo = v as u64;
        let half = 1u64 << 63;
        let round_up = lo > half || (lo == half && (sticky || hi & 1 == 1));
        let exp = exp + 64;
        if round_up {
            match hi.checked_add(1) {
                Some(m) => Ext { mant: m, exp },
                // 0xffff...f + 1 carries out: the significand becomes 2^63 one binade up.
                None => Ext {
                    mant: half,
                    exp: exp + 1,
                },
            }
        } else {
            Ext { mant: hi, exp }
        }
    }

    /// `x * x` rounded to extended precision (`fld x; fmul st0, st0`); `x` finite.
    pub(crate) fn square_of(x: f64) -> Ext {
        let (m, e) = decompose(x);
        if m == 0 {
            return Ext::ZERO;
        }
        let p = u128::from(m) * u128::from(m);
        Ext::round_u128(p, 2 * e, false)
    }

    /// `self + other` rounded to extended precision (`faddp`).
    pub(crate) fn add(self, other: Ext) -> Ext {
        if self.mant == 0 {
            return other;
        }
        if other.mant == 0 {
            return self;
        }
        let (big, small) = if self.exp >= other.exp {
            (self, other)
        } else {
            (other, self)
        };
        // Work with the significands shifted up by 62 bits, so that the carry of the sum
        // and the bits of the smaller operand below the larger's last bit both fit.
        let a = u128::from(big.mant) << 62;
        let shift = (big.exp - small.exp) as u32;
        let b_full = u128::from(small.mant) << 62;
        let (b, sticky) = if shift == 0 {
            (b_full, false)
        } else if shift < 126 {
            let b = b_full >> shift;
            (b, (b << shift) != b_full)
        } else {
            (0, true)
        };
        Ext::round_u128(a + b, big.exp - 62, sticky)
    }

    /// The square root rounded to extended precision (`fsqrt`).
    pub(crate) fn sqrt(self) -> Ext {
        if self.mant == 0 {
            return Ext::ZERO;
        }
        // value = mant * 2^exp; make the exponent even and scale the radicand to
        // [2^126, 2^128) so that its integer square root has exactly 64 bits.
        let (mut rad, mut exp) = (u128::from(self.mant), self.exp);
        if exp & 1 != 0 {
            rad <<= 1;
            exp -= 1;
        }
        let lz = rad.leading_zeros();
        // Shift by an even amount to keep the exponent even.
        let sh = lz & !1;
        rad <<= sh;
        exp -= sh as i32;
        // Now rad lies in [2^126, 2^128), so its integer square root has 64 bits.
        let (r, rem) = isqrt_u128(rad);
        let half_exp = exp / 2;
        // Round to nearest: the exact root lies in [r, r+1); it is above r + 1/2 exactly
        // when rad > r^2 + r (a tie is impossible for an integer radicand).
        let up = rem > u128::from(r);
        if up {
            match r.checked_add(1) {
                Some(m) => Ext {
                    mant: m,
                    exp: half_exp,
                },
                None => Ext {
                    mant: 1u64 << 63,
                    exp: half_exp + 1,
                },
            }
        } else {
            Ext {
                mant: r,
                exp: half_exp,
            }
        }
    }

    /// Rounds to a double, ties to even (`fstp qword`), with double subnormals and
    /// overflow to infinity.
    pub(crate) fn to_f64(self) -> f64 {
        if self.mant == 0 {
            return 0.0;
        }
        // value = mant * 2^exp, mant in [2^63, 2^64): the unbiased exponent of the value
        // is exp + 63.
        let e = self.exp + 63;
        // Number of significand bits kept: 53 for normal results, fewer for subnormals
        // (the smallest normal exponent is -1022, the subnormal quantum 2^-1074).
        let keep: i32 = if e >= -1022 { 53 } else { 53 - (-1022 - e) };
        if keep <= 0 {
            // Below half the smallest subnormal (or exactly half with keep == 0): the
            // value rounds to 0 or to the smallest subnormal.
            if keep == 0 {
                // value in [2^-1075, 2^-1074): rounds up unless exactly 2^-1075 (tie to
                // even, i.e. to zero).
                let exact_half = self.mant == 1u64 << 63;
                return if exact_half { 0.0 } else { f64::from_bits(1) };
            }
            return 0.0;
        }
        let drop = (64 - keep) as u32;
        let kept = self.mant >> drop;
        let rest = self.mant & ((1u64 << drop) - 1);
        let half = 1u64 << (drop - 1);
        let mut kept = kept;
        if rest > half || (rest == half && kept & 1 == 1) {
            kept += 1;
        }
        // kept * 2^(exp + drop); build the double from it (exact, since kept has at most
        // 54 bits and a carry to 2^53 is a power of two).
        let scale = self.exp + drop as i32;
        ldexp_exact(kept, scale)
    }
}

/// `x = m * 2^e` with `m` an integer of at most 53 bits (0 for zero); `x` finite.
fn decompose(x: f64) -> (u64, i32) {
    let bits = x.to_bits();
    let exp_field = ((bits >> 52) & 0x7ff) as i32;
    let frac = bits & ((1u64 << 52) - 1);
    if exp_field == 0 {
        (frac, -1074)
    } else {
        (frac | (1u64 << 52), exp_field - 1075)
    }
}

/// `m * 2^e` as a double, where the result is known to be representable (or to overflow,
/// giving infinity).
fn ldexp_exact(m: u64, e: i32) -> f64 {
    if m == 0 {
        return 0.0;
    }
    // Normalise m to 53 bits exactly when possible.
    let bitlen = 64 - m.leading_zeros() as i32;
    let top = e + bitlen - 1; // unbiased exponent of the value
    if top > 1023 {
        return f64::INFINITY;
    }
    if top >= -1022 {
        // Normal: shift m so that its top bit is bit 52.
        let shift = 53 - bitlen;
        let m53 = if shift >= 0 {
            m << shift
        } else {
            m >> (-shift)
        };
        let biased = (top + 1023) as u64;
        f64::from_bits((biased << 52) | (m53 & ((1u64 << 52) - 1)))
    } else {
        // Subnormal: value = frac * 2^-1074.
        let shift = e + 1074;
        let frac = if shift >= 0 {
            m << shift
        } else {
            m >> (-shift)
        };
        f64::from_bits(frac)
    }
}

/// Integer square root: `(r, v - r^2)` with `r = floor(sqrt(v))`, for `v < 2^128`.
fn isqrt_u128(v: u128) -> (u64, u128) {
    // Bit-by-bit method, 64 result bits.
    let mut rem: u128 = 0;
    let mut root: u128 = 0;
    let mut i = 64;
    while i > 0 {
        i -= 1;
        // Bring down the next two bits.
        rem = (rem << 2) | ((v >> (2 * i)) & 3);
        root <<= 1;
        let trial = (root << 1) | 1;
        if rem >= trial {
            rem -= trial;
            root |= 1;
        }
    }
    (root as u64, rem)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_values_round_trip() {
        for &x in &[1.0, 2.0, 3.0, 0.5, 1e-300, 5e-324, 1e300, 1.5] {
            let s = Ext::square_of(x).sqrt().to_f64();
            assert_eq!(s, x, "sqrt(x^2) for {x}");
        }
        let three_four = Ext::square_of(3.0).add(Ext::square_of(4.0)).sqrt();
        assert_eq!(three_four.to_f64(), 5.0);
        assert_eq!(Ext::ZERO.sqrt().to_f64(), 0.0);
    }

    #[test]
    fn sums_round_like_f64_when_exact() {
        let a = Ext::square_of(0.1);
        let b = Ext::square_of(0.2);
        let v = a.add(b).sqrt().to_f64();
        let plain = (0.1f64 * 0.1 + 0.2 * 0.2).sqrt();
        assert!((v - plain).abs() <= f64::EPSILON * plain);
    }

    #[test]
    fn overflow_and_tiny() {
        let big = Ext::square_of(1e200).add(Ext::square_of(1e200));
        assert_eq!(big.to_f64(), f64::INFINITY);
        assert!(big.sqrt().to_f64().is_finite());
        assert_eq!(Ext::square_of(1e-200).to_f64(), 0.0);
    }
}
