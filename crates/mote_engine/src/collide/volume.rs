//! Kill and trigger volumes of an effect: regions (inside or outside a sphere, a box, or one
//! side of a plane) that remove the particles ending a (sub)step in them, or report each
//! particle that crosses into them.
//!
//! Tested at the end of each collide pass, after the collision response, on the particle's
//! position `x` and its position at the start of the (sub)step `x0` ([`PreviousPosition`]):
//! - **Kill**: `x` in the region: the particle is removed by the lifecycle stage of the same
//!   step, counted in [`PopulationCounts::killed_by_volume`](crate::components::PopulationCounts::killed_by_volume).
//!   No particle survives in a kill volume past the step in which it entered.
//! - **Trigger**: `x0` outside the region and `x` in it: one [`VolumeEvent`] (particle,
//!   effect, volume index, time from the step's start), in [`VolumeEvents`], which keeps every
//!   step's events for the game as [`CollisionEvents`](super::CollisionEvents) does. A particle
//!   spawned inside a trigger volume does not report until it leaves and comes back.

use bevy_ecs::prelude::*;
use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::components::{EffectId, PerEffect, Position, PreviousPosition, VolumeKills};
use crate::plan::IntegrationPasses;
use crate::validate::Validator;

/// The shape of a volume.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum VolumeShape {
    /// A ball: `|x - center| < radius` (m).
    Sphere {
        /// Centre (m).
        center: Vec3,
        /// Radius (m), > 0.
        radius: f32,
    },
    /// An axis-aligned box: `min < x < max` on every axis (m).
    Box {
        /// Lowest corner (m).
        min: Vec3,
        /// Highest corner (m), above `min` on every axis.
        max: Vec3,
    },
    /// One side of a plane: `n . x < offset` (`n` the unit normal; the side the normal points
    /// away from).
    HalfSpace {
        /// Normal (normalised on use).
        normal: Vec3,
        /// Offset along the normal (m).
        offset: f32,
    },
}

/// What a volume does.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum VolumeAction {
    /// Removes the particles in it.
    #[default]
    Kill,
    /// Reports the particles crossing into it.
    Trigger,
}

/// One volume of an effect, as written in presets.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VolumeSettings {
    /// The shape.
    pub shape: VolumeShape,
    /// The region is outside the shape instead of inside (a kill volume that keeps particles
    /// within bounds). Default false.
    #[serde(default)]
    pub outside: bool,
    /// Kill (default) or trigger.
    #[serde(default)]
    pub action: VolumeAction,
}

impl VolumeSettings {
    /// Checks the shape.
    pub fn validate(&self, v: &mut Validator) {
        v.field("shape", |v| match self.shape {
            VolumeShape::Sphere { center, radius } => v.field("Sphere", |v| {
                v.point("center", center);
                v.size("radius", radius.into());
            }),
            VolumeShape::Box { min, max } => v.field("Box", |v| {
                if v.point("min", min) && v.point("max", max) && !min.cmplt(max).all() {
                    v.fail("max", "max must be above min on every axis");
                }
            }),
            VolumeShape::HalfSpace { normal, offset } => v.field("HalfSpace", |v| {
                v.direction("normal", normal);
                v.finite("offset", offset.into());
            }),
        });
    }

    /// Whether `x` (m) is in the volume's region.
    #[must_use]
    #[inline]
    pub fn contains(&self, x: Vec3) -> bool {
        let inside = match self.shape {
            VolumeShape::Sphere { center, radius } => {
                (x - center).length_squared() < radius * radius
            }
            VolumeShape::Box { min, max } => x.cmpgt(min).all() && x.cmplt(max).all(),
            VolumeShape::HalfSpace { normal, offset } => normal.normalize_or_zero().dot(x) < offset,
        };
        inside != self.outside
    }
}

/// A particle crossed into a trigger volume.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VolumeEvent {
    /// The particle.
    pub particle: Entity,
    /// Its effect.
    pub effect: EffectId,
    /// The volume's index in the effect's `volumes`.
    pub volume: u32,
    /// The end of the (sub)step in which it crossed, from the start of the step (s).
    pub time: f32,
}

/// Trigger events: the current step's and, for the game, every step's since the last
/// [`drain`](super::StepEvents::drain) (as [`CollisionEvents`](super::CollisionEvents)).
pub type VolumeEvents = super::StepEvents<VolumeEvent>;

/// The compiled volumes of one effect (kept in [`PerEffect<Volumes>`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Volumes(pub Vec<VolumeSettings>);

/// Emit stage: the last step's trigger events join the game's queue.
pub fn begin_volume_step(mut events: ResMut<VolumeEvents>) {
    events.begin_step();
}

/// Collide stage, after the collision response: kills and triggers (see the module doc).
pub fn apply_volumes(
    particles: Query<(Entity, &Position, &PreviousPosition, &EffectId)>,
    table: Res<PerEffect<Volumes>>,
    passes: Res<IntegrationPasses>,
    mut kills: ResMut<VolumeKills>,
    mut events: ResMut<VolumeEvents>,
) {
    if table.iter().all(|(_, v)| v.0.is_empty()) {
        return;
    }
    let before = events.events.len();
    for (entity, x, x0, effect) in &particles {
        let Some(volumes) = table.get(*effect) else {
            continue;
        };
        // Only when the effect stepped in this substep.
        let Some(dt) = passes
            .steps(effect.index())
            .or((!passes.in_step).then_some(0.0))
        else {
            continue;
        };
        let time = if passes.in_step {
            (passes.substep + 1) as f32 * dt
        } else {
            0.0
        };
        for (i, v) in volumes.0.iter().enumerate() {
            let now = v.contains(x.0);
            match v.action {
                VolumeAction::Kill if now => {
                    kills.0.insert(entity);
                }
                VolumeAction::Trigger if now && !v.contains(x0.0) => {
                    events.events.push(VolumeEvent {
                        particle: entity,
                        effect: *effect,
                        volume: i as u32,
                        time,
                    });
                }
                _ => {}
            }
        }
    }
    if events.events.len() > before {
        events.events[before..].sort_by(|a, b| {
            (a.particle, a.volume)
                .cmp(&(b.particle, b.volume))
                .then(a.time.total_cmp(&b.time))
        });
    }
}
