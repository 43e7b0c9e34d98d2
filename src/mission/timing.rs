//! Time along a route: each sample's time from departure at the aircraft's true airspeed along
//! the flight path (no wind: the 3D chord between samples flown at the airspeed), and UTC
//! timestamps (ISO-8601) for the exports.
//!
//! Dates are proleptic Gregorian, UTC, without leap seconds (Unix time), as GPX's `xsd:dateTime`
//! and KML's `<when>` expect.

/// Seconds from departure at each sample of `route`, flown at `airspeed_mps` along the straight
/// 3D chords between samples. Empty for an empty route; all zeros for a non-positive airspeed.
pub fn sample_times(route: &crate::plan::Route, airspeed_mps: f64) -> Vec<f64> {
    let mut out = Vec::with_capacity(route.samples.len());
    let mut t = 0.0;
    let v = if airspeed_mps.is_finite() && airspeed_mps > 0.0 {
        airspeed_mps
    } else {
        f64::INFINITY
    };
    for (i, p) in route.samples.iter().enumerate() {
        if i > 0 {
            let q = route.samples[i - 1];
            let d = ((p.x - q.x).powi(2) + (p.y - q.y).powi(2) + (p.z - q.z).powi(2)).sqrt();
            t += d / v;
        }
        out.push(t);
    }
    out
}

/// One leg of a timed mission: the samples after the previous leg's `last_sample` up to this
/// one's, flown at `airspeed_mps`, then `hold_s` seconds at the stop that ends it (the hold's
/// whole added time, [`crate::metrics::hold::Hold::added_time_s`]; 0 without a hold).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct TimedLeg {
    /// Index of the leg's last sample.
    pub last_sample: usize,
    /// Airspeed of the leg (m/s).
    pub airspeed_mps: f64,
    /// Time spent holding at the leg's end (s).
    pub hold_s: f64,
}

/// The times of a mission with per-leg airspeeds and holds.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Timeline {
    /// Seconds from departure at each sample. A hold's time comes after the sample that ends
    /// its leg (its arrival), so the next sample is later by the hold plus its chord: the
    /// times never decrease.
    pub sample_s: Vec<f64>,
    /// Each leg's time (s): from its departure (after the hold at its start stop) to its
    /// departure from its end stop (after the hold there). They add up to `total_s`.
    pub leg_s: Vec<f64>,
    /// The whole mission's time (s), the goal's hold included.
    pub total_s: f64,
}

/// The [`Timeline`] of `route` flown leg by leg: each chord at the airspeed of the leg it ends
/// in (a chord after the last leg at `default_airspeed_mps`), each hold added after its leg's
/// last sample. Non-positive or non-finite airspeeds count as infinitely fast, negative or
/// non-finite holds as none (inputs are validated before; this never panics).
pub fn timeline(
    route: &crate::plan::Route,
    legs: &[TimedLeg],
    default_airspeed_mps: f64,
) -> Timeline {
    let speed = |v: f64| {
        if v.is_finite() && v > 0.0 {
            v
        } else {
            f64::INFINITY
        }
    };
    let hold = |h: f64| if h.is_finite() && h > 0.0 { h } else { 0.0 };
    let n = route.samples.len();
    let mut sample_s = Vec::with_capacity(n);
    let mut leg_s = Vec::with_capacity(legs.len());
    let mut t = 0.0;
    let mut leg = 0;
    let mut departed = 0.0;
    for (i, p) in route.samples.iter().enumerate() {
        if i > 0 {
            let q = route.samples[i - 1];
            while leg < legs.len() && legs[leg].last_sample < i {
                leg += 1;
            }
            let v = legs
                .get(leg)
                .map_or(speed(default_airspeed_mps), |l| speed(l.airspeed_mps));
            let d = ((p.x - q.x).powi(2) + (p.y - q.y).powi(2) + (p.z - q.z).powi(2)).sqrt();
            t += d / v;
        }
        sample_s.push(t);
        // The holds of every leg ending here (a zero-length leg may share the sample).
        for l in legs.iter().filter(|l| l.last_sample == i) {
            let end = t + hold(l.hold_s);
            leg_s.push(end - departed);
            departed = end;
            t = end;
        }
    }
    // Legs beyond the route's samples (bad input): no time.
    while leg_s.len() < legs.len() {
        leg_s.push(0.0);
    }
    Timeline {
        sample_s,
        leg_s,
        total_s: t,
    }
}

