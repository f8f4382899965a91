//! Honest floors: for every per-particle scene of [`Scenario`], hand-written loops of exactly
//! that scene's math, which Mote's pipeline is measured against.
//!
//! # What a floor is
//!
//! A floor does the physics of one scene, and only that, as fast as plain code on this
//! machine does it:
//!
//! - **specialised**: the scene's numbers are read once from its public settings
//!   ([`Scenario::settings`]: `forces`, `fields`, `colliders`, `integrator`, `dt`) and its
//!   particles from [`initial_particles`] (or [`steady::particles`]), and hoisted: gravity and
//!   drag summed into `m g + (D_w - D v)`, the plane normalised, the integrator's coefficients
//!   multiplied out. There is no effect lookup, no dispatch and no `match` per particle: each
//!   integrator is its own monomorphised kernel (the choice is made once per step), terms whose
//!   coefficient is zero are not computed, and the cross-section (1 for every particle of these
//!   scenes) is not stored;
//! - **struct of arrays**: one `Vec<f32>` per coordinate (`px, py, pz`, `qx, qy, qz` for the
//!   previous position, `vx, vy, vz`, `fx, fy, fz` for the staged floor's force), mass and
//!   lifetime, an `f64` age (as Mote keeps it: an f32 sum of 1/60 s drifts);
//! - **8 wide**: every loop walks its arrays 8 particles at a time as [`wide::f32x8`] (the
//!   last few particles padded into one more group), so it is SIMD whatever the compiler
//!   decides (on the default x86-64 target, SSE2 like the rest of the build, an `f32x8` is two
//!   4-wide halves); the rare per-particle work (a collision, a Perlin sample, a trilinear
//!   lookup) is scalar. The loops are specialised to the scene's wind kind and ground too (the
//!   choice made once per step), so the common path carries nothing it does not use;
//! - **split over `bevy_tasks::ComputeTaskPool`** when `parallel`: one contiguous chunk per
//!   thread (none smaller than [`MIN_PARTICLES_PER_TASK`], as in Mote), like
//!   [`crate::Baseline::step`].
//!
//! Two floors per scene:
//!
//! - the **staged floor** ([`FloorKind::Staged`]) makes one pass over the arrays per stage, as
//!   Mote's pipeline is staged: clear forces (`F = 0`); accumulate forces (`F += m g + (D_w -
//!   D v)`); advect (`F += -D_f (v - u(x))`, the wind field's force, when the scene has one);
//!   integrate (save the previous position, the method's update); collide (the ground plane:
//!   restitution and dry friction, implementation 1); lifecycle (`age += dt`, the finite-state
//!   check, the expiry check, survivors counted);
//! - the **fused floor** ([`FloorKind::Fused`]) does the same math in one pass: the force
//!   never leaves registers (it is not stored), the previous position is still written (Mote
//!   exposes it for interpolation).
//!
//! The steady fountain ([`steady`]) adds a hand-written birth and death to both: the births due
//! in the step (the emitter's rate accumulated as the engine does, the same cone, speed, mass
//! and lifetime draws from the floor's own random stream) are appended to the arrays before the
//! passes, and the particles the lifecycle check finds expired are swap-removed after them.
//!
//! Mote's ratio to the staged floor is the cost of its generality (component tables, change
//! ticks, per-effect plans, generic kernels, extra solver passes) at the same number of
//! passes; its ratio to the fused floor adds the cost of staging itself (each pass streams the
//! arrays again). The fused floor is usually the lower; where a lookup table dominates (the
//! baked grid, 3.4 MB of nodes read at random) the staged floor's narrower advect pass keeps
//! more of the table in cache and can be as fast or faster. At a million particles the
//! floors are bound by memory bandwidth: the fused
//! floor reads and writes about 84 bytes per particle per step (position, velocity, mass,
//! lifetime and age read; previous position, position, velocity and age written), the staged
//! floor about 210.
//!
//! # Why they are honest
//!
//! - **Same physics, checked.** The floors follow the engine's formulas operation by operation
//!   (the same sums in the same order, no fused multiply-adds, the same closed forms), so they
//!   agree with Mote's own simulation of the scene to the last bit in practice; the tests
//!   (`crates/mote_bench/tests/floors.rs`) step every scene with Mote and with both floors and
//!   compare every particle, and the two floors with each other bitwise.
//! - **Nothing skipped.** Every stage Mote runs for the scene is done: the lifecycle check is
//!   computed and its survivors counted ([`Floor::alive`]) although no particle expires (their
//!   lifetime is [`BENCH_LIFETIME`]), the collision test runs on every particle, the previous
//!   position is saved.
//! - **Noise is paid for.** The noise scenes call the same noise functions the engine calls:
//!   `fountain` samples the `noise` crate's Perlin through
//!   [`PerlinVector::sample`](mote_engine::fields::PerlinVector::sample), `fountain_curl` the
//!   8-wide curl noise [`CurlNoise::velocity_x8`]. The cost of the noise itself is part of the
//!   floor (for `fountain` it is most of it); what the floor leaves out is everything around
//!   it. `fountain_curl_baked` bakes the same grid through the engine's public
//!   [`BakedGrid::bake`] (same nodes, same values) and samples it with its own trilinear loop;
//!   the particles that leave the grid's box get the direct curl noise, as in the engine.
//! - **Implicit methods in closed form.** The drag scenes' forces are linear in `x` and `v`
//!   (gravity and drag: `dF/dx = 0`, `dF/dv = -D`), so each implicit step is solved exactly by
//!   one Newton step from the start state: `a = (F0 - D (vp - v0)) / (m + D cv tv)` with the
//!   method's predictor `(xp, vp)` and coefficients (the table in
//!   `mote_engine::integrate::scheme`), then its finish. The floors take one force pass where
//!   Mote takes two (its second pass verifies the residual, as it must for forces it does not
//!   know): that difference is part of the measured gap. Position-first symplectic Euler is
//!   forward Euler's arithmetic here (the force does not depend on position); the staggered
//!   methods' kick length is one number for all particles (they share their step history).
//!
//! The floors do not call `mote_engine::effect::EffectParams` or the engine's stage kernels;
//! only the noise functions and the grid bake named above, and the settings types. They
//! implement what the bench scenes use (gravity and drag, at most one wind field of constant
//! plus Perlin or curl noise, direct or baked, at most one ground plane, every integrator;
//! scenes with a wind or a ground stepped by symplectic Euler) and refuse anything else with a
//! panic naming it.

use std::ops::{Add, Sub};

use bevy_tasks::ComputeTaskPool;
use glam::Vec3;
use mote_engine::collide::OnHit;
use mote_engine::fields::curl::CurlNoise;
use mote_engine::fields::{BakedGrid, FieldCoupling, FieldTerm, PerlinVector, Sampling, Strength};
use mote_engine::{
    ColliderSettings, CollisionSettings, Detection, EffectSettings, ForceSettings, Integrator,
    Substeps,
};
use wide::{CmpEq, CmpGt, CmpLt, f32x4, f32x8};

use crate::steady::{self, Births};
use crate::{BENCH_LIFETIME, Scenario, initial_particles};

pub use mote_engine::parallel::MIN_PARTICLES_PER_TASK;

/// Which of a scene's two floors.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FloorKind {
    /// One pass over the arrays per stage.
    Staged,
    /// One pass for the whole step.
    Fused,
}

impl FloorKind {
    /// Name used in benches (`floor_staged`, `floor_fused`).
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            FloorKind::Staged => "floor_staged",
            FloorKind::Fused => "floor_fused",
        }
    }
}

/// Slack of the expiry test (s), as the engine's: `age + slack >= lifetime` expires.
const LIFE_SLACK: f64 = mote_engine::emit::TIME_SLACK;

// ---------------------------------------------------------------------------------------------
// The scene's numbers.

