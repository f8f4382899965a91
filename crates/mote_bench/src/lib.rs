//! Benchmark scenes shared by the criterion benches and `mote bench`, and the floors Mote's
//! pipeline is measured against.
//!
//! The scenes are the fountain preset's per-particle pipeline: `n` particles spread over the
//! fountain's volume, stepped with every stage (the emit stage finds no emitter, except in
//! [`Scenario::FountainSteady`], where births equal deaths: [`steady`]).
//!
//! Each scene is timed three ways besides Mote ([`measure`], [`BenchRecord`]):
//!
//! - the **staged and fused floors** ([`floors`]): hand-written struct-of-arrays loops of
//!   exactly the scene's math, specialised (numbers hoisted from the settings, no dispatch per
//!   particle, one kernel per integrator, implicit steps in closed form), 8 particles at a time
//!   ([`wide::f32x8`]), split over the compute pool like Mote. The staged floor makes one pass
//!   per stage, as Mote does; the fused floor one pass for the whole step. They are honest
//!   floors because they do the same physics, and it is checked: the tests step every scene
//!   with Mote and with both floors and compare every particle (`tests/floors.rs`); nothing is
//!   skipped (the lifecycle check runs and counts survivors, every particle is tested against
//!   the ground), and the noise scenes call the engine's own noise functions, so the floor
//!   pays for the noise itself and leaves out only what Mote adds around it. Mote's ratio to
//!   the staged floor is the cost of its generality at the same number of passes; to the
//!   fused floor, that plus the cost of staging (the fused floor is usually the lower one; in
//!   the baked-grid scenes the staged floor's narrower passes keep more of the grid in cache);
//! - the **interpreter** ([`Baseline`], the record's `baseline_*` and `ratio`): a generic
//!   per-particle loop calling the engine's kernels through its compiled effect parameters,
//!   kept as a cross-check of the kernels' cost. It is slower than Mote (it dispatches per
//!   particle), so its ratio hides the real gap: the floors are the reference.
//!
//! All timings of one record are taken in the same run, interleaved: each round steps every
//! contender once, in turn, and each figure is the median over the rounds. Memory is measured
//! too: the resident-set growth of building the scene's simulation, per particle
//! ([`BenchRecord::resident_bytes_per_particle`]).

use std::time::Instant;

use bevy_tasks::ComputeTaskPool;
use glam::Vec3;
use mote_engine::effect::EffectParams;
use mote_engine::integrate::{ExplicitMethod, Scheme};
use mote_engine::{
    Anchor, EffectSettings, Force, ForceSettings, Integrator, Mass, ParticleBundle, ParticleId,
    Position, Simulation, Spring, SpringNetwork, StepConfig, Velocity, integrate, lifecycle,
};
use rand::{RngExt, SeedableRng};
use serde::Serialize;

pub mod colliders;
pub mod fields;
pub mod floors;
pub mod steady;

/// A benchmark scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Scenario {
    /// The fountain's pipeline: gravity, drag, constant + 2-octave Perlin wind, symplectic
    /// Euler, ground with restitution and dry friction, lifecycle.
    Fountain,
    /// The same without the noise field: gravity, drag, symplectic Euler, ground, lifecycle.
    FountainNoiseless,
    /// The fountain with its Perlin wind replaced by curl-noise wind
    /// ([`fields::curl_settings`] plus the breeze), evaluated directly 8 points at a time.
    FountainCurl,
    /// [`Scenario::FountainCurl`] with the wind baked onto a grid of 64 cells on its longest
    /// side over the particles' box and 1 m around it.
    FountainCurlBaked,
    /// Gravity and drag only (no field, no collider), stepped by the given integrator: the
    /// cost of each method, its extra force passes included.
    Drag(Integrator),
    /// The drag scene under symplectic Euler with compensated updates
    /// ([`EffectSettings::compensated`]): its cost beside `drag_symplectic_euler`.
    DragCompensated,
    /// [`Scenario::FountainCurlBaked`] with the fountain's emitter: `n` particles alive at
    /// every step, births equal to deaths, lifetimes of 2 to 3 s, pre-populated in the steady
    /// state ([`steady`]). Its record carries the cost of a birth and a death
    /// ([`BenchRecord::spawn_ns_per_particle`]).
    FountainSteady,
}

macro_rules! drag_scenarios {
    ($($i:expr),* $(,)?) => {
        [
            Scenario::Fountain,
            Scenario::FountainNoiseless,
            Scenario::FountainCurl,
            Scenario::FountainCurlBaked,
            $(Scenario::Drag($i),)*
            Scenario::DragCompensated,
            Scenario::FountainSteady,
        ]
    };
}

impl Scenario {
    /// Every scene: the four fountains, then the drag scene for every integrator, then the
    /// compensated drag scene, then the steady fountain.
    pub const ALL: [Scenario; 6 + Integrator::ALL.len()] = drag_scenarios!(
        Integrator::ALL[0],
        Integrator::ALL[1],
        Integrator::ALL[2],
        Integrator::ALL[3],
        Integrator::ALL[4],
        Integrator::ALL[5],
        Integrator::ALL[6],
        Integrator::ALL[7],
        Integrator::ALL[8],
        Integrator::ALL[9],
        Integrator::ALL[10],
    );

