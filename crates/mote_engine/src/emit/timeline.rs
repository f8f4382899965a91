//! An emitter over time: how many particles its bursts and its rate ask for in one step.
//!
//! The emitter's clock `tau` (s) starts at 0 and advances by `dt` each step while it plays.
//! Its **local time** is `u = tau - delay`: nothing is emitted before `u = 0`; with a
//! `duration` `D`, nothing at or after `u = D`, unless `looping`, when the timeline repeats:
//! cycle `c` covers `u` in `[c D, (c + 1) D)` and runs the same bursts and rate at local time
//! `u - c D`.
//!
//! - **Bursts**: `count` particles at local time `time + k interval` for `k = 0 .. repeat`
//!   (`repeat: 0` repeats for ever). A burst at `t` fires in the step whose interval
//!   `[a, b)` of local time holds it, both ends shifted down by
//!   [`TIME_SLACK`](crate::clock::TIME_SLACK) (so a burst at 0.3 s fires in the fourth step of
//!   0.1 s although `0.1 + 0.1 + 0.1 > 0.3`). Each `t_k` is computed as `time + k interval`,
//!   not summed.
//! - **Rate**: the particles asked for over the step are the integral of the rate over the
//!   step's local time; the emitter accumulates it and emits the whole part, so after local
//!   time `T` exactly `floor(integral_0^T r(u) du)` have been asked for (up to the slack).
//!   `rate_keys` `(t, r)` make the rate piecewise linear in local time (held at the first
//!   and last values outside the keys); otherwise it is the constant `rate`. For a constant
//!   rate without delay or duration the integral is `rate dt`, as it always was.

use super::{Burst, EmitterSettings};
use crate::clock::TIME_SLACK;

/// Bursts of `b` that fire in the local-time interval `[a, end)` (shifted by the slack).
fn burst_count(b: &Burst, a: f64, end: f64) -> u64 {
    let (lo, hi) = (a - TIME_SLACK, end - TIME_SLACK);
    let fires = |k: u64| {
        let t = b.time + k as f64 * b.interval;
        t >= lo && t < hi
    };
    if b.repeat == 1 || b.interval <= 0.0 {
        return if fires(0) { u64::from(b.count) } else { 0 };
    }
    let last = if b.repeat == 0 {
        u64::MAX
    } else {
        u64::from(b.repeat) - 1
    };
    // The first k with t_k >= lo, then every k with t_k < hi; the estimates are corrected by
    // testing the same expression `fires` uses, so the boundaries are exact.
    let estimate = |x: f64| ((x - b.time) / b.interval).max(0.0).ceil().min(1e18) as u64;
    let mut k0 = estimate(lo).min(last.saturating_add(1));
    while k0 > 0 && b.time + (k0 - 1) as f64 * b.interval >= lo {
        k0 -= 1;
    }
    while k0 <= last && b.time + k0 as f64 * b.interval < lo {
        k0 += 1;
    }
    let mut k1 = estimate(hi).max(k0);
    while k1 > k0 && b.time + (k1 - 1) as f64 * b.interval >= hi {
        k1 -= 1;
    }
    while k1 <= last && b.time + k1 as f64 * b.interval < hi {
        k1 += 1;
    }
    let k1 = k1.min(last.saturating_add(1));
    (k1.saturating_sub(k0)).saturating_mul(u64::from(b.count))
}

/// `integral_p^q r(u) du` for the emitter's rate (keys or constant), `p <= q`.
fn rate_integral(s: &EmitterSettings, p: f64, q: f64) -> f64 {
    if q <= p {
        return 0.0;
    }
    let keys = &s.rate_keys;
    if keys.is_empty() {
        return s.rate * (q - p);
    }
    // The rate at local time u (held outside the keys).
    let at = |u: f64| -> f64 {
        if u <= keys[0].0 {
            return keys[0].1;
        }
        for w in keys.windows(2) {
            let ((t0, r0), (t1, r1)) = (w[0], w[1]);
            if u < t1 {
                return r0 + (u - t0) / (t1 - t0) * (r1 - r0);
            }
        }
        keys[keys.len() - 1].1
    };
    // Trapezoids between the breakpoints inside [p, q]: exact for a piecewise linear rate.
    let mut points = vec![p];
    points.extend(keys.iter().map(|k| k.0).filter(|&t| t > p && t < q));
    points.push(q);
    points
        .windows(2)
        .map(|w| 0.5 * (at(w[0]) + at(w[1])) * (w[1] - w[0]))
        .sum()
}

