//! Helpers shared by the root tests: scenes built from plain settings.

#![allow(dead_code)]

use mote::prelude::*;
use mote::{EffectId, ParticleBundle};

/// A simulation at `dt` with one effect from `settings`, whose table entry is loaded (the emit
/// stage has run once).
pub fn sim_with(settings: EffectSettings, dt: f64) -> (Simulation, EffectId) {
    let mut sim = Simulation::new(StepConfig {
        dt,
        max_steps_per_frame: 8,
    })
    .expect("valid dt");
    let (_, id) = sim.spawn_effect(settings).expect("valid settings");
    sim.run_stage(MoteSystems::Emit);
    (sim, id)
}

/// Spawns one particle with a lifetime that never ends during a test.
pub fn spawn(
    sim: &mut Simulation,
    effect: EffectId,
    id: u64,
    x: Vec3,
    v: Vec3,
    m: f32,
) -> bevy_ecs::entity::Entity {
    sim.world_mut()
        .spawn(ParticleBundle::new(ParticleId(id), effect, x, v, m, 1.0e9))
        .id()
}

/// Number of particle entities in the world.
pub fn particle_count(sim: &mut Simulation) -> usize {
    sim.world_mut()
        .query::<&ParticleId>()
        .iter(sim.world())
        .count()
}

/// The entity of an effect.
pub fn effect_entity(sim: &mut Simulation, effect: EffectId) -> bevy_ecs::entity::Entity {
    let mut q = sim
        .world_mut()
        .query::<(bevy_ecs::entity::Entity, &mote::Effect, &EffectId)>();
    q.iter(sim.world())
        .find(|(_, _, id)| **id == effect)
        .map(|(e, ..)| e)
        .expect("effect entity exists")
}