    /// Name used in reports (`drag_<method>` for the drag scenes).
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Scenario::Fountain => "fountain",
            Scenario::FountainNoiseless => "fountain_noiseless",
            Scenario::FountainCurl => "fountain_curl",
            Scenario::FountainCurlBaked => "fountain_curl_baked",
            Scenario::Drag(i) => match i {
                Integrator::ForwardEuler => "drag_forward_euler",
                Integrator::SymplecticEuler => "drag_symplectic_euler",
                Integrator::SymplecticEulerPositionFirst => "drag_symplectic_euler_position_first",
                Integrator::StaggeredSymplecticEuler => "drag_staggered_symplectic_euler",
                Integrator::StaggeredImplicitVelocity => "drag_staggered_implicit_velocity",
                Integrator::ImplicitVelocity => "drag_implicit_velocity",
                Integrator::CentralDifferencing => "drag_central_differencing",
                Integrator::Trapezoidal => "drag_trapezoidal",
                Integrator::Newmark { .. } => "drag_newmark",
                Integrator::BackwardEuler => "drag_backward_euler",
                Integrator::ImplicitCompromise => "drag_implicit_compromise",
            },
            Scenario::DragCompensated => "drag_compensated",
            Scenario::FountainSteady => "fountain_steady",
        }
    }

    /// The scene's effect settings: the fountain without emitters, sized for `n` particles;
    /// for the drag scenes its gravity and drag with the scene's integrator; for the steady
    /// fountain [`steady::settings`].
    #[must_use]
    pub fn settings(self, n: usize) -> EffectSettings {
        if self == Scenario::FountainSteady {
            return steady::settings(n);
        }
        let mut s = mote_preset::fountain();
        s.emitters.clear();
        s.capacity = u32::try_from(n).unwrap_or(u32::MAX);
        match self {
            Scenario::Fountain => {}
            Scenario::FountainNoiseless => s.fields.clear(),
            Scenario::FountainCurl | Scenario::FountainCurlBaked => {
                let wind = &mut s.fields[0];
                wind.velocity = vec![
                    mote_engine::fields::FieldTerm::Constant(Vec3::new(0.6, 0.0, 0.0)),
                    mote_engine::fields::FieldTerm::CurlNoise(fields::curl_settings()),
                ];
                if self == Scenario::FountainCurlBaked {
                    wind.sampling =
                        mote_engine::fields::Sampling::Baked(mote_engine::fields::BakeSettings {
                            // The box with 1 m to spare: the particles move out of it.
                            min: fields::BOX_MIN - Vec3::new(1.0, 0.5, 1.0),
                            max: fields::BOX_MAX + Vec3::ONE,
                            resolution: 64,
                            refresh: None,
                        });
                }
            }
            Scenario::Drag(integrator) => {
                s.fields.clear();
                s.colliders.clear();
                s.integrator = integrator;
            }
            Scenario::DragCompensated => {
                s.fields.clear();
                s.colliders.clear();
                s.integrator = Integrator::SymplecticEuler;
                s.compensated = true;
            }
            Scenario::FountainSteady => unreachable!("returned above"),
        }
        s
    }
}

/// Initial particle states of a scene: uniform in a 4 m x 3 m x 4 m box above the ground,
/// random velocities up to 3 m/s per axis, the fountain's masses, lifetimes long enough that
/// none expires during a benchmark.
#[must_use]
pub fn initial_particles(n: usize, seed: u64) -> Vec<(Vec3, Vec3, f32)> {
    let mut rng = rand_pcg::Pcg32::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let x = Vec3::new(
                rng.random_range(-2.0..2.0),
                rng.random_range(0.0..3.0),
                rng.random_range(-2.0..2.0),
            );
            let v = Vec3::new(
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
            );
            (x, v, rng.random_range(0.01..0.02))
        })
        .collect()
}

/// Lifetime given to benchmark particles (s): longer than any benchmark runs.
pub const BENCH_LIFETIME: f32 = 1.0e6;

/// A simulation stepping at the settings' dt with their effect spawned (no particles yet).
#[must_use]
pub fn simulation_with(
    settings: EffectSettings,
    parallel: bool,
) -> (Simulation, mote_engine::EffectId) {
    let mut sim = Simulation::new(StepConfig {
        dt: settings.dt,
        max_steps_per_frame: 8,
    })
    .expect("the scene's dt is valid");
    let (_, effect) = sim
        .spawn_effect(settings)
        .expect("the scene's settings are valid");
    sim.set_parallel(parallel);
    (sim, effect)
}

