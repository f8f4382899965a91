//! Every preset under `assets/presets/` parses, validates and runs: two seconds of simulation
//! at its own `dt`, every particle's state finite, and no solver step left unconverged.

mod common;

use mote::prelude::*;

#[test]
fn every_shipped_preset_runs_two_seconds_finite() {
    let dir = format!("{}/assets/presets", env!("CARGO_MANIFEST_DIR"));
    let mut names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "ron"))
        .collect();
    names.sort();
    assert!(names.len() >= 6, "{names:?}");
    for path in names {
        let settings =
            mote::preset::load_preset(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let dt = settings.dt;
        let (mut sim, id) = common::sim_with(settings, dt);
        let steps = (2.0 / dt).ceil() as u32;
        for _ in 0..steps {
            sim.step();
        }
        let mut q = sim.world_mut().query::<(&Position, &Velocity)>();
        let mut n = 0;
        for (x, v) in q.iter(sim.world()) {
            assert!(x.0.is_finite() && v.0.is_finite(), "{}", path.display());
            n += 1;
        }
        assert!(n > 0, "{}: no particles", path.display());
        let stats = sim.effect_stats(id).unwrap();
        assert_eq!(
            stats.solver.unconverged,
            0,
            "{}: {:?}",
            path.display(),
            stats.solver
        );
    }
}
