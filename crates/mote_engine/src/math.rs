//! The float funnel: the few rounding operations the field kernels need, written once for `f32`
//! and for [`f32x8`] with the same operations in the same order, so the scalar and 8-wide paths
//! agree bit for bit.
//!
//! Why not `f32::floor` and `f32x8::floor`: on the default x86-64 target (SSE2, no SSE4.1) there
//! is no rounding instruction, so `f32::floor` is a call into libm and `wide`'s `f32x8::floor`
//! falls back to eight such calls. The noise kernels floor three or four coordinates per sample;
//! with libm calls that dominated the cost of a curl-noise sample (about 4x slower than the
//! arithmetic). The forms here use only add, subtract, compare and bit operations, which every
//! SIMD level has.

use wide::{CmpGt, CmpLt, f32x8};

/// `2^23`: from this magnitude on every `f32` is an integer.
const TWO_23: f32 = 8_388_608.0;

/// `floor(x)`, exactly as `f32::floor` for every finite `x` and for infinities (NaN stays NaN).
///
/// Method: for `|x| < 2^23`, `r = (|x| + 2^23) - 2^23` rounds `|x|` to an integer (the sum has
/// no fractional bits), `r` takes the sign of `x`, and `floor = r - 1` where `r > x` (without a
/// branch). From `2^23` on `x` is already an integer and is returned as it is.
#[must_use]
#[inline(always)]
pub fn floor(x: f32) -> f32 {
    let a = x.abs();
    if a < TWO_23 {
        let r = ((a + TWO_23) - TWO_23).copysign(x);
        // Branch-free: `r > x` is a coin toss for random points, a branch would mispredict.
        r - f32::from(u8::from(r > x))
    } else {
        x
    }
}

/// [`floor`] lane by lane (bitwise the same per lane).
#[must_use]
#[inline(always)]
pub fn floor_x8(x: f32x8) -> f32x8 {
    let two23 = f32x8::splat(TWO_23);
    let a = x.abs();
    let r = ((a + two23) - two23).copysign(x);
    let r = r - (r.cmp_gt(x) & f32x8::ONE);
    a.cmp_lt(two23).blend(r, x)
}

/// [`floor`] for either lane type, for code written once over `f32` and [`f32x8`].
pub trait Floor: Sized {
    /// [`floor`] lane by lane.
    #[must_use]
    fn floor_lanes(self) -> Self;
}

impl Floor for f32 {
    #[inline(always)]
    fn floor_lanes(self) -> Self {
        floor(self)
    }
}

impl Floor for f32x8 {
    #[inline(always)]
    fn floor_lanes(self) -> Self {
        floor_x8(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Agrees with `f32::floor` bit for bit on edge values and a sweep across magnitudes, and
    /// the 8-wide form agrees with the scalar one.
    #[test]
    fn floor_matches_std_bitwise() {
        let mut values = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            0.999_999_94,
            -0.999_999_94,
            1.5,
            -1.5,
            2.5,
            -2.5,
            TWO_23 - 0.5,
            -(TWO_23 - 0.5),
            TWO_23,
            -TWO_23,
            TWO_23 + 1.0,
            1.0e30,
            -1.0e30,
            f32::MIN_POSITIVE,
            -f32::MIN_POSITIVE,
            f32::MAX,
            f32::MIN,
            f32::INFINITY,
            f32::NEG_INFINITY,
        ];
        let mut x = 1.0e-6_f32;
        while x < 3.0e7 {
            for v in [x, -x, x + 0.5, -x - 0.5, x.next_up(), -x.next_up()] {
                values.push(v);
            }
            x *= 1.37;
        }
        for &v in &values {
            assert_eq!(floor(v).to_bits(), v.floor().to_bits(), "floor({v:e})");
        }
        assert!(floor(f32::NAN).is_nan());
        for chunk in values.chunks_exact(8) {
            let lanes: [f32; 8] = chunk.try_into().expect("8 values");
            let wide = floor_x8(f32x8::new(lanes)).to_array();
            for (w, v) in wide.iter().zip(lanes) {
                assert_eq!(w.to_bits(), floor(v).to_bits(), "floor_x8({v:e})");
            }
        }
    }
}