/// A ground plane `n . x = offset` with its material, normalised as the engine normalises
/// plane settings (in f64).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Ground {
    n: Vec3,
    offset: f32,
    restitution: f32,
    threshold: f32,
    mu_s: f32,
    mu_k: f32,
    wet: f32,
}

impl Ground {
    /// A placeholder for scenes without a ground (never tested against).
    const NONE: Ground = Ground {
        n: Vec3::Y,
        offset: f32::NEG_INFINITY,
        restitution: 0.0,
        threshold: 0.0,
        mu_s: 0.0,
        mu_k: 0.0,
        wet: 0.0,
    };
}

/// The wind field's velocity `u(x)` (m/s), and its force `-D_f (v - u)` as `ndrag = -D_f`.
#[derive(Clone, Debug)]
enum Wind {
    /// Constant plus the `noise` crate's Perlin, sampled point by point.
    Perlin {
        constant: Vec3,
        noise: Box<PerlinVector>,
    },
    /// Constant plus curl noise, 8 points per call.
    Curl {
        constant: Vec3,
        noise: Box<CurlNoise>,
    },
    /// Constant plus curl noise baked on a grid (direct curl noise outside its box).
    Baked {
        constant: Vec3,
        noise: Box<CurlNoise>,
        grid: Box<Grid>,
    },
}

/// The integrator, with its numbers.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Method {
    /// Forward Euler (and position-first symplectic Euler, the same arithmetic when the force
    /// does not depend on position).
    Forward,
    /// Symplectic Euler, velocity first.
    Symplectic,
    /// Staggered symplectic Euler: kick `h = (dt_prev + dt) / 2`, `dt / 2` on the first step.
    Staggered,
    /// Symplectic Euler with compensated (TwoSum) updates.
    Compensated,
    /// The uniform form of the solving methods, in closed form for linear forces.
    Solve(SolveForm),
}

/// A solving method's coefficients (see `mote_engine::integrate::scheme`): predictor
/// `xp = x0 + px_v dt v0 + px_a dt^2 a0`, `vp = v0 + pv_a dt a0`, force state
/// `(xp + cx dt^2 a, vp + cv tv a)`, finish at the solve or drift `x1 = x0 + dt v1`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct SolveForm {
    px_v: bool,
    px_a: f32,
    pv_a: f32,
    cx: f32,
    cv: f32,
    drift: bool,
    staggered: bool,
}

impl Method {
    /// The method's numbers, from the method's definition (the table of
    /// `mote_engine::integrate::scheme`).
    fn of(integrator: Integrator, compensated: bool) -> Self {
        let newmark = |beta: f32, gamma: f32| {
            Method::Solve(SolveForm {
                px_v: true,
                px_a: 0.5 - beta,
                pv_a: 1.0 - gamma,
                cx: beta,
                cv: gamma,
                drift: false,
                staggered: false,
            })
        };
        let implicit_velocity = |staggered| {
            Method::Solve(SolveForm {
                px_v: false,
                px_a: 0.0,
                pv_a: 0.0,
                cx: 0.0,
                cv: 1.0,
                drift: true,
                staggered,
            })
        };
        if compensated {
            assert_eq!(
                integrator,
                Integrator::SymplecticEuler,
                "the floors compensate symplectic Euler only"
            );
            return Method::Compensated;
        }
        match integrator {
            Integrator::ForwardEuler | Integrator::SymplecticEulerPositionFirst => Method::Forward,
            Integrator::SymplecticEuler => Method::Symplectic,
            Integrator::StaggeredSymplecticEuler => Method::Staggered,
            Integrator::CentralDifferencing => newmark(0.0, 0.5),
            Integrator::Trapezoidal => newmark(0.25, 0.5),
            Integrator::Newmark { beta, gamma } => newmark(beta, gamma),
            Integrator::ImplicitCompromise => newmark(0.5, 1.0),
            Integrator::BackwardEuler => Method::Solve(SolveForm {
                px_v: true,
                px_a: 0.0,
                pv_a: 0.0,
                cx: 1.0,
                cv: 1.0,
                drift: false,
                staggered: false,
            }),
            Integrator::ImplicitVelocity => implicit_velocity(false),
            Integrator::StaggeredImplicitVelocity => implicit_velocity(true),
        }
    }

    fn staggered(self) -> bool {
        match self {
            Method::Staggered => true,
            Method::Solve(s) => s.staggered,
            _ => false,
        }
    }
}

/// Everything a floor reads from a scene's settings, hoisted.
#[derive(Clone, Debug)]
struct Scene {
    dt: f32,
    dt64: f64,
    gravity: Vec3,
    drag: f32,
    drag_wind: Vec3,
    wind: Option<(Wind, f32)>,
    ground: Option<Ground>,
    method: Method,
}

impl Scene {
    /// Reads the settings.
    ///
    /// # Panics
    /// On anything the floors do not implement (they are written for the bench scenes).
    fn read(s: &EffectSettings) -> Self {
        assert_eq!(s.substeps, Substeps::Fixed(1), "floors run one substep");
        assert!(s.structures.is_empty(), "floors have no structures");
        let (mut gravity, mut drag, mut drag_wind) = (Vec3::ZERO, 0.0f32, Vec3::ZERO);
        for f in &s.forces {
            match *f {
                ForceSettings::Gravity(g) => gravity += g,
                ForceSettings::Drag { coefficient, wind } => {
                    drag += coefficient;
                    drag_wind += coefficient * wind;
                }
                other => panic!("the floors have gravity and drag only, not {other:?}"),
            }
        }
        assert!(s.fields.len() <= 1, "the floors have at most one field");
        let wind = s.fields.first().map(|field| {
            let FieldCoupling::Wind { drag } = field.acts else {
                panic!("the floors' field acts as wind");
            };
            assert!(
                field.region.is_none()
                    && field.strength == Strength::Constant(1.0)
                    && field.ramps.is_empty()
                    && field.collider_ramp.is_none(),
                "the floors' wind is everywhere, at strength 1, without ramps"
            );
            let mut constant = Vec3::ZERO;
            let (mut perlin, mut curl) = (None, None);
            for term in &field.velocity {
                match term {
                    FieldTerm::Constant(c) => constant += *c,
                    FieldTerm::Perlin(p) if perlin.is_none() && curl.is_none() => {
                        assert!(p.evolution == 0.0, "the floors' noise is static");
                        perlin = Some(PerlinVector::new(p));
                    }
                    FieldTerm::CurlNoise(c) if perlin.is_none() && curl.is_none() => {
                        assert!(c.evolution == 0.0, "the floors' noise is static");
                        curl = Some((CurlNoise::new(c), *c));
                    }
                    other => panic!("the floors' wind has no {other:?}"),
                }
            }
            let wind = match (perlin, curl, &field.sampling) {
                (Some(noise), None, Sampling::Direct) => Wind::Perlin {
                    constant,
                    noise: Box::new(noise),
                },
                (None, Some((noise, _)), Sampling::Direct) => Wind::Curl {
                    constant,
                    noise: Box::new(noise),
                },
                (None, Some((noise, _)), Sampling::Baked(b)) => {
                    assert!(b.refresh.is_none(), "the floors' grid is baked once");
                    // The same values the engine bakes: its field's terms at each node,
                    // constant + curl, summed in that order.
                    let direct = noise.clone();
                    let baked = BakedGrid::bake(b, move |x| constant + direct.velocity(x, 0.0));
                    Wind::Baked {
                        constant,
                        noise: Box::new(noise),
                        grid: Box::new(Grid::new(&baked)),
                    }
                }
                _ => panic!("the floors' wind is constant + one noise"),
            };
            (wind, -drag)
        });
        assert!(
            s.colliders.len() <= 1,
            "the floors have at most one collider"
        );
        let ground = s.colliders.first().map(|c| {
            let ColliderSettings::Plane(p) = c else {
                panic!("the floors' collider is a plane");
            };
            let CollisionSettings {
                detection,
                dt_collision,
                events,
                ..
            } = s.collision;
            assert!(
                detection == Detection::Interference && dt_collision.is_none() && !events,
                "the floors detect collisions by interference, one step at a time"
            );
            let m = p.material;
            assert!(m.on_hit == OnHit::Bounce, "the floors' ground bounces");
            // The engine's unit plane: normalised in f64.
            let n = p.normal.as_dvec3();
            let len = n.length();
            assert!(len > 0.0 && len.is_finite());
            Ground {
                n: (n / len).as_vec3(),
                offset: (f64::from(p.offset) / len) as f32,
                restitution: m.restitution,
                threshold: m.bounce_threshold,
                mu_s: m.static_friction.unwrap_or(m.friction),
                mu_k: m.friction,
                wet: m.wet_friction,
            }
        });
        let method = Method::of(s.integrator, s.compensated);
        assert!(
            (wind.is_none() && ground.is_none()) || method == Method::Symplectic,
            "the floors step scenes with a wind or a ground by symplectic Euler (whose \
             velocity is the step's average, as implementation 1 responds on)"
        );
        Self {
            dt: s.dt as f32,
            dt64: s.dt,
            gravity,
            drag,
            drag_wind,
            wind,
            ground,
            method,
        }
    }
}

