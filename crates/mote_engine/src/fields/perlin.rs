//! Perlin vector noise from the `noise` crate (Perlin's improved noise, fBm octaves).
//!
//! The generators are built on [`LatticePerlin`](crate::lattice::LatticePerlin), the crate's
//! Perlin made safe for every input.

use glam::Vec3;
use noise::{Fbm, MultiFractal, NoiseFn, Perlin, Seedable};
use serde::{Deserialize, Serialize};

use crate::lattice::LatticePerlin;
use crate::validate::Validator;

/// Perlin noise as a velocity: three decorrelated fBm samples (one generator per component,
/// with seeds hashed from `seed` and the component, sampled at points shifted by a fixed
/// non-lattice offset per component so the three are not all zero at the same points), each
///
/// `n(x) = (sum_k gain^(k+1) perlin_k(frequency lacunarity^k x)) / sum_k gain^(k+1)`
///
/// (the `noise` crate's `Fbm`, normalised so one octave is plain Perlin), scaled by
/// `amplitude`: `u(x) = amplitude (n_0(x), n_1(x), n_2(x))`, each component in
/// `[-amplitude, amplitude]`. Each component is exactly zero at the (shifted) lattice points of
/// its first octave.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerlinSettings {
    /// Peak speed (m/s), >= 0.
    pub amplitude: f32,
    /// Spatial frequency of the first octave (1/m), > 0: features about `1/frequency` m wide.
    pub frequency: f32,
    /// Octaves of fBm, 1..=8. Default 1.
    #[serde(default = "one")]
    pub octaves: u32,
    /// Frequency ratio between octaves, > 0. Default 2.
    #[serde(default = "two")]
    pub lacunarity: f32,
    /// Amplitude ratio between octaves (persistence), in (0, 1]. Default 0.5.
    #[serde(default = "half")]
    pub gain: f32,
    /// Noise seed. Default 0.
    #[serde(default)]
    pub seed: u32,
    /// Rate of the 4th noise coordinate `w = evolution t` (1/s, in lattice units of the first
    /// octave), finite, >= 0: the field changes over about `1/evolution` s (4D Perlin noise).
    /// Default 0: a frozen (3D) field. The `noise` crate's lattice hash leaves values a whole
    /// number of cells apart in `w` somewhat correlated (measured r = 0.13 at 10 cells, 0.06 at
    /// 30; about 0 in between), so the field does not fully forget itself at those shifts.
    #[serde(default)]
    pub evolution: f32,
}

pub(crate) fn one() -> u32 {
    1
}
pub(crate) fn two() -> f32 {
    2.0
}
pub(crate) fn half() -> f32 {
    0.5
}

/// Most octaves accepted.
pub const MAX_OCTAVES: u32 = 8;

impl PerlinSettings {
    /// Checks the parameters.
    pub fn validate(&self, v: &mut Validator) {
        validate_fbm(
            v,
            (self.amplitude, self.frequency),
            (self.octaves, self.lacunarity, self.gain),
        );
        v.non_negative("evolution", self.evolution.into());
    }
}

/// The checks every fBm noise shares: amplitude >= 0, frequency > 0, octaves in
/// `1..=MAX_OCTAVES`, lacunarity > 0, gain in `(0, 1]`, each under its field name.
pub(crate) fn validate_fbm(
    v: &mut Validator,
    (amplitude, frequency): (f32, f32),
    (octaves, lacunarity, gain): (u32, f32, f32),
) {
    v.non_negative("amplitude", amplitude.into());
    v.positive("frequency", frequency.into());
    if !(1..=MAX_OCTAVES).contains(&octaves) {
        v.fail(
            "octaves",
            format!("octaves must lie in 1..={MAX_OCTAVES} (got {octaves})"),
        );
    }
    v.positive("lacunarity", lacunarity.into());
    if v.finite("gain", gain.into()) && !(gain > 0.0 && gain <= 1.0) {
        v.fail("gain", format!("gain must lie in (0, 1] (got {gain})"));
    }
}

/// Offsets (in noise-lattice units) at which the three components are sampled.
const COMPONENT_OFFSETS: [[f64; 3]; 3] = [
    [0.0, 0.0, 0.0],
    [31.416, 47.853, 12.793],
    [-18.291, 23.719, -41.137],
];

/// Seed of one component: a SplitMix-style hash of the user seed and the component, kept below
/// `u32::MAX - 64` because the `noise` crate adds the octave index to it.
fn component_seed(seed: u32, component: u32) -> u32 {
    let mut z = (u64::from(seed) << 32 | u64::from(component)).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 31)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    ((z ^ (z >> 29)) % (u64::from(u32::MAX) - 64)) as u32
}

