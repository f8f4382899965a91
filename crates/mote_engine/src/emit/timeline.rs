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
//!   [`TIME_SLACK`] (so a burst at 0.3 s fires in the fourth step of
//!   0.1 s although `0.1 + 0.1 + 0.1 > 0.3`). Each `t_k` is computed as `time + k interval`,
//!   not summed.
//! - **Rate**: the particles asked for over the step are the integral of the rate over the
//!   step's local time; the emitter accumulates it and emits the whole part, so after local
//!   time `T` exactly `floor(integral_0^T r(u) du)` have been asked for (up to the slack).
//!   `rate_keys` `(t, r)` make the rate piecewise linear in local time (held at the first
//!   and last values outside the keys); otherwise it is the constant `rate`. For a constant
//!   rate without delay or duration the integral is `rate dt`, as it always was.

// The negated comparisons below are deliberate: `!(x > 0.0)` is also true for a NaN, which
// settings a game writes unvalidated may hold.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::{Burst, EmitterSettings};
use crate::clock::TIME_SLACK;

/// Shortest `interval` and `duration` validation accepts (s): a burst or a cycle at most every
/// microsecond. The timeline below stays bounded for any value (settings a game writes
/// through [`Emitter`](super::Emitter) are not validated): its cost per step does not depend
/// on how many repetitions or cycles a step holds.
pub const MIN_PERIOD: f64 = 1e-6;

/// Most rate keys validation accepts per emitter.
pub const MAX_RATE_KEYS: usize = 10_000;

/// Bursts of `b` that fire in the local-time interval `[a, end)` (shifted by the slack).
fn burst_count(b: &Burst, a: f64, end: f64) -> u64 {
    let (lo, hi) = (a - TIME_SLACK, end - TIME_SLACK);
    let t = |k: u64| b.time + k as f64 * b.interval;
    if b.repeat == 1 || !(b.interval > 0.0) || !b.interval.is_finite() {
        let t0 = b.time;
        return if t0 >= lo && t0 < hi {
            u64::from(b.count)
        } else {
            0
        };
    }
    // Repetitions k = 0 ..= last (u64::MAX: for ever), kept below 2^52 so that k is exact.
    const K_MAX: u64 = 1 << 52;
    let last = if b.repeat == 0 {
        K_MAX
    } else {
        u64::from(b.repeat) - 1
    };
    // The first k with t_k >= x: an estimate, then a few steps of the exact test either way
    // (the estimate is off by at most one or two from round-off).
    let first_at_or_after = |x: f64| -> u64 {
        let e = ((x - b.time) / b.interval).ceil();
        let mut k = if e.is_nan() || e <= 0.0 {
            0
        } else {
            (e.min(K_MAX as f64) as u64).min(last + 1)
        };
        for _ in 0..4 {
            if k > 0 && t(k - 1) >= x {
                k -= 1;
            } else {
                break;
            }
        }
        for _ in 0..4 {
            if k <= last && t(k) < x {
                k += 1;
            } else {
                break;
            }
        }
        k
    };
    let k0 = first_at_or_after(lo);
    let k1 = first_at_or_after(hi).max(k0);
    (k1 - k0).saturating_mul(u64::from(b.count))
}

/// The rate at local time `u` (held outside the keys), from key `i` on (`keys[i].0 <= u`).
fn rate_at(keys: &[(f64, f64)], u: f64) -> f64 {
    let i = keys.partition_point(|k| k.0 <= u);
    if i == 0 {
        return keys[0].1;
    }
    if i == keys.len() {
        return keys[keys.len() - 1].1;
    }
    let ((t0, r0), (t1, r1)) = (keys[i - 1], keys[i]);
    r0 + (u - t0) / (t1 - t0) * (r1 - r0)
}

