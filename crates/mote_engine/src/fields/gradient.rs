//! Perlin's improved gradient noise (K. Perlin, "Improving Noise", SIGGRAPH 2002) with its exact
//! analytic gradient, in 3D and 4D, for one point ([`GradientPerlin::sample`]) or 8 points at
//! once ([`GradientPerlin::sample_x8`], [`wide::f32x8`]), and its fBm sum ([`Fbm`]).
//!
//! Why hand-written rather than the `noise` crate: its `Perlin` output is scaled by
//! `2/sqrt(3)` and then clamped to `[-1, 1]`, and the clamp is reached, so a curl built from it by
//! finite differences has kinks; and it offers no correct derivatives (its simplex derivative
//! does not match its own value). Curl noise ([`super::curl`]) needs a smooth noise with an exact
//! analytic gradient, which this module provides.
//!
//! # The noise
//! Coordinates are in lattice units (one unit = one lattice cell). For `p` in the cell with
//! lower corner `i = floor(p)` and fractional position `f = p - i`, each of the 8 corners
//! `c in {0,1}^3` gets a gradient `g_c` chosen by hashing `i + c` through a seeded permutation
//! table, and
//!
//! `n(p) = sum_c W_c(f) g_c . (f - c)`, with `W_c(f) = prod_a (c_a ? s(f_a) : 1 - s(f_a))`,
//!
//! `s(t) = 6t^5 - 15t^4 + 10t^3` the quintic fade (`s'(t) = 30 t^2 (t - 1)^2`, `s''(0) = s''(1) =
//! 0`, so `n` is C2). The gradient is exact (product rule, no finite differences):
//! `dn/dp_a = sum_c W_c g_c,a + sum_c (dW_c/df_a) g_c . (f - c)`.
//!
//! Properties (see the tests): `n = 0` exactly at integer lattice points; not clamped;
//! `|n| <= `[`VALUE_BOUND`] `= 1.1` (the largest `|n|` found, over 16M random points refined by
//! local ascent, is 1.024); `|grad n| <= `[`GRADIENT_BOUND`] `= 4` (largest found 3.50; a proven
//! but loose bound is `8.5 sqrt(3) = 14.7`), so `|n(p) - n(q)| <= 4 |p - q|` everywhere. The 4D
//! noise is a little larger: `|n| <= `[`VALUE_BOUND_4D`] `= 1.5` (largest found 1.30) and its
//! `x, y, z` gradient `<= `[`GRADIENT_BOUND_4D`] `= 5` (largest found 4.24). The field is
//! periodic with period 256 in each lattice coordinate. Cell indices are taken from `floor(p)` as
//! `i32`, so use `|p| < 2^24` (beyond that `f32` has no fractional bits anyway).
//!
//! The 4D variant ([`GradientPerlin::sample4`]) is the same construction on the 16 corners of a
//! 4D cell with 32 gradients (all permutations of `(0, +-1, +-1, +-1)`); it is meant for fields
//! evolving in time, `w` being time in lattice units, and returns the gradient in `x, y, z`
//! only.
//!
//! # Scalar and 8-wide agree bitwise
//! The arithmetic is written once, generic over the lane type (`f32` or `f32x8`), with the same
//! operations in the same order and no fused multiply-add, so [`GradientPerlin::sample_x8`]
//! returns exactly the bits of [`GradientPerlin::sample`] per lane (the tests check agreement to
//! a few ulps and in practice find equality). The 8-wide path gathers the permutation table and the
//! gradient table per lane (scalar loads; SSE2 has no gather and no per-lane variable shift, so
//! table loads are the cheapest selection there), then runs the arithmetic on 8 lanes. Floors go
//! through [`crate::math`], since `floor` is a libm call on the default x86-64 target.

use std::ops::{Add, Mul, Sub};

use glam::Vec3;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg32;
use wide::{f32x8, i32x8};

use crate::math::{floor, floor_x8};

/// Bound of `|n|` for the 3D noise (dimensionless), with margin: the largest `|n|` found over
/// 16M random points (8 seeds), refined by local ascent, is 1.024. The value is not clamped;
/// this is a documented bound, not a limit applied.
pub const VALUE_BOUND: f32 = 1.1;

/// Bound of `|n|` for the 4D noise (dimensionless): largest found 1.30 (as [`VALUE_BOUND`]).
pub const VALUE_BOUND_4D: f32 = 1.5;

/// Lipschitz bound of the 3D noise (per lattice unit): `|grad n| <= GRADIENT_BOUND`, hence
/// `|n(p) - n(q)| <= GRADIENT_BOUND |p - q|`. The largest `|grad n|` found over 16M random
/// points refined by local search is 3.50; the bound keeps a margin. A proven bound is
/// `8.5 sqrt(3) = 14.7`: per axis, at most 1 from the interpolated corner gradients plus
/// `max s' = 15/8` times a corner-value difference of at most 4.
pub const GRADIENT_BOUND: f32 = 4.0;

/// Bound of the `x, y, z` gradient of the 4D noise (per lattice unit), so also its Lipschitz
/// bound at fixed `w`: largest found 4.24 (proven: `12.25 sqrt(3) = 21.2`).
pub const GRADIENT_BOUND_4D: f32 = 5.0;

/// The 16 gradients of 3D improved noise, chosen by `hash & 15`: the 12 edge midpoints of the
/// cube `(+-1, +-1, 0), (+-1, 0, +-1), (0, +-1, +-1)` (in the order of Perlin's reference code),
/// padded to 16 with `(1,1,0), (-1,1,0), (0,-1,1), (0,-1,-1)` as in Perlin (2002).
const GRAD3: [[i8; 3]; 16] = [
    [1, 1, 0],
    [-1, 1, 0],
    [1, -1, 0],
    [-1, -1, 0],
    [1, 0, 1],
    [-1, 0, 1],
    [1, 0, -1],
    [-1, 0, -1],
    [0, 1, 1],
    [0, -1, 1],
    [0, 1, -1],
    [0, -1, -1],
    [1, 1, 0],
    [-1, 1, 0],
    [0, -1, 1],
    [0, -1, -1],
];

