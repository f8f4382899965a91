//! Criterion benches of the fountain's per-particle pipeline (no emission): Mote's ECS stages
//! beside the fused struct-of-arrays loop doing the same math, on one thread and on the compute
//! pool. `cargo bench --bench pipeline`; `mote bench` runs the same scenes at 100k and 1M.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use mote_bench::{Baseline, Scenario, build_simulation};
use std::time::Duration;

const PARTICLES: [usize; 2] = [100_000, 1_000_000];

fn pipeline(c: &mut Criterion) {
    let pool = mote::parallel::init_compute_pool();
    for scenario in Scenario::ALL {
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

criterion_group!(benches, pipeline);
criterion_main!(benches);
