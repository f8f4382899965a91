//! Curl noise (R. Bridson, J. Hourihan, M. Nordenstam, "Curl-Noise for Procedural Fluid Flow",
//! SIGGRAPH 2007): a velocity field that is the curl of a noise vector potential, hence
//! divergence-free (no sinks or sources where particles pile up), with obstacles handled by
//! ramping the potential near them so that the flow does not enter them (paper sec. 2.4).
//!
//! # Potential and velocity
//! Three fBm noises of [`GradientPerlin`] (seeds [`component_seed`]`(seed, i)`) give the
//! dimensionless potential
//!
//! `psi_i(x, t) = F_i(f x + o_i, e t)`, `i = 0, 1, 2`,
//!
//! with `f` the frequency (1/m), `o_i` fixed non-lattice offsets (lattice units: `o_0 = 0`,
//! `o_1 = (326, 687, 471)/1024`, `o_2 = (760, 219, 602)/1024`; below one cell so that adding
//! them loses no precision beyond that of `f x` itself), `e` the evolution
//! rate (1/s) and `F_i` the fBm ([`Fbm`]) of noise `i`: 4D noise with `w = e t` when `e > 0`,
//! 3D noise when `e = 0` (frozen field; cheaper, and a different but statistically equal field
//! to the `e -> 0` limit of the 4D one). The world potential (m^2/s) and velocity (m/s) are
//!
//! `Psi(x, t) = (s / f) psi(x, t)`, `u = curl Psi = s curl_p psi`,
//!
//! where `curl_p` is the curl in lattice coordinates `p = f x` (so `d/dx = f d/dp`), computed
//! from the analytic noise gradients: `u = s (dpsi_2/dp_y - dpsi_1/dp_z, dpsi_0/dp_z -
//! dpsi_2/dp_x, dpsi_1/dp_x - dpsi_0/dp_y)`. The scale
//!
//! `s = amplitude / (C R)`
//!
//! makes `amplitude` the RMS speed: `C` is the RMS of `|curl_p psi|` for one octave
//! ([`CURL_RMS_3D`], [`CURL_RMS_4D`], measured) and `R =
//! `[`Fbm::gradient_rms_factor`]` = sqrt(sum_k (gain lacunarity)^(2k)) / sum_k gain^k` the growth
//! of the RMS gradient with octaves. The tests measure RMS `|u| = amplitude` within 3% for 1 to 4
//! octaves, 3D and 4D. Features are about `1/f` m wide; the field repeats every `256/f` m.
//!
//! # Obstacles
//! A [`Ramp`] constrains the potential near a solid of signed distance `d(x)` (positive in the
//! fluid) and unit normal `n = grad d`:
//!
//! `Psi_c = a Psi + (1 - a) n (n . Psi)`, `a = ramp(d / d0)`,
//!
//! `ramp(r) = 15/8 r - 10/8 r^3 + 3/8 r^5` for `0 <= r < 1`, 1 for `r >= 1`, 0 for `r <= 0`
//! (C2 at `r = 1`). On the surface `Psi_c` is normal to it, so `u . n = 0` there: the flow slides
//! along the obstacle. The velocity `curl Psi_c` is computed exactly by the product rule from
//! `Psi`, its Jacobian `J`, `grad a = ramp'(d/d0)/d0 n` and the Jacobian `J_n` of the normal:
//! with `g = n . Psi`,
//!
//! `J_c = (Psi - g n) grad a^T + a J + (1 - a)(n grad g^T + g J_n)`,
//! `grad g = J_n^T Psi + J^T n`,
//!
//! and `u = curl` of `J_c` (its antisymmetric part). For these shapes `curl n = 0` and `J_n` is
//! symmetric, so this equals `grad a x Psi + a curl Psi + (1 - a) grad g x n`. Several ramps are
//! applied one after another to `(Psi, J)` in the order given: the constrained potential stays
//! smooth, so the field is exactly divergence-free everywhere, and `u . n = 0` holds exactly on
//! every obstacle whose surface lies outside the ramp zones (`d < d0`) of the ramps listed after
//! it (where zones overlap, the later ramp wins; inside a solid the flow is meaningless).

use glam::{Mat3, Vec3};
use serde::{Deserialize, Serialize};
use wide::f32x8;

use super::gradient::{Fbm, GradientPerlin};
use crate::validate::Validator;

/// RMS of `|curl_p psi|` (per lattice unit) for one octave of 3D noise: `sqrt(2 E|grad n|^2)`
/// (the three components are independent, so `E|curl|^2 = 2 E|grad n|^2`) with
/// `E|grad n|^2 = 1.4874` measured over 4M random points, 8 seeds.
pub const CURL_RMS_3D: f32 = 1.7247;

/// RMS of `|curl_p psi|` (per lattice unit) for one octave of 4D noise at random `w`
/// (`x, y, z` gradient, `E|grad n|^2 = 1.5691`, measured as [`CURL_RMS_3D`]).
pub const CURL_RMS_4D: f32 = 1.7715;

