//! Batched field evaluation: the Advect stage's hot loop.
//!
//! The stage hands each effect's particles over in runs; every run is cut into batches of
//! [`BATCH`] points, and each batch is evaluated term by term over all its points, so that:
//! - per-field work (the strength `s(t)`, which terms a field has, its coupling) is done once
//!   per batch, not once per particle;
//! - curl noise without ramps runs on [`CurlNoise::velocity_x8`](super::curl::CurlNoise), 8
//!   points per call ([`wide::f32x8`]);
//! - baked fields read their grid point after point ([`BakedGrid::sample`](super::BakedGrid)).
//!
//! The results are those of the point-by-point forms ([`CompiledField::velocity`],
//! [`CompiledFields::flow_map`], [`CompiledFields::force`]) up to the last ulp of the 8-wide
//! curl (see the tests).

use glam::Vec3;
use wide::f32x8;

use super::{AdvectionScheme, CompiledField, CompiledFields, FieldCoupling, FieldTerm};
use crate::forces::drag_force;

/// Points per batch: a multiple of 8, small enough for the scratch arrays to live on the stack
/// (a few KiB) and in L1.
pub const BATCH: usize = 64;

impl CompiledField {
    /// [`direct_terms`](Self::direct_terms) at every point of `xs` (at most [`BATCH`]),
    /// written to `out`.
    fn direct_terms_batch(&self, xs: &[Vec3], t: f64, out: &mut [Vec3]) {
        out.fill(self.constant);
        for term in &self.shaped {
            match term {
                FieldTerm::Expansion(e) => {
                    for (o, &x) in out.iter_mut().zip(xs) {
                        *o += e.velocity(x);
                    }
                }
                FieldTerm::Rotation(r) => {
                    for (o, &x) in out.iter_mut().zip(xs) {
                        *o += r.velocity(x);
                    }
                }
                _ => {}
            }
        }
        for n in &self.noise {
            for (o, &x) in out.iter_mut().zip(xs) {
                *o += n.sample(x, t);
            }
        }
        for n in &self.fourier {
            for (o, &x) in out.iter_mut().zip(xs) {
                *o += n.velocity(x);
            }
        }
        let tf = t as f32;
        for c in &self.curl {
            if self.ramps.is_empty() {
                for (o, x) in out.chunks_mut(8).zip(xs.chunks(8)) {
                    // A short last chunk repeats its last point in the unused lanes.
                    let lane =
                        |a: usize| f32x8::new(std::array::from_fn(|l| x[l.min(x.len() - 1)][a]));
                    let u = c.velocity_x8([lane(0), lane(1), lane(2)], tf);
                    let u = u.map(f32x8::to_array);
                    for (l, o) in o.iter_mut().enumerate() {
                        *o += Vec3::new(u[0][l], u[1][l], u[2][l]);
                    }
                }
            } else {
                for (o, &x) in out.iter_mut().zip(xs) {
                    *o += c.velocity_ramped(x, tf, &self.ramps);
                }
            }
        }
    }

    /// [`terms`](Self::terms) at every point of `xs` (at most [`BATCH`]), written to `out`:
    /// from the baked grid inside its bounds, else exactly.
    fn terms_batch(&self, xs: &[Vec3], t: f64, out: &mut [Vec3]) {
        let Some(grid) = &self.baked else {
            self.direct_terms_batch(xs, t, out);
            return;
        };
        let mut outside = false;
        for (o, &x) in out.iter_mut().zip(xs) {
            if grid.contains(x) {
                *o = grid.sample(x);
            } else {
                outside = true;
            }
        }
        if outside {
            for (o, &x) in out.iter_mut().zip(xs) {
                if !grid.contains(x) {
                    *o = self.direct_terms(x, t);
                }
            }
        }
    }

    /// `s(t)` times the terms at every point of `xs` (at most [`BATCH`]), written to `out`
    /// (m/s): [`velocity`](Self::velocity) without the region, which the callers apply once
    /// each, as they use it. Zero without evaluating the terms when `s(t) = 0`.
    fn strength_terms_batch(&self, xs: &[Vec3], t: f64, out: &mut [Vec3]) {
        let s = self.strength.at(t);
        if s == 0.0 {
            out.fill(Vec3::ZERO);
            return;
        }
        self.terms_batch(xs, t, out);
        for u in out.iter_mut() {
            *u *= s;
        }
    }
}

