//! The accumulate-forces stage's part of spring networks ([`crate::network`]): their springs'
//! forces, attaching a network to an effect, and despawning networks whose effect is gone.

use bevy_ecs::prelude::*;
use glam::Vec3;

use crate::components::{EffectId, Force, Position, Velocity};
pub use crate::network::{Anchor, NetworkError, Spring, SpringNetwork, SpringNode};

/// Adds a network to `effect`: checks that every node is a particle of that effect and in no
/// other network, and that the effect's integrator stays stable with the network's springs at
/// the world's step ([`NetworkError::Unstable`], with the numbers and the fix); marks the
/// nodes, and spawns the network's entity (returned).
pub fn attach_spring_network(
    world: &mut World,
    effect: EffectId,
    network: SpringNetwork,
) -> Result<Entity, NetworkError> {
    let entity = attach_spring_network_unchecked(world, effect, network)?;
    // The effect's method must stay stable with the network (the advisor's verdict at the
    // world's step, as `Simulation::stability` gives it); otherwise the attach is undone.
    if let Some(verdict) = crate::step::effect_stability(world, effect, None)
        && !verdict.is_stable()
    {
        let integrator = world
            .query::<(&crate::effect::Effect, &EffectId)>()
            .iter(world)
            .find(|(_, e)| **e == effect)
            .map(|(s, _)| s.settings().integrator)
            .unwrap_or_default();
        world.despawn(entity);
        world.flush();
        return Err(NetworkError::Unstable(verdict.unstable_message(integrator)));
    }
    Ok(entity)
}

/// [`attach_spring_network`] without the stability check: for experiments and benchmarks
/// that run a network at a step its integrator is unstable at on purpose. Every such step is
/// counted in [`SolverStats::unstable_steps`](crate::SolverStats::unstable_steps).
pub fn attach_spring_network_unchecked(
    world: &mut World,
    effect: EffectId,
    network: SpringNetwork,
) -> Result<Entity, NetworkError> {
    for (i, &node) in network.nodes.iter().enumerate() {
        let Ok(e) = world.get_entity(node) else {
            return Err(NetworkError::NotAParticle(i, effect));
        };
        if e.get::<EffectId>() != Some(&effect) || !e.contains::<Position>() {
            return Err(NetworkError::NotAParticle(i, effect));
        }
        if e.contains::<SpringNode>() {
            return Err(NetworkError::AlreadyInNetwork(i));
        }
    }
    let mut unique = network.nodes.clone();
    unique.sort_unstable();
    if let Some(w) = unique.windows(2).position(|w| w[0] == w[1]) {
        let dup = network
            .nodes
            .iter()
            .rposition(|&n| n == unique[w])
            .unwrap_or(w);
        return Err(NetworkError::AlreadyInNetwork(dup));
    }
    let nodes = network.nodes.clone();
    let entity = world
        .spawn((network, effect, crate::network::NetworkSolve::default()))
        .id();
    for (i, node) in nodes.into_iter().enumerate() {
        world.entity_mut(node).insert(SpringNode {
            network: entity,
            index: i as u32,
        });
    }
    Ok(entity)
}

/// Gathers a network's node states; a node that is gone, or whose position is outside the
/// world bound or velocity not finite ([`crate::bounds`]), reads as absent: its springs and
/// anchors do not act (the integrate stage then condemns it).
pub(crate) fn gather_states(
    network: &SpringNetwork,
    nodes: &Query<(&Position, &Velocity, &mut Force), With<SpringNode>>,
    x: &mut Vec<Vec3>,
    v: &mut Vec<Vec3>,
    present: &mut Vec<bool>,
) {
    x.clear();
    v.clear();
    present.clear();
    for &node in &network.nodes {
        match nodes.get(node) {
            Ok((p, vel, _)) if crate::bounds::in_world(p.0) && vel.0.is_finite() => {
                x.push(p.0);
                v.push(vel.0);
                present.push(true);
            }
            _ => {
                x.push(Vec3::ZERO);
                v.push(Vec3::ZERO);
                present.push(false);
            }
        }
    }
}

/// Gathered node states of one network: positions, velocities, presence, forces.
pub type SpringScratch = (Vec<Vec3>, Vec<Vec3>, Vec<bool>, Vec<Vec3>);

/// Accumulate-forces stage, built-in part: adds every network's spring and anchor forces to its
/// nodes. Springs touching a node that was despawned are skipped. Reads position and velocity;
/// writes force.
pub fn accumulate_spring_forces(
    networks: Query<(&SpringNetwork, &EffectId)>,
    mut nodes: Query<(&Position, &Velocity, &mut Force), With<SpringNode>>,
    passes: Res<crate::plan::IntegrationPasses>,
    condemned: Option<Res<crate::plan::Condemned>>,
    mut scratch: Local<SpringScratch>,
) {
    let (x, v, present, f) = &mut *scratch;
    for (network, effect) in &networks {
        if !passes.wants_forces(effect.index()) {
            continue;
        }
        gather_states(network, &nodes, x, v, present);
        // A node the integrate stage left out of the solve this step acts on nobody: the
        // forces stay consistent with the solve's matrix.
        if let Some(condemned) = &condemned
            && !condemned.0.is_empty()
        {
            for (p, node) in present.iter_mut().zip(&network.nodes) {
                *p &= !condemned.0.contains(node);
            }
        }
        f.clear();
        f.resize(x.len(), Vec3::ZERO);
        network.forces_of_present(x, v, present, f);
        for (&node, f) in network.nodes.iter().zip(f.iter()) {
            if let Ok((_, _, mut force)) = nodes.get_mut(node) {
                force.0 += *f;
            }
        }
    }
}

/// Emit stage: despawns the spring networks whose effect is gone (their nodes are then free
/// particles of a gone effect, which the lifecycle stage removes as orphans).
pub fn despawn_orphan_networks(
    mut commands: Commands,
    networks: Query<(Entity, &EffectId), With<SpringNetwork>>,
    table: Res<crate::effect::EffectTable>,
) {
    for (entity, effect) in &networks {
        if !table.is_live(*effect) {
            commands.entity(entity).despawn();
        }
    }
}