/// Offsets `o_i` (lattice units) of the three potential components.
const COMPONENT_OFFSETS: [[f32; 3]; 3] = [
    [0.0, 0.0, 0.0],
    [326.0 / 1024.0, 687.0 / 1024.0, 471.0 / 1024.0],
    [760.0 / 1024.0, 219.0 / 1024.0, 602.0 / 1024.0],
];

/// Curl-noise velocity field settings (see the module doc for the formula).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CurlNoiseSettings {
    /// RMS speed (m/s), >= 0.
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
    /// Rate of the 4th noise coordinate `w = evolution t` (1/s), finite, >= 0: the field
    /// changes over about `1/evolution` s. Default 0: a frozen (3D) field.
    #[serde(default)]
    pub evolution: f32,
    /// A uniform flow `U` (m/s) through the noise, made part of the potential as
    /// `Psi_U = U x x / 2` (whose curl is `U`), so obstacle ramps bend it around solids as
    /// they bend the noise: smoke rising past a ball. Default zero.
    #[serde(default)]
    pub flow: Vec3,
}

use super::perlin::{half, one, two};

impl CurlNoiseSettings {
    /// Checks the parameters: amplitude >= 0, frequency > 0, octaves in `1..=8`,
    /// lacunarity > 0, gain in `(0, 1]`, evolution finite and >= 0. Reports under the field
    /// names.
    pub fn validate(&self, v: &mut Validator) {
        super::perlin::validate_fbm(
            v,
            (self.amplitude, self.frequency),
            (self.octaves, self.lacunarity, self.gain),
        );
        v.non_negative("evolution", self.evolution.into());
    }
}

/// Seed of potential component `i`: a SplitMix64 hash of `(seed << 32) | i`, its high 32 bits.
#[must_use]
pub fn component_seed(seed: u32, i: u32) -> u32 {
    let mut z = (u64::from(seed) << 32 | u64::from(i)).wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ((z ^ (z >> 31)) >> 32) as u32
}

/// Curl of a Jacobian `J_ij = dPsi_i/dx_j` (glam column `j` is `dPsi/dx_j`):
/// `(J_zy - J_yz, J_xz - J_zx, J_yx - J_xy)`.
#[inline]
fn curl_of(j: &Mat3) -> Vec3 {
    Vec3::new(
        j.y_axis.z - j.z_axis.y,
        j.z_axis.x - j.x_axis.z,
        j.x_axis.y - j.y_axis.x,
    )
}

/// Outer product `u v^T`.
#[inline]
fn outer(u: Vec3, v: Vec3) -> Mat3 {
    Mat3::from_cols(u * v.x, u * v.y, u * v.z)
}

/// A curl-noise field with its generators built (see the module doc). Reads only its own
/// tables; evaluating it writes nothing.
#[derive(Clone, Debug)]
pub struct CurlNoise {
    noise: [GradientPerlin; 3],
    fbm: Fbm,
    frequency: f32,
    evolution: f32,
    /// `s` (m/s per unit of lattice-coordinate curl).
    scale: f32,
    /// Uniform flow `U` (m/s).
    flow: Vec3,
}

impl CurlNoise {
    /// Builds the three generators and the scale `s = amplitude / (C R)`. Expects validated
    /// settings.
    #[must_use]
    pub fn new(s: &CurlNoiseSettings) -> Self {
        let fbm = Fbm {
            octaves: s.octaves,
            lacunarity: s.lacunarity,
            gain: s.gain,
        };
        let c = if s.evolution > 0.0 {
            CURL_RMS_4D
        } else {
            CURL_RMS_3D
        };
        Self {
            noise: std::array::from_fn(|i| GradientPerlin::new(component_seed(s.seed, i as u32))),
            fbm,
            frequency: s.frequency,
            evolution: s.evolution,
            scale: s.amplitude / (c * fbm.gradient_rms_factor()),
            flow: s.flow,
        }
    }

    /// Whether the field changes over time (`evolution > 0`).
    #[must_use]
    pub fn evolves(&self) -> bool {
        self.evolution > 0.0
    }

    /// The dimensionless potential components `psi_i` and their gradients in lattice
    /// coordinates `d psi_i / dp`.
    #[inline]
    fn psi(&self, x: Vec3, t: f32) -> [(f32, Vec3); 3] {
        let p = x * self.frequency;
        let w = self.evolution * t;
        // Written out per component (not `array::from_fn`, which the compiler left out of
        // line, costing a round trip through memory per component).
        let component = |i: usize| {
            let q = p + Vec3::from_array(COMPONENT_OFFSETS[i]);
            if self.evolution > 0.0 {
                self.fbm.sample4(&self.noise[i], q, w)
            } else {
                self.fbm.sample(&self.noise[i], q)
            }
        };
        [component(0), component(1), component(2)]
    }