/// The 32 gradients of 4D noise, chosen by `hash & 31`: index `h` has its zero component at
/// `h >> 3` and the other three components, in order, negative where bits 0, 1, 2 of `h` are set.
const GRAD4: [[i8; 4]; 32] = grad4_table();

const fn grad4_table() -> [[i8; 4]; 32] {
    let mut t = [[0i8; 4]; 32];
    let mut h = 0;
    while h < 32 {
        let zero = h >> 3;
        let mut bit = 0;
        let mut a = 0;
        while a < 4 {
            if a != zero {
                t[h][a] = if (h >> bit) & 1 == 1 { -1 } else { 1 };
                bit += 1;
            }
            a += 1;
        }
        h += 1;
    }
    t
}

const fn to_f32<const N: usize, const M: usize>(t: [[i8; N]; M]) -> [[f32; N]; M] {
    let mut out = [[0.0f32; N]; M];
    let mut i = 0;
    while i < M {
        let mut a = 0;
        while a < N {
            out[i][a] = t[i][a] as f32;
            a += 1;
        }
        i += 1;
    }
    out
}

const GRAD3_F: [[f32; 3]; 16] = to_f32(GRAD3);
const GRAD4_F: [[f32; 4]; 32] = to_f32(GRAD4);

/// The arithmetic the scalar and 8-wide paths share (`f32` and `f32x8`).
trait Lane: Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> {
    fn splat(v: f32) -> Self;
}

impl Lane for f32 {
    #[inline(always)]
    fn splat(v: f32) -> Self {
        v
    }
}

impl Lane for f32x8 {
    #[inline(always)]
    fn splat(v: f32) -> Self {
        f32x8::splat(v)
    }
}

/// Quintic fade `s(t) = 6t^5 - 15t^4 + 10t^3` and its derivative `s'(t) = 30 t^2 (t - 1)^2`.
#[inline(always)]
fn fade<T: Lane>(t: T) -> (T, T) {
    let s = t * t * t * (t * (t * T::splat(6.0) - T::splat(15.0)) + T::splat(10.0));
    let q = t * (t - T::splat(1.0));
    (s, T::splat(30.0) * q * q)
}

/// A value with its gradient in `x, y, z`.
type Vg<T> = (T, [T; 3]);

/// Interpolates `a` to `b` with weight `t = s(f_axis)`, `dt = s'(f_axis)`: value
/// `a + t (b - a)`, gradient `ga + t (gb - ga)` plus `dt (b - a)` on `axis` (none for `axis >=
/// 3`, the 4D `w` axis whose derivative is not tracked).
#[inline(always)]
fn lerp_vg<T: Lane>(t: T, dt: T, axis: usize, a: Vg<T>, b: Vg<T>) -> Vg<T> {
    let diff = b.0 - a.0;
    let mut g = [
        a.1[0] + t * (b.1[0] - a.1[0]),
        a.1[1] + t * (b.1[1] - a.1[1]),
        a.1[2] + t * (b.1[2] - a.1[2]),
    ];
    if axis < 3 {
        g[axis] = g[axis] + dt * diff;
    }
    (a.0 + t * diff, g)
}

/// 3D noise in one cell: fractional position `f` and corner gradients `g[i + 2j + 4k]` for
/// corner `(i, j, k)`.
#[inline(always)]
fn core3<T: Lane>(f: [T; 3], g: &[[T; 3]; 8]) -> Vg<T> {
    let one = T::splat(1.0);
    let r = [[f[0], f[0] - one], [f[1], f[1] - one], [f[2], f[2] - one]];
    let corner = |c: usize| -> Vg<T> {
        let (i, j, k) = (c & 1, (c >> 1) & 1, (c >> 2) & 1);
        let gc = g[c];
        (gc[0] * r[0][i] + gc[1] * r[1][j] + gc[2] * r[2][k], gc)
    };
    let (sx, dsx) = fade(f[0]);
    let (sy, dsy) = fade(f[1]);
    let (sz, dsz) = fade(f[2]);
    let x = |c: usize| lerp_vg(sx, dsx, 0, corner(c), corner(c + 1));
    let y0 = lerp_vg(sy, dsy, 1, x(0), x(2));
    let y1 = lerp_vg(sy, dsy, 1, x(4), x(6));
    lerp_vg(sz, dsz, 2, y0, y1)
}

/// 4D noise in one cell: fractional position `f` and corner gradients `g[i + 2j + 4k + 8l]`;
/// the gradient returned is in `x, y, z` only.
#[inline(always)]
fn core4<T: Lane>(f: [T; 4], g: &[[T; 4]; 16]) -> Vg<T> {
    let one = T::splat(1.0);
    let r = [
        [f[0], f[0] - one],
        [f[1], f[1] - one],
        [f[2], f[2] - one],
        [f[3], f[3] - one],
    ];
    let corner = |c: usize| -> Vg<T> {
        let (i, j, k, l) = (c & 1, (c >> 1) & 1, (c >> 2) & 1, (c >> 3) & 1);
        let gc = g[c];
        let v = gc[0] * r[0][i] + gc[1] * r[1][j] + gc[2] * r[2][k] + gc[3] * r[3][l];
        (v, [gc[0], gc[1], gc[2]])
    };
    let (sx, dsx) = fade(f[0]);
    let (sy, dsy) = fade(f[1]);
    let (sz, dsz) = fade(f[2]);
    let (sw, dsw) = fade(f[3]);
    let x = |c: usize| lerp_vg(sx, dsx, 0, corner(c), corner(c + 1));
    let y = |c: usize| lerp_vg(sy, dsy, 1, x(c), x(c + 2));
    let z = |c: usize| lerp_vg(sz, dsz, 2, y(c), y(c + 4));
    lerp_vg(sw, dsw, 3, z(0), z(8))
}

