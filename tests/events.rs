//! Collision events reach the game: reading after each `advance` of several steps gives every
//! event of every step, once, in step order; an impact is told from a resting contact.

mod common;

use common::spawn;
use mote::prelude::*;
use mote::{ColliderSettings, CollisionEvent, CollisionSettings, Material, PlaneSettings};

fn bouncing() -> EffectSettings {
    EffectSettings {
        forces: vec![mote::ForceSettings::Gravity(Vec3::new(0.0, -9.81, 0.0))],
        colliders: vec![ColliderSettings::Plane(PlaneSettings {
            normal: Vec3::Y,
            offset: 0.0,
            material: Material {
                restitution: 0.5,
                ..Material::default()
            },
        })],
        collision: CollisionSettings {
            events: true,
            ..CollisionSettings::default()
        },
        ..EffectSettings::default()
    }
}

fn scene(max_steps: u32) -> Simulation {
    let mut sim = Simulation::new(StepConfig {
        dt: 1.0 / 60.0,
        max_steps_per_frame: max_steps,
    })
    .unwrap();
    let (_, id) = sim.spawn_effect(bouncing()).unwrap();
    sim.run_stage(mote::MoteSystems::Emit);
    for i in 0..20u64 {
        let h = 0.2 + 0.05 * i as f32;
        spawn(
            &mut sim,
            id,
            i,
            Vec3::new(i as f32, h, 0.0),
            Vec3::ZERO,
            1.0,
        );
    }
    sim
}

#[test]
fn every_event_of_every_step_reaches_a_game_reading_per_frame() {
    // The reference: one step at a time, this step's events read after each.
    let mut one = scene(8);
    let mut want: Vec<CollisionEvent> = Vec::new();
    for _ in 0..240 {
        one.step();
        want.extend(
            one.world()
                .resource::<mote::CollisionEvents>()
                .events
                .iter()
                .copied(),
        );
    }
    // The game: frames of 3 steps (1/20 s at dt 1/60), drained after each advance.
    let mut game = scene(8);
    let mut got = Vec::new();
    let mut steps = 0;
    while steps < 240 {
        let frame = game.advance(3.0 / 60.0).unwrap();
        steps += frame.steps;
        got.extend(game.drain_collision_events());
    }
    assert_eq!(steps, 240);
    assert!(
        want.len() > 240,
        "particles bounce and then rest: {} events",
        want.len()
    );
    // Entities are spawned in the same order in both worlds, so they are equal too.
    assert_eq!(got, want);
    // Drained once: nothing is left.
    assert!(game.drain_collision_events().is_empty());
}

#[test]
fn impacts_are_told_from_resting_contacts() {
    let mut sim = scene(8);
    let mut per_particle_first: Vec<Option<CollisionEvent>> = vec![None; 20];
    let mut last_second = Vec::new();
    for step in 0..600 {
        sim.step();
        for e in sim.drain_collision_events() {
            let i = sim.world().get::<ParticleId>(e.particle).unwrap().0 as usize;
            per_particle_first[i].get_or_insert(e);
            if step >= 540 {
                last_second.push(e);
            }
        }
    }
    // The first contact of each: falling from h, it meets the ground at sqrt(2 g h) >= 1.98
    // m/s and the response takes out (1 + e) of it: an impact.
    for (i, e) in per_particle_first.iter().enumerate() {
        let e = e.expect("every particle reaches the ground");
        assert!(e.is_impact(), "particle {i}: dv.n = {}", e.normal_dv());
    }
    // Ten seconds later they lie on the ground: every event is a resting contact.
    assert!(!last_second.is_empty());
    for e in &last_second {
        assert!(
            !e.is_impact(),
            "resting contact with dv.n = {}",
            e.normal_dv()
        );
        assert!(e.normal_dv() <= mote::collide::RESTING_SPEED);
    }
}
