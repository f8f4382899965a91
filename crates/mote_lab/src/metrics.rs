//! Pure helpers that turn sampled runs into the lab's numbers: observed order of convergence,
//! per-step growth, per-step ratios, and clipping a curve to a plot's y-range.

/// Observed order of convergence from errors measured at steps `h, h/r, h/r^2, ...`
/// (`errors[0]` at the largest step): the least-squares slope of `log(error)` against
/// `log(step)`. With two errors this is `log_r(e0 / e1)`; with three at halving steps
/// `log2(e0 / e2) / 2`, the mean of the two pairwise orders. `None` with fewer than two
/// errors, `refinement <= 1`, or an error that is not finite and > 0.
#[must_use]
pub fn observed_order(errors: &[f64], refinement: f64) -> Option<f64> {
    if errors.len() < 2
        || !(refinement.is_finite() && refinement > 1.0)
        || errors.iter().any(|e| !(e.is_finite() && *e > 0.0))
    {
        return None;
    }
    // log(step_i) = log(h) - i log(r): fit log(e_i) = c + p log(step_i), i.e. slope in i is
    // -p log(r).
    let points: Vec<(f64, f64)> = errors
        .iter()
        .enumerate()
        .map(|(i, e)| (i as f64, e.ln()))
        .collect();
    least_squares_slope(&points).map(|slope| -slope / refinement.ln())
}

/// The per-step growth factor `q` of a sequence that behaves like `C q^n` times a bounded
/// oscillation: `exp` of the least-squares slope of `log(values[n])` against `n`. A
/// bounded periodic wobble (a symplectic method's energy band) biases the slope only by
/// `O(1/N^2)`. `None` with fewer than two values or a value that is not finite and > 0.
#[must_use]
pub fn per_step_growth(values: &[f64]) -> Option<f64> {
    if values.len() < 2 || values.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
        return None;
    }
    let points: Vec<(f64, f64)> = values
        .iter()
        .enumerate()
        .map(|(n, v)| (n as f64, v.ln()))
        .collect();
    least_squares_slope(&points).map(f64::exp)
}

/// Mean of the consecutive ratios `values[n+1] / values[n]` (signed: a method that flips the
/// sign every step has a negative ratio). `None` with fewer than two values or when a ratio
/// is not finite (a zero or non-finite value).
#[must_use]
pub fn mean_ratio(values: &[f64]) -> Option<f64> {
    if values.len() < 2 {
        return None;
    }
    let mut sum = 0.0;
    for w in values.windows(2) {
        let r = w[1] / w[0];
        if !r.is_finite() {
            return None;
        }
        sum += r;
    }
    Some(sum / (values.len() - 1) as f64)
}

/// Slope of the least-squares line through `points`; `None` with fewer than two distinct x.
#[must_use]
pub fn least_squares_slope(points: &[(f64, f64)]) -> Option<f64> {
    let n = points.len() as f64;
    if points.len() < 2 {
        return None;
    }
    let mx = points.iter().map(|p| p.0).sum::<f64>() / n;
    let my = points.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = points.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = points.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    (sxx > 0.0).then(|| sxy / sxx)
}

