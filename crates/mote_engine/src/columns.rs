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
use wide::f32x4;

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

/// Numbers per group of [`LANES`] particles' `Vec3`s.
pub const GROUP: usize = 12;
/// Particles per group: four `Vec3`s are twelve numbers, three 4-lane registers
/// ([`Group`]), so a kernel over groups is SIMD without shuffles inside the arithmetic.
pub const LANES: usize = 4;

/// Four particles' `Vec3`s (or a per-particle number spread over them) as three registers of
/// four lanes: `[x0 y0 z0 x1] [y1 z1 x2 y2] [z2 x3 y3 z3]`. Lane-wise arithmetic on groups is
/// the same IEEE arithmetic as on the `Vec3`s, lane by lane (bit for bit).
pub type Group = [f32x4; 3];

/// The group of the twelve numbers `s[..12]`.
#[must_use]
#[inline(always)]
pub fn load(s: &[f32]) -> Group {
    let lane = |i: usize| f32x4::new([s[i], s[i + 1], s[i + 2], s[i + 3]]);
    [lane(0), lane(4), lane(8)]
}

/// Writes a group into `s[..12]`.
#[inline(always)]
pub fn store(g: Group, s: &mut [f32]) {
    for (k, lane) in g.iter().enumerate() {
        s[4 * k..4 * k + 4].copy_from_slice(&lane.to_array());
    }
}

/// A per-particle number of four particles spread over their `Vec3` lanes:
/// `[s0 s0 s0 s1] [s1 s1 s2 s2] [s2 s3 s3 s3]`.
#[must_use]
#[inline(always)]
pub fn spread(s: &[f32]) -> Group {
    let (a, b, c, d) = (s[0], s[1], s[2], s[3]);
    [
        f32x4::new([a, a, a, b]),
        f32x4::new([b, b, c, c]),
        f32x4::new([c, d, d, d]),
    ]
}

/// A vector repeated for four particles: `[x y z x] [y z x y] [z x y z]`.
#[must_use]
#[inline(always)]
pub fn tile(v: glam::Vec3) -> Group {
    let [x, y, z] = v.to_array();
    [
        f32x4::new([x, y, z, x]),
        f32x4::new([y, z, x, y]),
        f32x4::new([z, x, y, z]),
    ]
}

/// How many particles of `n` the grouped part of a kernel takes (a multiple of [`LANES`]);
/// the rest go through the kernel's per-particle form.
#[must_use]
#[inline]
pub fn grouped(n: usize) -> usize {
    n - n % LANES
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
