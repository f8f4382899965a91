//! Lifecycle stage: age, kill, remove invalid state, cull to capacity.
//!
//! Per particle, in this order:
//! 1. `age += dt`;
//! 2. a particle whose position, velocity or force is not finite, or whose mass is not finite
//!    and > 0, is removed and counted in [`EffectStats::invalid`](crate::EffectStats::invalid):
//!    bad state never spreads, and never goes unreported;
//! 3. a particle with `age >= lifetime` is despawned (counted as expired);
//! 4. a particle whose effect no longer exists is despawned (counted in
//!    [`EffectTable`]'s orphan count).
//!
//! Then, per effect, if more particles are alive than its capacity (the capacity was lowered
//! by a hot reload), the oldest (lowest [`ParticleId`]) are culled.

use bevy_ecs::prelude::*;

use crate::components::{Age, EffectId, Force, Lifetime, Mass, ParticleId, Position, Velocity};
use crate::effect::EffectTable;
use crate::simulation::SimClock;

/// Particles removed because their effect was gone.
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct OrphanCount(pub u64);

/// Whether a particle's state is usable: every value finite, mass > 0.
#[must_use]
#[inline]
pub fn state_is_valid(x: &Position, v: &Velocity, f: &Force, m: &Mass) -> bool {
    x.0.is_finite() && v.0.is_finite() && f.0.is_finite() && m.0.is_finite() && m.0 > 0.0
}

/// Lifecycle stage, built-in part.
#[allow(clippy::type_complexity)]
pub fn lifecycle(
    mut commands: Commands,
    mut q: Query<(
        Entity,
        &ParticleId,
        &EffectId,
        &mut Age,
        &Lifetime,
        &Position,
        &Velocity,
        &Force,
        &Mass,
    )>,
    mut table: ResMut<EffectTable>,
    mut orphans: ResMut<OrphanCount>,
    clock: Res<SimClock>,
) {
    let dt = clock.dt as f32;
    let bound = table.id_bound();
    let mut alive = vec![0u32; bound];
    let mut expired = vec![0u64; bound];
    let mut invalid = vec![0u64; bound];
    let mut over: Vec<bool> = vec![false; bound];
    let mut doomed = Vec::new();
    for (entity, _, &effect, mut age, life, x, v, f, m) in &mut q {
        let i = effect.index();
        if !table.is_live(effect) {
            orphans.0 += 1;
            doomed.push(entity);
            continue;
        }
        age.0 += dt;
        if !state_is_valid(x, v, f, m) {
            invalid[i] += 1;
            doomed.push(entity);
        } else if age.0 >= life.0 {
            expired[i] += 1;
            doomed.push(entity);
        } else {
            alive[i] += 1;
        }
    }
    for (i, slot_over) in over.iter_mut().enumerate() {
        if let Some(slot) = table.slot_mut(EffectId(i as u32)) {
            slot.stats.expired += expired[i];
            slot.stats.invalid += invalid[i];
            slot.stats.alive = alive[i];
            *slot_over = alive[i] > slot.params.capacity;
        }
    }
    if over.iter().any(|&o| o) {
        cull_to_capacity(&mut commands, &q, &mut table, &over, &doomed);
    }
    for entity in doomed {
        commands.entity(entity).despawn();
    }
}

/// Despawns the oldest surviving particles of each over-capacity effect.
#[allow(clippy::type_complexity)]
fn cull_to_capacity(
    commands: &mut Commands,
    q: &Query<(
        Entity,
        &ParticleId,
        &EffectId,
        &mut Age,
        &Lifetime,
        &Position,
        &Velocity,
        &Force,
        &Mass,
    )>,
    table: &mut EffectTable,
    over: &[bool],
    doomed: &[Entity],
) {
    let doomed: std::collections::HashSet<Entity> = doomed.iter().copied().collect();
    let mut survivors: Vec<(EffectId, ParticleId, Entity)> = q
        .iter()
        .filter(|(e, _, effect, ..)| over[effect.index()] && !doomed.contains(e))
        .map(|(e, id, effect, ..)| (*effect, *id, e))
        .collect();
    survivors.sort_unstable_by_key(|&(effect, id, _)| (effect, std::cmp::Reverse(id)));
    let mut kept = vec![0u32; over.len()];
    for (effect, _, entity) in survivors {
        let Some(slot) = table.slot_mut(effect) else {
            continue;
        };
        if kept[effect.index()] < slot.params.capacity {
            kept[effect.index()] += 1;
        } else {
            commands.entity(entity).despawn();
            slot.stats.culled += 1;
            slot.stats.alive -= 1;
        }
    }
}