impl CompiledFields {
    /// [`flow`](Self::flow) at every point of `xs` (at most [`BATCH`]), written to `out`.
    pub fn flow_batch(&self, xs: &[Vec3], t: f64, out: &mut [Vec3]) {
        debug_assert!(xs.len() <= BATCH && out.len() == xs.len());
        out.fill(Vec3::ZERO);
        let mut u = [Vec3::ZERO; BATCH];
        let u = &mut u[..xs.len()];
        for f in &self.fields {
            if matches!(f.coupling, FieldCoupling::Kinematic { .. }) {
                f.strength_terms_batch(xs, t, u);
                for ((o, u), &x) in out.iter_mut().zip(u.iter()).zip(xs) {
                    if f.covers(x) {
                        *o += *u;
                    }
                }
            }
        }
    }

    /// [`flow_map`](Self::flow_map) at every point of `xs` (at most [`BATCH`]), written to
    /// `out` (m).
    pub fn flow_map_batch(
        &self,
        scheme: AdvectionScheme,
        xs: &[Vec3],
        t: f64,
        dt: f32,
        out: &mut [Vec3],
    ) {
        let n = xs.len();
        debug_assert!(n <= BATCH && out.len() == n);
        let h = f64::from(dt);
        let mut k = [Vec3::ZERO; BATCH];
        let k = &mut k[..n];
        self.flow_batch(xs, t, k);
        if scheme == AdvectionScheme::Euler {
            for ((o, &x), &k) in out.iter_mut().zip(xs).zip(k.iter()) {
                *o = x + dt * k;
            }
            return;
        }
        let mut y = [Vec3::ZERO; BATCH];
        let y = &mut y[..n];
        let mut k2 = [Vec3::ZERO; BATCH];
        let k2 = &mut k2[..n];
        for ((y, &x), &k) in y.iter_mut().zip(xs).zip(k.iter()) {
            *y = x + 0.5 * dt * k;
        }
        self.flow_batch(y, t + 0.5 * h, k2);
        if scheme == AdvectionScheme::Midpoint {
            for ((o, &x), &k2) in out.iter_mut().zip(xs).zip(k2.iter()) {
                *o = x + dt * k2;
            }
            return;
        }
        // RK4: out accumulates k1 + 2 k2 + 2 k3 + k4.
        for ((o, &k1), &k2) in out.iter_mut().zip(k.iter()).zip(k2.iter()) {
            *o = k1 + 2.0 * k2;
        }
        for ((y, &x), &k2) in y.iter_mut().zip(xs).zip(k2.iter()) {
            *y = x + 0.5 * dt * k2;
        }
        self.flow_batch(y, t + 0.5 * h, k);
        for ((o, y), (&x, &k3)) in out
            .iter_mut()
            .zip(y.iter_mut())
            .zip(xs.iter().zip(k.iter()))
        {
            *o += 2.0 * k3;
            *y = x + dt * k3;
        }
        self.flow_batch(y, t + h, k);
        for ((o, &x), &k4) in out.iter_mut().zip(xs).zip(k.iter()) {
            *o = x + dt / 6.0 * (*o + k4);
        }
    }

