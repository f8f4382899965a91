//! Steps one benchmark scene for callgrind: `cargo build --profile profiling --example
//! profile_step`, then `valgrind --tool=callgrind target/profiling/examples/profile_step
//! fountain_noiseless 100000 10`. Arguments: scene name, particles, steps (one thread; `MOTE_THREADS=2` for the compute pool).

use mote_bench::{Scenario, build_simulation};

fn main() {
    let mut args = std::env::args().skip(1);
    let name = args.next().unwrap_or_else(|| "fountain_noiseless".into());
    let n: usize = args.next().and_then(|s| s.parse().ok()).unwrap_or(100_000);
    let steps: usize = args.next().and_then(|s| s.parse().ok()).unwrap_or(10);
    let scenario = Scenario::ALL
        .into_iter()
        .find(|s| s.name() == name)
        .expect("known scene");
    mote::parallel::init_compute_pool();
    let mut sim = build_simulation(scenario, n, false);
    let parallel = std::env::var("MOTE_THREADS").is_ok_and(|t| t != "1");
    sim.set_parallel(parallel);
    sim.step();
    let start = std::time::Instant::now();
    for _ in 0..steps {
        sim.step();
    }
    let ns = start.elapsed().as_secs_f64() * 1e9 / (steps * n) as f64;
    println!("{name} {n} particles: {ns:.2} ns per particle-step (parallel: {parallel})");
    // Each stage alone (`MOTE_STAGES=1`): ns per particle per run of that stage.
    if std::env::var("MOTE_STAGES").is_ok() {
        for stage in mote::MoteSystems::ALL {
            let start = std::time::Instant::now();
            for _ in 0..steps {
                sim.run_stage(stage);
            }
            let ns = start.elapsed().as_secs_f64() * 1e9 / (steps * n) as f64;
            println!("  {stage:?}: {ns:.2} ns");
        }
    }
}
