//! Velocity-field benchmarks: the Advect stage alone, per field kind, at random and at sorted
//! particle order, beside the bare point-by-point kernel.
//!
//! The scene is the drag scene's particles (uniform in the fountain's 4 m x 3 m x 4 m box) with
//! one kinematic field advected by the Euler scheme, so each particle costs exactly one field
//! evaluation per step. The stage is timed through [`Simulation::run_stage`] (the Advect stage
//! only); the kernel is [`CompiledField::velocity`] called point by point over a plain array of
//! the same positions, in the same order.

use std::time::Instant;

use glam::Vec3;
use mote_engine::fields::curl::CurlNoiseSettings;
use mote_engine::fields::{
    AdvectionScheme, BakeSettings, BakedGrid, CompiledField, FieldCoupling, FieldSettings,
    FieldTerm, PerlinSettings, Sampling,
};
use mote_engine::{
    EffectSettings, Integrator, MoteSystems, ParticleBundle, ParticleId, Simulation, StepConfig,
};
use serde::Serialize;

use crate::{BENCH_LIFETIME, initial_particles};

/// Lower corner of the box the bench particles fill (m), which baked grids cover.
pub const BOX_MIN: Vec3 = Vec3::new(-2.0, 0.0, -2.0);
/// Upper corner of that box (m).
pub const BOX_MAX: Vec3 = Vec3::new(2.0, 3.0, 2.0);

/// A field to benchmark.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FieldKind {
    /// Perlin vector noise from the `noise` crate, 2 octaves, evaluated directly.
    Perlin,
    /// Curl noise (2 octaves, analytic gradient), evaluated directly, 8 points at a time.
    Curl,
    /// The same curl noise baked onto a grid over the box with this many cells on its longest
    /// side, sampled trilinearly.
    CurlBaked(u32),
}

impl FieldKind {
    /// The kinds `mote bench --fields` runs.
    pub const ALL: [FieldKind; 5] = [
        FieldKind::Perlin,
        FieldKind::Curl,
        FieldKind::CurlBaked(32),
        FieldKind::CurlBaked(64),
        FieldKind::CurlBaked(128),
    ];

    /// Name used in reports.
    #[must_use]
    pub fn name(self) -> String {
        match self {
            FieldKind::Perlin => "perlin_direct".into(),
            FieldKind::Curl => "curl_direct".into(),
            FieldKind::CurlBaked(r) => format!("curl_baked_{r}"),
        }
    }

    /// The field's settings: kinematic, Euler scheme.
    #[must_use]
    pub fn settings(self) -> FieldSettings {
        let curl = FieldTerm::CurlNoise(curl_settings());
        let (term, sampling) = match self {
            FieldKind::Perlin => (
                FieldTerm::Perlin(PerlinSettings {
                    amplitude: 1.5,
                    frequency: 0.6,
                    octaves: 2,
                    lacunarity: 2.0,
                    gain: 0.5,
                    seed: 3,
                    evolution: 0.0,
                }),
                Sampling::Direct,
            ),
            FieldKind::Curl => (curl, Sampling::Direct),
            FieldKind::CurlBaked(resolution) => (
                curl,
                Sampling::Baked(BakeSettings {
                    min: BOX_MIN,
                    max: BOX_MAX,
                    resolution,
                    refresh: None,
                }),
            ),
        };
        FieldSettings {
            velocity: vec![term],
            acts: FieldCoupling::Kinematic {
                scheme: AdvectionScheme::Euler,
            },
            sampling,
            ..FieldSettings::default()
        }
    }
}

/// The curl noise of the field benchmarks and of the `fountain_curl` scenes: 1.5 m/s RMS,
/// 0.6 cycles per metre, 2 octaves, static.
#[must_use]
pub fn curl_settings() -> CurlNoiseSettings {
    CurlNoiseSettings {
        amplitude: 1.5,
        frequency: 0.6,
        octaves: 2,
        lacunarity: 2.0,
        gain: 0.5,
        seed: 5,
        evolution: 0.0,
        flow: Vec3::ZERO,
    }
}

/// Particle order of a field benchmark.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Order {
    /// Uniformly random positions in spawn order (the worst case for a grid beyond cache).
    Random,
    /// The same positions spawned in the order of a 64^3 grid's cells over the box
    /// ([`BakedGrid::sort_key`]), as particles emitted together and moving together are.
    Sorted,
}

