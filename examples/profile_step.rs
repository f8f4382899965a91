//! Steps one benchmark scene for callgrind: `cargo build --profile profiling --example
//! profile_step`, then `valgrind --tool=callgrind target/profiling/examples/profile_step
//! fountain_noiseless 100000 10`. Arguments: scene name, particles, steps (one thread).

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
    sim.step();
    for _ in 0..steps {
        sim.step();
    }
    println!("{}", sim.world().entities().len());
}
