//! Hot reload from files: saving a changed preset changes the running effect within one step
//! and keeps every particle; saving a broken one keeps the old effect and reports where the
//! problem is.

use std::time::{Duration, Instant};

use mote_engine::{EffectId, Emitter, MoteSystems, Simulation, StepConfig};
use mote_preset::{PresetError, PresetWatcher, parse_preset};

const PRESET: &str = "(\n    name: \"w\",\n    dt: 0.125,\n    emitters: [\n        (rate: 8.0, speed: (0.0, 0.0), mass: (1.0, 1.0), lifetime: (100.0, 100.0)),\n    ],\n)\n";

fn count(sim: &mut Simulation) -> usize {
    sim.world_mut()
        .query::<&mote_engine::ParticleId>()
        .iter(sim.world())
        .count()
}

fn rate(sim: &mut Simulation) -> f64 {
    let mut q = sim.world_mut().query::<&Emitter>();
    q.iter(sim.world()).next().unwrap().settings.rate
}

/// Polls until the watcher reports (file events arrive asynchronously), for at most 5 s.
fn wait(w: &mut PresetWatcher, sim: &mut Simulation, id: EffectId) -> Result<(), PresetError> {
    let start = Instant::now();
    loop {
        if let Some(r) = w.apply(sim.world_mut(), id) {
            return r;
        }
        assert!(
            start.elapsed() < Duration::from_secs(5),
            "no file event within 5 s"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn saved_edits_reload_the_effect_and_broken_ones_keep_it() {
    let dir = std::env::temp_dir().join(format!("mote_watch_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("w.ron");
    std::fs::write(&path, PRESET).unwrap();
    let mut sim = Simulation::new(StepConfig {
        dt: 0.125,
        max_steps_per_frame: 8,
    })
    .unwrap();
    let (_, id) = sim
        .spawn_effect(parse_preset(PRESET, "w.ron").unwrap())
        .unwrap();
    let mut watcher = PresetWatcher::new(&path).unwrap();
    assert!(watcher.apply(sim.world_mut(), id).is_none(), "no edit yet");
    for _ in 0..4 {
        sim.step();
    }
    let before = count(&mut sim);
    assert_eq!(before, 4, "8/s at 1/8 s: one a step");

    // A valid edit: 24 particles/s.
    std::fs::write(&path, PRESET.replace("rate: 8.0", "rate: 24.0")).unwrap();
    wait(&mut watcher, &mut sim, id).unwrap();
    sim.step();
    assert_eq!(rate(&mut sim), 24.0);
    // Every particle kept, and this step emitted 24 / 8 = 3.
    assert_eq!(count(&mut sim), before + 3);

    // A broken edit (a negative mass on line 5): the error names its place, the effect stays.
    let broken = PRESET
        .replace("rate: 8.0", "rate: 24.0")
        .replace("mass: (1.0, 1.0)", "mass: (-1.0, 1.0)");
    std::fs::write(&path, &broken).unwrap();
    let err = wait(&mut watcher, &mut sim, id).unwrap_err();
    let d = err.diagnostics();
    assert_eq!(d.len(), 1, "{err}");
    assert_eq!(d[0].path, "emitters[0].mass");
    // Line 5: `        (rate: 24.0, speed: (0.0, 0.0), mass: (-1.0, 1.0), ...`: the mass at column 47.
    let line = broken.lines().nth(4).unwrap();
    assert_eq!(line.find("(-1.0").unwrap() + 1, 47);
    assert_eq!((d[0].at.line, d[0].at.col), (5, 47), "{err}");
    let n = count(&mut sim);
    sim.step();
    assert_eq!(rate(&mut sim), 24.0, "the old effect keeps running");
    assert_eq!(count(&mut sim), n + 3);

    // A syntax error is reported too, and fixing it reloads.
    std::fs::write(&path, "(\n    name: \"w\",\n    dt: 0.125,\n    @@@\n)\n").unwrap();
    match wait(&mut watcher, &mut sim, id) {
        Err(PresetError::Parse(d)) => assert_eq!((d.at.line, d.at.col), (4, 5)),
        other => panic!("expected a parse error, got {other:?}"),
    }
    std::fs::write(&path, PRESET).unwrap();
    wait(&mut watcher, &mut sim, id).unwrap();
    sim.run_stage(MoteSystems::Emit);
    assert_eq!(rate(&mut sim), 8.0);
    std::fs::remove_dir_all(&dir).ok();
}