/// A simulation holding the scene with `n` particles (for the steady fountain,
/// [`steady::simulation`] with its births).
#[must_use]
pub fn build_simulation(scenario: Scenario, n: usize, parallel: bool) -> Simulation {
    if scenario == Scenario::FountainSteady {
        return steady::simulation(n, parallel, true);
    }
    let settings = scenario.settings(n);
    let solve_state = settings.needs_solve_state();
    let (mut sim, effect) = simulation_with(settings, parallel);
    let particles = initial_particles(n, 1)
        .into_iter()
        .enumerate()
        .map(move |(i, (x, v, m))| {
            ParticleBundle::new(ParticleId(i as u64), effect, x, v, m, BENCH_LIFETIME)
        });
    // Particles of an implicit (or staggered, compensated) method are spawned with their solve
    // state, as the emit stage spawns them: in their final table at once.
    if solve_state {
        sim.world_mut()
            .spawn_batch(particles.map(ParticleBundle::with_solve_state));
    } else {
        sim.world_mut().spawn_batch(particles);
    }
    sim
}

/// The interpreter kept as a cross-check: one array per quantity, one pass per step, each
/// particle through the engine's generic kernels (force sums, field terms, the uniform
/// integrator form, the collider sets) via its compiled effect parameters. For the steady
/// fountain it has no births (the interpreter of `fountain_curl_baked`).
pub struct Baseline {
    params: EffectParams,
    dt: f32,
    position: Vec<Vec3>,
    previous: Vec<Vec3>,
    velocity: Vec<Vec3>,
    mass: Vec<f32>,
    age: Vec<f32>,
    lifetime: Vec<f32>,
}

impl Baseline {
    /// The same scene as [`build_simulation`], as plain arrays.
    #[must_use]
    pub fn new(scenario: Scenario, n: usize) -> Self {
        let settings = scenario.settings(n);
        let particles = initial_particles(n, 1);
        Self {
            params: EffectParams::compile(&settings),
            dt: settings.dt as f32,
            position: particles.iter().map(|p| p.0).collect(),
            previous: particles.iter().map(|p| p.0).collect(),
            velocity: particles.iter().map(|p| p.1).collect(),
            mass: particles.iter().map(|p| p.2).collect(),
            age: vec![0.0; n],
            lifetime: vec![BENCH_LIFETIME; n],
        }
    }

    /// Particles still valid and alive (the baseline keeps them in place; the count shows the
    /// lifecycle check runs).
    #[must_use]
    pub fn alive(&self) -> usize {
        (0..self.position.len())
            .filter(|&i| self.age[i] < self.lifetime[i] && self.position[i].is_finite())
            .count()
    }

    /// One fused step over every particle, split over the compute pool when `parallel`.
    pub fn step(&mut self, parallel: bool) {
        let threads = if parallel {
            ComputeTaskPool::get().thread_num().max(1)
        } else {
            1
        };
        let n = self.position.len();
        let chunk = n.div_ceil(threads).max(1);
        let params = &self.params;
        let dt = self.dt;
        let chunks = self
            .position
            .chunks_mut(chunk)
            .zip(self.previous.chunks_mut(chunk))
            .zip(self.velocity.chunks_mut(chunk))
            .zip(self.mass.chunks(chunk))
            .zip(self.age.chunks_mut(chunk))
            .zip(self.lifetime.chunks(chunk));
        if threads == 1 {
            for (((((x, p), v), m), a), l) in chunks {
                fused_step(params, dt, x, p, v, m, a, l);
            }
        } else {
            ComputeTaskPool::get().scope(|s| {
                for (((((x, p), v), m), a), l) in chunks {
                    s.spawn(async move { fused_step(params, dt, x, p, v, m, a, l) });
                }
            });
        }
    }
}

/// The whole per-particle pipeline in one loop: clear, forces, fields, integrate, collide,
/// lifecycle, with the engine's kernels.
#[allow(clippy::too_many_arguments)]
fn fused_step(
    params: &EffectParams,
    dt: f32,
    position: &mut [Vec3],
    previous: &mut [Vec3],
    velocity: &mut [Vec3],
    mass: &[f32],
    age: &mut [f32],
    lifetime: &[f32],
) {
    let mut scratch = Vec::new();
    for i in 0..position.len() {
        let (x, v, m) = (position[i], velocity[i], mass[i]);
        let force = |x: Vec3, v: Vec3| {
            let mut f = params.forces.linear.eval(x, v, m, 1.0);
            if !params.fields.fields.is_empty() {
                // The bench fields do not vary in time: sampled at t = 0.
                f += params.fields.force(x, v, 1.0, 0.0);
            }
            f
        };
        let f = force(x, v);
        let (mut nx, mut nv) = match params.integrate.scheme {
            Scheme::Explicit(ExplicitMethod::ForwardEuler) => {
                integrate::forward_euler(x, v, f / m, dt)
            }
            Scheme::Explicit(ExplicitMethod::SymplecticEuler | ExplicitMethod::Staggered) => {
                integrate::symplectic_euler(x, v, f / m, dt)
            }
            Scheme::Solve(s) => {
                // The per-particle forces are linear in x and v with declared K and D, so
                // the implicit step has the closed form a = F(xp, vp) / (m + cx K + cv D).
                let (xp, vp) = s.predict(x, v, f / m, dt);
                let (cx, cv) = s.coefficients(dt, dt);
                let k = params.forces.linear.stiffness;
                let d = params.forces.linear.drag_at(1.0) + params.fields.wind_drag();
                let a = force(xp, vp) / (m + cx * k + cv * d);
                s.finish(x, v, xp + cx * a, vp + cv * a, a, dt)
            }
        };
        let mut step = mote_engine::collide::ParticleStep {
            x0: x,
            x: nx,
            v: nv,
            dt,
            lag: 0.0,
            velocity_is_average: params.collide.velocity_is_average,
        };
        mote_engine::collide::resolve_interference(
            &[&params.collide.colliders],
            &mut step,
            &mut scratch,
            &mut |_| {},
        );
        (nx, nv) = (step.x, step.v);
        previous[i] = x;
        position[i] = nx;
        velocity[i] = nv;
        age[i] += dt;
        let valid = lifecycle::state_is_valid(&Position(nx), &Velocity(nv), &Force(f), &Mass(m));
        if !valid || age[i] >= lifetime[i] {
            // A real loop would swap-remove here; benchmark particles never expire.
            age[i] = age[i].min(lifetime[i]);
        }
    }
}