// ---------------------------------------------------------------------------------------------
// The hand-written trilinear grid.

/// A baked grid in the floor's own layout: node values as 16-byte [`f32x4`] (x, y, z, 0), x
/// fastest, and the numbers that locate a point.
#[derive(Clone, Debug)]
struct Grid {
    min: Vec3,
    max: Vec3,
    inv_h: Vec3,
    upper: Vec3,
    last: Vec3,
    stride_y: usize,
    stride_z: usize,
    values: Vec<f32x4>,
}

/// `2^23`: adding and subtracting it rounds an f32 in `[0, 2^23)` to an integer.
const TWO_23: f32 = 8_388_608.0;

impl Grid {
    fn new(g: &BakedGrid) -> Self {
        let s = g.settings();
        let cells = g.cells();
        let n = cells.as_vec3();
        let stride_y = cells.x as usize + 1;
        Self {
            min: s.min,
            max: s.max,
            inv_h: n / (s.max - s.min),
            upper: n,
            last: (cells - 1).as_vec3(),
            stride_y,
            stride_z: stride_y * (cells.y as usize + 1),
            values: g
                .values()
                .iter()
                .map(|v| f32x4::new([v.x, v.y, v.z, 0.0]))
                .collect(),
        }
    }

    #[inline(always)]
    fn contains(&self, x: Vec3) -> bool {
        x.cmpge(self.min).all() && x.cmple(self.max).all()
    }

    /// Trilinear interpolation of the cell holding `x` (inside the box).
    #[inline(always)]
    fn sample(&self, x: Vec3) -> Vec3 {
        let axis = |a: usize| {
            let t = ((x[a] - self.min[a]) * self.inv_h[a])
                .max(0.0)
                .min(self.upper[a]);
            // floor(t) for 0 <= t < 2^23, without a libm call.
            let r = (t + TWO_23) - TWO_23;
            let i = if r > t { r - 1.0 } else { r };
            let i = i.min(self.last[a]);
            (i, t - i)
        };
        let ((ix, fx), (iy, fy), (iz, fz)) = (axis(0), axis(1), axis(2));
        let base = ix as usize + self.stride_y * iy as usize + self.stride_z * iz as usize;
        let (sy, sz) = (self.stride_y, self.stride_z);
        let v = &self.values;
        let (fx, fy, fz) = (f32x4::splat(fx), f32x4::splat(fy), f32x4::splat(fz));
        let one = f32x4::splat(1.0);
        let (gx, gy, gz) = (one - fx, one - fy, one - fz);
        let c00 = v[base] * gx + v[base + 1] * fx;
        let c10 = v[base + sy] * gx + v[base + sy + 1] * fx;
        let c01 = v[base + sz] * gx + v[base + sz + 1] * fx;
        let c11 = v[base + sz + sy] * gx + v[base + sz + sy + 1] * fx;
        let c0 = c00 * gy + c10 * fy;
        let c1 = c01 * gy + c11 * fy;
        let [x, y, z, _] = (c0 * gz + c1 * fz).to_array();
        Vec3::new(x, y, z)
    }
}

/// A wind field's velocity at 8 points, one implementation per kind (the kind is chosen once
/// per step, not per particle).
trait WindField: Sync {
    /// Whether there is a wind at all.
    const PRESENT: bool = true;
    fn velocity8(&self, x: V8) -> V8;
}

/// Whether `W` is a wind at all.
fn present<W: WindField>(_: &W) -> bool {
    W::PRESENT
}

/// No wind field.
struct NoWind;

impl WindField for NoWind {
    const PRESENT: bool = false;
    #[inline(always)]
    fn velocity8(&self, x: V8) -> V8 {
        x
    }
}

/// Constant plus Perlin, point by point.
struct PerlinWind<'a> {
    constant: Vec3,
    noise: &'a PerlinVector,
}

impl WindField for PerlinWind<'_> {
    #[inline(always)]
    fn velocity8(&self, x: V8) -> V8 {
        x.map_points(|p| self.constant + self.noise.sample(p, 0.0))
    }
}

/// Constant plus curl noise, 8 points per call.
struct CurlWind<'a> {
    constant: Vec3,
    noise: &'a CurlNoise,
}

impl WindField for CurlWind<'_> {
    #[inline(always)]
    fn velocity8(&self, x: V8) -> V8 {
        let [ux, uy, uz] = self.noise.velocity_x8([x.x, x.y, x.z], 0.0);
        V8::splat(self.constant)
            + V8 {
                x: ux,
                y: uy,
                z: uz,
            }
    }
}

/// Constant plus curl noise from the baked grid inside its box, directly outside it.
struct BakedWind<'a> {
    constant: Vec3,
    noise: &'a CurlNoise,
    grid: &'a Grid,
}

impl WindField for BakedWind<'_> {
    #[inline(always)]
    fn velocity8(&self, x: V8) -> V8 {
        let (xs, ys, zs) = (x.x.to_array(), x.y.to_array(), x.z.to_array());
        let mut u = [[0.0f32; 8]; 3];
        let mut outside = 0u32;
        for l in 0..8 {
            let p = Vec3::new(xs[l], ys[l], zs[l]);
            if self.grid.contains(p) {
                let v = self.grid.sample(p);
                (u[0][l], u[1][l], u[2][l]) = (v.x, v.y, v.z);
            } else {
                outside |= 1 << l;
            }
        }
        if outside != 0 {
            self.outside(&x, &mut u, outside);
        }
        V8 {
            x: f32x8::new(u[0]),
            y: f32x8::new(u[1]),
            z: f32x8::new(u[2]),
        }
    }
}

impl BakedWind<'_> {
    /// The lanes in `outside` (bits): outside the grid's box, the direct curl noise (rare:
    /// out of the common path).
    #[cold]
    #[inline(never)]
    fn outside(&self, x: &V8, u: &mut [[f32; 8]; 3], outside: u32) {
        for l in (0..8).filter(|l| outside & (1 << l) != 0) {
            let v = self.constant + self.noise.velocity(x.lane(l), 0.0);
            (u[0][l], u[1][l], u[2][l]) = (v.x, v.y, v.z);
        }
    }
}

/// Calls `$body` with `$w` bound to the scene's wind kind.
macro_rules! with_wind {
    ($wind:expr, |$w:ident| $body:expr) => {
        match $wind {
            None => {
                let $w = NoWind;
                $body
            }
            Some(Wind::Perlin { constant, noise }) => {
                let $w = PerlinWind {
                    constant: *constant,
                    noise,
                };
                $body
            }
            Some(Wind::Curl { constant, noise }) => {
                let $w = CurlWind {
                    constant: *constant,
                    noise,
                };
                $body
            }
            Some(Wind::Baked {
                constant,
                noise,
                grid,
            }) => {
                let $w = BakedWind {
                    constant: *constant,
                    noise,
                    grid,
                };
                $body
            }
        }
    };
}