/// Days from 1970-01-01 to the civil date `y-m-d` (H. Hinnant's algorithm).
fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// The civil date `(y, m, d)` of a day count from 1970-01-01.
fn civil_from_days(z: i64) -> (i64, i64, i64) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    (
        if m <= 2 {
            yoe + era * 400 + 1
        } else {
            yoe + era * 400
        },
        m,
        d,
    )
}

fn days_in_month(y: i64, m: i64) -> i64 {
    match m {
        2 if (y % 4 == 0 && y % 100 != 0) || y % 400 == 0 => 29,
        2 => 28,
        4 | 6 | 9 | 11 => 30,
        _ => 31,
    }
}

/// Parses an ISO-8601 date-time — `YYYY-MM-DDTHH:MM[:SS[.fff]]` followed by `Z` or `±HH:MM`, or
/// a date `YYYY-MM-DD` (midnight UTC) — into Unix seconds. Years 1900–9999.
pub fn parse_iso8601(s: &str) -> Result<f64, String> {
    let bad = |why: &str| {
        format!(
            "'{s}' is not an ISO-8601 date-time ({why}; e.g. 2026-06-01T08:30:00Z or 2026-06-01)"
        )
    };
    let b = s.trim().as_bytes();
    let num = |r: std::ops::Range<usize>| -> Option<i64> {
        let t = b.get(r)?;
        if t.iter().all(u8::is_ascii_digit) {
            std::str::from_utf8(t).ok()?.parse().ok()
        } else {
            None
        }
    };
    if b.len() < 10 || b[4] != b'-' || b[7] != b'-' {
        return Err(bad("expected YYYY-MM-DD"));
    }
    let (y, mo, d) = (
        num(0..4).ok_or_else(|| bad("year"))?,
        num(5..7).ok_or_else(|| bad("month"))?,
        num(8..10).ok_or_else(|| bad("day"))?,
    );
    if !(1900..=9999).contains(&y)
        || !(1..=12).contains(&mo)
        || !(1..=days_in_month(y, mo)).contains(&d)
    {
        return Err(bad("no such date"));
    }
    let day = days_from_civil(y, mo, d) as f64 * 86_400.0;
    if b.len() == 10 {
        return Ok(day);
    }
    if !(b[10] == b'T' || b[10] == b't' || b[10] == b' ') || b.len() < 16 || b[13] != b':' {
        return Err(bad("expected THH:MM after the date"));
    }
    let h = num(11..13).ok_or_else(|| bad("hour"))?;
    let mi = num(14..16).ok_or_else(|| bad("minute"))?;
    let mut i = 16;
    let mut sec = 0.0;
    if b.get(i) == Some(&b':') {
        sec = num(i + 1..i + 3).ok_or_else(|| bad("second"))? as f64;
        i += 3;
        if b.get(i) == Some(&b'.') || b.get(i) == Some(&b',') {
            let start = i + 1;
            let mut j = start;
            while j < b.len() && b[j].is_ascii_digit() {
                j += 1;
            }
            if j == start || j - start > 9 {
                return Err(bad("fraction of a second"));
            }
            let frac: f64 = std::str::from_utf8(&b[start..j])
                .ok()
                .and_then(|t| format!("0.{t}").parse().ok())
                .ok_or_else(|| bad("fraction of a second"))?;
            sec += frac;
            i = j;
        }
    }
    if h > 23 || mi > 59 || sec >= 60.0 {
        return Err(bad("no such time of day"));
    }
    let offset = match b.get(i) {
        Some(b'Z' | b'z') if i + 1 == b.len() => 0.0,
        Some(&c @ (b'+' | b'-')) if b.len() == i + 6 && b[i + 3] == b':' => {
            let oh = num(i + 1..i + 3).ok_or_else(|| bad("offset hours"))?;
            let om = num(i + 4..i + 6).ok_or_else(|| bad("offset minutes"))?;
            if oh > 23 || om > 59 {
                return Err(bad("offset"));
            }
            let o = (oh * 3600 + om * 60) as f64;
            if c == b'+' { o } else { -o }
        }
        None => return Err(bad("a time zone is needed: Z or ±HH:MM")),
        _ => return Err(bad("expected Z or ±HH:MM after the time")),
    };
    Ok(day + (h * 3600 + mi * 60) as f64 + sec - offset)
}