/// Built generators of a [`PerlinSettings`].
#[derive(Clone, Debug)]
pub struct PerlinVector {
    amplitude: f64,
    frequency: f64,
    evolution: f64,
    /// The crate's fBm, for samples whose every coordinate, at every octave, stays below
    /// [`WRAP_FROM`] (all of them in practice): no per-octave checks.
    components: [Fbm<Perlin>; 3],
    /// The same fBm on [`LatticePerlin`], for the rest (huge or non-finite coordinates).
    wrapped: [Fbm<LatticePerlin>; 3],
    /// World coordinates (m) below which [`Self::components`] is safe: `WRAP_FROM` over the
    /// highest octave's frequency.
    safe: f64,
}

impl PerlinVector {
    /// Builds the three generators.
    #[must_use]
    pub fn new(s: &PerlinSettings) -> Self {
        fn make<T: Default + Seedable>(s: &PerlinSettings, component: u32) -> Fbm<T> {
            Fbm::<T>::new(component_seed(s.seed, component))
                .set_octaves(s.octaves as usize)
                .set_frequency(s.frequency.into())
                .set_lacunarity(s.lacunarity.into())
                .set_persistence(s.gain.into())
        }
        let top = f64::from(s.frequency)
            * f64::from(s.lacunarity)
                .max(1.0)
                .powi(s.octaves.saturating_sub(1) as i32);
        Self {
            amplitude: s.amplitude.into(),
            frequency: s.frequency.into(),
            evolution: s.evolution.into(),
            components: [make(s, 0), make(s, 1), make(s, 2)],
            wrapped: [make(s, 0), make(s, 1), make(s, 2)],
            // Half of it: the component offsets add to the coordinates.
            safe: 0.5 * crate::lattice::WRAP_FROM / top,
        }
    }

    /// Whether the field changes over time (`evolution > 0`).
    #[must_use]
    pub fn evolves(&self) -> bool {
        self.evolution > 0.0
    }

    /// The noise velocity at `x` (m/s) and time `t` (s): `a F_k(f x + o_k)` per component `k`
    /// (3D fBm), or `a F_k(f x + o_k, evolution t)` (4D fBm) when the field evolves.
    #[must_use]
    #[inline]
    pub fn sample(&self, x: Vec3, t: f64) -> Vec3 {
        let p = [f64::from(x.x), f64::from(x.y), f64::from(x.z)];
        let a = self.amplitude;
        // The fBm scales every coordinate by the frequency: w in world units is w / f.
        let w = self.evolution * t / self.frequency;
        // One test per sample picks the generators (NaN fails it, so goes to the wrapped ones).
        let plain = p[0].abs().max(p[1].abs()).max(p[2].abs()).max(w.abs()) < self.safe
            && p.iter().all(|c| c.is_finite());
        let sample = |k: usize| {
            // The offset is in lattice units of the first octave.
            let o = COMPONENT_OFFSETS[k].map(|c| c / self.frequency);
            let q = [p[0] + o[0], p[1] + o[1], p[2] + o[2]];
            let n = match (plain, self.evolution > 0.0) {
                (true, true) => self.components[k].get([q[0], q[1], q[2], w]),
                (true, false) => self.components[k].get(q),
                (false, true) => self.wrapped[k].get([q[0], q[1], q[2], w]),
                (false, false) => self.wrapped[k].get(q),
            };
            (a * n) as f32
        };
        Vec3::new(sample(0), sample(1), sample(2))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every finite coordinate is safe (the crate's own Perlin panics beyond ~9.2e18); a
    /// non-finite one answers NaN, which the lifecycle stage then removes.
    #[test]
    fn every_finite_input_is_safe_and_non_finite_is_nan() {
        let field = PerlinVector::new(&PerlinSettings {
            amplitude: 2.5,
            frequency: 0.4,
            octaves: 4,
            lacunarity: 2.0,
            gain: 0.5,
            seed: 3,
            evolution: 0.5,
        });
        for c in [1e20f32, -1e20, 3.4e38, -3.4e38, 1e-30, 8.5e18] {
            let u = field.sample(Vec3::new(c, 1.0, -c), 1e300);
            assert!(u.is_finite() && u.abs().max_element() <= 2.5, "{c}: {u}");
        }
        for c in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            assert!(field.sample(Vec3::new(0.0, c, 0.0), 0.0).is_nan());
        }
    }
}