// ---------------------------------------------------------------------------------------------
// 8 particles at a time.

/// A vector per lane of 8 particles.
#[derive(Clone, Copy, Debug)]
struct V8 {
    x: f32x8,
    y: f32x8,
    z: f32x8,
}

impl Add for V8 {
    type Output = V8;
    #[inline(always)]
    fn add(self, o: V8) -> V8 {
        V8 {
            x: self.x + o.x,
            y: self.y + o.y,
            z: self.z + o.z,
        }
    }
}

impl Sub for V8 {
    type Output = V8;
    #[inline(always)]
    fn sub(self, o: V8) -> V8 {
        V8 {
            x: self.x - o.x,
            y: self.y - o.y,
            z: self.z - o.z,
        }
    }
}

impl V8 {
    #[inline(always)]
    fn splat(v: Vec3) -> Self {
        V8 {
            x: f32x8::splat(v.x),
            y: f32x8::splat(v.y),
            z: f32x8::splat(v.z),
        }
    }

    /// `s v` lane by lane.
    #[inline(always)]
    fn scale(self, s: f32x8) -> Self {
        V8 {
            x: s * self.x,
            y: s * self.y,
            z: s * self.z,
        }
    }

    /// `v / m` lane by lane.
    #[inline(always)]
    fn div(self, m: f32x8) -> Self {
        V8 {
            x: self.x / m,
            y: self.y / m,
            z: self.z / m,
        }
    }

    /// `n . v` lane by lane, summed x, y, z.
    #[inline(always)]
    fn dot(self, n: Vec3) -> f32x8 {
        self.x * f32x8::splat(n.x) + self.y * f32x8::splat(n.y) + self.z * f32x8::splat(n.z)
    }

    #[inline(always)]
    fn lane(&self, l: usize) -> Vec3 {
        Vec3::new(
            self.x.as_array_ref()[l],
            self.y.as_array_ref()[l],
            self.z.as_array_ref()[l],
        )
    }

    #[inline(always)]
    fn set_lane(&mut self, l: usize, v: Vec3) {
        self.x.as_array_mut()[l] = v.x;
        self.y.as_array_mut()[l] = v.y;
        self.z.as_array_mut()[l] = v.z;
    }

    /// `f` at each of the 8 points.
    #[inline(always)]
    fn map_points(self, mut f: impl FnMut(Vec3) -> Vec3) -> Self {
        let mut out = self;
        for l in 0..8 {
            out.set_lane(l, f(self.lane(l)));
        }
        out
    }

    #[inline(always)]
    fn load(c: &[&mut [f32]; 3], i: usize, k: usize) -> Self {
        V8 {
            x: ld(c[0], i, k),
            y: ld(c[1], i, k),
            z: ld(c[2], i, k),
        }
    }

    #[inline(always)]
    fn store(self, c: &mut [&mut [f32]; 3], i: usize, k: usize) {
        st(self.x, c[0], i, k);
        st(self.y, c[1], i, k);
        st(self.z, c[2], i, k);
    }
}

/// Lanes `i..i + k` of a column (`k <= 8`; a short group repeats its last particle).
#[inline(always)]
fn ld(s: &[f32], i: usize, k: usize) -> f32x8 {
    if k == 8 {
        f32x8::new(s[i..i + 8].try_into().expect("8 lanes"))
    } else {
        let mut a = [s[i + k - 1]; 8];
        a[..k].copy_from_slice(&s[i..i + k]);
        f32x8::new(a)
    }
}

/// Writes the first `k` lanes to `s[i..i + k]` (a whole group as one fixed-size store, not a
/// `memcpy` call).
#[inline(always)]
fn st(v: f32x8, s: &mut [f32], i: usize, k: usize) {
    if k == 8 {
        let dst: &mut [f32; 8] = (&mut s[i..i + 8]).try_into().expect("8 lanes");
        *dst = v.to_array();
    } else {
        s[i..i + k].copy_from_slice(&v.as_array_ref()[..k]);
    }
}

/// Runs `$body` for each group of 8 of `0..$len` with `$i` its start and `$k` its lanes: the
/// whole groups with a constant 8 (so their loads and stores are fixed-size), then the short
/// last group. A macro, so that both copies of the body are inlined into the loop.
macro_rules! for_groups {
    ($len:expr, |$i:ident, $k:ident| $body:block) => {{
        let len: usize = $len;
        let full = len / 8 * 8;
        let mut start = 0;
        while start < full {
            let ($i, $k) = (start, 8usize);
            $body
            start += 8;
        }
        if full < len {
            let ($i, $k) = (full, len - full);
            $body
        }
    }};
}

/// `s + d` with the exact rounding error carried (Knuth's TwoSum), lane by lane: the engine's
/// compensated update.
#[inline(always)]
fn two_sum(s: f32x8, d: f32x8, carry: &mut f32x8) -> f32x8 {
    let y = d + *carry;
    let t = s + y;
    let bp = t - s;
    *carry = (s - (t - bp)) + (y - bp);
    t
}

// ---------------------------------------------------------------------------------------------
// Integrators, one kernel each.

/// One integrator's step of 8 particles from `(x0, v0)` under the start force `f`.
trait Integrate: Sync {
    /// Whether it carries rounding errors (compensated updates).
    const CARRIES: bool = false;
    fn step(&self, x0: V8, v0: V8, f: V8, m: f32x8, carry: &mut [V8; 2]) -> (V8, V8);
}

/// `x1 = x0 + dt v0`, `v1 = v0 + dt F/m`.
struct Forward {
    dt: f32x8,
}

impl Integrate for Forward {
    #[inline(always)]
    fn step(&self, x0: V8, v0: V8, f: V8, m: f32x8, _: &mut [V8; 2]) -> (V8, V8) {
        let a = f.div(m);
        (x0 + v0.scale(self.dt), v0 + a.scale(self.dt))
    }
}

/// `v1 = v0 + h F/m`, `x1 = x0 + dt v1` (`h = dt`, or the staggered kick).
struct Symplectic {
    h: f32x8,
    dt: f32x8,
}

impl Integrate for Symplectic {
    #[inline(always)]
    fn step(&self, x0: V8, v0: V8, f: V8, m: f32x8, _: &mut [V8; 2]) -> (V8, V8) {
        let v1 = v0 + f.div(m).scale(self.h);
        (x0 + v1.scale(self.dt), v1)
    }
}

/// Symplectic Euler with both updates compensated.
struct Compensated {
    dt: f32x8,
}

impl Integrate for Compensated {
    const CARRIES: bool = true;
    #[inline(always)]
    fn step(&self, x0: V8, v0: V8, f: V8, m: f32x8, carry: &mut [V8; 2]) -> (V8, V8) {
        let dv = f.div(m).scale(self.dt);
        let [cx, cv] = carry;
        let v1 = V8 {
            x: two_sum(v0.x, dv.x, &mut cv.x),
            y: two_sum(v0.y, dv.y, &mut cv.y),
            z: two_sum(v0.z, dv.z, &mut cv.z),
        };
        let dx = v1.scale(self.dt);
        let x1 = V8 {
            x: two_sum(x0.x, dx.x, &mut cx.x),
            y: two_sum(x0.y, dx.y, &mut cx.y),
            z: two_sum(x0.z, dx.z, &mut cx.z),
        };
        (x1, v1)
    }
}