/// One benchmark result: ns per particle per step, Mote's ECS pipeline against the scene's
/// floors and the interpreter, all measured in the same run, interleaved.
#[derive(Clone, Debug, Serialize)]
pub struct BenchRecord {
    /// Scene name.
    pub scenario: String,
    /// Particles.
    pub particles: usize,
    /// Threads the work was split over (1, or the compute pool's size).
    pub threads: usize,
    /// Mote's pipeline (ns per particle per step).
    pub mote_ns_per_particle_step: f64,
    /// The interpreter, [`Baseline`] (ns per particle per step).
    pub baseline_ns_per_particle_step: f64,
    /// `mote / baseline`.
    pub ratio: f64,
    /// The staged floor, [`floors::FloorKind::Staged`] (ns per particle per step).
    pub staged_floor_ns_per_particle_step: f64,
    /// The fused floor, [`floors::FloorKind::Fused`] (ns per particle per step).
    pub fused_floor_ns_per_particle_step: f64,
    /// `mote / staged floor`.
    pub ratio_to_staged_floor: f64,
    /// `mote / fused floor`.
    pub ratio_to_fused_floor: f64,
    /// Resident bytes per particle of the scene's simulation: the growth of the process's
    /// resident set (`/proc/self/statm`, resident pages times the page size) from just
    /// before to just after [`build_simulation`] (the world, the effect, its baked grid and
    /// the `n` spawned particles), divided by `n` ([`resident_bytes_per_particle`]). It counts
    /// the pages the build touched for the first time, so it must run in a process that has
    /// not freed memory the allocator could hand out again: `mote bench` measures it in a
    /// fresh child process per scene and count ([`measure_with_resident`]); [`measure`] alone
    /// measures it in its own process, before anything else of the record is built, where an
    /// earlier record's freed memory can make it read low (even 0). `None` where `/proc` is
    /// missing.
    pub resident_bytes_per_particle: Option<f64>,
    /// The cost of one birth plus one death (ns), from the steady scene: (ns per step of the
    /// steady scene - ns per step of its twin without births or deaths, same `n`, interleaved)
    /// / births per step ([`steady`]). A difference of two timings. `None` for scenes without
    /// births.
    pub spawn_ns_per_particle: Option<f64>,
}

/// The process's resident set (bytes): `/proc/self/statm`'s resident pages times the page
/// size (`KernelPageSize` of `/proc/self/smaps`, 4096 if it cannot be read). `None` without
/// `/proc`.
#[must_use]
pub fn resident_bytes() -> Option<u64> {
    let statm = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: u64 = statm.split_whitespace().nth(1)?.parse().ok()?;
    Some(pages * page_size())
}

/// The kernel's page size (bytes), from the first `KernelPageSize` of `/proc/self/smaps`.
fn page_size() -> u64 {
    use std::io::BufRead;
    static PAGE: std::sync::OnceLock<u64> = std::sync::OnceLock::new();
    *PAGE.get_or_init(|| {
        let read = || -> Option<u64> {
            let file = std::fs::File::open("/proc/self/smaps").ok()?;
            let line = std::io::BufReader::new(file)
                .lines()
                .map_while(Result::ok)
                .find(|l| l.starts_with("KernelPageSize:"))?;
            let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
            Some(kb * 1024)
        };
        read().unwrap_or(4096)
    })
}

/// Times interleaved contenders: `warmup` untimed steps of each, then `rounds` rounds in which
/// every contender steps once (the order rotating from round to round); returns each
/// contender's median step time (ns).
fn interleaved(warmup: usize, rounds: usize, contenders: &mut [&mut dyn FnMut()]) -> Vec<f64> {
    for step in contenders.iter_mut() {
        for _ in 0..warmup {
            step();
        }
    }
    let k = contenders.len();
    let mut times = vec![Vec::with_capacity(rounds); k];
    for round in 0..rounds.max(1) {
        for j in 0..k {
            let c = (round + j) % k;
            let start = Instant::now();
            (contenders[c])();
            times[c].push(start.elapsed().as_secs_f64() * 1e9);
        }
    }
    times
        .into_iter()
        .map(|mut t| {
            t.sort_by(f64::total_cmp);
            let m = t.len() / 2;
            if t.len() % 2 == 1 {
                t[m]
            } else {
                0.5 * (t[m - 1] + t[m])
            }
        })
        .collect()
}

