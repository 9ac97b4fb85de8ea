//! Exact storage of `f64` values: little-endian IEEE-754 bits, 8 bytes per value.
//!
//! SQLite's REAL cannot hold NaN (it becomes NULL) and may store an integral REAL as an
//! integer (losing `-0.0`), and JSON has neither NaN nor infinities; a resumed search needs
//! every stored number back bit for bit, so the store keeps these BLOBs beside readable
//! copies.

use crate::error::Error;

/// The bits of `values`, 8 little-endian bytes each.
pub fn encode(values: &[f64]) -> Vec<u8> {
    let mut out = Vec::with_capacity(values.len() * 8);
    for v in values {
        out.extend_from_slice(&v.to_bits().to_le_bytes());
    }
    out
}

/// The values of a BLOB written by [`encode`]; `what` names the column in the error.
pub fn decode(bytes: &[u8], what: &str) -> Result<Vec<f64>, Error> {
    if !bytes.chunks_exact(8).remainder().is_empty() {
        return Err(Error::Corrupt(format!(
            "{what}: {} bytes is not a whole number of f64",
            bytes.len()
        )));
    }
    Ok(bytes
        .chunks_exact(8)
        .map(|c| {
            let mut b = [0u8; 8];
            b.copy_from_slice(c);
            f64::from_bits(u64::from_le_bytes(b))
        })
        .collect())
}

/// One value written by [`encode`].
pub fn decode_one(bytes: &[u8], what: &str) -> Result<f64, Error> {
    match decode(bytes, what)?.as_slice() {
        [v] => Ok(*v),
        other => Err(Error::Corrupt(format!(
            "{what}: expected one f64, got {}",
            other.len()
        ))),
    }
}

/// Whether two vectors are equal bit for bit (NaN equals the same NaN, `-0.0` differs
/// from `0.0`).
pub fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// `Some(v)` for a finite value, `None` otherwise: the readable REAL copy.
pub fn readable(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_keeps_every_bit() {
        let v = [
            0.0,
            -0.0,
            f64::NAN,
            -f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MIN_POSITIVE / 2.0,
            std::f64::consts::FRAC_PI_2,
            1.0 - f64::EPSILON / 2.0,
        ];
        let back = decode(&encode(&v), "t").expect("decode");
        assert!(same_bits(&v, &back));
        assert_eq!(decode_one(&encode(&[2.5]), "t").expect("one"), 2.5);
        assert!(decode(&[0u8; 7], "t").is_err());
        assert!(decode_one(&encode(&[1.0, 2.0]), "t").is_err());
        assert!(!same_bits(&[0.0], &[-0.0]));
        assert!(same_bits(&[f64::NAN], &[f64::NAN]));
    }
}