/// A solving method in closed form for `F = m g + D_w - D v`, its zero terms left out at
/// compile time: `PXV` (`px_v = 1`), `A0X` (`px_a != 0`), `A0V` (`pv_a != 0`), `CX`
/// (`cx != 0`), `DRIFT` (finish `x1 = x0 + dt v1`).
struct Solve<const PXV: bool, const A0X: bool, const A0V: bool, const CX: bool, const DRIFT: bool> {
    dt: f32x8,
    /// `px_a dt^2`.
    kxa: f32x8,
    /// `pv_a dt`.
    kva: f32x8,
    /// `cx dt^2`.
    cx: f32x8,
    /// `cv tv`.
    cv: f32x8,
    /// `D`.
    d: f32x8,
    /// `cv tv D`.
    cvd: f32x8,
}

impl<const PXV: bool, const A0X: bool, const A0V: bool, const CX: bool, const DRIFT: bool> Integrate
    for Solve<PXV, A0X, A0V, CX, DRIFT>
{
    #[inline(always)]
    fn step(&self, x0: V8, v0: V8, f: V8, m: f32x8, _: &mut [V8; 2]) -> (V8, V8) {
        let a0 = f.div(m);
        let xp = if PXV { x0 + v0.scale(self.dt) } else { x0 };
        let xp = if A0X { xp + a0.scale(self.kxa) } else { xp };
        let vp = if A0V { v0 + a0.scale(self.kva) } else { v0 };
        // One Newton step from the start state, exact for linear forces:
        // (m + cv tv D) a = F0 - D (vp - v0).
        let rhs = if A0V { f - (vp - v0).scale(self.d) } else { f };
        let a = rhs.div(m + self.cvd);
        let x1 = if CX { xp + a.scale(self.cx) } else { xp };
        let v1 = vp + a.scale(self.cv);
        if DRIFT {
            (x0 + v1.scale(self.dt), v1)
        } else {
            (x1, v1)
        }
    }
}

/// Calls `$body` with `$i` bound to the scene's integrator kernel (chosen once per step).
macro_rules! with_integrator {
    ($method:expr, $dt:expr, $h:expr, $drag:expr, |$i:ident| $body:expr) => {{
        let dt = f32x8::splat($dt);
        match $method {
            Method::Forward => {
                let $i = Forward { dt };
                $body
            }
            Method::Symplectic => {
                let $i = Symplectic { h: dt, dt };
                $body
            }
            Method::Staggered => {
                let $i = Symplectic {
                    h: f32x8::splat($h),
                    dt,
                };
                $body
            }
            Method::Compensated => {
                let $i = Compensated { dt };
                $body
            }
            Method::Solve(s) => {
                let tv = if s.staggered { $h } else { $dt };
                let cv = s.cv * tv;
                macro_rules! solve {
                    ($pxv:literal, $a0x:literal, $a0v:literal, $cx:literal, $drift:literal) => {{
                        let $i = Solve::<$pxv, $a0x, $a0v, $cx, $drift> {
                            dt,
                            kxa: f32x8::splat(s.px_a * $dt * $dt),
                            kva: f32x8::splat(s.pv_a * $dt),
                            cx: f32x8::splat(s.cx * $dt * $dt),
                            cv: f32x8::splat(cv),
                            d: f32x8::splat($drag),
                            cvd: f32x8::splat(cv * $drag),
                        };
                        $body
                    }};
                }
                match (s.px_v, s.px_a != 0.0, s.pv_a != 0.0, s.cx != 0.0, s.drift) {
                    // Central differencing.
                    (true, true, true, false, false) => solve!(true, true, true, false, false),
                    // Trapezoidal, Newmark.
                    (true, true, true, true, false) => solve!(true, true, true, true, false),
                    // Backward Euler, the implicit compromise.
                    (true, false, false, true, false) => solve!(true, false, false, true, false),
                    // Implicit velocity, staggered or not.
                    (false, false, false, false, true) => solve!(false, false, false, false, true),
                    // Any other Newmark: every term (a zero one adds nothing).
                    (_, _, _, _, false) => solve!(true, true, true, true, false),
                    (_, _, _, _, true) => solve!(true, true, true, true, true),
                }
            }
        }
    }};
}

// ---------------------------------------------------------------------------------------------
// Collision and lifecycle, shared by both floors.

/// The engine's collision response on the ground (`collision_response`): restitution `eps`
/// (0 below the bounce threshold), dry friction with static and kinetic coefficients, wet
/// friction.
#[inline]
fn respond(g: &Ground, v: Vec3) -> Vec3 {
    let n = g.n;
    let vn = v.dot(n);
    if vn >= 0.0 {
        return v;
    }
    let eps = if -vn < g.threshold {
        0.0
    } else {
        g.restitution
    };
    let vt = v - vn * n;
    let dvn = (1.0 + eps) * -vn;
    let speed = vt.length();
    let mut vt = if speed <= g.mu_s * dvn.abs() {
        Vec3::ZERO
    } else {
        let cut = g.mu_k * dvn.abs();
        if speed <= cut {
            Vec3::ZERO
        } else {
            (1.0 - cut / speed) * vt
        }
    };
    if g.wet > 0.0 {
        vt *= (-g.wet * dvn.abs()).exp();
    }
    vt - eps * vn * n
}

/// Implementation 1 on the ground for one particle that ended its step at `x` inside:
/// respond on the stored velocity (the step's average), replay `x = x0 + dt v'`, push what is
/// still inside onto the plane. Non-finite state is left for the lifecycle check.
#[inline]
fn collide_one(g: &Ground, dt: f32, x0: Vec3, x: &mut Vec3, v: &mut Vec3) {
    if !(x.is_finite() && x0.is_finite() && v.is_finite()) {
        return;
    }
    *v = respond(g, *v);
    *x = x0 + dt * *v;
    let phi = g.n.dot(*x) - g.offset;
    if phi < 0.0 {
        *x -= phi * g.n;
    }
}

/// The collide test of 8 particles, and the response of those inside.
#[inline(always)]
fn collide8(g: &Ground, dt: f32, x0: V8, x: &mut V8, v: &mut V8) {
    let inside = (x.dot(g.n) - f32x8::splat(g.offset)).cmp_lt(f32x8::ZERO);
    let mut bits = inside.move_mask();
    while bits != 0 {
        let l = bits.trailing_zeros() as usize;
        bits &= bits - 1;
        let (mut xl, mut vl) = (x.lane(l), v.lane(l));
        collide_one(g, dt, x0.lane(l), &mut xl, &mut vl);
        x.set_lane(l, xl);
        v.set_lane(l, vl);
    }
}

/// The lifecycle of `k` particles of a group: `valid` (all-ones lanes) from the finite-state
/// check, `age += dt`, then alive while `age + slack < lifetime`; returns how many are, and
/// pushes the others' indices (`offset + i + lane`) to `dead`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn live8(
    valid: f32x8,
    dt: f64,
    age: &mut [f64],
    life: &[f32],
    i: usize,
    k: usize,
    offset: usize,
    dead: &mut Vec<u32>,
) -> usize {
    let mut keep = 0u32;
    if k == 8 {
        let a: &mut [f64; 8] = (&mut age[i..i + 8]).try_into().expect("8 lanes");
        let l: &[f32; 8] = life[i..i + 8].try_into().expect("8 lanes");
        for j in 0..8 {
            a[j] += dt;
            keep |= u32::from(a[j] + LIFE_SLACK < f64::from(l[j])) << j;
        }
    } else {
        for j in 0..k {
            age[i + j] += dt;
            keep |= u32::from(age[i + j] + LIFE_SLACK < f64::from(life[i + j])) << j;
        }
    }
    let alive = keep & valid.move_mask() as u32;
    let all = (1u32 << k) - 1;
    if alive != all {
        for j in 0..k {
            if alive & (1 << j) == 0 {
                dead.push((offset + i + j) as u32);
            }
        }
    }
    alive.count_ones() as usize
}

