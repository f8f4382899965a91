//! Component columns as flat number slices, for stage kernels the compiler vectorises.
//!
//! A table's column of [`Position`](crate::Position) is `[Vec3]`, i.e. `x0 y0 z0 x1 y1 z1 ...`.
//! Many per-particle tests and updates treat every number alike (is it finite? add `dt`), and
//! over the flat `[f32]` view they become plain loops over one array that LLVM turns into SIMD
//! (4 lanes with SSE2, the default x86-64 target). The views are `bytemuck` casts: the
//! particle components are `#[repr(transparent)]` over `Vec3`/`f32`/`f64` and `Pod`, so the
//! cast is free and safe (no `unsafe` in Mote).
//!
//! The reductions below have no early exit on purpose: a branch per number would stop the
//! vectorisation, and a run is scanned whole in the common case (nothing found) anyway.

use bytemuck::Pod;

/// The numbers of a column of `Pod` components, as one flat slice of `T` (`f32` for the
/// `Vec3` and `f32` components, `f64` for [`Age`](crate::Age)).
#[must_use]
#[inline]
pub fn flat<C: Pod, T: Pod>(column: &[C]) -> &[T] {
    bytemuck::cast_slice(column)
}

/// [`flat`], mutable.
#[must_use]
#[inline]
pub fn flat_mut<C: Pod, T: Pod>(column: &mut [C]) -> &mut [T] {
    bytemuck::cast_slice_mut(column)
}

/// Exponent bits of an `f32`: all set for an infinity or a NaN.
const EXPONENT: u32 = 0x7f80_0000;

/// Whether any number of `values` is infinite or NaN (all exponent bits set). One pass of
/// integer ands and ors: vectorised, no branch per number.
#[must_use]
#[inline]
pub fn any_non_finite(values: &[f32]) -> bool {
    values.iter().fold(0u32, |acc, v| {
        acc | u32::from(v.to_bits() & EXPONENT == EXPONENT)
    }) != 0
}

/// Whether any number of `values` is not finite and `> 0` (zero, negative, infinite or NaN):
/// the test of masses and lifetimes.
#[must_use]
#[inline]
pub fn any_not_positive_finite(values: &[f32]) -> bool {
    values
        .iter()
        .fold(0u32, |acc, &v| acc | u32::from(!(v > 0.0 && v <= f32::MAX)))
        != 0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reductions_find_every_kind_of_bad_number_anywhere() {
        let bad = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -f32::NAN];
        for n in [1usize, 3, 4, 7, 16, 33] {
            let good = vec![1.5f32; n];
            assert!(!any_non_finite(&good));
            assert!(!any_not_positive_finite(&good));
            let mut extreme = good.clone();
            extreme[n - 1] = f32::MAX;
            extreme[0] = -f32::MAX;
            assert!(!any_non_finite(&extreme));
            for at in 0..n {
                for &b in &bad {
                    let mut v = good.clone();
                    v[at] = b;
                    assert!(any_non_finite(&v), "{b} at {at} of {n}");
                    assert!(any_not_positive_finite(&v), "{b} at {at} of {n}");
                }
                for b in [0.0, -0.0, -1.0] {
                    let mut v = good.clone();
                    v[at] = b;
                    assert!(!any_non_finite(&v));
                    assert!(any_not_positive_finite(&v), "{b} at {at} of {n}");
                }
            }
        }
    }

    #[test]
    fn flat_views_are_the_components_numbers_in_order() {
        let xs = [
            crate::Position(glam::Vec3::new(1.0, 2.0, 3.0)),
            crate::Position(glam::Vec3::new(4.0, 5.0, 6.0)),
        ];
        assert_eq!(flat::<_, f32>(&xs), &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        let ages = [crate::Age(0.5), crate::Age(2.0)];
        assert_eq!(flat::<_, f64>(&ages), &[0.5, 2.0]);
    }
}
