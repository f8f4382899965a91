//! The steady fountain ([`Scenario::FountainSteady`], `fountain_steady`): `n` particles alive
//! at every step, births equal to deaths, so the cost of a birth and a death is part of every
//! step.
//!
//! The scene is [`Scenario::FountainCurlBaked`] (gravity, drag, constant + curl-noise wind
//! baked on a 64-cell grid, symplectic Euler, the ground) with the fountain's own emitter
//! (`mote_preset::fountain()`'s cone at the origin, its speeds and masses) without its burst,
//! lifetimes drawn uniformly from [`LIFETIME`] (2 to 3 s) and the rate set so that
//! `rate * mean lifetime = n` ([`rate`]). It starts with `n` particles (the other scenes'
//! [`initial_particles`], spawned with [`ParticleBundle`] and their `age` and `lifetime`
//! set) already in the renewal process's steady state ([`particles`]), so the count is steady
//! from the first step: deaths per step are then `n dt / mean lifetime`, the births per step
//! ([`births_per_step`]), on average.
//!
//! Its `spawn_ns_per_particle` ([`crate::BenchRecord::spawn_ns_per_particle`]) is a
//! *difference measurement*: the ns per step of this scene minus that of its twin
//! ([`simulation`] with `births = false`: the same particles with no emitter and infinite
//! lifetimes, so nobody is born or dies), measured interleaved in the same rounds, divided by
//! the births per step. It is the cost of one birth plus one death (the emit stage's sampling
//! and spawn, the lifecycle stage's despawn, the census), noise included: the two timings are
//! of similar size and the difference carries the noise of both (it can come out negative on
//! a noisy machine with few rounds).
//!
//! The floors of this scene ([`crate::floors`]) are those of `fountain_curl_baked` plus a
//! hand-written birth ([`Births`]: the same cone, speed, mass and lifetime draws, appended to
//! the arrays at the start of the step) and death (swap-remove of the expired particles at
//! the end of the step).

use glam::Vec3;
use mote_engine::emit::ParticleIdAllocator;
use mote_engine::{Age, EffectSettings, Lifetime, ParticleBundle, Shape, Simulation, Span};
use rand::{RngExt, SeedableRng};

use crate::{Scenario, initial_particles};

/// Lifetime range of the steady fountain's particles (s): uniform in `[2, 3]`.
pub const LIFETIME: (f32, f32) = (2.0, 3.0);

/// Mean of [`LIFETIME`] (s).
#[must_use]
pub fn mean_lifetime() -> f64 {
    0.5 * (f64::from(LIFETIME.0) + f64::from(LIFETIME.1))
}

/// The emitter's rate for `n` alive (particles/s): `n / mean lifetime`.
#[must_use]
pub fn rate(n: usize) -> f64 {
    n as f64 / mean_lifetime()
}

/// The effect's capacity for `n` alive: `n` plus a quarter, so that the count's fluctuation
/// (deaths per step vary, births do not) never meets it.
#[must_use]
pub fn capacity(n: usize) -> u32 {
    u32::try_from(n + n / 4 + 64).unwrap_or(u32::MAX)
}

/// Births per step at `n` alive: `rate dt` (6 667 at 1M, dt = 1/60 s).
#[must_use]
pub fn births_per_step(n: usize) -> f64 {
    rate(n) * Scenario::FountainSteady.settings(n).dt
}

/// The scene's settings: [`Scenario::FountainCurlBaked`]'s with the fountain's emitter (no
/// burst, lifetimes [`LIFETIME`], rate [`rate`]) and capacity [`capacity`].
#[must_use]
pub fn settings(n: usize) -> EffectSettings {
    let mut s = Scenario::FountainCurlBaked.settings(n);
    let mut emitter = mote_preset::fountain()
        .emitters
        .into_iter()
        .next()
        .expect("the fountain preset has an emitter");
    emitter.bursts.clear();
    emitter.lifetime = Span(LIFETIME.0, LIFETIME.1);
    emitter.rate = rate(n);
    s.emitters = vec![emitter];
    s.capacity = capacity(n);
    s
}

/// One pre-populated particle of the steady scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SteadyParticle {
    /// Position (m).
    pub position: Vec3,
    /// Velocity (m/s).
    pub velocity: Vec3,
    /// Mass (kg).
    pub mass: f32,
    /// Age (s), in `[0, lifetime)`.
    pub age: f64,
    /// Lifetime (s), in [`LIFETIME`].
    pub lifetime: f32,
}

/// `n` particles in the steady state of births at a constant rate with lifetimes uniform in
/// `[a, b]` = [`LIFETIME`]: positions, velocities and masses of [`initial_particles`] (`seed`),
/// and, from a second stream, lifetimes drawn from the *length-biased* law (density
/// proportional to `L` on `[a, b]`: `L = sqrt(a^2 + (b^2 - a^2) u)`), ages uniform in
/// `[0, L)`. A particle of lifetime `L` is alive a fraction `L / mean` of the time, so this is
/// the law of the lifetimes of the particles alive at any instant; with it the expected deaths
/// per step are `n dt E[1/L] = n dt / mean`, the births per step, from the first step (with
/// plainly uniform lifetimes they would be `n dt ln(b/a) / (b - a)`, 1.4% more).
#[must_use]
pub fn particles(n: usize, seed: u64) -> Vec<SteadyParticle> {
    let mut rng = rand_pcg::Pcg32::seed_from_u64(seed ^ 0x5EAD_F00D);
    let (a, b) = (f64::from(LIFETIME.0), f64::from(LIFETIME.1));
    initial_particles(n, seed)
        .into_iter()
        .map(|(x, v, m)| {
            let u: f64 = rng.random();
            let lifetime = (a * a + (b * b - a * a) * u).sqrt() as f32;
            let age = f64::from(lifetime) * rng.random::<f64>();
            SteadyParticle {
                position: x,
                velocity: v,
                mass: m,
                age,
                lifetime,
            }
        })
        .collect()
}