impl Order {
    /// Name used in reports.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Order::Random => "random",
            Order::Sorted => "sorted",
        }
    }
}

/// Bench positions: [`initial_particles`]'s, in `order`.
#[must_use]
pub fn positions(n: usize, order: Order) -> Vec<Vec3> {
    let mut x: Vec<Vec3> = initial_particles(n, 1).into_iter().map(|p| p.0).collect();
    if order == Order::Sorted {
        let key = BakedGrid::bake(
            &BakeSettings {
                min: BOX_MIN,
                max: BOX_MAX,
                resolution: 64,
                refresh: None,
            },
            |_| Vec3::ZERO,
        );
        x.sort_by_key(|&p| key.sort_key(p));
    }
    x
}

/// The drag scene (gravity and drag, symplectic Euler) with `kind`'s field and `n` particles
/// at [`positions`].
#[must_use]
pub fn field_simulation(kind: FieldKind, n: usize, order: Order, parallel: bool) -> Simulation {
    let mut settings: EffectSettings =
        crate::Scenario::Drag(Integrator::SymplecticEuler).settings(n);
    settings.fields = vec![kind.settings()];
    let mut sim = Simulation::new(StepConfig {
        dt: settings.dt,
        max_steps_per_frame: 8,
    })
    .expect("the fountain's dt is valid");
    let (_, effect) = sim.spawn_effect(settings).expect("valid bench field");
    sim.set_parallel(parallel);
    // The emit stage registers the effect (no emitters: it spawns nothing).
    sim.run_stage(MoteSystems::Emit);
    let masses = initial_particles(n, 1);
    let bundles: Vec<_> = positions(n, order)
        .into_iter()
        .zip(masses)
        .enumerate()
        .map(|(i, (x, (_, v, m)))| {
            ParticleBundle::new(ParticleId(i as u64), effect, x, v, m, BENCH_LIFETIME)
        })
        .collect();
    sim.world_mut().spawn_batch(bundles);
    sim
}

/// One field benchmark result.
#[derive(Clone, Debug, Serialize)]
pub struct FieldRecord {
    /// Field kind ([`FieldKind::name`]).
    pub field: String,
    /// Particle order ([`Order::name`]).
    pub order: String,
    /// Particles.
    pub particles: usize,
    /// Threads the stage was split over.
    pub threads: usize,
    /// The Advect stage (ns per particle per step).
    pub stage_ns_per_particle: f64,
    /// The bare kernel, point by point on one thread (ns per particle).
    pub kernel_ns_per_particle: f64,
    /// `stage / kernel` (below 1: batching beats point-by-point evaluation; with more threads
    /// it also divides by their number).
    pub ratio: f64,
}

/// Times `steps` runs of the Advect stage (after 2 warm-ups) and the bare kernel over the same
/// positions.
#[must_use]
pub fn measure_field(
    kind: FieldKind,
    n: usize,
    order: Order,
    parallel: bool,
    steps: usize,
) -> FieldRecord {
    let pool = mote_engine::parallel::init_compute_pool();
    let steps = steps.max(1);
    let mut sim = field_simulation(kind, n, order, parallel);
    for _ in 0..2 {
        sim.run_stage(MoteSystems::Advect);
    }
    let start = Instant::now();
    for _ in 0..steps {
        sim.run_stage(MoteSystems::Advect);
    }
    let stage = start.elapsed().as_secs_f64() * 1e9 / (steps * n) as f64;
    drop(sim);
    let field = CompiledField::compile(&kind.settings());
    let x = positions(n, order);
    let kernel_passes = steps.min(3);
    let mut sink = Vec3::ZERO;
    let start = Instant::now();
    for _ in 0..kernel_passes {
        for &p in &x {
            sink += field.velocity(p, 0.0);
        }
    }
    let kernel = start.elapsed().as_secs_f64() * 1e9 / (kernel_passes * n) as f64;
    std::hint::black_box(sink);
    FieldRecord {
        field: kind.name(),
        order: order.name().into(),
        particles: n,
        threads: if parallel { pool } else { 1 },
        stage_ns_per_particle: stage,
        kernel_ns_per_particle: kernel,
        ratio: stage / kernel,
    }
}