    /// [`force`](Self::force) of the wind fields on every particle of the batch (positions
    /// `xs`, velocities `vs`, drag factors `ss`, at most [`BATCH`]), added to `out` (N).
    pub fn add_wind_force_batch(
        &self,
        xs: &[Vec3],
        vs: &[Vec3],
        ss: &[f32],
        t: f64,
        out: &mut [Vec3],
    ) {
        let n = xs.len();
        debug_assert!(n <= BATCH && vs.len() == n && ss.len() == n && out.len() == n);
        for f in &self.fields {
            let FieldCoupling::Wind { drag } = f.coupling else {
                continue;
            };
            let mut u = [Vec3::ZERO; BATCH];
            let u = &mut u[..n];
            f.strength_terms_batch(xs, t, u);
            for (i, o) in out.iter_mut().enumerate() {
                if f.covers(xs[i]) {
                    *o += drag_force(ss[i] * drag, vs[i], u[i]);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fields::curl::{CurlNoiseSettings, Ramp, RampShape};
    use crate::fields::{
        BakeSettings, Falloff, FieldSettings, PerlinSettings, Region, RotationSettings, Sampling,
        Strength,
    };
    use rand::{RngExt, SeedableRng};
    use rand_pcg::Pcg32;

    fn curl(seed: u32, evolution: f32) -> FieldTerm {
        FieldTerm::CurlNoise(CurlNoiseSettings {
            amplitude: 1.5,
            frequency: 0.7,
            octaves: 2,
            lacunarity: 2.0,
            gain: 0.5,
            seed,
            evolution,
            flow: Vec3::new(0.0, 0.4, 0.0),
        })
    }

    /// Every kind of term, region, strength, ramp and sampling, kinematic and wind.
    fn fields() -> CompiledFields {
        let rotation = FieldTerm::Rotation(RotationSettings {
            center: Vec3::ZERO,
            omega: Vec3::new(0.0, 1.2, 0.3),
            falloff: Falloff::Smooth { radius: 3.0 },
        });
        let perlin = FieldTerm::Perlin(PerlinSettings {
            amplitude: 0.8,
            frequency: 0.5,
            octaves: 2,
            lacunarity: 2.0,
            gain: 0.5,
            seed: 4,
            evolution: 0.25,
        });
        let kinematic = FieldCoupling::Kinematic {
            scheme: AdvectionScheme::Rk4,
        };
        let settings = [
            FieldSettings {
                velocity: vec![FieldTerm::Constant(Vec3::X), rotation, curl(1, 0.3)],
                acts: kinematic,
                strength: Strength::Sine {
                    mean: 1.0,
                    amplitude: 0.5,
                    period: 2.0,
                    phase: 0.1,
                },
                ..FieldSettings::default()
            },
            FieldSettings {
                velocity: vec![curl(2, 0.0)],
                acts: kinematic,
                region: Some(Region::Sphere {
                    center: Vec3::ZERO,
                    radius: 1.5,
                }),
                ramps: vec![Ramp {
                    shape: RampShape::Sphere {
                        center: Vec3::new(0.5, 0.0, 0.0),
                        radius: 0.3,
                    },
                    length: 0.5,
                }],
                ..FieldSettings::default()
            },
            FieldSettings {
                velocity: vec![curl(3, 0.0), perlin],
                acts: kinematic,
                sampling: Sampling::Baked(BakeSettings {
                    min: Vec3::splat(-1.0),
                    max: Vec3::splat(1.0),
                    resolution: 16,
                    refresh: None,
                }),
                ..FieldSettings::default()
            },
            FieldSettings {
                velocity: vec![perlin, curl(5, 0.0)],
                acts: FieldCoupling::Wind { drag: 0.3 },
                region: Some(Region::Box {
                    min: Vec3::splat(-1.2),
                    max: Vec3::splat(1.2),
                }),
                ..FieldSettings::default()
            },
        ];
        CompiledFields::compile(&settings)
    }

    fn points(n: usize) -> Vec<Vec3> {
        let mut rng = Pcg32::seed_from_u64(9);
        (0..n)
            .map(|_| {
                Vec3::new(
                    rng.random_range(-2.0..2.0),
                    rng.random_range(-2.0..2.0),
                    rng.random_range(-2.0..2.0),
                )
            })
            .collect()
    }

    /// Relative agreement with the point-by-point forms: the 8-wide curl may differ from the
    /// scalar one in the last ulps, so compare to 1e-5 of the magnitude (plus 1e-6 absolute).
    fn close(a: Vec3, b: Vec3) -> bool {
        (a - b).length() <= 1e-5 * a.length().max(b.length()) + 1e-6
    }

    /// Batches of every length up to BATCH (a short tail of the x8 curl included) give what the
    /// point-by-point flow, flow map (every scheme) and wind force give.
    #[test]
    fn batches_agree_with_the_point_forms() {
        let f = fields();
        let xs = points(BATCH);
        let vs: Vec<Vec3> = xs.iter().map(|x| Vec3::new(x.z, x.x, -x.y) * 0.7).collect();
        let ss: Vec<f32> = (0..BATCH).map(|i| 0.5 + i as f32 / 32.0).collect();
        let (t, dt) = (0.37, 1.0 / 60.0);
        for n in [1, 3, 8, 13, BATCH] {
            let (xs, vs, ss) = (&xs[..n], &vs[..n], &ss[..n]);
            let mut out = vec![Vec3::ZERO; n];
            f.flow_batch(xs, t, &mut out);
            for (x, o) in xs.iter().zip(&out) {
                assert!(
                    close(*o, f.flow(*x, t)),
                    "flow at {x}: {o} vs {}",
                    f.flow(*x, t)
                );
            }
            for scheme in [
                AdvectionScheme::Euler,
                AdvectionScheme::Midpoint,
                AdvectionScheme::Rk4,
            ] {
                f.flow_map_batch(scheme, xs, t, dt, &mut out);
                for (x, o) in xs.iter().zip(&out) {
                    let want = f.flow_map(scheme, *x, t, dt);
                    // Compare the displacements, which carry the field's error.
                    assert!(
                        close(*o - *x, want - *x),
                        "{scheme:?} at {x}: {o} vs {want}"
                    );
                }
            }
            let mut force = vec![Vec3::ONE; n];
            f.add_wind_force_batch(xs, vs, ss, t, &mut force);
            for i in 0..n {
                let want = Vec3::ONE + f.force(xs[i], vs[i], ss[i], t);
                assert!(
                    close(force[i], want),
                    "wind at {}: {} vs {want}",
                    xs[i],
                    force[i]
                );
            }
        }
    }
}
