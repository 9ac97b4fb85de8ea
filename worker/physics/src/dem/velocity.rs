//! Group velocity of the pulse, for validation (SPEC section 4).

use super::recording::Recording;

/// Speed of the pulse in particle layers per second: for each layer `k` the arrival time is
/// the centroid of `v_k(t)^2` over `[(k - 1) / w_travel, (k - 1) / w_travel + 2 T_p]`; a least
/// squares line through arrival time versus `k` for `k = 2 .. floor(2N - 3 - w_travel T_p)`
/// gives seconds per layer. `None` when fewer than two layers qualify or the fit is degenerate.
pub fn group_velocity(rec: &Recording) -> Option<f64> {
    let last = (rec.layers as f64 - 3.0 - rec.w_travel * rec.pulse_period).floor();
    if last < 3.0 {
        return None;
    }
    let last = last as usize;
    let mut ks = Vec::new();
    let mut ts = Vec::new();
    for k in 2..=last.min(rec.layers - 1) {
        let t0 = (k as f64 - 1.0) / rec.w_travel;
        let t1 = t0 + 2.0 * rec.pulse_period;
        let (mut num, mut den) = (0.0, 0.0);
        let series = rec.layer(k);
        let first = (t0 / rec.dt_s).ceil().max(0.0) as usize;
        for (l, &v) in series.iter().enumerate().skip(first) {
            let t = l as f64 * rec.dt_s;
            if t > t1 {
                break;
            }
            num += t * v * v;
            den += v * v;
        }
        if den > 0.0 {
            ks.push(k as f64);
            ts.push(num / den);
        }
    }
    let slope = fit_slope(&ks, &ts)?;
    (slope > 0.0).then(|| 1.0 / slope)
}

/// Least-squares slope of `y` against `x`.
fn fit_slope(x: &[f64], y: &[f64]) -> Option<f64> {
    if x.len() < 2 {
        return None;
    }
    let n = x.len() as f64;
    let mx = x.iter().sum::<f64>() / n;
    let my = y.iter().sum::<f64>() / n;
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let sxx: f64 = x.iter().map(|a| (a - mx) * (a - mx)).sum();
    (sxx > 0.0).then(|| sxy / sxx)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slope_of_a_line() {
        let x = [1.0, 2.0, 3.0, 4.0];
        let y = [3.0, 5.0, 7.0, 9.0];
        assert!((fit_slope(&x, &y).expect("fit") - 2.0).abs() < 1e-12);
    }
}