/// `integral_p^q r(u) du` for the emitter's rate (keys or constant), `p <= q`: trapezoids
/// between the keys inside `[p, q]` (exact for a piecewise linear rate), in one pass.
fn rate_integral(s: &EmitterSettings, p: f64, q: f64) -> f64 {
    if !(q > p) {
        return 0.0;
    }
    let keys = &s.rate_keys;
    if keys.is_empty() {
        return s.rate * (q - p);
    }
    let start = keys.partition_point(|k| k.0 <= p);
    let mut sum = 0.0;
    let (mut u, mut r) = (p, rate_at(keys, p));
    for &(t, rk) in keys[start..].iter().take_while(|k| k.0 < q) {
        sum += 0.5 * (r + rk) * (t - u);
        (u, r) = (t, rk);
    }
    sum + 0.5 * (r + rate_at(keys, q)) * (q - u)
}

/// The repetitions of `b` that fall before the end `d` of a timeline of duration `d`, or
/// `None` when none does.
fn within(b: &Burst, d: f64) -> Option<Burst> {
    let mut b = *b;
    if b.repeat != 1 && b.interval > 0.0 && b.interval.is_finite() {
        let before = ((d - TIME_SLACK - b.time) / b.interval).ceil().max(0.0);
        let n = if before.is_nan() {
            0
        } else {
            before.min(f64::from(u32::MAX)) as u32
        };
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
        Some(d) if !s.looping || !(d > 0.0) || !d.is_finite() => {
            let d = if d.is_nan() { 0.0 } else { d };
            for burst in s.bursts.iter().filter_map(|x| within(x, d)) {
                bursts = bursts.saturating_add(burst_count(&burst, a, b));
            }
            integral = rate_integral(s, a.max(0.0), b.min(d));
        }
        Some(d) => {
            // Cycle c covers local time [c d, (c + 1) d). The cycles the step overlaps: the
            // first and last partly (each in its own local time; times below 0 belong to the
            // cycle before, whose bursts end before d), those between whole, counted at once.
            let cycles = |x: f64| (x / d).floor();
            let (first, last) = (cycles(a.max(0.0)), cycles(b));
            let part = |c: f64| -> (u64, f64) {
                let (la, lb) = (a - c * d, b - c * d);
                let mut n = 0u64;
                for burst in s.bursts.iter().filter_map(|x| within(x, d)) {
                    n = n.saturating_add(burst_count(&burst, la.max(0.0), lb.min(d)));
                }
                (n, rate_integral(s, la.max(0.0), lb.min(d)))
            };
            if !(last >= first) || !first.is_finite() || !last.is_finite() {
                integral = 0.0;
            } else if last - first < 2.0 {
                let (n0, i0) = part(first);
                let (n1, i1) = if last > first { part(last) } else { (0, 0.0) };
                bursts = n0.saturating_add(n1);
                integral = i0 + i1;
            } else {
                // Whole cycles in between: every burst repetition and the whole integral.
                let whole = last - first - 1.0;
                let per_cycle: u64 = s
                    .bursts
                    .iter()
                    .filter_map(|x| within(x, d))
                    .map(|x| u64::from(x.count).saturating_mul(u64::from(x.repeat)))
                    .fold(0, u64::saturating_add);
                let (n0, i0) = part(first);
                let (n1, i1) = part(last);
                let many = (whole.min(u64::MAX as f64) as u64).saturating_mul(per_cycle);
                bursts = n0.saturating_add(n1).saturating_add(many);
                integral = i0 + i1 + whole * rate_integral(s, 0.0, d);
            }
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
    let no_rate = if s.rate_keys.is_empty() {
        !(s.rate > 0.0)
    } else {
        s.rate_keys.iter().all(|k| !(k.1 > 0.0))
    };
    if s.looping && s.duration.is_some() {
        return no_rate && s.bursts.iter().all(|b| b.count == 0);
    }
    // With keys, the last key's rate holds for ever after it.
    let rate = !no_rate
        && (s.rate_keys.is_empty() || s.rate_keys.last().is_some_and(|k| k.1 > 0.0 || u < k.0));
    !rate
        && s.bursts.iter().all(|b| {
            b.count == 0
                || (b.repeat != 0 && {
                    let last = b.time + f64::from(b.repeat.saturating_sub(1)) * b.interval;
                    last < u - TIME_SLACK
                })
        })
}