/// Lattice index (mod 256) of a floored coordinate.
#[inline(always)]
fn lattice(floored: f32) -> usize {
    ((floored as i32) & 255) as usize
}

/// Perlin's improved noise with its analytic gradient, 3D and 4D (see the module doc for the
/// formula, range and smoothness). Holds only the seeded permutation table (512 bytes); reads
/// nothing else, writes nothing.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GradientPerlin {
    seed: u32,
    /// A permutation of `0..256`, stored twice so that `perm[perm[x] + y]` needs no wrap.
    perm: [u8; 512],
}

impl GradientPerlin {
    /// Builds the permutation table for `seed`: the identity `0..256` shuffled by Fisher-Yates
    /// (`for i in (1..256).rev(): swap(i, j)`, `j = (r * (i + 1)) >> 32` with `r` the next
    /// `u32` of `Pcg32::seed_from_u64(seed)`; the multiply-shift bound is biased by less than
    /// `2^-24`, which is irrelevant here and keeps the shuffle fixed across `rand` versions),
    /// then doubled to 512 entries. Same seed, same table, same field bit for bit.
    #[must_use]
    pub fn new(seed: u32) -> Self {
        let mut rng = Pcg32::seed_from_u64(u64::from(seed));
        let mut p: [u8; 256] = std::array::from_fn(|i| i as u8);
        for i in (1..256usize).rev() {
            let j = ((u64::from(rng.next_u32()) * (i as u64 + 1)) >> 32) as usize;
            p.swap(i, j);
        }
        Self {
            seed,
            perm: std::array::from_fn(|i| p[i & 255]),
        }
    }

    /// The seed the table was built from.
    #[must_use]
    pub fn seed(&self) -> u32 {
        self.seed
    }

    #[inline(always)]
    fn p(&self, i: usize) -> usize {
        usize::from(self.perm[i])
    }

    /// Hashes of the 8 corners of cell `(x, y, z)` (each in `0..256`), corner `i + 2j + 4k`.
    #[inline(always)]
    fn corners3(&self, x: usize, y: usize, z: usize) -> [u8; 8] {
        let px = [self.p(x), self.p(x + 1)];
        let pxy = [
            self.p(px[0] + y),
            self.p(px[1] + y),
            self.p(px[0] + y + 1),
            self.p(px[1] + y + 1),
        ];
        std::array::from_fn(|c| self.perm[pxy[c & 3] + z + (c >> 2)])
    }

    /// Hashes of the 16 corners of 4D cell `(x, y, z, w)`, corner `i + 2j + 4k + 8l`.
    #[inline(always)]
    fn corners4(&self, x: usize, y: usize, z: usize, w: usize) -> [u8; 16] {
        let h3 = self.corners3(x, y, z);
        std::array::from_fn(|c| self.perm[usize::from(h3[c & 7]) + w + (c >> 3)])
    }

    /// 3D noise value `n(p)` (dimensionless, `|n| <= `[`VALUE_BOUND`]) and its exact gradient
    /// `(dn/dx, dn/dy, dn/dz)` (per lattice unit) at `p` in lattice units. `n = 0` exactly at
    /// integer points. Reads the permutation table only.
    #[must_use]
    #[inline]
    pub fn sample(&self, p: Vec3) -> (f32, Vec3) {
        let i = [floor(p.x), floor(p.y), floor(p.z)];
        let f = [p.x - i[0], p.y - i[1], p.z - i[2]];
        let h = self.corners3(lattice(i[0]), lattice(i[1]), lattice(i[2]));
        let g = h.map(|h| GRAD3_F[usize::from(h & 15)]);
        let (v, d) = core3(f, &g);
        (v, Vec3::from_array(d))
    }

    /// [`Self::sample`] for 8 points `(x[l], y[l], z[l])` at once: returns the 8 values and
    /// the gradient components `[dn/dx, dn/dy, dn/dz]`, lane by lane equal to `sample`.
    /// Branch-free apart from the per-lane table gathers.
    #[must_use]
    #[inline]
    pub fn sample_x8(&self, x: f32x8, y: f32x8, z: f32x8) -> (f32x8, [f32x8; 3]) {
        let i = [floor_x8(x), floor_x8(y), floor_x8(z)];
        let f = [x - i[0], y - i[1], z - i[2]];
        let ii = i.map(|v| (v.round_int() & i32x8::splat(255)).to_array());
        // g[corner][axis][lane]
        let mut g = [[[0.0f32; 8]; 3]; 8];
        for l in 0..8 {
            let c = self.corners3(ii[0][l] as usize, ii[1][l] as usize, ii[2][l] as usize);
            for (gc, h) in g.iter_mut().zip(c) {
                let grad = GRAD3_F[usize::from(h & 15)];
                for a in 0..3 {
                    gc[a][l] = grad[a];
                }
            }
        }
        core3(f, &g.map(|gc| gc.map(f32x8::new)))
    }

    /// 4D noise value `n(p, w)` (dimensionless, `|n| <= `[`VALUE_BOUND_4D`]) and its exact
    /// gradient in `x, y, z` (per lattice unit; `dn/dw` is not computed), at `(p, w)` in lattice
    /// units. `n = 0` exactly at integer 4D points. Reads the permutation table only.
    #[must_use]
    #[inline]
    pub fn sample4(&self, p: Vec3, w: f32) -> (f32, Vec3) {
        let i = [floor(p.x), floor(p.y), floor(p.z), floor(w)];
        let f = [p.x - i[0], p.y - i[1], p.z - i[2], w - i[3]];
        let h = self.corners4(lattice(i[0]), lattice(i[1]), lattice(i[2]), lattice(i[3]));
        let g = h.map(|h| GRAD4_F[usize::from(h & 31)]);
        let (v, d) = core4(f, &g);
        (v, Vec3::from_array(d))
    }

