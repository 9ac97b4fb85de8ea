//! RFC 3339 UTC timestamps, the wire form of every time (`created_at`, `updated_at`,
//! `last_seen`), without a date-time dependency: `2024-05-01T12:00:00.250Z`, always `Z`, with
//! milliseconds. Strings of this one form sort lexicographically in time order (years
//! 0000-9999).

use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// `t` as RFC 3339 UTC with milliseconds, e.g. `2024-05-01T12:00:00.250Z`. Times before
/// 1970 are written as 1970-01-01T00:00:00.000Z.
pub fn rfc3339(t: SystemTime) -> String {
    let d = t.duration_since(UNIX_EPOCH).unwrap_or(Duration::ZERO);
    let secs = d.as_secs();
    let millis = d.subsec_millis();
    let days = secs / 86_400;
    let rem = secs % 86_400;
    let (y, m, day) = civil_from_days(days);
    format!(
        "{y:04}-{m:02}-{day:02}T{:02}:{:02}:{:02}.{millis:03}Z",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}

/// The current time as [`rfc3339`].
pub fn now() -> String {
    rfc3339(SystemTime::now())
}

/// Seconds since the epoch of a timestamp in [`rfc3339`]'s form (the fraction and the
/// trailing `Z` optional); `None` for anything else. The inverse of [`rfc3339`], for
/// reports that compute durations from stored times.
pub fn epoch_seconds(t: &str) -> Option<f64> {
    let (date, time) = t.strip_suffix('Z').unwrap_or(t).split_once('T')?;
    let mut d = date.split('-').map(|s| s.parse::<i64>());
    let (y, m, day) = (d.next()?.ok()?, d.next()?.ok()?, d.next()?.ok()?);
    if d.next().is_some() || !(1..=12).contains(&m) || !(1..=31).contains(&day) {
        return None;
    }
    let mut h = time.split(':');
    let (hh, mm) = (
        h.next()?.parse::<f64>().ok()?,
        h.next()?.parse::<f64>().ok()?,
    );
    let ss = h.next()?.parse::<f64>().ok()?;
    if h.next().is_some() {
        return None;
    }
    Some(days_from_civil(y, m, day) as f64 * 86_400.0 + hh * 3600.0 + mm * 60.0 + ss)
}

/// Days since 1970-01-01 of a proleptic Gregorian date (H. Hinnant's `days_from_civil`).
fn days_from_civil(y: i64, m: i64, day: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + day - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// Proleptic Gregorian `(year, month, day)` of `days` since 1970-01-01 (H. Hinnant's
/// `civil_from_days`, for non-negative day counts).
fn civil_from_days(days: u64) -> (u64, u32, u32) {
    let z = days + 719_468;
    let era = z / 146_097;
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    // Both fit a u32 by construction: day in 1..=31, month in 1..=12.
    let day = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let month = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let year = yoe + era * 400 + u64::from(month <= 2);
    (year, month, day)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(secs: u64, millis: u64) -> String {
        rfc3339(UNIX_EPOCH + Duration::from_millis(secs * 1000 + millis))
    }

    #[test]
    fn epoch_seconds_inverts_rfc3339() {
        for (secs, millis) in [
            (0, 0),
            (951_782_400, 0),
            (1_714_564_800, 250),
            (4_102_444_800, 999),
        ] {
            let t = at(secs, millis);
            let back = epoch_seconds(&t).expect("parse");
            assert!(
                (back - (secs as f64 + millis as f64 / 1e3)).abs() < 1e-6,
                "{t}"
            );
        }
        let a = epoch_seconds("2026-12-12T20:41:51.250Z").expect("parse");
        let b = epoch_seconds("2026-12-13T00:00:00.000Z").expect("parse");
        assert!((b - a - (3.0 * 3600.0 + 18.0 * 60.0 + 8.75)).abs() < 1e-6);
        assert_eq!(epoch_seconds("1970-01-01T00:00:00Z"), Some(0.0));
        for bad in [
            "",
            "2024-05-01",
            "2024-13-01T00:00:00Z",
            "2024-05-01T12:00",
            "x",
        ] {
            assert_eq!(epoch_seconds(bad), None, "{bad}");
        }
    }

    #[test]
    fn known_instants() {
        assert_eq!(at(0, 0), "1970-01-01T00:00:00.000Z");
        assert_eq!(at(951_782_400, 0), "2000-02-29T00:00:00.000Z");
        assert_eq!(at(1_714_564_800, 250), "2024-05-01T12:00:00.250Z");
        assert_eq!(at(1_709_251_199, 999), "2024-02-29T23:59:59.999Z");
        assert_eq!(at(4_102_444_800, 0), "2100-01-01T00:00:00.000Z");
        assert_eq!(at(253_402_300_799, 0), "9999-12-31T23:59:59.000Z");
        assert_eq!(
            rfc3339(UNIX_EPOCH - Duration::from_secs(5)),
            "1970-01-01T00:00:00.000Z"
        );
    }

    #[test]
    fn order_is_lexicographic() {
        let a = at(1_714_564_800, 250);
        let b = at(1_714_564_800, 251);
        let c = at(1_714_564_801, 0);
        assert!(a < b && b < c);
        assert_eq!(now().len(), "2024-05-01T12:00:00.250Z".len());
    }
}