/// Splits the polyline `points` into the pieces that lie within `lo <= y <= hi`, cutting each
/// segment that crosses a bound at the crossing (linear interpolation), so that a curve that
/// leaves the plot's y-range stops at its edge instead of squashing the other curves or
/// drawing over the axes. Points with a non-finite coordinate end a piece.
#[must_use]
pub fn clip_to_band(points: &[(f64, f64)], lo: f64, hi: f64) -> Vec<Vec<(f64, f64)>> {
    let inside = |y: f64| (lo..=hi).contains(&y);
    let finite = |p: &(f64, f64)| p.0.is_finite() && p.1.is_finite();
    let mut pieces: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut current: Vec<(f64, f64)> = Vec::new();
    let mut flush = |current: &mut Vec<(f64, f64)>| {
        if !current.is_empty() {
            pieces.push(std::mem::take(current));
        }
    };
    for (i, &p) in points.iter().enumerate() {
        if !finite(&p) {
            flush(&mut current);
            continue;
        }
        let prev = i.checked_sub(1).map(|j| points[j]).filter(finite);
        match prev {
            None => {
                if inside(p.1) {
                    current.push(p);
                }
            }
            Some(q) => {
                // The part of the segment q -> p with y in [lo, hi]: parameters s in [0, 1].
                let (dx, dy) = (p.0 - q.0, p.1 - q.1);
                let (mut s0, mut s1) = (0.0f64, 1.0f64);
                if dy == 0.0 {
                    if !inside(p.1) {
                        flush(&mut current);
                        continue;
                    }
                } else {
                    let (a, b) = ((lo - q.1) / dy, (hi - q.1) / dy);
                    s0 = s0.max(a.min(b));
                    s1 = s1.min(a.max(b));
                    if s0 > s1 {
                        flush(&mut current);
                        continue;
                    }
                }
                let at = |s: f64| (q.0 + s * dx, (q.1 + s * dy).clamp(lo, hi));
                if s0 > 0.0 || current.is_empty() {
                    flush(&mut current);
                    current.push(at(s0));
                }
                current.push(if s1 < 1.0 { at(s1) } else { p });
                if s1 < 1.0 {
                    flush(&mut current);
                }
            }
        }
    }
    flush(&mut current);
    pieces
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn observed_order_of_synthetic_power_laws() {
        for p in [1.0, 2.0, 3.0] {
            let errors: Vec<f64> = [0.1f64, 0.05, 0.025]
                .iter()
                .map(|h| 3.7 * h.powf(p))
                .collect();
            let q = observed_order(&errors, 2.0).unwrap();
            assert!((q - p).abs() < 1e-12, "{q} vs {p}");
        }
        // Two errors: log_r of the ratio.
        let q = observed_order(&[8.0, 1.0], 2.0).unwrap();
        assert!((q - 3.0).abs() < 1e-12);
        // Three at halving steps: the mean of the pairwise orders.
        let q = observed_order(&[1.0, 0.5, 0.0625], 2.0).unwrap();
        assert!((q - 2.0).abs() < 1e-12);
    }

    #[test]
    fn observed_order_rejects_bad_input() {
        assert_eq!(observed_order(&[1.0], 2.0), None);
        assert_eq!(observed_order(&[1.0, 0.0], 2.0), None);
        assert_eq!(observed_order(&[1.0, f64::NAN], 2.0), None);
        assert_eq!(observed_order(&[1.0, 0.5], 1.0), None);
    }

    #[test]
    fn growth_of_a_geometric_sequence_with_a_wobble() {
        let q = 0.97f64;
        let clean: Vec<f64> = (0..200).map(|n| 2.0 * q.powi(n)).collect();
        assert!((per_step_growth(&clean).unwrap() - q).abs() < 1e-12);
        // A bounded periodic modulation (an energy band) barely moves the fit.
        let wobbly: Vec<f64> = (0..1000)
            .map(|n| q.powi(n) * (1.0 + 0.3 * (0.5 * f64::from(n)).cos()))
            .collect();
        assert!((per_step_growth(&wobbly).unwrap() - q).abs() < 1e-5);
        assert_eq!(per_step_growth(&[1.0]), None);
        assert_eq!(per_step_growth(&[1.0, -1.0]), None);
    }

    #[test]
    fn mean_ratio_is_signed() {
        let v: Vec<f64> = (0..10).map(|n| (-0.5f64).powi(n)).collect();
        assert!((mean_ratio(&v).unwrap() + 0.5).abs() < 1e-12);
        assert_eq!(mean_ratio(&[1.0, 0.0, 1.0]), None);
        assert_eq!(mean_ratio(&[1.0]), None);
    }

    #[test]
    fn clipping_cuts_at_the_bounds() {
        // Inside, out above, back in: two pieces, cut exactly at y = 1.
        let pts = [(0.0, 0.0), (1.0, 2.0), (2.0, 0.0)];
        let pieces = clip_to_band(&pts, -1.0, 1.0);
        assert_eq!(
            pieces,
            vec![vec![(0.0, 0.0), (0.5, 1.0)], vec![(1.5, 1.0), (2.0, 0.0)]]
        );
        // All inside: one piece, unchanged.
        let pts = [(0.0, 0.0), (1.0, 0.5), (2.0, -0.5)];
        assert_eq!(clip_to_band(&pts, -1.0, 1.0), vec![pts.to_vec()]);
        // A segment crossing the whole band keeps only the part inside.
        let pieces = clip_to_band(&[(0.0, -3.0), (4.0, 5.0)], -1.0, 1.0);
        assert_eq!(pieces, vec![vec![(1.0, -1.0), (2.0, 1.0)]]);
        // Entirely outside, and non-finite points, give nothing.
        assert!(clip_to_band(&[(0.0, 5.0), (1.0, 6.0)], -1.0, 1.0).is_empty());
        let pieces = clip_to_band(
            &[(0.0, 0.0), (1.0, f64::NAN), (2.0, 0.0), (3.0, 0.0)],
            -1.0,
            1.0,
        );
        assert_eq!(pieces, vec![vec![(0.0, 0.0)], vec![(2.0, 0.0), (3.0, 0.0)]]);
    }
}