    /// [`Self::sample4`] for 8 points at once (lane by lane equal to it).
    #[must_use]
    #[inline]
    pub fn sample4_x8(&self, x: f32x8, y: f32x8, z: f32x8, w: f32x8) -> (f32x8, [f32x8; 3]) {
        let i = [floor_x8(x), floor_x8(y), floor_x8(z), floor_x8(w)];
        let f = [x - i[0], y - i[1], z - i[2], w - i[3]];
        let ii = i.map(|v| (v.round_int() & i32x8::splat(255)).to_array());
        // g[corner][axis][lane]
        let mut g = [[[0.0f32; 8]; 4]; 16];
        for l in 0..8 {
            let c = self.corners4(
                ii[0][l] as usize,
                ii[1][l] as usize,
                ii[2][l] as usize,
                ii[3][l] as usize,
            );
            for (gc, h) in g.iter_mut().zip(c) {
                let grad = GRAD4_F[usize::from(h & 31)];
                for a in 0..4 {
                    gc[a][l] = grad[a];
                }
            }
        }
        core4(f, &g.map(|gc| gc.map(f32x8::new)))
    }
}

/// Steps of the per-octave shifts, `o_k = fract(k OCTAVE_STEP)` (`x, y, z, w`, lattice units):
/// `(633, 724, 887, 1145) / 1024`, close to `(sqrt 5 - 1, sqrt 2, sqrt 3, sqrt 5) / 2`. Multiples
/// of `2^-10` (so for coordinates on a `2^-10` grid the shifted coordinates are exact), with no
/// octave below 256 shifted by a whole cell.
const OCTAVE_STEP: [f32; 4] = [
    633.0 / 1024.0,
    724.0 / 1024.0,
    887.0 / 1024.0,
    1145.0 / 1024.0,
];

/// Shift of octave `k` along axis `a`: `fract(k OCTAVE_STEP[a])`, in `[0, 1)`.
#[inline(always)]
fn octave_offset(k: u32, a: usize) -> f32 {
    let v = k as f32 * OCTAVE_STEP[a];
    v - floor(v)
}

/// Fractal Brownian motion over [`GradientPerlin`]:
///
/// `F(p) = sum_{k<K} gain^k n(lacunarity^k p + o_k) / sum_{k<K} gain^k`
///
/// with `K = max(octaves, 1)` and octave shifts `o_k = fract(k (633, 724, 887) / 1024)`
/// (lattice units; never a whole cell for `k < 256`, so the octaves' lattice points and zeros do
/// not line up; below one cell, so adding them costs no precision beyond that of
/// `lacunarity^k p`; `o_0 = 0`, so one octave is exactly the plain noise). Its gradient is exact:
/// `grad F = sum_k gain^k lacunarity^k (grad n)(lacunarity^k p + o_k) / sum_k gain^k`.
/// The 4D forms scale and shift `w` the same way (`o_k,w = fract(1145 k / 1024)`).
/// `|F| <= `[`VALUE_BOUND`]; `|grad F| <= GRADIENT_BOUND sum gain^k lacunarity^k / sum gain^k`
/// (the 4D bounds for the 4D forms).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fbm {
    /// Number of octaves `K` (0 is taken as 1).
    pub octaves: u32,
    /// Frequency ratio between successive octaves (dimensionless, > 0).
    pub lacunarity: f32,
    /// Amplitude ratio between successive octaves (dimensionless, in (0, 1]).
    pub gain: f32,
}

impl Default for Fbm {
    /// One octave, lacunarity 2, gain 0.5.
    fn default() -> Self {
        Self {
            octaves: 1,
            lacunarity: 2.0,
            gain: 0.5,
        }
    }
}

impl Fbm {
    /// `sum_{k<K} gain^k`, the normalisation of [`Fbm`] (dimensionless).
    #[must_use]
    pub fn normalisation(&self) -> f32 {
        let mut amp = 1.0f32;
        let mut norm = 0.0f32;
        for _ in 0..self.octaves.max(1) {
            norm += amp;
            amp *= self.gain;
        }
        norm
    }

    /// RMS gradient of the fBm relative to that of one octave, assuming uncorrelated octaves:
    /// `sqrt(sum_k (gain lacunarity)^(2k)) / sum_k gain^k` (dimensionless; 1 for one octave).
    #[must_use]
    pub fn gradient_rms_factor(&self) -> f32 {
        let gl = f64::from(self.gain) * f64::from(self.lacunarity);
        let mut s = 0.0f64;
        let mut term = 1.0f64;
        for _ in 0..self.octaves.max(1) {
            s += term;
            term *= gl * gl;
        }
        (s.sqrt() / f64::from(self.normalisation())) as f32
    }

    /// The octave loop shared by every form: `sample` evaluates one octave at its scaled and
    /// shifted coordinates.
    #[inline(always)]
    fn sum<T: Lane, const N: usize>(&self, p: [T; N], sample: impl Fn([T; N]) -> Vg<T>) -> Vg<T> {
        let mut amp = 1.0f32;
        let mut freq = 1.0f32;
        let mut norm = 0.0f32;
        let mut v = T::splat(0.0);
        let mut g = [T::splat(0.0); 3];
        for k in 0..self.octaves.max(1) {
            let q: [T; N] =
                std::array::from_fn(|a| p[a] * T::splat(freq) + T::splat(octave_offset(k, a)));
            let (n, dn) = sample(q);
            v = v + T::splat(amp) * n;
            let s = T::splat(amp * freq);
            g = [g[0] + s * dn[0], g[1] + s * dn[1], g[2] + s * dn[2]];
            norm += amp;
            amp *= self.gain;
            freq *= self.lacunarity;
        }
        let inv = T::splat(1.0 / norm);
        (v * inv, [g[0] * inv, g[1] * inv, g[2] * inv])
    }