/// Unix seconds as `YYYY-MM-DDTHH:MM:SS.mmmZ` (UTC, milliseconds rounded).
pub fn format_utc(t: f64) -> String {
    let ms = (t * 1000.0).round() as i64;
    let (days, rem) = (ms.div_euclid(86_400_000), ms.rem_euclid(86_400_000));
    let (y, m, d) = civil_from_days(days);
    let (h, rem) = (rem / 3_600_000, rem % 3_600_000);
    let (mi, rem) = (rem / 60_000, rem % 60_000);
    let (s, ms) = (rem / 1000, rem % 1000);
    format!("{y:04}-{m:02}-{d:02}T{h:02}:{mi:02}:{s:02}.{ms:03}Z")
}

/// 00:00 UTC of the current day (Unix seconds).
pub fn start_of_today_utc() -> f64 {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    (now - now % 86_400) as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn known_dates_and_offsets() {
        assert_eq!(parse_iso8601("1970-01-01T00:00:00Z").unwrap(), 0.0);
        assert_eq!(parse_iso8601("2000-03-01").unwrap(), 951_868_800.0);
        assert_eq!(
            parse_iso8601("2026-06-01T08:30:00+02:00").unwrap(),
            parse_iso8601("2026-06-01T06:30Z").unwrap()
        );
        assert_eq!(
            parse_iso8601("2024-02-29T23:59:59.5Z").unwrap(),
            1_709_251_199.5
        );
        assert_eq!(format_utc(1_709_251_199.5), "2024-02-29T23:59:59.500Z");
        assert_eq!(format_utc(0.0), "1970-01-01T00:00:00.000Z");
        for bad in [
            "2026-02-29T00:00Z",
            "2026-13-01",
            "2026-06-01T08:30",
            "2026-06-01T24:00Z",
            "tomorrow",
            "2026-06-01T08:30:00+2",
            "",
        ] {
            assert!(parse_iso8601(bad).is_err(), "{bad}");
        }
        assert_eq!(start_of_today_utc() % 86_400.0, 0.0);
    }

    #[test]
    fn per_leg_airspeeds_and_holds() {
        use crate::plan::{Route, RouteSample, SearchStats};
        // 0 → 100 → 300 → 600 m along x, level: legs end at samples 1, 2 and 3.
        let xs = [0.0, 100.0, 300.0, 600.0];
        let route = Route {
            planner: "t".into(),
            samples: xs
                .iter()
                .map(|&x| RouteSample {
                    x,
                    y: 0.0,
                    z: 100.0,
                    heading: 0.0,
                    pitch: 0.0,
                    terrain: 0.0,
                    agl: 100.0,
                    s: x,
                })
                .collect(),
            waypoints: vec![],
            stats: SearchStats::default(),
        };
        let legs = [
            TimedLeg {
                last_sample: 1,
                airspeed_mps: 10.0,
                hold_s: 30.0,
            },
            TimedLeg {
                last_sample: 2,
                airspeed_mps: 20.0,
                hold_s: 0.0,
            },
            TimedLeg {
                last_sample: 3,
                airspeed_mps: 30.0,
                hold_s: 5.0,
            },
        ];
        let tl = timeline(&route, &legs, 25.0);
        assert_eq!(tl.sample_s, vec![0.0, 10.0, 50.0, 60.0]);
        assert_eq!(tl.leg_s, vec![40.0, 10.0, 15.0]);
        assert_eq!(tl.total_s, 65.0);
        assert!((tl.leg_s.iter().sum::<f64>() - tl.total_s).abs() < 1e-12);
        // Without legs: the one airspeed of sample_times.
        let one = timeline(&route, &[], 25.0);
        assert_eq!(one.sample_s, sample_times(&route, 25.0));
        assert_eq!(one.total_s, 24.0);
    }

    proptest! {
        #[test]
        fn format_and_parse_round_trip(ms in 0i64..253_402_300_799_000i64) {
            let t = ms as f64 / 1000.0;
            prop_assume!(t >= parse_iso8601("1900-01-01").unwrap());
            let s = format_utc(t);
            let back = parse_iso8601(&s).unwrap();
            prop_assert!((back - t).abs() < 1e-3, "{s}: {back} vs {t}");
        }
    }
}