/// Resident bytes per particle of building the scene's simulation in this process: the
/// resident-set growth ([`resident_bytes`]) across [`build_simulation`] (after the compute pool
/// exists), divided by `n`; the simulation is dropped. Meaningful in a fresh process (see
/// [`BenchRecord::resident_bytes_per_particle`]).
#[must_use]
pub fn resident_bytes_per_particle(scenario: Scenario, n: usize) -> Option<f64> {
    mote_engine::parallel::init_compute_pool();
    let before = resident_bytes()?;
    let sim = build_simulation(scenario, n, false);
    let after = resident_bytes()?;
    drop(sim);
    Some((after as f64 - before as f64) / n.max(1) as f64)
}

/// Runs one scene at `n` particles with one thread or all: Mote, the staged and fused floors
/// and the interpreter, `steps` interleaved rounds after 2 warm-up steps each (for the steady
/// fountain its twin without births too). The resident bytes are measured in this process
/// (see [`BenchRecord::resident_bytes_per_particle`]; [`measure_with_resident`] takes them
/// from elsewhere).
#[must_use]
pub fn measure(scenario: Scenario, n: usize, parallel: bool, steps: usize) -> BenchRecord {
    measure_with_resident(scenario, n, parallel, steps, None)
}

/// [`measure`], with the resident bytes per particle given (measured in a fresh process);
/// `None`: measured in this process, before the rest of the record is built.
#[must_use]
pub fn measure_with_resident(
    scenario: Scenario,
    n: usize,
    parallel: bool,
    steps: usize,
    resident: Option<f64>,
) -> BenchRecord {
    let pool = mote_engine::parallel::init_compute_pool();
    let before = resident.is_none().then(resident_bytes).flatten();
    let mut sim = build_simulation(scenario, n, parallel);
    let after = resident.is_none().then(resident_bytes).flatten();
    let resident = resident.or_else(|| {
        before
            .zip(after)
            .map(|(b, a)| (a as f64 - b as f64) / n.max(1) as f64)
    });
    let mut twin =
        (scenario == Scenario::FountainSteady).then(|| steady::simulation(n, parallel, false));
    let mut base = Baseline::new(scenario, n);
    let mut staged = floors::Floor::new(scenario, n, floors::FloorKind::Staged);
    let mut fused = floors::Floor::new(scenario, n, floors::FloorKind::Fused);
    let mut mote_step = || sim.step();
    let mut base_step = || base.step(parallel);
    let mut staged_step = || staged.step(parallel);
    let mut fused_step = || fused.step(parallel);
    let mut contenders: Vec<&mut dyn FnMut()> = vec![
        &mut mote_step,
        &mut staged_step,
        &mut fused_step,
        &mut base_step,
    ];
    let mut twin_step = twin.as_mut().map(|t| move || t.step());
    if let Some(t) = twin_step.as_mut() {
        contenders.push(t);
    }
    let ns = interleaved(2, steps, &mut contenders);
    drop(contenders);
    std::hint::black_box((base.alive(), staged.alive(), fused.alive()));
    let per = |t: f64| t / n.max(1) as f64;
    let (mote, floor_staged, floor_fused, baseline) =
        (per(ns[0]), per(ns[1]), per(ns[2]), per(ns[3]));
    let spawn = ns
        .get(4)
        .map(|&twin| (ns[0] - twin) / steady::births_per_step(n));
    BenchRecord {
        scenario: scenario.name().to_owned(),
        particles: n,
        threads: if parallel { pool } else { 1 },
        mote_ns_per_particle_step: mote,
        baseline_ns_per_particle_step: baseline,
        ratio: mote / baseline,
        staged_floor_ns_per_particle_step: floor_staged,
        fused_floor_ns_per_particle_step: floor_fused,
        ratio_to_staged_floor: mote / floor_staged,
        ratio_to_fused_floor: mote / floor_fused,
        resident_bytes_per_particle: resident,
        spawn_ns_per_particle: spawn,
    }
}

/// One spring-grid benchmark result.
#[derive(Clone, Debug, Serialize)]
pub struct GridRecord {
    /// Integrator.
    pub method: String,
    /// Nodes (particles).
    pub nodes: usize,
    /// Springs.
    pub springs: usize,
    /// Wall time of one step (ms).
    pub ms_per_step: f64,
    /// Newton iterations per step (force passes after the first), on average.
    pub newton_iterations_per_step: f64,
    /// Conjugate-gradient iterations per step, on average.
    pub cg_iterations_per_step: f64,
    /// Steps accepted without converging.
    pub unconverged: u64,
}