/// The finite-state check: position, velocity and force finite, mass finite and > 0,
/// lifetime > 0. `a - a` is exactly 0 for a finite `a` and NaN otherwise, so one sum of them
/// and one comparison check every coordinate.
#[inline(always)]
fn valid8(x: V8, v: V8, f: V8, m: f32x8, life: f32x8) -> f32x8 {
    // `a - a` on purpose: 0 for a finite `a`, NaN for a NaN or an infinity.
    #[allow(clippy::eq_op)]
    let z = |a: f32x8| a - a;
    let sum = ((z(x.x) + z(x.y)) + (z(x.z) + z(v.x)))
        + ((z(v.y) + z(v.z)) + (z(f.x) + z(f.y)))
        + (z(f.z) + z(m));
    sum.cmp_eq(f32x8::ZERO) & m.cmp_gt(f32x8::ZERO) & life.cmp_gt(f32x8::ZERO)
}

/// `m g + (D_w - D v)`: the accumulated gravity and drag, in the engine's order.
#[inline(always)]
fn linear_force(sc: &Scene, v: V8, m: f32x8) -> V8 {
    let g = sc.gravity;
    let (dw, d) = (sc.drag_wind, f32x8::splat(sc.drag));
    V8 {
        x: m * f32x8::splat(g.x) + (f32x8::splat(dw.x) - d * v.x),
        y: m * f32x8::splat(g.y) + (f32x8::splat(dw.y) - d * v.y),
        z: m * f32x8::splat(g.z) + (f32x8::splat(dw.z) - d * v.z),
    }
}

/// `F + (-D_f) (v - u(x))`: the wind's force added, in the engine's order.
#[inline(always)]
fn add_wind<W: WindField>(wind: &W, ndrag: f32, x: V8, v: V8, f: V8) -> V8 {
    let u = wind.velocity8(x);
    f + (v - u).scale(f32x8::splat(ndrag))
}

// ---------------------------------------------------------------------------------------------
// Columns and their chunks.

/// The floor's arrays.
#[derive(Clone, Debug, Default)]
struct Columns {
    x: [Vec<f32>; 3],
    q: [Vec<f32>; 3],
    v: [Vec<f32>; 3],
    /// Force (staged floor only).
    f: [Vec<f32>; 3],
    /// Rounding carries of position, then of velocity (compensated scene only).
    carry: [[Vec<f32>; 3]; 2],
    m: Vec<f32>,
    life: Vec<f32>,
    age: Vec<f64>,
    /// Stable ids (the steady scene only, for its cross-check; never read in a step).
    id: Vec<u64>,
}

