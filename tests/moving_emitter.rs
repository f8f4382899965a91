//! Emitters that move: one following an entity takes its position at each emit stage; a
//! moving emitter's particles are spread along its path over the step, so that each one's
//! position back-propagated by its age along its velocity lies on that path; they inherit the
//! stated fraction of the emitter's velocity.

mod common;

use common::sim_with;
use mote::prelude::*;
use mote::{EmitterSettings, Span};

fn trail(inherit: f32) -> EffectSettings {
    EffectSettings {
        capacity: 100_000,
        emitters: vec![EmitterSettings {
            rate: 800.0, // 100 a step at dt 1/8
            speed: Span(0.0, 0.0),
            mass: Span(1.0, 1.0),
            lifetime: Span(1.0e6, 1.0e6),
            inherit_velocity: inherit,
            ..EmitterSettings::default()
        }],
        ..EffectSettings::default()
    }
}

#[test]
fn a_followed_entity_leaves_a_continuous_trail_on_its_path() {
    for inherit in [0.0f32, 0.5, 1.0] {
        let dt = 0.125;
        let (mut sim, id) = sim_with(trail(inherit), dt);
        let u = Vec3::new(4.0, 0.0, 2.0); // m/s
        let target = sim.world_mut().spawn(Position(Vec3::ZERO)).id();
        sim.emitter_mut(id, 0).unwrap().follow = Some(target);
        // The entity moves by u dt before each step.
        let mut p = Vec3::ZERO;
        let mut paths = Vec::new();
        for _ in 0..5 {
            let p0 = p;
            p += u * dt as f32;
            sim.world_mut().get_mut::<Position>(target).unwrap().0 = p;
            sim.run_stage(MoteSystems::Emit);
            paths.push((p0, p));
            // Check the particles just emitted (the newest 100) before they move on.
            let mut q = sim
                .world_mut()
                .query_filtered::<(&ParticleId, &Position, &Velocity, &Age), mote::Particles>();
            let mut rows: Vec<_> = q
                .iter(sim.world())
                .map(|(i, x, v, a)| (i.0, x.0, v.0, a.0))
                .collect();
            rows.sort_by_key(|r| r.0);
            let fresh = &rows[rows.len() - 100..];
            let (a, b) = (p0, p);
            for &(_, x, v, age) in fresh {
                // Inherited velocity: the fraction of u (the drawn speed is 0).
                assert!((v - inherit * u).length() <= 1e-6, "v {v}");
                // Back along its velocity by its age: on the segment [a, b].
                let birth = x - v * age as f32;
                let t = (birth - a).dot(b - a) / (b - a).length_squared();
                let off = (birth - (a + t * (b - a))).length();
                assert!(
                    off <= 1e-5 && (-1e-5..=1.0 + 1e-5).contains(&t),
                    "{birth} off {a}..{b}"
                );
                assert!(age >= 0.0 && age <= dt);
            }
            // Spread: births cover the segment evenly (fractions (j + 1/2) / 100).
            let mut ts: Vec<f32> = fresh
                .iter()
                .map(|&(_, x, v, age)| {
                    let birth = x - v * age as f32;
                    (birth - a).dot(b - a) / (b - a).length_squared()
                })
                .collect();
            ts.sort_by(f32::total_cmp);
            assert!(ts[0] < 0.01 && ts[99] > 0.99, "{} .. {}", ts[0], ts[99]);
            // The rest of the step (the emitted particles integrate; nothing acts on them).
            for &s in &MoteSystems::ALL[1..] {
                sim.run_stage(s);
            }
            mote::simulation::advance_clock(sim.world_mut());
        }
        assert_eq!(
            sim.effect_stats(id).unwrap().spawned,
            600,
            "inherit {inherit}"
        );
    }
}

#[test]
fn an_emitter_whose_entity_is_gone_stays_and_stops_following() {
    let (mut sim, id) = sim_with(trail(0.0), 0.125);
    let target = sim
        .world_mut()
        .spawn(Position(Vec3::new(1.0, 2.0, 3.0)))
        .id();
    sim.emitter_mut(id, 0).unwrap().follow = Some(target);
    sim.step();
    sim.world_mut().despawn(target);
    sim.step();
    let e = sim.emitter_mut(id, 0).unwrap();
    assert_eq!(e.settings.position, Vec3::new(1.0, 2.0, 3.0));
    assert_eq!(e.follow, None);
}