/// A `side x side` cloth-like grid of mass-1/side^2 kg particles in the `y = 0` plane,
/// 1 m across, joined by structural (rest-length) springs along rows and columns and shear
/// springs along the diagonals, its two far corners anchored, under gravity, stepped by
/// `integrator` at 1/60 s. Spring stiffness is chosen so that `K/m` is about 1e6 1/s^2: too
/// stiff for the explicit methods at 1/60 s, which is what the implicit solve is for.
#[must_use]
pub fn spring_grid(integrator: Integrator, side: usize) -> (Simulation, mote_engine::EffectId) {
    let settings = EffectSettings {
        name: "spring grid".into(),
        integrator,
        forces: vec![ForceSettings::Gravity(Vec3::new(0.0, -9.81, 0.0))],
        ..EffectSettings::default()
    };
    let mut sim = Simulation::new(StepConfig::default()).expect("1/60 s is a valid dt");
    let (_, effect) = sim.spawn_effect(settings).expect("valid settings");
    sim.run_stage(mote_engine::MoteSystems::Emit);
    let side = side.max(2);
    let h = 1.0 / (side - 1) as f32;
    let m = 1.0 / (side * side) as f32;
    let nodes: Vec<_> = (0..side * side)
        .map(|i| {
            let x = Vec3::new((i % side) as f32 * h, 0.0, (i / side) as f32 * h);
            sim.world_mut()
                .spawn(ParticleBundle::new(
                    ParticleId(i as u64),
                    effect,
                    x,
                    Vec3::ZERO,
                    m,
                    BENCH_LIFETIME,
                ))
                .id()
        })
        .collect();
    // Axial stiffness K/L per spring with K/(L m) = 1e6.
    let k = 1.0e6 * m * h;
    let mut springs = Vec::new();
    let idx = |r: usize, c: usize| (r * side + c) as u32;
    for r in 0..side {
        for c in 0..side {
            let mut join = |r2: usize, c2: usize, len: f32| {
                springs.push(Spring {
                    a: idx(r, c),
                    b: idx(r2, c2),
                    stiffness: k * len / h,
                    rest_length: len,
                    damping: 0.1 * m * 60.0,
                    damping_mode: mote_engine::SpringDamping::Along,
                });
            };
            if c + 1 < side {
                join(r, c + 1, h);
            }
            if r + 1 < side {
                join(r + 1, c, h);
            }
            if r + 1 < side && c + 1 < side {
                join(r + 1, c + 1, h * std::f32::consts::SQRT_2);
            }
        }
    }
    let corner = |i: u32| Anchor {
        node: i,
        point: Vec3::new(
            (i as usize % side) as f32 * h,
            0.0,
            (i as usize / side) as f32 * h,
        ),
        stiffness: 1.0e6 * m,
        damping: 0.0,
    };
    let anchors = vec![corner(idx(side - 1, 0)), corner(idx(side - 1, side - 1))];
    let network = SpringNetwork::new(nodes, springs, anchors).expect("valid grid");
    // The force-pass timings run the grid under symplectic Euler, unstable at this stiffness
    // on purpose (only the force pass is timed): attach without the stability check.
    mote_engine::attach_spring_network_unchecked(sim.world_mut(), effect, network)
        .expect("grid nodes");
    (sim, effect)
}

/// Times `steps` steps of [`spring_grid`] after 2 warm-up steps.
#[must_use]
pub fn measure_spring_grid(integrator: Integrator, side: usize, steps: usize) -> GridRecord {
    let (mut sim, effect) = spring_grid(integrator, side);
    let springs = {
        let w = sim.world_mut();
        let mut q = w.query::<&SpringNetwork>();
        q.iter(w).map(|n| n.springs().len()).sum()
    };
    for _ in 0..2 {
        sim.step();
    }
    let before = sim.effect_stats(effect).unwrap_or_default().solver;
    let steps = steps.max(1);
    let start = Instant::now();
    for _ in 0..steps {
        sim.step();
    }
    let elapsed = start.elapsed().as_secs_f64();
    let after = sim.effect_stats(effect).unwrap_or_default().solver;
    let per = |a: u64, b: u64| (a - b) as f64 / steps as f64;
    GridRecord {
        method: integrator.name(),
        nodes: side * side,
        springs,
        ms_per_step: elapsed * 1e3 / steps as f64,
        newton_iterations_per_step: per(after.extra_force_passes, before.extra_force_passes),
        cg_iterations_per_step: per(after.cg_iterations, before.cg_iterations),
        unconverged: after.unconverged - before.unconverged,
    }
}

/// One cloth-spring benchmark result: the cost of evaluating a spring network's forces,
/// through the engine's force stages and as the bare kernel.
#[derive(Clone, Debug, Serialize)]
pub struct SpringRecord {
    /// Record kind: always `"cloth_springs"`.
    pub bench: &'static str,
    /// Nodes per side of the grid.
    pub side: usize,
    /// Nodes (particles), `side^2`.
    pub nodes: usize,
    /// Springs (structural along rows and columns, shear along one diagonal).
    pub springs: usize,
    /// Timed force passes.
    pub passes: usize,
    /// Wall time of one force pass through the engine (ms): the clear-forces and
    /// accumulate-forces stages (gather of node states, every spring and anchor, gravity,
    /// scatter into the force components, schedule overhead).
    pub ms_per_force_pass: f64,
    /// Springs evaluated per second through the engine's force stages (1/s):
    /// `springs * passes / seconds`.
    pub springs_per_second: f64,
    /// Wall time of the bare kernel [`SpringNetwork::forces`] on the same states (ms).
    pub kernel_ms_per_pass: f64,
    /// Springs evaluated per second by the bare kernel (1/s).
    pub kernel_springs_per_second: f64,
}