/// Mutable views of (a chunk of) the columns.
struct View<'a> {
    x: [&'a mut [f32]; 3],
    q: [&'a mut [f32]; 3],
    v: [&'a mut [f32]; 3],
    f: [&'a mut [f32]; 3],
    carry: [[&'a mut [f32]; 3]; 2],
    m: &'a [f32],
    life: &'a [f32],
    age: &'a mut [f64],
}

/// Splits a column at `mid` (an unused, empty column stays empty on both sides).
fn cut<T>(s: &mut [T], mid: usize) -> (&mut [T], &mut [T]) {
    if s.is_empty() {
        (Default::default(), Default::default())
    } else {
        s.split_at_mut(mid)
    }
}

fn cut_n<const N: usize>(s: [&mut [f32]; N], mid: usize) -> ([&mut [f32]; N], [&mut [f32]; N]) {
    let mut lo: [&mut [f32]; N] = std::array::from_fn(|_| Default::default());
    let mut hi: [&mut [f32]; N] = std::array::from_fn(|_| Default::default());
    for (j, s) in s.into_iter().enumerate() {
        (lo[j], hi[j]) = cut(s, mid);
    }
    (lo, hi)
}

impl Columns {
    fn view(&mut self) -> View<'_> {
        fn arr(c: &mut [Vec<f32>; 3]) -> [&mut [f32]; 3] {
            let [a, b, c] = c;
            [a.as_mut_slice(), b.as_mut_slice(), c.as_mut_slice()]
        }
        let [cx, cv] = &mut self.carry;
        View {
            x: arr(&mut self.x),
            q: arr(&mut self.q),
            v: arr(&mut self.v),
            f: arr(&mut self.f),
            carry: [arr(cx), arr(cv)],
            m: &self.m,
            life: &self.life,
            age: &mut self.age,
        }
    }

    fn swap_remove(&mut self, i: usize) {
        let cols = self
            .x
            .iter_mut()
            .chain(&mut self.q)
            .chain(&mut self.v)
            .chain(&mut self.f)
            .chain(self.carry.iter_mut().flatten())
            .chain([&mut self.m, &mut self.life]);
        for c in cols {
            if !c.is_empty() {
                c.swap_remove(i);
            }
        }
        self.age.swap_remove(i);
        self.id.swap_remove(i);
    }
}

impl<'a> View<'a> {
    fn len(&self) -> usize {
        self.m.len()
    }

    fn split_at(self, mid: usize) -> (Self, Self) {
        let (x0, x1) = cut_n(self.x, mid);
        let (q0, q1) = cut_n(self.q, mid);
        let (v0, v1) = cut_n(self.v, mid);
        let (f0, f1) = cut_n(self.f, mid);
        let [cx, cv] = self.carry;
        let ((cx0, cx1), (cv0, cv1)) = (cut_n(cx, mid), cut_n(cv, mid));
        let (c0, c1) = ([cx0, cv0], [cx1, cv1]);
        let (m0, m1) = self.m.split_at(mid);
        let (l0, l1) = self.life.split_at(mid);
        let (a0, a1) = self.age.split_at_mut(mid);
        (
            View {
                x: x0,
                q: q0,
                v: v0,
                f: f0,
                carry: c0,
                m: m0,
                life: l0,
                age: a0,
            },
            View {
                x: x1,
                q: q1,
                v: v1,
                f: f1,
                carry: c1,
                m: m1,
                life: l1,
                age: a1,
            },
        )
    }
}

/// Runs `f(offset, chunk)` over one contiguous chunk per thread (a multiple of 8 long, at
/// least [`MIN_PARTICLES_PER_TASK`]), or over everything on this thread.
fn run_chunks<'a, R: Send + 'static>(
    view: View<'a>,
    threads: usize,
    f: &(impl Fn(usize, View<'a>) -> R + Sync),
) -> Vec<R> {
    let len = view.len();
    let pieces = threads.min(len / MIN_PARTICLES_PER_TASK).max(1);
    if pieces <= 1 {
        return vec![f(0, view)];
    }
    let chunk = len.div_ceil(pieces).next_multiple_of(8);
    ComputeTaskPool::get().scope(|s| {
        let (mut rest, mut offset) = (view, 0);
        while rest.len() > chunk {
            let (head, tail) = rest.split_at(chunk);
            s.spawn(async move { f(offset, head) });
            offset += chunk;
            rest = tail;
        }
        s.spawn(async move { f(offset, rest) });
    })
}

// ---------------------------------------------------------------------------------------------
// The floor.

/// One floor of one scene: its arrays and its hoisted numbers. [`Floor::step`] advances it by
/// one step.
#[derive(Clone, Debug)]
pub struct Floor {
    kind: FloorKind,
    scene: Scene,
    cols: Columns,
    /// The staggered methods' previous step length (s), shared by every particle.
    last: f32,
    alive: usize,
    births: Option<Births>,
    capacity: usize,
    next_id: u64,
}

/// A particle's starting state: position, velocity, mass, age, lifetime.
type Start = (Vec3, Vec3, f32, f64, f32);

/// One particle of a floor, for cross-checks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FloorParticle {
    /// Stable id: the index in [`initial_particles`] (or [`steady::particles`]), then birth
    /// order.
    pub id: u64,
    /// Position (m).
    pub position: Vec3,
    /// Position at the start of the last step (m).
    pub previous: Vec3,
    /// Velocity (m/s).
    pub velocity: Vec3,
    /// Mass (kg).
    pub mass: f32,
    /// Age (s).
    pub age: f64,
}

impl Floor {
    /// The floor of `scenario` with `n` particles, as [`crate::build_simulation`] builds them.
    ///
    /// # Panics
    /// If the scene uses something the floors do not implement.
    #[must_use]
    pub fn new(scenario: Scenario, n: usize, kind: FloorKind) -> Self {
        let settings = scenario.settings(n);
        let scene = Scene::read(&settings);
        let (states, births): (Vec<Start>, _) = if scenario == Scenario::FountainSteady {
            let p = steady::particles(n, 1);
            let states = p
                .into_iter()
                .map(|p| (p.position, p.velocity, p.mass, p.age, p.lifetime))
                .collect();
            (states, Some(Births::new(&settings)))
        } else {
            assert!(
                settings.emitters.is_empty(),
                "the floors emit in the steady scene only"
            );
            let states = initial_particles(n, 1)
                .into_iter()
                .map(|(x, v, m)| (x, v, m, 0.0, BENCH_LIFETIME))
                .collect();
            (states, None)
        };
        let capacity = settings.capacity as usize;
        let room = if births.is_some() { capacity } else { n };
        let column = |f: &dyn Fn(&Start) -> f32| {
            let mut c = Vec::with_capacity(room);
            c.extend(states.iter().map(f));
            c
        };
        let axis = |a: usize| -> [Vec<f32>; 2] { [column(&|s| s.0[a]), column(&|s| s.1[a])] };
        let ([px, vx], [py, vy], [pz, vz]) = (axis(0), axis(1), axis(2));
        let zeros = || {
            let mut c = Vec::with_capacity(room);
            c.resize(n, 0.0f32);
            c
        };
        let mut age = Vec::with_capacity(room);
        age.extend(states.iter().map(|s| s.3));
        let mut id = Vec::with_capacity(room);
        id.extend(0..n as u64);
        let cols = Columns {
            q: [px.clone(), py.clone(), pz.clone()],
            x: [px, py, pz],
            v: [vx, vy, vz],
            f: match kind {
                FloorKind::Staged => [zeros(), zeros(), zeros()],
                FloorKind::Fused => Default::default(),
            },
            carry: if scene.method == Method::Compensated {
                [[zeros(), zeros(), zeros()], [zeros(), zeros(), zeros()]]
            } else {
                Default::default()
            },
            m: column(&|s| s.2),
            life: column(&|s| s.4),
            age,
            id,
        };
        Self {
            kind,
            scene,
            cols,
            last: 0.0,
            alive: n,
            births,
            capacity,
            next_id: n as u64,
        }
    }

    /// Which floor this is.
    #[must_use]
    pub fn kind(&self) -> FloorKind {
        self.kind
    }

    /// Particles the last step's lifecycle check found valid and unexpired (all of them
    /// before the first step).
    #[must_use]
    pub fn alive(&self) -> usize {
        self.alive
    }

    /// Particles in the arrays.
    #[must_use]
    pub fn len(&self) -> usize {
        self.cols.m.len()
    }

    /// Whether the arrays are empty.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.cols.m.is_empty()
    }

    /// Particle `i` of the arrays (in array order: the steady scene's removals reorder them).
    #[must_use]
    pub fn particle(&self, i: usize) -> FloorParticle {
        let c = &self.cols;
        let v3 = |a: &[Vec<f32>; 3]| Vec3::new(a[0][i], a[1][i], a[2][i]);
        FloorParticle {
            id: c.id[i],
            position: v3(&c.x),
            previous: v3(&c.q),
            velocity: v3(&c.v),
            mass: c.m[i],
            age: c.age[i],
        }
    }

    /// Every particle, sorted by id.
    #[must_use]
    pub fn particles_by_id(&self) -> Vec<FloorParticle> {
        let mut out: Vec<FloorParticle> = (0..self.len()).map(|i| self.particle(i)).collect();
        out.sort_by_key(|p| p.id);
        out
    }

    /// One step, split over the compute pool when `parallel`.
    pub fn step(&mut self, parallel: bool) {
        let threads = if parallel {
            ComputeTaskPool::get().thread_num().max(1)
        } else {
            1
        };
        self.emit();
        let dt = self.scene.dt;
        // The staggered kick: (dt_prev + dt) / 2, dt / 2 on the first step.
        let h = if self.last > 0.0 {
            0.5 * (self.last + dt)
        } else {
            0.5 * dt
        };
        let dead = match self.kind {
            FloorKind::Staged => self.step_staged(threads, h),
            FloorKind::Fused => self.step_fused(threads, h),
        };
        if self.scene.method.staggered() {
            self.last = dt;
        }
        if self.births.is_some() {
            // Deaths: swap-remove, from the highest index down (each swap brings in a
            // particle already kept).
            for &i in dead.iter().rev() {
                self.cols.swap_remove(i as usize);
            }
        }
    }

    /// Births due this step, appended (the steady scene).
    fn emit(&mut self) {
        let Some(births) = &mut self.births else {
            return;
        };
        let due = births.due(self.scene.dt64);
        let room = self.capacity.saturating_sub(self.cols.m.len());
        let c = &mut self.cols;
        for _ in 0..due.min(room) {
            let (x, v, m, life) = births.sample();
            for a in 0..3 {
                c.x[a].push(x[a]);
                c.q[a].push(x[a]);
                c.v[a].push(v[a]);
                if !c.f[a].is_empty() {
                    c.f[a].push(0.0);
                }
            }
            c.m.push(m);
            c.life.push(life);
            c.age.push(0.0);
            c.id.push(self.next_id);
            self.next_id += 1;
        }
    }

    /// The staged floor: six passes. Returns the dead particles' indices, ascending.
    fn step_staged(&mut self, threads: usize, h: f32) -> Vec<u32> {
        let Self { scene, cols, .. } = self;
        let sc = &*scene;
        let (dt, dt64) = (sc.dt, sc.dt64);
        // Clear forces.
        run_chunks(cols.view(), threads, &|_, c: View<'_>| {
            for f in c.f {
                f.fill(0.0);
            }
        });
        // Accumulate forces: F += m g + (D_w - D v).
        run_chunks(cols.view(), threads, &|_, mut c: View<'_>| {
            for_groups!(c.len(), |i, k| {
                let v = V8::load(&c.v, i, k);
                let m = ld(c.m, i, k);
                let f = V8::load(&c.f, i, k) + linear_force(sc, v, m);
                f.store(&mut c.f, i, k);
            });
        });
        // Advect: F += -D_f (v - u(x)).
        let ndrag = sc.wind.as_ref().map_or(0.0, |w| w.1);
        with_wind!(sc.wind.as_ref().map(|w| &w.0), |wind| {
            if present(&wind) {
                run_chunks(cols.view(), threads, &|_, c: View<'_>| {
                    advect_pass(&wind, ndrag, c);
                });
            }
        });
        // Integrate: previous position, then the method's update.
        with_integrator!(sc.method, dt, h, sc.drag, |integ| {
            run_chunks(cols.view(), threads, &|_, c: View<'_>| {
                integrate_pass(&integ, c);
            })
        });
        // Collide with the ground.
        if let Some(g) = &sc.ground {
            run_chunks(cols.view(), threads, &|_, mut c: View<'_>| {
                for_groups!(c.len(), |i, k| {
                    let mut x = V8::load(&c.x, i, k);
                    let inside = (x.dot(g.n) - f32x8::splat(g.offset)).cmp_lt(f32x8::ZERO);
                    if inside.any() {
                        let x0 = V8::load(&c.q, i, k);
                        let mut v = V8::load(&c.v, i, k);
                        collide8(g, dt, x0, &mut x, &mut v);
                        x.store(&mut c.x, i, k);
                        v.store(&mut c.v, i, k);
                    }
                });
            });
        }
        // Lifecycle.
        let found = run_chunks(cols.view(), threads, &|offset, c: View<'_>| {
            let mut dead = Vec::new();
            let mut alive = 0;
            for_groups!(c.len(), |i, k| {
                let valid = valid8(
                    V8::load(&c.x, i, k),
                    V8::load(&c.v, i, k),
                    V8::load(&c.f, i, k),
                    ld(c.m, i, k),
                    ld(c.life, i, k),
                );
                alive += live8(valid, dt64, c.age, c.life, i, k, offset, &mut dead);
            });
            (alive, dead)
        });
        self.collect(found)
    }

    /// The fused floor: one pass, its loop specialised to the scene's integrator, wind kind and
    /// ground. Returns the dead particles' indices, ascending.
    fn step_fused(&mut self, threads: usize, h: f32) -> Vec<u32> {
        let Self { scene, cols, .. } = self;
        let sc = &*scene;
        let ndrag = sc.wind.as_ref().map_or(0.0, |w| w.1);
        let found = if sc.wind.is_none() && sc.ground.is_none() {
            with_integrator!(sc.method, sc.dt, h, sc.drag, |integ| {
                run_chunks(cols.view(), threads, &|offset, c: View<'_>| {
                    fused_pass::<_, _, false>(sc, &integ, &NoWind, ndrag, offset, c)
                })
            })
        } else {
            // Scenes with a wind or a ground are stepped by symplectic Euler (checked when
            // the scene is read).
            let dt = f32x8::splat(sc.dt);
            let integ = Symplectic { h: dt, dt };
            with_wind!(sc.wind.as_ref().map(|w| &w.0), |wind| {
                if sc.ground.is_some() {
                    run_chunks(cols.view(), threads, &|offset, c: View<'_>| {
                        fused_pass::<_, _, true>(sc, &integ, &wind, ndrag, offset, c)
                    })
                } else {
                    run_chunks(cols.view(), threads, &|offset, c: View<'_>| {
                        fused_pass::<_, _, false>(sc, &integ, &wind, ndrag, offset, c)
                    })
                }
            })
        };
        self.collect(found)
    }

    fn collect(&mut self, found: Vec<(usize, Vec<u32>)>) -> Vec<u32> {
        self.alive = found.iter().map(|r| r.0).sum();
        found.into_iter().flat_map(|r| r.1).collect()
    }
}

