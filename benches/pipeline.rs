//! Criterion benches of Mote's per-particle pipeline, each beside the fused struct-of-arrays
//! loop doing the same math, and of the implicit solve on a spring grid.
//!
//! - `fountain*/N`: the fountain's pipeline (no emission), at 100k and 1M particles, one
//!   thread and the compute pool;
//! - `drag/<method>`: gravity and drag at 100k particles, stepped by each integrator (its
//!   extra force passes included);
//! - `spring_grid/100x100/<method>`: one step of a 100 x 100 cloth-like spring grid
//!   (`K/m ~ 1e6 1/s^2`, dt = 1/60 s) by the implicit methods (Newton + conjugate gradients).
//!
//! `cargo bench --bench pipeline`; `mote bench` runs the same scenes and writes JSON.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use mote::Integrator;
use mote_bench::{Baseline, Scenario, build_simulation, spring_grid};
use std::time::Duration;

const PARTICLES: [usize; 2] = [100_000, 1_000_000];

fn pipeline(c: &mut Criterion) {
    let pool = mote::parallel::init_compute_pool();
    for scenario in [Scenario::Fountain, Scenario::FountainNoiseless] {
        for n in PARTICLES {
            let mut group = c.benchmark_group(format!("{}/{n}", scenario.name()));
            group
                .sample_size(10)
                .measurement_time(Duration::from_secs(5))
                .throughput(Throughput::Elements(n as u64));
            for parallel in [false, true] {
                let threads = if parallel { pool } else { 1 };
                let mut sim = build_simulation(scenario, n, parallel);
                group.bench_function(BenchmarkId::new("mote", format!("{threads}t")), |b| {
                    b.iter(|| sim.step());
                });
                let mut base = Baseline::new(scenario, n);
                group.bench_function(BenchmarkId::new("fused_soa", format!("{threads}t")), |b| {
                    b.iter(|| base.step(parallel));
                });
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
    for integrator in Integrator::ALL {
        let scenario = Scenario::Drag(integrator);
        let mut sim = build_simulation(scenario, n, false);
        group.bench_function(BenchmarkId::new(scenario.name(), "1t"), |b| {
            b.iter(|| sim.step());
        });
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

criterion_group!(benches, pipeline, integrators, grid);
criterion_main!(benches);