/// A copy of a scene's (first) spring network and its node states (positions, velocities) in
/// node order: the bare kernel's inputs.
#[must_use]
pub fn spring_network_inputs(sim: &mut Simulation) -> (SpringNetwork, Vec<Vec3>, Vec<Vec3>) {
    let w = sim.world_mut();
    let network = {
        let mut q = w.query::<&SpringNetwork>();
        q.iter(w).next().expect("the grid has a network").clone()
    };
    let mut q = w.query::<(&Position, &Velocity)>();
    let (x, v) = network
        .nodes()
        .iter()
        .map(|&e| {
            let (x, v) = q.get(w, e).expect("grid nodes are particles");
            (x.0, v.0)
        })
        .unzip();
    (network, x, v)
}

/// One force pass of a scene through the engine: the clear-forces then the accumulate-forces
/// stage.
pub fn force_pass(sim: &mut Simulation) {
    sim.run_stage(mote_engine::MoteSystems::ClearForces);
    sim.run_stage(mote_engine::MoteSystems::AccumulateForces);
}

/// The spring-evaluation cost of the [`spring_grid`] cloth at `side x side` nodes
/// (`(side - 1) (3 side - 1)` springs, 29 601 at 100 x 100): `passes` force passes
/// ([`force_pass`]) timed after 2 warm-up passes, then as many calls of the bare kernel
/// [`SpringNetwork::forces`]. The grid is built for symplectic Euler but never integrated
/// (it is too stiff for an explicit method at 1/60 s), so every pass sees the same states.
/// For the cost of a whole implicit step see [`measure_spring_grid`].
#[must_use]
pub fn measure_cloth_springs(side: usize, passes: usize) -> SpringRecord {
    let passes = passes.max(1);
    let (mut sim, _) = spring_grid(Integrator::SymplecticEuler, side);
    let side = side.max(2);
    for _ in 0..2 {
        force_pass(&mut sim);
    }
    let start = Instant::now();
    for _ in 0..passes {
        force_pass(&mut sim);
    }
    let engine = start.elapsed().as_secs_f64();
    let (network, x, v) = spring_network_inputs(&mut sim);
    let springs = network.springs().len();
    let mut out = vec![Vec3::ZERO; x.len()];
    let mut kernel_pass = || {
        out.fill(Vec3::ZERO);
        network.forces(std::hint::black_box(&x), &v, &mut out);
        std::hint::black_box(&out);
    };
    for _ in 0..2 {
        kernel_pass();
    }
    let start = Instant::now();
    for _ in 0..passes {
        kernel_pass();
    }
    let kernel = start.elapsed().as_secs_f64();
    let evaluated = (springs * passes) as f64;
    SpringRecord {
        bench: "cloth_springs",
        side,
        nodes: side * side,
        springs,
        passes,
        ms_per_force_pass: engine * 1e3 / passes as f64,
        springs_per_second: evaluated / engine,
        kernel_ms_per_pass: kernel * 1e3 / passes as f64,
        kernel_springs_per_second: evaluated / kernel,
    }
}

/// Gravitational constant of the mutual-gravity benchmark (m^3/(kg s^2)): small enough that
/// the ball barely moves over a benchmark's steps.
pub const GRAVITY_BENCH_G: f32 = 1.0e-6;

/// Plummer softening of the mutual-gravity benchmark (m).
pub const GRAVITY_BENCH_SOFTENING: f32 = 0.01;

/// `n` particles uniform in the unit ball (by rejection from the cube, seeded PCG), each of
/// mass `1/n` kg (1 kg in all): positions (m) and masses (kg).
#[must_use]
pub fn ball_particles(n: usize, seed: u64) -> (Vec<Vec3>, Vec<f32>) {
    let mut rng = rand_pcg::Pcg32::seed_from_u64(seed);
    let mut x = Vec::with_capacity(n);
    while x.len() < n {
        let p = Vec3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        if p.length_squared() <= 1.0 {
            x.push(p);
        }
    }
    let m = vec![1.0 / n.max(1) as f32; n];
    (x, m)
}

/// A simulation of one effect with only mutual gravity ([`GRAVITY_BENCH_G`],
/// [`GRAVITY_BENCH_SOFTENING`], `method`), symplectic Euler at 1/60 s, holding the
/// [`ball_particles`] (seed 1) at rest.
#[must_use]
pub fn mutual_gravity_scene(
    method: mote_engine::forces::mutual::MutualGravityMethod,
    n: usize,
) -> Simulation {
    let settings = EffectSettings {
        name: "mutual gravity".into(),
        integrator: Integrator::SymplecticEuler,
        capacity: u32::try_from(n).unwrap_or(u32::MAX),
        forces: vec![ForceSettings::MutualGravity(
            mote_engine::forces::MutualGravitySettings {
                g: GRAVITY_BENCH_G,
                softening: GRAVITY_BENCH_SOFTENING,
                method,
            },
        )],
        ..EffectSettings::default()
    };
    let mut sim = Simulation::new(StepConfig::default()).expect("1/60 s is a valid dt");
    let (_, effect) = sim.spawn_effect(settings).expect("valid settings");
    let (x, m) = ball_particles(n, 1);
    sim.world_mut()
        .spawn_batch(x.into_iter().zip(m).enumerate().map(move |(i, (x, m))| {
            ParticleBundle::new(
                ParticleId(i as u64),
                effect,
                x,
                Vec3::ZERO,
                m,
                BENCH_LIFETIME,
            )
        }));
    sim
}