/// The staged floor's advect pass: `F += -D_f (v - u(x))`.
#[inline(always)]
fn advect_pass<W: WindField>(wind: &W, ndrag: f32, mut c: View<'_>) {
    for_groups!(c.len(), |i, k| {
        let x = V8::load(&c.x, i, k);
        let v = V8::load(&c.v, i, k);
        let f = add_wind(wind, ndrag, x, v, V8::load(&c.f, i, k));
        f.store(&mut c.f, i, k);
    });
}

/// The staged floor's integrate pass: `q = x`, then the method's update from `(x, v)` under
/// `F`.
#[inline(always)]
fn integrate_pass<I: Integrate>(integ: &I, mut c: View<'_>) {
    let mut carry = [V8::splat(Vec3::ZERO); 2];
    for_groups!(c.len(), |i, k| {
        let x0 = V8::load(&c.x, i, k);
        let v0 = V8::load(&c.v, i, k);
        let f = V8::load(&c.f, i, k);
        let m = ld(c.m, i, k);
        if I::CARRIES {
            carry = [V8::load(&c.carry[0], i, k), V8::load(&c.carry[1], i, k)];
        }
        let (x1, v1) = integ.step(x0, v0, f, m, &mut carry);
        x0.store(&mut c.q, i, k);
        x1.store(&mut c.x, i, k);
        v1.store(&mut c.v, i, k);
        if I::CARRIES {
            let [cx, cv] = &mut c.carry;
            carry[0].store(cx, i, k);
            carry[1].store(cv, i, k);
        }
    });
}

/// The fused floor's pass over one chunk: every stage of a group of 8 before the next group.
/// `GROUND`: the scene has its ground plane.
#[inline(always)]
fn fused_pass<I: Integrate, W: WindField, const GROUND: bool>(
    sc: &Scene,
    integ: &I,
    wind: &W,
    ndrag: f32,
    offset: usize,
    mut c: View<'_>,
) -> (usize, Vec<u32>) {
    let mut dead = Vec::new();
    let mut alive = 0;
    let mut carry = [V8::splat(Vec3::ZERO); 2];
    let ground = sc.ground.unwrap_or(Ground::NONE);
    for_groups!(c.len(), |i, k| {
        let x0 = V8::load(&c.x, i, k);
        let v0 = V8::load(&c.v, i, k);
        let m = ld(c.m, i, k);
        // Clear and accumulate forces, advect.
        let mut f = linear_force(sc, v0, m);
        if W::PRESENT {
            f = add_wind(wind, ndrag, x0, v0, f);
        }
        // Integrate.
        if I::CARRIES {
            carry = [V8::load(&c.carry[0], i, k), V8::load(&c.carry[1], i, k)];
        }
        let (mut x1, mut v1) = integ.step(x0, v0, f, m, &mut carry);
        if I::CARRIES {
            let [cx, cv] = &mut c.carry;
            carry[0].store(cx, i, k);
            carry[1].store(cv, i, k);
        }
        // Collide.
        if GROUND {
            collide8(&ground, sc.dt, x0, &mut x1, &mut v1);
        }
        x0.store(&mut c.q, i, k);
        x1.store(&mut c.x, i, k);
        v1.store(&mut c.v, i, k);
        // Lifecycle.
        let valid = valid8(x1, v1, f, m, ld(c.life, i, k));
        alive += live8(valid, sc.dt64, c.age, c.life, i, k, offset, &mut dead);
    });
    (alive, dead)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v8(v: f32) -> V8 {
        V8::splat(Vec3::splat(v))
    }

    /// The finite-state check rejects a NaN or an infinity in any coordinate, a mass that is
    /// not > 0 or not finite, a lifetime that is not > 0, lane by lane; `live8` counts the
    /// others and lists the rejected and the expired.
    #[test]
    fn lifecycle_check_rejects_bad_state_and_expired_particles() {
        let one = f32x8::splat(1.0);
        let ok = valid8(v8(1.0), v8(-2.0), v8(3.0), one, one);
        assert_eq!(ok.move_mask(), 0xFF);
        let bad = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY];
        for b in bad {
            for slot in 0..9 {
                let mut vs = [v8(1.0), v8(1.0), v8(1.0)];
                let mut lanes = vs[slot / 3].lane(0).to_array();
                lanes[slot % 3] = b;
                vs[slot / 3].set_lane(5, Vec3::from_array(lanes));
                let m = valid8(vs[0], vs[1], vs[2], one, one).move_mask();
                assert_eq!(m, 0xFF & !(1 << 5), "{b} in slot {slot}");
            }
            let mut m = one;
            m.as_array_mut()[2] = b;
            assert_eq!(valid8(v8(1.0), v8(1.0), v8(1.0), m, one).move_mask(), 0xFB);
        }
        let mut m = one;
        m.as_array_mut()[0] = 0.0;
        m.as_array_mut()[1] = -1.0;
        let mut life = one;
        life.as_array_mut()[7] = 0.0;
        let mask = valid8(v8(1.0), v8(1.0), v8(1.0), m, life);
        assert_eq!(mask.move_mask(), 0x7C);
        // Ages 0.5 s before a step of 0.25 s: lane 3 has a lifetime of 0.75 s and expires.
        let mut age = [0.5f64; 11];
        let mut lifes = [10.0f32; 11];
        lifes[3 + 2] = 0.75;
        let mut dead = Vec::new();
        let alive = live8(mask, 0.25, &mut age, &lifes, 2, 8, 100, &mut dead);
        assert_eq!(alive, 4);
        assert_eq!(dead, vec![102, 103, 105, 109]);
        assert_eq!(age[2..10], [0.75; 8]);
        assert_eq!((age[0], age[10]), (0.5, 0.5));
    }
}
