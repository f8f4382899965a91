//! Criterion benches of Mote's per-particle pipeline, each beside the scene's hand-written
//! floors (`mote_bench::floors`: `floor_staged`, one pass per stage, and `floor_fused`, one
//! pass per step, both doing exactly the scene's math) and the interpreter cross-check, and of
//! the implicit solve on a spring grid.
//!
//! - `fountain*/N`: the fountain's pipeline (no emission), at 100k and 1M particles, one
//!   thread and the compute pool: `mote`, `floor_staged`, `floor_fused` and the interpreter
//!   (`fused_soa`, the old name of `mote_bench::Baseline`);
//! - `fountain_steady/N`: the steady fountain (births equal deaths, curl wind baked), at 100k
//!   and 1M, `mote` beside the floors (with their hand-written births and deaths);
//! - `drag/<scene>/1t`: gravity and drag at 100k particles, stepped by each integrator (its
//!   extra force passes included), one thread, beside `drag/<scene>/floor_staged` and
//!   `drag/<scene>/floor_fused`;
//! - `spring_grid/100x100/<method>`: one step of a 100 x 100 cloth-like spring grid
//!   (`K/m ~ 1e6 1/s^2`, dt = 1/60 s) by the implicit methods (Newton + conjugate gradients);
//! - `cloth_springs/100x100`: one force pass over that grid's 29 601 springs, through the
//!   clear- and accumulate-forces stages (`accumulate`) and as the bare network kernel
//!   (`kernel`), throughput in springs;
//! - `mutual_gravity/direct/2000`, `mutual_gravity/barnes_hut/100000` (theta 0.5): one engine
//!   step (`step`) and one call of the bare kernel (`kernel`) on particles uniform in the unit
//!   ball. Barnes-Hut at 100k takes about a second per call on 2 cores, so that group takes
//!   10 flat samples of one iteration each (about 25 s with its warm-up).
//!
//! - `fields/<kind>/<order>`: the Advect stage alone on 100k particles with one kinematic
//!   field (Euler scheme: one evaluation per particle): direct Perlin (the noise crate),
//!   direct curl noise (8-wide) and curl noise baked at 64^3, at random and sorted particle
//!   order, one thread.
//!
//! - `colliders/<mode>/20000`: a step of 20k particles falling through 1000 sphere pegs
//!   (collider entities) onto the ground, with the broad phase's grid (interference and
//!   continuous detection), without it (every particle tests every peg), and without pegs.
//!
//! `cargo bench --bench pipeline`; `mote bench` runs the same scenes and writes JSON
//! (`mote bench --fields` the field ones at 1M particles).

use criterion::{
    BenchmarkId, Criterion, SamplingMode, Throughput, criterion_group, criterion_main,
};
use mote::Integrator;
use mote::Vec3;
use mote::forces::mutual::MutualGravityMethod;
use mote_bench::floors::{Floor, FloorKind};
use mote_bench::{
    Baseline, GravityKernel, Scenario, build_simulation, force_pass, mutual_gravity_scene,
    spring_grid, spring_network_inputs,
};
use std::time::Duration;

const PARTICLES: [usize; 2] = [100_000, 1_000_000];

/// Mote's step and the scene's two floors, in `group` under `mote`, `floor_staged` and
/// `floor_fused` (`/<threads>t`).
fn mote_and_floors(
    group: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    scenario: Scenario,
    n: usize,
    parallel: bool,
    threads: usize,
) {
    let mut sim = build_simulation(scenario, n, parallel);
    group.bench_function(BenchmarkId::new("mote", format!("{threads}t")), |b| {
        b.iter(|| sim.step());
    });
    drop(sim);
    for kind in [FloorKind::Staged, FloorKind::Fused] {
        let mut floor = Floor::new(scenario, n, kind);
        group.bench_function(BenchmarkId::new(kind.name(), format!("{threads}t")), |b| {
            b.iter(|| floor.step(parallel));
        });
    }
}

fn pipeline(c: &mut Criterion) {
    let pool = mote::parallel::init_compute_pool();
    for scenario in [
        Scenario::Fountain,
        Scenario::FountainNoiseless,
        Scenario::FountainCurl,
        Scenario::FountainCurlBaked,
        Scenario::FountainSteady,
    ] {
        for n in PARTICLES {
            let mut group = c.benchmark_group(format!("{}/{n}", scenario.name()));
            group
                .sample_size(10)
                .measurement_time(Duration::from_secs(5))
                .throughput(Throughput::Elements(n as u64));
            for parallel in [false, true] {
                let threads = if parallel { pool } else { 1 };
                mote_and_floors(&mut group, scenario, n, parallel, threads);
                if scenario != Scenario::FountainSteady {
                    let mut base = Baseline::new(scenario, n);
                    group.bench_function(
                        BenchmarkId::new("fused_soa", format!("{threads}t")),
                        |b| {
                            b.iter(|| base.step(parallel));
                        },
                    );
                }
            }
            group.finish();
        }
    }
}