/// Report name of a mutual-gravity method (`direct`, `barnes_hut`; `Auto` as it resolves
/// at `n` particles).
#[must_use]
pub fn mutual_gravity_method_name(
    method: mote_engine::forces::mutual::MutualGravityMethod,
    n: usize,
) -> &'static str {
    use mote_engine::forces::mutual::MutualGravityMethod as M;
    match method.resolve(n) {
        M::BarnesHut { .. } => "barnes_hut",
        _ => "direct",
    }
}

/// One mutual-gravity benchmark result: a whole engine step against the bare kernel.
#[derive(Clone, Debug, Serialize)]
pub struct GravityRecord {
    /// Record kind: always `"mutual_gravity"`.
    pub bench: &'static str,
    /// Method: `direct` or `barnes_hut` (`Auto` resolved at this count).
    pub method: &'static str,
    /// Barnes-Hut opening angle (dimensionless); `null` for direct summation.
    pub theta: Option<f32>,
    /// Particles.
    pub particles: usize,
    /// Timed steps (and timed kernel calls).
    pub steps: usize,
    /// Wall time of one [`Simulation::step`] (ms): the gather of positions and masses in
    /// particle-id order, the kernel, the scatter into the force components, integration and
    /// the other stages.
    pub ms_per_step: f64,
    /// Wall time of one call of the bare kernel
    /// [`mutual_gravity_forces`](mote_engine::forces::mutual::mutual_gravity_forces) on the
    /// same particles (ms).
    pub kernel_ms: f64,
    /// `ms_per_step - kernel_ms` (ms): what the engine adds around the kernel. A difference
    /// of two timings: where the kernel dominates (Barnes-Hut at large counts) it is within
    /// their noise and may come out negative.
    pub overhead_ms: f64,
}

/// The bare mutual-gravity kernel on the scene's initial state ([`ball_particles`]), as the
/// benches call it: one evaluation per [`GravityKernel::run`].
pub struct GravityKernel {
    method: mote_engine::forces::mutual::MutualGravityMethod,
    x: Vec<Vec3>,
    m: Vec<f32>,
    out: Vec<Vec3>,
}

impl GravityKernel {
    /// `n` particles uniform in the unit ball.
    #[must_use]
    pub fn new(method: mote_engine::forces::mutual::MutualGravityMethod, n: usize) -> Self {
        let (x, m) = ball_particles(n, 1);
        Self {
            method,
            x,
            m,
            out: vec![Vec3::ZERO; n],
        }
    }

    /// One evaluation of the forces (N).
    pub fn run(&mut self) {
        self.out.fill(Vec3::ZERO);
        mote_engine::forces::mutual::mutual_gravity_forces(
            self.method,
            std::hint::black_box(&self.x),
            &self.m,
            f64::from(GRAVITY_BENCH_G),
            GRAVITY_BENCH_SOFTENING,
            &mut self.out,
        );
        std::hint::black_box(&self.out);
    }
}

/// Times mutual gravity on `n` particles uniform in the unit ball ([`mutual_gravity_scene`]):
/// `steps` engine steps after 1 warm-up step, then `steps` calls of the bare kernel (after 1
/// warm-up call) on the initial positions and masses. Barnes-Hut splits its walk over the
/// compute pool (every core); direct summation runs on one thread.
#[must_use]
pub fn measure_mutual_gravity(
    method: mote_engine::forces::mutual::MutualGravityMethod,
    n: usize,
    steps: usize,
) -> GravityRecord {
    use mote_engine::forces::mutual::MutualGravityMethod as M;
    mote_engine::parallel::init_compute_pool();
    let steps = steps.max(1);
    let n = n.max(1);
    let mut sim = mutual_gravity_scene(method, n);
    sim.step();
    let start = Instant::now();
    for _ in 0..steps {
        sim.step();
    }
    let engine = start.elapsed().as_secs_f64() * 1e3 / steps as f64;
    drop(sim);
    let mut kernel = GravityKernel::new(method, n);
    let mut kernel_call = || kernel.run();
    kernel_call();
    let start = Instant::now();
    for _ in 0..steps {
        kernel_call();
    }
    let kernel = start.elapsed().as_secs_f64() * 1e3 / steps as f64;
    GravityRecord {
        bench: "mutual_gravity",
        method: mutual_gravity_method_name(method, n),
        theta: match method.resolve(n) {
            M::BarnesHut { theta } => Some(theta),
            _ => None,
        },
        particles: n,
        steps,
        ms_per_step: engine,
        kernel_ms: kernel,
        overhead_ms: engine - kernel,
    }
}
