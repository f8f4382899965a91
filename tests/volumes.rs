//! Kill and trigger volumes: nobody survives inside a kill volume past the step in which it
//! entered, and each is counted by its reason; a trigger volume reports each crossing into it
//! once (and again only after the particle left and came back).

mod common;

use common::{sim_with, spawn};
use mote::collide::{VolumeAction, VolumeSettings, VolumeShape};
use mote::prelude::*;

fn with_volumes(volumes: Vec<VolumeSettings>) -> EffectSettings {
    EffectSettings {
        volumes,
        ..EffectSettings::default()
    }
}

#[test]
fn nobody_survives_in_a_kill_volume_past_the_step_it_entered() {
    let kill = VolumeSettings {
        shape: VolumeShape::Box {
            min: Vec3::new(1.0, -1.0, -1.0),
            max: Vec3::new(2.0, 1.0, 1.0),
        },
        outside: false,
        action: VolumeAction::Kill,
    };
    let (mut sim, id) = sim_with(with_volumes(vec![kill]), 0.125);
    // 40 particles moving along +x at 1 to 4.9 m/s from x = 0: every one reaches the box.
    for i in 0..40u64 {
        let v = Vec3::new(1.0 + 0.1 * i as f32, 0.0, 0.0);
        spawn(
            &mut sim,
            id,
            i,
            // y in [-0.95, 0.805]: inside the box's y range (-1, 1).
            Vec3::new(0.0, 0.045 * i as f32 - 0.95, 0.0),
            v,
            1.0,
        );
    }
    for _ in 0..40 {
        sim.step();
        let mut q = sim
            .world_mut()
            .query_filtered::<&Position, mote::Particles>();
        for x in q.iter(sim.world()) {
            assert!(
                !kill.contains(x.0),
                "a particle lives on inside the box at {}",
                x.0
            );
        }
    }
    let stats = sim.effect_stats(id).unwrap();
    // The fast ones (v dt > 1 m: 8.1 m/s and up) could jump the 1 m box; none are that fast,
    // so every particle ends a step inside it once.
    assert_eq!(stats.killed_by_volume, 40);
    assert_eq!(stats.alive, 0);
    assert_eq!(stats.spawned - stats.despawned(), u64::from(stats.alive));
}

#[test]
fn an_outside_kill_volume_keeps_particles_within_bounds() {
    let bound = VolumeSettings {
        shape: VolumeShape::Sphere {
            center: Vec3::ZERO,
            radius: 3.0,
        },
        outside: true,
        action: VolumeAction::Kill,
    };
    let (mut sim, id) = sim_with(with_volumes(vec![bound]), 0.125);
    for i in 0..10u64 {
        // Speeds 0.5 .. 5 m/s outwards: after 1 s the faster half is past 3 m.
        let v = Vec3::new(0.5 * (i + 1) as f32, 0.0, 0.0);
        spawn(&mut sim, id, i, Vec3::ZERO, v, 1.0);
    }
    for _ in 0..8 {
        sim.step();
    }
    // After 1 s (8 steps of 1/8 s, exact): x = v t; those with v t >= 3 m are gone.
    let stats = sim.effect_stats(id).unwrap();
    assert_eq!(stats.killed_by_volume, 5, "v = 3, 3.5, 4, 4.5, 5 m/s");
    assert_eq!(stats.alive, 5);
}

#[test]
fn a_trigger_reports_each_crossing_once() {
    let gate = VolumeSettings {
        shape: VolumeShape::HalfSpace {
            normal: Vec3::NEG_X,
            offset: -1.0, // -x < -1: the side x > 1
        },
        outside: false,
        action: VolumeAction::Trigger,
    };
    let (mut sim, id) = sim_with(with_volumes(vec![gate]), 0.125);
    let ps: Vec<_> = (0..20u64)
        .map(|i| {
            let v = Vec3::new(0.5 + 0.1 * i as f32, 0.0, 0.0);
            spawn(&mut sim, id, i, Vec3::ZERO, v, 1.0)
        })
        .collect();
    let mut events = Vec::new();
    for _ in 0..40 {
        let frame = sim.advance(0.125).unwrap();
        assert_eq!(frame.steps, 1);
        events.extend(sim.drain_volume_events());
    }
    // Each particle crosses x = 1 once, at the step where x0 <= 1 < x.
    assert_eq!(events.len(), 20);
    for p in &ps {
        assert_eq!(events.iter().filter(|e| e.particle == *p).count(), 1);
    }
    assert!(events.iter().all(|e| e.volume == 0 && e.effect == id));
    // Nothing is killed by a trigger.
    assert_eq!(sim.effect_stats(id).unwrap().alive, 20);
}

#[test]
fn bad_volumes_are_errors_at_their_fields() {
    let settings = with_volumes(vec![
        VolumeSettings {
            shape: VolumeShape::Sphere {
                center: Vec3::ZERO,
                radius: -1.0,
            },
            outside: false,
            action: VolumeAction::Kill,
        },
        VolumeSettings {
            shape: VolumeShape::Box {
                min: Vec3::ONE,
                max: Vec3::ZERO,
            },
            outside: false,
            action: VolumeAction::Trigger,
        },
    ]);
    let paths: Vec<String> = settings
        .validate()
        .unwrap_err()
        .0
        .into_iter()
        .map(|i| i.path)
        .collect();
    assert!(
        paths.contains(&"volumes[0].shape.Sphere.radius".to_owned()),
        "{paths:?}"
    );
    assert!(
        paths.contains(&"volumes[1].shape.Box.max".to_owned()),
        "{paths:?}"
    );
}