/// The repetitions of `b` that fall before the end `d` of a timeline of duration `d`, or
/// `None` when none does.
fn within(b: &Burst, d: f64) -> Option<Burst> {
    let mut b = *b;
    if b.repeat != 1 && b.interval > 0.0 {
        let before = ((d - TIME_SLACK - b.time) / b.interval).ceil().max(0.0);
        let n = before.min(f64::from(u32::MAX)) as u32;
        b.repeat = if b.repeat == 0 { n } else { b.repeat.min(n) };
        (b.repeat > 0).then_some(b)
    } else {
        (b.time < d - TIME_SLACK).then_some(b)
    }
}

/// What one emitter asks for over its clock's step `[start, start + dt)`: particles from
/// bursts, and the rate's integral (particles, fractional).
#[must_use]
pub fn due(s: &EmitterSettings, start: f64, dt: f64) -> (u64, f64) {
    let (a, b) = (start - s.delay, start + dt - s.delay);
    let mut bursts = 0u64;
    let integral;
    match s.duration {
        None => {
            for burst in &s.bursts {
                bursts = bursts.saturating_add(burst_count(burst, a, b));
            }
            integral = if s.delay == 0.0 && s.rate_keys.is_empty() {
                // As it always was: exact for a constant rate.
                s.rate * dt
            } else {
                rate_integral(s, a.max(0.0), b)
            };
        }
        Some(d) if !s.looping => {
            for burst in s.bursts.iter().filter_map(|x| within(x, d)) {
                bursts = bursts.saturating_add(burst_count(&burst, a, b));
            }
            integral = rate_integral(s, a.max(0.0), b.min(d));
        }
        Some(d) => {
            // Each cycle the step overlaps, in that cycle's local time; times below 0 belong
            // to the cycle before (whose bursts end before d).
            let mut sum = 0.0;
            let first = (a.max(0.0) / d).floor();
            let mut c = first;
            while c * d < b && c - first < 1e6 {
                let (la, lb) = (a - c * d, b - c * d);
                for burst in s.bursts.iter().filter_map(|x| within(x, d)) {
                    let n = burst_count(&burst, la.max(0.0), lb.min(d));
                    bursts = bursts.saturating_add(n);
                }
                sum += rate_integral(s, la.max(0.0), lb.min(d));
                c += 1.0;
            }
            integral = sum;
        }
    }
    (bursts, integral)
}

/// Whether the emitter has nothing left to emit after its clock reached `elapsed`: no rate
/// (no key above 0) and every burst fired, or a non-looping duration passed.
#[must_use]
pub fn exhausted(s: &EmitterSettings, elapsed: f64) -> bool {
    let u = elapsed - s.delay;
    if let Some(d) = s.duration
        && !s.looping
        && u >= d - TIME_SLACK
    {
        return true;
    }
    if s.looping && s.duration.is_some() {
        return s.rate == 0.0 && s.rate_keys.iter().all(|k| k.1 == 0.0) && s.bursts.is_empty();
    }
    let rate = if s.rate_keys.is_empty() {
        s.rate > 0.0
    } else {
        // The last key's rate holds for ever.
        s.rate_keys.last().is_some_and(|k| k.1 > 0.0) || u < s.rate_keys.last().map_or(0.0, |k| k.0)
    };
    !rate
        && s.bursts.iter().all(|b| {
            b.repeat != 0 && {
                let last = b.time + f64::from(b.repeat.saturating_sub(1)) * b.interval;
                last < u - TIME_SLACK
            }
        })
}