    /// fBm value `F(p)` (dimensionless) and exact gradient (per lattice unit) of `noise` at `p`
    /// (lattice units of the first octave). Reads `noise`'s table only.
    #[must_use]
    #[inline]
    pub fn sample(&self, noise: &GradientPerlin, p: Vec3) -> (f32, Vec3) {
        let (v, g) = self.sum(p.to_array(), |q| {
            let (n, d) = noise.sample(Vec3::from_array(q));
            (n, d.to_array())
        });
        (v, Vec3::from_array(g))
    }

    /// [`Self::sample`] for 8 points at once (lane by lane equal to it).
    #[must_use]
    #[inline]
    pub fn sample_x8(
        &self,
        noise: &GradientPerlin,
        x: f32x8,
        y: f32x8,
        z: f32x8,
    ) -> (f32x8, [f32x8; 3]) {
        self.sum([x, y, z], |q| noise.sample_x8(q[0], q[1], q[2]))
    }

    /// 4D fBm value and exact gradient in `x, y, z` of `noise` at `(p, w)` (lattice units of
    /// the first octave; `w` is scaled and shifted per octave like the space coordinates).
    #[must_use]
    #[inline]
    pub fn sample4(&self, noise: &GradientPerlin, p: Vec3, w: f32) -> (f32, Vec3) {
        let (v, g) = self.sum([p.x, p.y, p.z, w], |q| {
            let (n, d) = noise.sample4(Vec3::new(q[0], q[1], q[2]), q[3]);
            (n, d.to_array())
        });
        (v, Vec3::from_array(g))
    }

