//! The `noise` crate's Perlin lattice, safe for every input: used by the velocity fields and
//! by the heightfield colliders' noise, below both.
//!
//! The crate's Perlin converts each lattice coordinate to `isize` with `unwrap()`, so it
//! panics on NaN, on infinities and beyond `|x| ~ 9.2e18`. Its lattice hash takes each corner
//! modulo its 256-entry permutation table, so the noise repeats every 256 lattice units:
//! [`LatticePerlin`] reduces every coordinate from `1e15` on modulo 256 (`%` on f64 is exact,
//! so the result is bit for bit the crate's wherever the crate's own arithmetic is exact,
//! `|x| < 2^52`; beyond that the crate loses the lattice position, and the reduced value is
//! the periodic one) and answers NaN for a non-finite coordinate (the particle is then
//! removed by the lifecycle stage, not repaired). Smaller coordinates pass untouched, so the
//! common case costs one comparison, not a libm `fmod`.
//! Every finite input is safe, whatever the frequency or octave.

use noise::{NoiseFn, Perlin, Seedable};

/// Period of the `noise` crate's Perlin lattice (its permutation table's size).
const LATTICE_PERIOD: f64 = 256.0;

/// Coordinates from this magnitude on are reduced to the lattice period: far below the
/// crate's `isize` limit (9.2e18), and beyond any fractional part (the f64 spacing at 1e15 is
/// 0.125).
pub const WRAP_FROM: f64 = 1e15;

/// The `noise` crate's [`Perlin`] with each coordinate reduced modulo the lattice period
/// (exact, so the values are the crate's), safe for every finite input; NaN for a non-finite
/// one. See the [module docs](self).
#[derive(Clone, Copy, Debug, Default)]
pub struct LatticePerlin(Perlin);

impl Seedable for LatticePerlin {
    fn set_seed(self, seed: u32) -> Self {
        Self(self.0.set_seed(seed))
    }

    fn seed(&self) -> u32 {
        self.0.seed()
    }
}

impl<const N: usize> NoiseFn<f64, N> for LatticePerlin
where
    Perlin: NoiseFn<f64, N>,
{
    #[inline]
    fn get(&self, point: [f64; N]) -> f64 {
        if point.iter().any(|c| !c.is_finite()) {
            return f64::NAN;
        }
        // Below WRAP_FROM the crate takes the coordinate as it is (and `%` is a libm call
        // worth avoiding per sample); above it the reduction is exact all the same.
        self.0
            .get(point.map(|c| if c.abs() < WRAP_FROM { c } else { reduce(c) }))
    }
}

/// `c` modulo the lattice period. Out of line and cold: left inline, the compiler evaluates
/// the libm `fmod` on every sample and selects the result (it measured as 11% of the
/// fountain's instructions).
#[cold]
#[inline(never)]
fn reduce(c: f64) -> f64 {
    c % LATTICE_PERIOD
}

#[cfg(test)]
mod tests {
    use super::*;
    use noise::{Fbm, MultiFractal};

    /// Where the crate's Perlin works, the wrapped one gives the same bits; the period is 256
    /// lattice units on every axis (the crate's permutation table).
    #[test]
    fn wrapped_lattice_is_the_crates_perlin() {
        let raw = Fbm::<Perlin>::new(11).set_octaves(3).set_frequency(0.37);
        let wrapped = Fbm::<LatticePerlin>::new(11)
            .set_octaves(3)
            .set_frequency(0.37);
        let mut s = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64 * 4000.0 - 2000.0
        };
        for _ in 0..2000 {
            let p = [next(), next(), next()];
            assert_eq!(raw.get(p).to_bits(), wrapped.get(p).to_bits(), "{p:?}");
            let q = [p[0], p[1], p[2], next()];
            assert_eq!(raw.get(q).to_bits(), wrapped.get(q).to_bits(), "{q:?}");
        }
        // Beyond WRAP_FROM (where the reduction applies) and below 2^52, where the crate's
        // own `corner as f64` is still exact, the reduced coordinates give the crate's bits.
        let (raw1, wrapped1) = (Perlin::new(11), LatticePerlin(Perlin::new(11)));
        for p in [
            [1.5e15, -2.25e15, 0.375],
            [-4.0e15 + 0.5, 2.0e15 + 0.125, 1.0],
            [3.0e15, 3.0e15 - 0.25, -1.0e15],
        ] {
            assert_eq!(raw1.get(p).to_bits(), wrapped1.get(p).to_bits(), "{p:?}");
        }
        // One plain octave repeats every 256 lattice units exactly (dyadic points, so the
        // shifted coordinates are exact too).
        let one = LatticePerlin::default();
        for p in [[0.375, 1.6875, -2.25], [100.25, -7.5, 3.125]] {
            let shifted = [p[0] + 256.0 * 5.0, p[1] - 256.0 * 3.0, p[2] + 256.0];
            assert_eq!(one.get(p).to_bits(), one.get(shifted).to_bits());
        }
    }
}