    /// Velocity `u(x, t) = s curl_p psi` (m/s) at `x` (m), time `t` (s), from the analytic
    /// gradients.
    #[must_use]
    #[inline]
    pub fn velocity(&self, x: Vec3, t: f32) -> Vec3 {
        let [(_, g0), (_, g1), (_, g2)] = self.psi(x, t);
        Vec3::new(g2.y - g1.z, g0.z - g2.x, g1.x - g0.y) * self.scale + self.flow
    }

    /// [`Self::velocity`] for 8 points `(x[0][l], x[1][l], x[2][l])` at one time `t`: returns
    /// `[u_x, u_y, u_z]` lane by lane (equal to `velocity` to a few ulps).
    #[must_use]
    #[inline]
    pub fn velocity_x8(&self, x: [f32x8; 3], t: f32) -> [f32x8; 3] {
        let f = f32x8::splat(self.frequency);
        let w = f32x8::splat(self.evolution * t);
        let component = |i: usize| {
            let o = COMPONENT_OFFSETS[i];
            let q = [
                x[0] * f + f32x8::splat(o[0]),
                x[1] * f + f32x8::splat(o[1]),
                x[2] * f + f32x8::splat(o[2]),
            ];
            if self.evolution > 0.0 {
                self.fbm.sample4_x8(&self.noise[i], q[0], q[1], q[2], w).1
            } else {
                self.fbm.sample_x8(&self.noise[i], q[0], q[1], q[2]).1
            }
        };
        let g: [[f32x8; 3]; 3] = [component(0), component(1), component(2)];
        let s = f32x8::splat(self.scale);
        let u = self.flow;
        [
            (g[2][1] - g[1][2]) * s + f32x8::splat(u.x),
            (g[0][2] - g[2][0]) * s + f32x8::splat(u.y),
            (g[1][0] - g[0][1]) * s + f32x8::splat(u.z),
        ]
    }

    /// World potential `Psi = (s/f) psi` (m^2/s) at `x` (m), time `t` (s), and its Jacobian
    /// `J_ij = dPsi_i/dx_j = s dpsi_i/dp_j` (m/s; glam column `j` is `dPsi/dx_j`, row `i` is
    /// `grad Psi_i`). [`Self::velocity`] is the curl of `J`:
    /// `(J_zy - J_yz, J_xz - J_zx, J_yx - J_xy)`.
    #[must_use]
    #[inline]
    pub fn potential_and_jacobian(&self, x: Vec3, t: f32) -> (Vec3, Mat3) {
        let [(v0, g0), (v1, g1), (v2, g2)] = self.psi(x, t);
        let k = self.scale / self.frequency;
        let mut psi = Vec3::new(v0, v1, v2) * k;
        let mut jac = Mat3::from_cols(g0, g1, g2).transpose() * self.scale;
        if self.flow != Vec3::ZERO {
            // Psi_U = U x x / 2: column j of its Jacobian is U x e_j / 2.
            let u = self.flow;
            psi += 0.5 * u.cross(x);
            jac += Mat3::from_cols(u.cross(Vec3::X), u.cross(Vec3::Y), u.cross(Vec3::Z)) * 0.5;
        }
        (psi, jac)
    }

    /// Velocity of the potential constrained by `ramps`, applied one after another in order
    /// (see the module doc): `u = curl Psi_c` (m/s) at `x` (m), time `t` (s), exact by the
    /// product rule. With no ramp it equals [`Self::velocity`] to rounding.
    #[must_use]
    pub fn velocity_ramped(&self, x: Vec3, t: f32, ramps: &[Ramp]) -> Vec3 {
        let (mut psi, mut jac) = self.potential_and_jacobian(x, t);
        for r in ramps {
            (psi, jac) = r.constrain(x, psi, jac);
        }
        curl_of(&jac)
    }
}

/// The solid an obstacle ramp is built on.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum RampShape {
    /// Solid ball: `d(x) = |x - center| - radius` (m), `n = (x - center)/|x - center|`,
    /// `J_n = (I - n n^T)/|x - center|` (1/m). At the centre itself `n = +z`, `J_n = 0`.
    Sphere {
        /// Centre (m).
        center: Vec3,
        /// Radius (m), > 0.
        radius: f32,
    },
    /// Solid half-space below the plane `n . x = offset`: `d(x) = n . x - offset` (m) with
    /// `n = normal / |normal|` (the unit normal, pointing into the fluid), `J_n = 0`.
    Plane {
        /// Normal direction, non-zero (normalised when used).
        normal: Vec3,
        /// Signed distance of the plane from the origin along the unit normal (m).
        offset: f32,
    },
}