fn integrators(c: &mut Criterion) {
    let n = 100_000;
    let mut group = c.benchmark_group("drag");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(3))
        .throughput(Throughput::Elements(n as u64));
    let scenes = Integrator::ALL
        .map(Scenario::Drag)
        .into_iter()
        .chain([Scenario::DragCompensated]);
    for scenario in scenes {
        let mut sim = build_simulation(scenario, n, false);
        group.bench_function(BenchmarkId::new(scenario.name(), "1t"), |b| {
            b.iter(|| sim.step());
        });
        drop(sim);
        for kind in [FloorKind::Staged, FloorKind::Fused] {
            let mut floor = Floor::new(scenario, n, kind);
            group.bench_function(BenchmarkId::new(scenario.name(), kind.name()), |b| {
                b.iter(|| floor.step(false));
            });
        }
    }
    group.finish();
}

fn grid(c: &mut Criterion) {
    let mut group = c.benchmark_group("spring_grid/100x100");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(10));
    for integrator in [
        Integrator::BackwardEuler,
        Integrator::ImplicitCompromise,
        Integrator::Trapezoidal,
        Integrator::ImplicitVelocity,
    ] {
        let (mut sim, _) = spring_grid(integrator, 100);
        group.bench_function(integrator.name(), |b| b.iter(|| sim.step()));
    }
    group.finish();
}

fn cloth_springs(c: &mut Criterion) {
    let (mut sim, _) = spring_grid(Integrator::SymplecticEuler, 100);
    let (network, x, v) = spring_network_inputs(&mut sim);
    let mut group = c.benchmark_group("cloth_springs/100x100");
    group
        .sample_size(20)
        .measurement_time(Duration::from_secs(3))
        .throughput(Throughput::Elements(network.springs().len() as u64));
    group.bench_function("accumulate", |b| b.iter(|| force_pass(&mut sim)));
    let mut out = vec![Vec3::ZERO; x.len()];
    group.bench_function("kernel", |b| {
        b.iter(|| {
            out.fill(Vec3::ZERO);
            network.forces(std::hint::black_box(&x), &v, &mut out);
        });
    });
    group.finish();
}

fn mutual_gravity(c: &mut Criterion) {
    mote::parallel::init_compute_pool();
    for (name, method, n, secs) in [
        ("direct", MutualGravityMethod::Direct, 2000, 3),
        (
            "barnes_hut",
            MutualGravityMethod::BarnesHut { theta: 0.5 },
            100_000,
            12,
        ),
    ] {
        let mut group = c.benchmark_group(format!("mutual_gravity/{name}/{n}"));
        group
            .sample_size(10)
            .sampling_mode(SamplingMode::Flat)
            .warm_up_time(Duration::from_secs(1))
            .measurement_time(Duration::from_secs(secs))
            .throughput(Throughput::Elements(n as u64));
        let mut sim = mutual_gravity_scene(method, n);
        group.bench_function("step", |b| b.iter(|| sim.step()));
        drop(sim);
        let mut kernel = GravityKernel::new(method, n);
        group.bench_function("kernel", |b| b.iter(|| kernel.run()));
        group.finish();
    }
}

fn fields(c: &mut Criterion) {
    use mote_bench::fields::{FieldKind, Order, field_simulation};
    let n = 100_000;
    let mut group = c.benchmark_group("fields");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(3))
        .throughput(Throughput::Elements(n as u64));
    for kind in [FieldKind::Perlin, FieldKind::Curl, FieldKind::CurlBaked(64)] {
        for order in [Order::Random, Order::Sorted] {
            let mut sim = field_simulation(kind, n, order, false);
            group.bench_function(BenchmarkId::new(kind.name(), order.name()), |b| {
                b.iter(|| sim.run_stage(mote::MoteSystems::Advect));
            });
        }
    }
    group.finish();
}

fn colliders(c: &mut Criterion) {
    use mote_bench::colliders::{PegMode, peg_simulation};
    let n = 20_000;
    let mut group = c.benchmark_group("colliders");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(3))
        .throughput(Throughput::Elements(n as u64));
    for mode in PegMode::ALL {
        let mut sim = peg_simulation(mode, n, false);
        group.bench_function(BenchmarkId::new(mode.name(), n), |b| b.iter(|| sim.step()));
    }
    group.finish();
}

criterion_group!(
    benches,
    pipeline,
    fields,
    colliders,
    integrators,
    grid,
    cloth_springs,
    mutual_gravity
);
criterion_main!(benches);