    /// [`Self::sample4`] for 8 points at once (lane by lane equal to it).
    #[must_use]
    #[inline]
    pub fn sample4_x8(
        &self,
        noise: &GradientPerlin,
        x: f32x8,
        y: f32x8,
        z: f32x8,
        w: f32x8,
    ) -> (f32x8, [f32x8; 3]) {
        self.sum([x, y, z, w], |q| noise.sample4_x8(q[0], q[1], q[2], q[3]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fields::test_support::{random_point, rng};
    use rand::RngExt;

    // ---- f64 reference: the textbook sum over corners, written independently of `core3`.

    fn fade64(t: f64) -> f64 {
        t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
    }

    fn ref3(n: &GradientPerlin, p: [f64; 3]) -> f64 {
        let i = p.map(f64::floor);
        let f = [p[0] - i[0], p[1] - i[1], p[2] - i[2]];
        let l = i.map(|v| (v as i64).rem_euclid(256) as usize);
        let s = f.map(fade64);
        let mut sum = 0.0;
        for c in 0..8 {
            let o = [c & 1, (c >> 1) & 1, (c >> 2) & 1];
            let h = n.p(n.p(n.p(l[0] + o[0]) + l[1] + o[1]) + l[2] + o[2]);
            let g = GRAD3[h & 15];
            let mut w = 1.0;
            let mut d = 0.0;
            for a in 0..3 {
                w *= if o[a] == 1 { s[a] } else { 1.0 - s[a] };
                d += f64::from(g[a]) * (f[a] - o[a] as f64);
            }
            sum += w * d;
        }
        sum
    }

    fn ref4(n: &GradientPerlin, p: [f64; 4]) -> f64 {
        let i = p.map(f64::floor);
        let f: [f64; 4] = std::array::from_fn(|a| p[a] - i[a]);
        let l = i.map(|v| (v as i64).rem_euclid(256) as usize);
        let s = f.map(fade64);
        let mut sum = 0.0;
        for c in 0..16 {
            let o: [usize; 4] = std::array::from_fn(|a| (c >> a) & 1);
            let h = n.p(n.p(n.p(n.p(l[0] + o[0]) + l[1] + o[1]) + l[2] + o[2]) + l[3] + o[3]);
            let g = GRAD4[h & 31];
            let mut w = 1.0;
            let mut d = 0.0;
            for a in 0..4 {
                w *= if o[a] == 1 { s[a] } else { 1.0 - s[a] };
                d += f64::from(g[a]) * (f[a] - o[a] as f64);
            }
            sum += w * d;
        }
        sum
    }

    /// Central finite-difference gradient (first 3 coordinates) of an f64 function.
    fn fd<const N: usize>(f: impl Fn([f64; N]) -> f64, p: [f64; N], h: f64) -> [f64; 3] {
        std::array::from_fn(|a| {
            let mut lo = p;
            let mut hi = p;
            lo[a] -= h;
            hi[a] += h;
            (f(hi) - f(lo)) / (2.0 * h)
        })
    }

    fn v64(p: Vec3) -> [f64; 3] {
        p.to_array().map(f64::from)
    }

    /// Step of the f64 finite differences. Truncation error `h^2/6 max|n'''|` with
    /// `|n'''| <= 60*4 + 3*(10/sqrt 3)*2 < 280` per axis (`max|s'''| = 60`, `max|s''| = 10/sqrt
    /// 3`, corner-value differences <= 4, gradient differences <= 2): below 5e-7.
    const FD_H: f64 = 1e-4;
    /// Tolerance of analytic (f32) vs FD (f64) gradients: FD truncation 5e-7 plus the f32
    /// rounding of the analytic gradient (about 20 operations on values up to ~3: ~1e-5).
    const GRAD_TOL: f64 = 5e-5;

    fn assert_grad_close(analytic: Vec3, fd: [f64; 3], tol: f64, what: &str) {
        for a in 0..3 {
            let e = (f64::from(analytic[a]) - fd[a]).abs();
            assert!(
                e <= tol,
                "{what}: d/dx{a} analytic {} fd {} (err {e})",
                analytic[a],
                fd[a]
            );
        }
    }

    #[test]
    fn gradient_tables() {
        // First 12: the 12 distinct cube edges; every entry has two components +-1, one 0.
        for (h, g) in GRAD3.iter().enumerate() {
            assert_eq!(g.iter().filter(|c| **c != 0).count(), 2, "entry {h}");
            if h < 12 {
                assert!(!GRAD3[..h].contains(g), "entry {h} repeated");
            } else {
                assert!(GRAD3[..12].contains(g));
            }
        }
        for (h, g) in GRAD4.iter().enumerate() {
            assert_eq!(g.iter().filter(|c| **c != 0).count(), 3);
            assert!(!GRAD4[..h].contains(g), "4D entry {h} repeated");
        }
    }

    #[test]
    fn permutation_is_a_permutation() {
        for seed in [0, 1, 7, u32::MAX] {
            let n = GradientPerlin::new(seed);
            let mut seen = [false; 256];
            for &v in &n.perm[..256] {
                assert!(!seen[usize::from(v)]);
                seen[usize::from(v)] = true;
            }
            assert_eq!(n.perm[..256], n.perm[256..]);
        }
        assert_ne!(GradientPerlin::new(0).perm, GradientPerlin::new(1).perm);
    }

    #[test]
    fn zero_at_lattice_points() {
        let n = GradientPerlin::new(3);
        for x in -20..20 {
            for y in -20..20 {
                for z in [-300, -17, -1, 0, 1, 5, 255, 256, 1000] {
                    let p = Vec3::new(x as f32, y as f32, z as f32);
                    assert_eq!(n.sample(p).0, 0.0, "3D at {p}");
                    for w in [-3, 0, 2] {
                        assert_eq!(n.sample4(p, w as f32).0, 0.0, "4D at {p}, {w}");
                        let pp = Vec3::new(z as f32, x as f32, y as f32);
                        assert_eq!(n.sample4(pp, w as f32).0, 0.0, "4D at {pp}, {w}");
                    }
                }
            }
        }
        // Not zero between lattice points, and not zero at 4D points integer in x, y, z only.
        assert!(n.sample(Vec3::splat(0.5)).0 != 0.0 || n.sample(Vec3::splat(0.3)).0 != 0.0);
        let mut r = rng(1);
        let nonzero = (0..100)
            .filter(|_| {
                let p = random_point(&mut r, 50.0).floor();
                n.sample4(p, r.random_range(0.1..0.9)).0 != 0.0
            })
            .count();
        assert!(nonzero > 90);
    }

    #[test]
    fn value_matches_reference_and_gradient_matches_finite_differences() {
        let n = GradientPerlin::new(11);
        let mut r = rng(2);
        let mut max_grad_err = 0.0f64;
        for i in 0..20_000 {
            // Half the points near cell faces, edges and corners.
            let mut p = random_point(&mut r, 40.0);
            if i % 2 == 0 {
                p = p.round() + (random_point(&mut r, 1.0) * 2e-3);
            }
            let (v, g) = n.sample(p);
            let q = v64(p);
            let rv = ref3(&n, q);
            assert!(
                (f64::from(v) - rv).abs() <= 2e-6,
                "value {v} vs reference {rv} at {p}"
            );
            let d = fd(|q| ref3(&n, q), q, FD_H);
            assert_grad_close(g, d, GRAD_TOL, "3D");
            for a in 0..3 {
                max_grad_err = max_grad_err.max((f64::from(g[a]) - d[a]).abs());
            }
        }
        assert!(max_grad_err > 0.0);
    }

    #[test]
    fn four_d_matches_reference_and_finite_differences() {
        let n = GradientPerlin::new(12);
        let mut r = rng(3);
        for i in 0..10_000 {
            let mut p = random_point(&mut r, 40.0);
            let mut w = r.random_range(-40.0..40.0f32);
            if i % 2 == 0 {
                p = p.round() + random_point(&mut r, 1.0) * 2e-3;
                w = w.round() + r.random_range(-1e-3..1e-3);
            }
            let (v, g) = n.sample4(p, w);
            let q = [p.x, p.y, p.z, w].map(f64::from);
            let rv = ref4(&n, q);
            assert!((f64::from(v) - rv).abs() <= 2e-6, "4D value {v} vs {rv}");
            let d = fd(|q| ref4(&n, q), q, FD_H);
            assert_grad_close(g, d, GRAD_TOL, "4D");
        }
    }

    /// Largest `|n|` and `|grad n|` over many points (the constants in the docs).
    #[test]
    fn range_and_gradient_bound() {
        let mut r = rng(4);
        let (mut vmax, mut gmax, mut v4max, mut g4max) = (0.0f32, 0.0f32, 0.0f32, 0.0f32);
        for seed in 0..4 {
            let n = GradientPerlin::new(seed);
            for _ in 0..250_000 {
                let p = random_point(&mut r, 128.0);
                let (v, g) = n.sample(p);
                vmax = vmax.max(v.abs());
                gmax = gmax.max(g.length());
                let (v, g) = n.sample4(p, r.random_range(-128.0..128.0));
                v4max = v4max.max(v.abs());
                g4max = g4max.max(g.length());
            }
        }
        println!("max |n| 3D {vmax}, 4D {v4max}; max |grad n| 3D {gmax}, 4D {g4max}");
        assert!(vmax <= VALUE_BOUND && v4max <= VALUE_BOUND_4D);
        assert!(gmax <= GRADIENT_BOUND && g4max <= GRADIENT_BOUND_4D);
        // Not clamped (the noise crate's clamp would cap at 1 after scaling), of the expected
        // order.
        assert!(vmax > 0.9 && v4max > 1.0 && gmax > 3.0 && g4max > 3.2);
    }

    #[test]
    fn lipschitz_continuity_across_cells() {
        let n = GradientPerlin::new(5);
        let mut r = rng(5);
        let mut worst = 0.0f64;
        for i in 0..50_000 {
            let base = random_point(&mut r, 30.0);
            // Start near a cell boundary every other time, so steps cross it.
            let p = if i % 2 == 0 {
                base.round() + random_point(&mut r, 0.01)
            } else {
                base
            };
            let dir = random_point(&mut r, 1.0).normalize_or(Vec3::X);
            let h = [1e-3f32, 1e-2, 0.1, 0.7][i % 4];
            let q = p + dir * h;
            let dist = (0..3)
                .map(|a| (f64::from(q[a]) - f64::from(p[a])).powi(2))
                .sum::<f64>()
                .sqrt();
            let dv = (f64::from(n.sample(q).0) - f64::from(n.sample(p).0)).abs();
            // 1e-6: f32 rounding of the two values.
            assert!(
                dv <= f64::from(GRADIENT_BOUND) * dist + 1e-6,
                "|n(q) - n(p)| = {dv} > L |q - p| = {}",
                f64::from(GRADIENT_BOUND) * dist
            );
            worst = worst.max(dv / dist);
            let w = r.random_range(-10.0..10.0f32);
            let dv4 = (f64::from(n.sample4(q, w).0) - f64::from(n.sample4(p, w).0)).abs();
            assert!(dv4 <= f64::from(GRADIENT_BOUND_4D) * dist + 1e-6);
        }
        assert!(
            worst > 1.0,
            "difference quotients unexpectedly small: {worst}"
        );
    }

    #[test]
    fn same_seed_same_field_bitwise() {
        let a = GradientPerlin::new(42);
        let b = GradientPerlin::new(42);
        assert_eq!(a, b);
        let mut r = rng(6);
        for _ in 0..1000 {
            let p = random_point(&mut r, 100.0);
            let (va, ga) = a.sample(p);
            let (vb, gb) = b.sample(p);
            assert_eq!(va.to_bits(), vb.to_bits());
            assert_eq!(
                ga.to_array().map(f32::to_bits),
                gb.to_array().map(f32::to_bits)
            );
            assert_eq!(a.sample4(p, 0.3).0.to_bits(), b.sample4(p, 0.3).0.to_bits());
        }
    }

    fn pearson(a: &[f64], b: &[f64]) -> f64 {
        let n = a.len() as f64;
        let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
        let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
        for (x, y) in a.iter().zip(b) {
            sab += (x - ma) * (y - mb);
            saa += (x - ma).powi(2);
            sbb += (y - mb).powi(2);
        }
        sab / (saa * sbb).sqrt()
    }

    /// Different seeds give decorrelated fields: over `n = 20000` random points (spread over
    /// `200^3` cells, so nearly independent), the sample correlation of two independent fields
    /// has standard deviation about `1/sqrt(n) = 0.0071`; `|r| < 0.03` is a 4-sigma bound
    /// (`4/sqrt(20000) = 0.028`).
    #[test]
    fn different_seeds_decorrelated() {
        const N: usize = 20_000;
        let mut r = rng(7);
        let pts: Vec<Vec3> = (0..N).map(|_| random_point(&mut r, 100.0)).collect();
        let ws: Vec<f32> = (0..N).map(|_| r.random_range(-100.0..100.0)).collect();
        for (sa, sb) in [(0, 1), (1, 2), (7, 1000), (123_456, 654_321)] {
            let (a, b) = (GradientPerlin::new(sa), GradientPerlin::new(sb));
            let va: Vec<f64> = pts.iter().map(|p| f64::from(a.sample(*p).0)).collect();
            let vb: Vec<f64> = pts.iter().map(|p| f64::from(b.sample(*p).0)).collect();
            let c = pearson(&va, &vb);
            assert!(c.abs() < 0.03, "seeds {sa}, {sb}: r = {c}");
            let va: Vec<f64> = pts
                .iter()
                .zip(&ws)
                .map(|(p, w)| f64::from(a.sample4(*p, *w).0))
                .collect();
            let vb: Vec<f64> = pts
                .iter()
                .zip(&ws)
                .map(|(p, w)| f64::from(b.sample4(*p, *w).0))
                .collect();
            let c = pearson(&va, &vb);
            assert!(c.abs() < 0.03, "4D seeds {sa}, {sb}: r = {c}");
        }
        // Sanity: a field is perfectly correlated with itself.
        let a = GradientPerlin::new(0);
        let va: Vec<f64> = pts.iter().map(|p| f64::from(a.sample(*p).0)).collect();
        assert!((pearson(&va, &va) - 1.0).abs() < 1e-12);
    }

    /// `a` and `b` within `ulps` units in the last place of the larger magnitude (at least that
    /// of 1e-3, so values near zero are compared absolutely).
    fn close_ulps(a: f32, b: f32, ulps: f32) -> bool {
        let scale = a.abs().max(b.abs()).max(1e-3);
        (a - b).abs() <= ulps * f32::EPSILON * scale
    }

    fn batch(r: &mut Pcg32, half: f32) -> [[f32; 8]; 4] {
        std::array::from_fn(|a| {
            std::array::from_fn(|l| {
                let v = r.random_range(-half..half);
                // Some lanes exactly on lattice points or faces.
                if (l + a) % 5 == 0 { v.round() } else { v }
            })
        })
    }

    #[test]
    fn x8_agrees_with_scalar() {
        let n = GradientPerlin::new(9);
        let mut r = rng(8);
        let mut bitwise = true;
        for _ in 0..5000 {
            let b = batch(&mut r, 300.0);
            let (v, g) = n.sample_x8(f32x8::new(b[0]), f32x8::new(b[1]), f32x8::new(b[2]));
            let (v4, g4) = n.sample4_x8(
                f32x8::new(b[0]),
                f32x8::new(b[1]),
                f32x8::new(b[2]),
                f32x8::new(b[3]),
            );
            let (v, v4) = (v.to_array(), v4.to_array());
            let (g, g4) = (g.map(f32x8::to_array), g4.map(f32x8::to_array));
            for l in 0..8 {
                let p = Vec3::new(b[0][l], b[1][l], b[2][l]);
                let (sv, sg) = n.sample(p);
                let (sv4, sg4) = n.sample4(p, b[3][l]);
                assert!(close_ulps(v[l], sv, 4.0), "x8 {} vs {sv} at {p}", v[l]);
                assert!(close_ulps(v4[l], sv4, 4.0), "4D x8 {} vs {sv4}", v4[l]);
                bitwise &= v[l].to_bits() == sv.to_bits() && v4[l].to_bits() == sv4.to_bits();
                for a in 0..3 {
                    assert!(close_ulps(g[a][l], sg[a], 4.0));
                    assert!(close_ulps(g4[a][l], sg4[a], 4.0));
                    bitwise &= g[a][l].to_bits() == sg[a].to_bits();
                    bitwise &= g4[a][l].to_bits() == sg4[a].to_bits();
                }
            }
        }
        println!("x8 bitwise equal to scalar: {bitwise}");
    }

    fn ref_fbm(f: &Fbm, n: &GradientPerlin, p: [f64; 4], four: bool) -> f64 {
        let (mut amp, mut freq, mut norm, mut sum) = (1.0f64, 1.0f64, 0.0, 0.0);
        for k in 0..f.octaves.max(1) {
            let q: [f64; 4] = std::array::from_fn(|a| p[a] * freq + f64::from(octave_offset(k, a)));
            sum += amp
                * if four {
                    ref4(n, q)
                } else {
                    ref3(n, [q[0], q[1], q[2]])
                };
            norm += amp;
            amp *= f64::from(f.gain);
            freq *= f64::from(f.lacunarity);
        }
        sum / norm
    }

    #[test]
    fn fbm_one_octave_is_plain_noise() {
        let n = GradientPerlin::new(1);
        let f = Fbm::default();
        let mut r = rng(9);
        for _ in 0..1000 {
            let p = random_point(&mut r, 50.0);
            assert_eq!(f.sample(&n, p), n.sample(p));
            assert_eq!(f.sample4(&n, p, 0.25), n.sample4(p, 0.25));
        }
        assert_eq!(f.normalisation(), 1.0);
        assert_eq!(f.gradient_rms_factor(), 1.0);
    }

    #[test]
    fn fbm_gradient_matches_finite_differences() {
        let n = GradientPerlin::new(21);
        let mut r = rng(10);
        for fbm in [
            Fbm {
                octaves: 4,
                lacunarity: 2.0,
                gain: 0.5,
            },
            Fbm {
                octaves: 3,
                lacunarity: 2.7,
                gain: 0.8,
            },
            Fbm {
                octaves: 2,
                lacunarity: 0.5,
                gain: 1.0,
            },
        ] {
            let lmax = fbm.lacunarity.max(1.0).powi(fbm.octaves as i32 - 1);
            for _ in 0..3000 {
                let p = random_point(&mut r, 8.0);
                let w = r.random_range(-8.0..8.0f32);
                let q = [p.x, p.y, p.z, w].map(f64::from);
                // f32 rounding of the scaled octave coordinates (up to ~8 lmax + 100) shifts
                // where each octave is evaluated by ~1e-5 cells: tolerance 1e-3 relative.
                let tol = 1e-3 * f64::from(lmax.max(1.0)).sqrt();
                let (v, g) = fbm.sample(&n, p);
                let rv = ref_fbm(&fbm, &n, q, false);
                assert!((f64::from(v) - rv).abs() <= 1e-4, "fbm value {v} vs {rv}");
                let d = fd(|q| ref_fbm(&fbm, &n, q, false), q, FD_H / f64::from(lmax));
                assert_grad_close(g, d, tol, "fbm");
                let (v, g) = fbm.sample4(&n, p, w);
                let rv = ref_fbm(&fbm, &n, q, true);
                assert!((f64::from(v) - rv).abs() <= 1e-4, "fbm4 value {v} vs {rv}");
                let d = fd(|q| ref_fbm(&fbm, &n, q, true), q, FD_H / f64::from(lmax));
                assert_grad_close(g, d, tol, "fbm4");
            }
        }
    }

    #[test]
    fn fbm_x8_agrees_with_scalar() {
        let n = GradientPerlin::new(2);
        let fbm = Fbm {
            octaves: 5,
            lacunarity: 2.0,
            gain: 0.5,
        };
        let mut r = rng(11);
        for _ in 0..1000 {
            let b = batch(&mut r, 40.0);
            let [x, y, z, w] = b.map(f32x8::new);
            let (v, g) = fbm.sample_x8(&n, x, y, z);
            let (v4, g4) = fbm.sample4_x8(&n, x, y, z, w);
            let (v, v4) = (v.to_array(), v4.to_array());
            for (l, (v, v4)) in v.iter().zip(v4).enumerate() {
                let p = Vec3::new(b[0][l], b[1][l], b[2][l]);
                let (sv, sg) = fbm.sample(&n, p);
                let (sv4, sg4) = fbm.sample4(&n, p, b[3][l]);
                assert!(close_ulps(*v, sv, 4.0));
                assert!(close_ulps(v4, sv4, 4.0));
                for a in 0..3 {
                    assert!(close_ulps(g[a].to_array()[l], sg[a], 4.0));
                    assert!(close_ulps(g4[a].to_array()[l], sg4[a], 4.0));
                }
            }
        }
    }

    #[test]
    fn fbm_normalisation_and_rms_factor() {
        let f = Fbm {
            octaves: 3,
            lacunarity: 2.0,
            gain: 0.5,
        };
        assert!((f.normalisation() - 1.75).abs() < 1e-6);
        // sqrt(1 + 1 + 1) / 1.75
        assert!((f.gradient_rms_factor() - 3f32.sqrt() / 1.75).abs() < 1e-6);
        let zero = Fbm { octaves: 0, ..f };
        assert_eq!(zero.normalisation(), 1.0);
    }
}