impl RampShape {
    /// Signed distance `d(x)` (m, positive in the fluid), unit normal `n = grad d`, and the
    /// normal's Jacobian `J_n` (1/m, `(J_n)_ij = dn_i/dx_j`) at `x` (m).
    #[must_use]
    #[inline]
    pub fn distance(&self, x: Vec3) -> (f32, Vec3, Mat3) {
        match *self {
            Self::Sphere { center, radius } => {
                let r = x - center;
                let l = r.length();
                if l > 0.0 {
                    let n = r / l;
                    let jn = (Mat3::IDENTITY - outer(n, n)) * (1.0 / l);
                    (l - radius, n, jn)
                } else {
                    (-radius, Vec3::Z, Mat3::ZERO)
                }
            }
            Self::Plane { normal, offset } => {
                let n = normal.normalize_or(Vec3::Z);
                (n.dot(x) - offset, n, Mat3::ZERO)
            }
        }
    }

    /// Checks the shape: finite centre, radius > 0; non-zero normal, finite offset.
    pub fn validate(&self, v: &mut Validator) {
        match *self {
            Self::Sphere { center, radius } => {
                v.point("center", center);
                v.size("radius", radius.into());
            }
            Self::Plane { normal, offset } => {
                v.direction("normal", normal);
                v.finite("offset", offset.into());
            }
        }
    }
}

/// The ramp `ramp(r) = 15/8 r - 10/8 r^3 + 3/8 r^5` on `[0, 1)` (0 below, 1 above) and its
/// derivative `15/8 (1 - r^2)^2` (0 outside `[0, 1)`).
#[inline]
fn ramp(r: f32) -> (f32, f32) {
    if r >= 1.0 {
        (1.0, 0.0)
    } else if r > 0.0 {
        let r2 = r * r;
        let q = 1.0 - r2;
        (
            r * (15.0 / 8.0 - r2 * (10.0 / 8.0 - 3.0 / 8.0 * r2)),
            15.0 / 8.0 * q * q,
        )
    } else {
        (0.0, 0.0)
    }
}

/// An obstacle ramp (Bridson 2007 sec. 2.4): within `length` of the solid's surface the
/// potential is blended toward its normal component, `Psi_c = a Psi + (1 - a) n (n . Psi)`,
/// `a = ramp(d/length)` (see the module doc), so the flow does not enter the solid.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ramp {
    /// The solid.
    pub shape: RampShape,
    /// Ramp width `d0` (m), > 0: the field is untouched where `d >= d0`.
    pub length: f32,
}

impl Ramp {
    /// Checks the shape and the length (> 0).
    pub fn validate(&self, v: &mut Validator) {
        v.field("shape", |v| self.shape.validate(v));
        v.positive("length", self.length.into());
    }

