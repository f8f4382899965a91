//! Compensated state updates: `x += dx` without losing the low-order bits of `dx`.
//!
//! A particle's state is f32. Each step adds a small increment to it (`v += dt a`,
//! `x += dt v`), and the sum rounds by up to half an ulp of the state: over `n` steps a
//! random walk of about `0.3 sqrt(n)` ulps. For pair forces this is the only thing that moves
//! total momentum (the pair force is added to one end and subtracted from the other exactly),
//! so after 10000 steps momentum has drifted by a few parts in 1e6 of its scale.
//!
//! With [`EffectSettings::compensated`](crate::EffectSettings::compensated) on, each update
//! is Knuth's TwoSum: the exact rounding error of `s + d` is computed in f32 and carried into
//! the next update of the same quantity, so the state is the exactly rounded running sum of
//! its increments (to the rounding of the increments themselves, which are `O(dt)` smaller).
//! The momentum and position errors then stay at one ulp instead of walking. The carries live
//! in [`SolveScratch`](super::SolveScratch). Hand-written because it is six f32 operations on
//! a glam `Vec3`; the compensated-summation crates work on scalar f64 streams.
//!
//! Cost: six flops instead of one per component per update (see `mote bench`'s
//! `drag_compensated` scene beside `drag_symplectic_euler`).

use glam::Vec3;

/// `s + d`, rounded, with the exact rounding error of the sum (plus the incoming `carry`)
/// left in `carry` for the next update (Knuth's TwoSum; needs round-to-nearest, no fast-math).
///
/// The carry is bounded by half an ulp of the result, so it never grows.
#[must_use]
#[inline]
pub fn compensated_add(s: Vec3, d: Vec3, carry: &mut Vec3) -> Vec3 {
    let y = d + *carry;
    let t = s + y;
    let bp = t - s;
    *carry = (s - (t - bp)) + (y - bp);
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sum_of_many_small_increments_is_exact_to_one_ulp() {
        // 1 + 1e5 increments of 1e-8: plain f32 addition loses every increment (1e-8 is
        // below half an ulp of 1, 6e-8), the compensated sum keeps them all.
        let (mut plain, mut comp, mut carry) = (Vec3::ONE, Vec3::ONE, Vec3::ZERO);
        let d = Vec3::splat(1e-8);
        for _ in 0..100_000 {
            plain += d;
            comp = compensated_add(comp, d, &mut carry);
        }
        assert_eq!(plain, Vec3::ONE);
        let exact = 1.0 + 1e5 * f64::from(1e-8f32);
        let err = (f64::from(comp.x) - exact).abs();
        assert!(err <= f64::from(f32::EPSILON), "error {err}");
        // The carry is the part of the sum f32 cannot hold: below half an ulp of the result.
        assert!(carry.abs().max_element() <= 0.5 * f32::EPSILON * comp.x);
    }

    #[test]
    fn twosum_is_exact_when_the_increment_is_larger_than_the_sum() {
        // TwoSum (not Fast2Sum) holds for |d| > |s| too: a particle starting from rest.
        let mut carry = Vec3::ZERO;
        let s = Vec3::splat(3.0e-9);
        let d = Vec3::splat(1.0);
        let t = compensated_add(s, d, &mut carry);
        assert_eq!(
            f64::from(t.x) + f64::from(carry.x),
            1.0 + f64::from(3.0e-9f32)
        );
    }
}