/// The steady scene with `n` particles ([`particles`], seed 1), ids `0..n` from the world's
/// allocator (so births get the next ones). With `births = false`, its twin: no emitter and
/// every lifetime infinite, so nobody is born or dies (the baseline of the difference
/// measurement).
#[must_use]
pub fn simulation(n: usize, parallel: bool, births: bool) -> Simulation {
    let mut settings = settings(n);
    if !births {
        settings.emitters.clear();
    }
    let (mut sim, effect) = crate::simulation_with(settings, parallel);
    let bundles: Vec<ParticleBundle> = {
        let world = sim.world_mut();
        let mut ids = world.resource_mut::<ParticleIdAllocator>();
        particles(n, 1)
            .into_iter()
            .map(|p| {
                let lifetime = if births { p.lifetime } else { f32::INFINITY };
                ParticleBundle {
                    age: Age(p.age),
                    lifetime: Lifetime(lifetime),
                    ..ParticleBundle::new(
                        ids.allocate(),
                        effect,
                        p.position,
                        p.velocity,
                        p.mass,
                        lifetime,
                    )
                }
            })
            .collect()
    };
    sim.world_mut().spawn_batch(bundles);
    sim
}

/// The floors' hand-written emitter: the steady scene's emitter (a cone, speed, mass and
/// lifetime ranges) with its numbers hoisted and the rate accumulated as the engine does
/// (`floor(rate dt + carry)` particles per step). Its random stream is its own (PCG-32), so its
/// particles are drawn from the same distributions as the engine's, not the same values.
#[derive(Clone, Debug)]
pub struct Births {
    rate: f64,
    accumulator: f64,
    origin: Vec3,
    axis: Vec3,
    e1: Vec3,
    e2: Vec3,
    height: f32,
    tan_half_angle: f32,
    speed: (f32, f32),
    mass: (f32, f32),
    lifetime: (f32, f32),
    rng: rand_pcg::Pcg32,
}

/// A newborn particle: position (m), velocity (m/s), mass (kg), lifetime (s).
pub type Newborn = (Vec3, Vec3, f32, f32);

impl Births {
    /// The emitter of `settings` (its first, which must be a cone with no burst and unit
    /// cross-sections).
    ///
    /// # Panics
    /// If the settings have no such emitter.
    #[must_use]
    pub fn new(settings: &EffectSettings) -> Self {
        let e = settings
            .emitters
            .first()
            .expect("the steady scene has an emitter");
        assert!(
            e.bursts.is_empty() && e.cross_section.min() == 1.0 && e.cross_section.max() == 1.0,
            "the floor's emitter has no bursts and unit cross-sections"
        );
        let Shape::Cone { half_angle, height } = e.shape else {
            panic!("the floor's emitter is a cone");
        };
        let axis = e.direction.normalize_or(Vec3::Y);
        let (e1, e2) = axis.any_orthonormal_pair();
        let span = |s: Span| (s.min(), s.max());
        Self {
            rate: e.rate,
            accumulator: 0.0,
            origin: e.position,
            axis,
            e1,
            e2,
            height,
            tan_half_angle: half_angle.tan(),
            speed: span(e.speed),
            mass: span(e.mass),
            lifetime: span(e.lifetime),
            rng: rand_pcg::Pcg32::seed_from_u64(settings.seed ^ 0xB1_87A5),
        }
    }

    /// Particles due in a step of `dt` (s): the whole part of the accumulated `rate dt`.
    pub fn due(&mut self, dt: f64) -> usize {
        self.accumulator += self.rate * dt;
        let whole = (self.accumulator + mote_engine::emit::TIME_SLACK).floor();
        self.accumulator = (self.accumulator - whole).max(0.0);
        whole as usize
    }

    /// One newborn: uniform in the cone (axial distance `H cbrt(u1)`, radial
    /// `h tan(a) sqrt(u2)`, azimuth `2 pi u3`), leaving along the ray from the apex, speed,
    /// mass and lifetime uniform in their ranges.
    pub fn sample(&mut self) -> Newborn {
        let rng = &mut self.rng;
        let mut u = || rng.random::<f32>();
        let h = self.height * u().cbrt();
        let r = h * self.tan_half_angle * u().sqrt();
        let phi = std::f32::consts::TAU * u();
        let (sin, cos) = phi.sin_cos();
        let offset = h * self.axis + r * (cos * self.e1 + sin * self.e2);
        let dir = offset.try_normalize().unwrap_or(self.axis);
        let span = |(a, b): (f32, f32), u: f32| a + (b - a) * u;
        let speed = span(self.speed, u());
        let mass = span(self.mass, u());
        let lifetime = span(self.lifetime, u());
        (self.origin + offset, speed * dir, mass, lifetime)
    }
}
