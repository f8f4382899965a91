//! Determinism contract (after Box2D's `test_determinism`): the fountain stepped N times gives a
//! bit-identical state hash whether the per-particle work runs on one thread or is split over
//! the compute pool, and on every repeat.

use mote::prelude::*;
use mote::snapshot::{particles_by_id, state_hash};

fn fountain_hash(parallel: bool, steps: usize) -> (u64, usize) {
    let settings = mote::preset::fountain();
    let mut sim = Simulation::new(StepConfig {
        dt: settings.dt,
        max_steps_per_frame: 8,
    })
    .unwrap();
    sim.set_parallel(parallel);
    sim.spawn_effect(settings).unwrap();
    for _ in 0..steps {
        sim.step();
    }
    let n = particles_by_id(sim.world_mut()).len();
    (state_hash(sim.world_mut()), n)
}

#[test]
fn same_state_on_one_thread_and_on_the_pool() {
    let threads = mote::parallel::init_compute_pool();
    // 240 steps (4 s): emission, bouncing and sliding, expiry all happen.
    let serial = fountain_hash(false, 240);
    let parallel = fountain_hash(true, 240);
    assert!(serial.1 > 1000, "the scene has particles: {}", serial.1);
    assert_eq!(serial, parallel, "serial vs {threads}-thread pool");
    assert_eq!(parallel, fountain_hash(true, 240), "repeat");
}