    /// Constrains a potential `psi` (m^2/s) with Jacobian `jac` (m/s) at `x` (m): returns
    /// `(Psi_c, J_c)` (formulas in the module doc). Unchanged where `d >= length`.
    #[must_use]
    #[inline]
    pub fn constrain(&self, x: Vec3, psi: Vec3, jac: Mat3) -> (Vec3, Mat3) {
        let (d, n, jn) = self.shape.distance(x);
        let (a, da) = ramp(d / self.length);
        if a >= 1.0 {
            return (psi, jac);
        }
        let grad_a = n * (da / self.length);
        let g = n.dot(psi);
        let grad_g = jn.transpose() * psi + jac.transpose() * n;
        let b = 1.0 - a;
        let psi_c = psi * a + n * (b * g);
        let jac_c = outer(psi - n * g, grad_a) + jac * a + (outer(n, grad_g) + jn * g) * b;
        (psi_c, jac_c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fields::test_support::{random_point, rng};
    use rand::RngExt;
    use rand_pcg::Pcg32;

    fn settings(octaves: u32, evolution: f32) -> CurlNoiseSettings {
        CurlNoiseSettings {
            amplitude: 1.0,
            frequency: 0.7,
            octaves,
            lacunarity: 2.0,
            gain: 0.5,
            seed: 17,
            evolution,
            flow: Vec3::ZERO,
        }
    }

    fn random_dir(r: &mut Pcg32) -> Vec3 {
        loop {
            let v = random_point(r, 1.0);
            if (0.01..=1.0).contains(&v.length_squared()) {
                return v.normalize();
            }
        }
    }

    /// Finite-difference divergence of `u` at `x` by the fourth-order central stencil
    /// `du/dx ~ (8 (u(x+h) - u(x-h)) - (u(x+2h) - u(x-2h))) / (12 h)` (truncation error
    /// `h^4/30 |u^(5)|`), differences formed in f64. `x` must lie on a `2^-12` m grid and `h` be
    /// a power of two >= `2^-12` m, so that `x +- h`, `x +- 2h` are exact in f32.
    fn fd_divergence(u: impl Fn(Vec3) -> Vec3, x: Vec3, h: f32) -> f64 {
        (0..3)
            .map(|a| {
                let at = |k: f32| {
                    let mut y = x;
                    y[a] += k * h;
                    f64::from(u(y)[a])
                };
                (8.0 * (at(1.0) - at(-1.0)) - (at(2.0) - at(-2.0))) / (12.0 * f64::from(h))
            })
            .sum()
    }

    fn snap(x: Vec3) -> Vec3 {
        (x * 4096.0).round() / 4096.0
    }

    /// The raw noise used as a velocity: `amplitude (psi_0, psi_1, psi_2)`.
    fn raw(c: &CurlNoise, amplitude: f32, x: Vec3, t: f32) -> Vec3 {
        let [(a, _), (b, _), (d, _)] = c.psi(x, t);
        Vec3::new(a, b, d) * amplitude
    }

    /// Mean `|div|` by finite differences over 4000 random points in a 40 m box (on a `2^-12` m
    /// grid), of the curl noise and of the raw noise, with FD step `h` (m, a power of two).
    fn divergence_ratio(s: &CurlNoiseSettings, t: f32, h: f32) -> (f64, f64) {
        let c = CurlNoise::new(s);
        let mut r = rng(1);
        let (mut curl, mut rawd) = (0.0, 0.0);
        const N: usize = 4000;
        for _ in 0..N {
            let x = snap(random_point(&mut r, 20.0));
            curl += fd_divergence(|x| c.velocity(x, t), x, h).abs();
            rawd += fd_divergence(|x| raw(&c, s.amplitude, x, t), x, h).abs();
        }
        (curl / N as f64, rawd / N as f64)
    }

    /// FD step of the divergence tests (m). Measured ratios `mean |div curl| / mean |div raw|`
    /// against the step: truncation (`~h^4`) dominates above, the f32 rounding of the velocity
    /// values (`~1e-7 |u| / h`) below; `2^-8` m is near the optimum for 1 to 3 octaves.
    const DIV_H: f32 = 1.0 / 256.0;

    /// Curl noise's FD divergence is below 1e-3 of the raw noise's (4000 points, fourth-order
    /// FD). With frequency 0.5 every coordinate the noise sees is exact, and the measured
    /// ratios are 3.9e-5 (1 octave) and 6.6e-5 (3 octaves), all f32 rounding of the velocity;
    /// with frequency 0.7 the rounding of `f x + o` adds to it: 1.6e-4 and 4.1e-4.
    #[test]
    fn divergence_free_compared_with_raw_noise() {
        for (frequency, bound) in [(0.5, 2e-4), (0.7, 1e-3)] {
            for (octaves, evolution, t) in
                [(1, 0.0, 0.0), (3, 0.0, 0.0), (1, 0.5, 1.3), (3, 0.5, 7.0)]
            {
                let s = CurlNoiseSettings {
                    frequency,
                    ..settings(octaves, evolution)
                };
                let (curl, rawd) = divergence_ratio(&s, t, DIV_H);
                let ratio = curl / rawd;
                println!(
                    "frequency {frequency}, octaves {octaves}, evolution {evolution}: mean |div| \
                     curl {curl:.3e}, raw {rawd:.3e}, ratio {ratio:.2e}"
                );
                assert!(rawd > 0.5 * f64::from(frequency), "raw divergence {rawd}");
                assert!(ratio < bound, "divergence ratio {ratio} >= {bound}");
            }
        }
    }

    /// RMS speed over random points is `amplitude` within 3% (for 1 to 4 octaves, 3D and 4D).
    #[test]
    fn rms_speed_is_amplitude() {
        let mut r = rng(2);
        for octaves in 1..=4 {
            for evolution in [0.0, 0.3] {
                let mut s = settings(octaves, evolution);
                s.amplitude = 2.5;
                s.seed = octaves * 7;
                let c = CurlNoise::new(&s);
                let n = 100_000;
                let mut s2 = 0.0f64;
                for _ in 0..n {
                    let x = random_point(&mut r, 200.0);
                    let t = r.random_range(0.0..500.0);
                    s2 += f64::from(c.velocity(x, t).length_squared());
                }
                let rms = (s2 / f64::from(n)).sqrt();
                println!("octaves {octaves}, evolution {evolution}: RMS speed {rms:.4} / 2.5");
                assert!((rms / 2.5 - 1.0).abs() < 0.03, "RMS {rms}");
            }
        }
    }

    #[test]
    fn velocity_is_curl_of_the_jacobian_and_the_jacobian_is_exact() {
        for evolution in [0.0, 0.4] {
            let c = CurlNoise::new(&settings(2, evolution));
            let mut r = rng(3);
            for _ in 0..2000 {
                let x = random_point(&mut r, 30.0);
                let t = r.random_range(0.0..10.0);
                let u = c.velocity(x, t);
                let (psi, j) = c.potential_and_jacobian(x, t);
                let cj = curl_of(&j);
                assert!(
                    (u - cj).length() <= 1e-6 * (1.0 + u.length()),
                    "{u} vs {cj}"
                );
                // J against finite differences of Psi (f32 values, actual steps, f64
                // differences): truncation ~ (h f)^2 and rounding ~ 1e-7 |Psi| / h.
                let h = 1e-2;
                for a in 0..3 {
                    let (mut lo, mut hi) = (x, x);
                    lo[a] -= h;
                    hi[a] += h;
                    let dp = (c.potential_and_jacobian(hi, t).0
                        - c.potential_and_jacobian(lo, t).0)
                        .as_dvec3()
                        / (f64::from(hi[a]) - f64::from(lo[a]));
                    let col = j.col(a).as_dvec3();
                    assert!(
                        (dp - col).length() <= 2e-3 * (1.0 + col.length()),
                        "dPsi/dx{a}: fd {dp} vs J {col}"
                    );
                }
                assert!(psi.is_finite());
            }
        }
    }

    fn close(a: f32, b: f32) -> bool {
        (a - b).abs() <= 4.0 * f32::EPSILON * a.abs().max(b.abs()).max(1e-3)
    }

    #[test]
    fn x8_agrees_with_scalar() {
        for (octaves, evolution) in [(1, 0.0), (3, 0.0), (2, 0.8)] {
            let c = CurlNoise::new(&settings(octaves, evolution));
            let mut r = rng(4);
            for _ in 0..2000 {
                let pts: [Vec3; 8] = std::array::from_fn(|_| random_point(&mut r, 100.0));
                let t = r.random_range(0.0..20.0);
                let x = [0, 1, 2].map(|a| f32x8::new(pts.map(|p| p[a])));
                let u = c.velocity_x8(x, t).map(f32x8::to_array);
                for (l, p) in pts.iter().enumerate() {
                    let s = c.velocity(*p, t);
                    for a in 0..3 {
                        assert!(
                            close(u[a][l], s[a]),
                            "lane {l} axis {a}: {} vs {}",
                            u[a][l],
                            s[a]
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn evolution_changes_the_field_and_fixed_time_reproduces_it() {
        let s = settings(2, 0.5);
        let (a, b) = (CurlNoise::new(&s), CurlNoise::new(&s));
        let frozen = CurlNoise::new(&settings(2, 0.0));
        let mut r = rng(5);
        let mut moved = 0.0f64;
        let mut norm = 0.0f64;
        for _ in 0..2000 {
            let x = random_point(&mut r, 50.0);
            let t = r.random_range(0.0..100.0);
            let u = a.velocity(x, t);
            assert_eq!(
                u.to_array().map(f32::to_bits),
                b.velocity(x, t).to_array().map(f32::to_bits)
            );
            assert_eq!(
                u.to_array().map(f32::to_bits),
                a.velocity(x, t).to_array().map(f32::to_bits)
            );
            // Two seconds later (one lattice unit of w) the field has decorrelated.
            moved += f64::from((a.velocity(x, t + 2.0) - u).length_squared());
            norm += f64::from(u.length_squared());
            // Frozen: time does not matter.
            assert_eq!(frozen.velocity(x, 0.0), frozen.velocity(x, t));
        }
        assert!(moved / norm > 0.5, "field barely changed: {}", moved / norm);
        // And small time steps change it a little (continuity in t).
        let x = Vec3::new(1.3, -2.1, 0.4);
        let d = (a.velocity(x, 3.0 + 1e-3) - a.velocity(x, 3.0)).length();
        assert!(d > 0.0 && d < 1e-2, "{d}");
    }

    #[test]
    fn seeds_differ() {
        let a = CurlNoise::new(&settings(1, 0.0));
        let b = CurlNoise::new(&CurlNoiseSettings {
            seed: 18,
            ..settings(1, 0.0)
        });
        let x = Vec3::new(0.37, 1.2, -3.3);
        assert_ne!(a.velocity(x, 0.0), b.velocity(x, 0.0));
        let seeds: Vec<u32> = (0..3).map(|i| component_seed(17, i)).collect();
        assert!(seeds[0] != seeds[1] && seeds[1] != seeds[2] && seeds[0] != seeds[2]);
    }

    /// Normal speed on an obstacle surface relative to the RMS speed (amplitude 1), and mean
    /// tangential speed there.
    fn surface_flow(c: &CurlNoise, ramps: &[Ramp], on: &[(Vec3, Vec3)], t: f32) -> (f32, f32) {
        let (mut worst, mut tangential) = (0.0f32, 0.0f32);
        for &(x, n) in on {
            let u = c.velocity_ramped(x, t, ramps);
            worst = worst.max(u.dot(n).abs());
            tangential += (u - n * u.dot(n)).length();
        }
        (worst, tangential / on.len() as f32)
    }

    fn sphere() -> Ramp {
        Ramp {
            shape: RampShape::Sphere {
                center: Vec3::new(0.3, -0.2, 0.5),
                radius: 1.5,
            },
            length: 1.2,
        }
    }

    fn plane() -> Ramp {
        Ramp {
            shape: RampShape::Plane {
                normal: Vec3::new(0.2, 1.0, -0.1),
                offset: -0.4,
            },
            length: 0.8,
        }
    }

    fn on_surface(ramp: &Ramp, r: &mut Pcg32) -> (Vec3, Vec3) {
        match ramp.shape {
            RampShape::Sphere { center, radius } => {
                let n = random_dir(r);
                (center + n * radius, n)
            }
            RampShape::Plane { normal, offset } => {
                let n = normal.normalize();
                let p = random_point(r, 10.0);
                (p - n * (n.dot(p) - offset), n)
            }
        }
    }

    /// On the surface `u . n = 0` analytically; in f32 the point lies within ~1e-6 m of the
    /// surface (rounding of `|x| <= 10` m, so `a <~ 3e-6`) and the product-rule terms round at
    /// ~1e-7 of the speed, so `|u . n| <= 1e-4` RMS speed is a wide bound (measured: 6e-7 on the
    /// sphere, 9e-6 on the plane). Without the ramp the normal speed reaches about 2.
    #[test]
    fn no_flow_through_ramped_obstacles() {
        for evolution in [0.0, 0.5] {
            let c = CurlNoise::new(&settings(2, evolution));
            for ramp in [sphere(), plane()] {
                let mut r = rng(6);
                let on: Vec<(Vec3, Vec3)> = (0..5000).map(|_| on_surface(&ramp, &mut r)).collect();
                let (worst, tangential) = surface_flow(&c, &[ramp], &on, 1.5);
                let (free, _) = surface_flow(&c, &[], &on, 1.5);
                println!(
                    "{ramp:?}: max |u.n| {worst:.2e} (unramped {free:.2}), mean |u_t| {tangential:.3}"
                );
                assert!(worst <= 1e-4, "max |u . n| = {worst}");
                assert!(free > 0.5, "unramped normal speed {free}");
                assert!(
                    tangential > 0.1,
                    "the flow should slide along: {tangential}"
                );
            }
        }
    }

    /// The ramped field is still divergence-free (by FD, same measure as the free field), in
    /// the ramp zone and beyond, for one and two obstacles.
    #[test]
    fn ramped_field_is_divergence_free() {
        let s = settings(2, 0.5);
        let c = CurlNoise::new(&s);
        let h = DIV_H;
        let (_, rawd) = divergence_ratio(&s, 1.5, h);
        for ramps in [vec![sphere()], vec![plane()], vec![plane(), sphere()]] {
            let mut r = rng(7);
            let mut sum = 0.0;
            let mut n = 0;
            while n < 4000 {
                // Points within 2 ramp lengths of the first obstacle.
                let (x0, nrm) = on_surface(&ramps[0], &mut r);
                let x = snap(x0 + nrm * r.random_range(0.01..2.4) + random_dir(&mut r) * 0.05);
                // The stencil (+-2h) must not reach the surface, where the ramp has a kink.
                if ramps.iter().any(|ramp| ramp.shape.distance(x).0 < 3.0 * h) {
                    continue;
                }
                sum += fd_divergence(|x| c.velocity_ramped(x, 1.5, &ramps), x, h).abs();
                n += 1;
            }
            let ratio = sum / f64::from(n) / rawd;
            println!("{} ramps: divergence ratio {ratio:.2e}", ramps.len());
            assert!(ratio < 1e-3, "ramped divergence ratio {ratio}");
            assert!(sum > 0.0);
        }
    }

    /// The product-rule velocity equals the FD curl of the constrained potential.
    #[test]
    fn ramped_velocity_is_curl_of_constrained_potential() {
        let c = CurlNoise::new(&settings(1, 0.0));
        let ramps = [plane(), sphere()];
        let psi_c = |x: Vec3| {
            let (mut psi, mut j) = c.potential_and_jacobian(x, 0.0);
            for ramp in &ramps {
                (psi, j) = ramp.constrain(x, psi, j);
            }
            psi
        };
        let mut r = rng(8);
        let h = 5e-3;
        let mut n = 0;
        while n < 2000 {
            let (x0, nrm) = on_surface(&ramps[n % 2], &mut r);
            let x = x0 + nrm * r.random_range(0.02..1.5);
            if ramps.iter().any(|ramp| ramp.shape.distance(x).0 < 2.0 * h) {
                continue;
            }
            n += 1;
            let d: [glam::DVec3; 3] = std::array::from_fn(|a| {
                let (mut lo, mut hi) = (x, x);
                lo[a] -= h;
                hi[a] += h;
                (psi_c(hi) - psi_c(lo)).as_dvec3() / (f64::from(hi[a]) - f64::from(lo[a]))
            });
            let fd = glam::DVec3::new(d[1].z - d[2].y, d[2].x - d[0].z, d[0].y - d[1].x);
            let u = c.velocity_ramped(x, 0.0, &ramps).as_dvec3();
            assert!(
                (fd - u).length() <= 2e-3 * (1.0 + u.length()),
                "at {x}: fd {fd} vs {u}"
            );
        }
    }

    #[test]
    fn ramp_function_and_far_field() {
        assert_eq!(ramp(0.0), (0.0, 0.0));
        assert_eq!(ramp(-1.0), (0.0, 0.0));
        assert_eq!(ramp(1.0), (1.0, 0.0));
        assert_eq!(ramp(3.0), (1.0, 0.0));
        let (a, da) = ramp(0.999_999);
        assert!((a - 1.0).abs() < 1e-5 && da < 1e-6);
        // Derivative by FD.
        for i in 1..100 {
            let r = i as f32 / 100.0;
            let e = 1e-3;
            let fd = (ramp(r + e).0 - ramp(r - e).0) / (2.0 * e);
            assert!((fd - ramp(r).1).abs() < 1e-3, "ramp'({r})");
        }
        // Beyond the ramp length the field is the free one.
        let c = CurlNoise::new(&settings(1, 0.0));
        let x = Vec3::new(10.0, 3.0, -2.0);
        let (u, ur) = (c.velocity(x, 0.0), c.velocity_ramped(x, 0.0, &[sphere()]));
        assert!((u - ur).length() <= 1e-6 * (1.0 + u.length()));
        assert_eq!(ur, c.velocity_ramped(x, 0.0, &[]));
    }

    #[test]
    fn shapes_distance_normal_and_jacobian() {
        let s = sphere();
        let p = Ramp {
            shape: RampShape::Plane {
                normal: Vec3::new(0.0, 2.0, 0.0),
                offset: 1.0,
            },
            length: 1.0,
        };
        let (d, n, j) = p.shape.distance(Vec3::new(5.0, 3.0, -1.0));
        assert_eq!((d, n, j), (2.0, Vec3::Y, Mat3::ZERO));
        let mut r = rng(9);
        for _ in 0..500 {
            let x = random_point(&mut r, 5.0);
            let (d, n, jn) = s.shape.distance(x);
            // n = grad d and J_n by central differences.
            let h = 1e-3;
            for a in 0..3 {
                let (mut lo, mut hi) = (x, x);
                lo[a] -= h;
                hi[a] += h;
                let (dl, nl, _) = s.shape.distance(lo);
                let (dh, nh, _) = s.shape.distance(hi);
                assert!(((dh - dl) / (2.0 * h) - n[a]).abs() < 1e-2);
                assert!(
                    ((nh - nl) / (2.0 * h) - jn.col(a)).length()
                        < 1e-2 * (1.0 + jn.col(a).length())
                );
            }
            assert!((n.length() - 1.0).abs() < 1e-6 && d.is_finite());
        }
        let (_, n, j) = s.shape.distance(Vec3::new(0.3, -0.2, 0.5));
        assert_eq!((n, j), (Vec3::Z, Mat3::ZERO));
    }

    fn issues(s: &CurlNoiseSettings) -> Vec<crate::validate::Issue> {
        let mut v = Validator::new();
        s.validate(&mut v);
        v.finish().err().map(|e| e.0).unwrap_or_default()
    }

    #[test]
    fn validation() {
        assert!(issues(&settings(1, 0.0)).is_empty());
        assert!(issues(&settings(8, 2.0)).is_empty());
        let fails = |s: CurlNoiseSettings, field: &str| {
            let found = issues(&s);
            assert!(
                found.iter().any(|i| i.path == field),
                "{s:?}: expected {field}, got {found:?}"
            );
        };
        let ok = settings(1, 0.0);
        fails(
            CurlNoiseSettings {
                amplitude: -1.0,
                ..ok
            },
            "amplitude",
        );
        fails(
            CurlNoiseSettings {
                frequency: 0.0,
                ..ok
            },
            "frequency",
        );
        fails(CurlNoiseSettings { octaves: 0, ..ok }, "octaves");
        fails(CurlNoiseSettings { octaves: 9, ..ok }, "octaves");
        fails(
            CurlNoiseSettings {
                lacunarity: 0.0,
                ..ok
            },
            "lacunarity",
        );
        fails(CurlNoiseSettings { gain: 0.0, ..ok }, "gain");
        fails(CurlNoiseSettings { gain: 1.5, ..ok }, "gain");
        fails(
            CurlNoiseSettings {
                evolution: -0.1,
                ..ok
            },
            "evolution",
        );
        fails(
            CurlNoiseSettings {
                evolution: f32::INFINITY,
                ..ok
            },
            "evolution",
        );
        let mut v = Validator::new();
        v.each(
            "ramps",
            &[Ramp {
                length: 0.0,
                ..plane()
            }],
            |v, r| r.validate(v),
        );
        let bad = Ramp {
            shape: RampShape::Sphere {
                center: Vec3::ZERO,
                radius: -1.0,
            },
            length: 1.0,
        };
        bad.validate(&mut v);
        let found = v.finish().unwrap_err().0;
        assert!(
            found.iter().any(|i| i.path == "ramps[0].length"),
            "{found:?}"
        );
        assert!(found.iter().any(|i| i.path == "shape.radius"), "{found:?}");
    }
}
