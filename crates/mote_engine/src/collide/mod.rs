//! Collide stage: interference detection against the effect's colliders and the collision
//! response, by the notes' numerical implementation 1:
//!
//! 1. the integrator has produced the candidate `x(t + dt)` (and saved `x(t)`);
//! 2. if `x(t + dt)` is inside a collider (`phi < 0`), take the normal `n` there;
//! 3. apply the response formulas ([`collision_response`]: restitution, dry friction) to the
//!    step's average velocity `v = (x(t + dt) - x(t)) / dt`;
//! 4. replay `x(t + dt) = x(t) + dt v'`.
//!
//! The stored velocity gets the same change `v' - v` (for symplectic Euler it equals the
//! average velocity; for forward Euler it does not). If the replayed position is still inside
//! (the particle started inside), it is projected onto the surface, so after this stage no
//! particle is inside a collider. Interference detection works while `v dt < w / 2` for an
//! obstacle of width `w`: fine for the ground, thick objects and slow particles. Its error is
//! O(dt): particles bounce from slightly off the surface.

mod plane;
mod response;

pub use plane::{Plane, PlaneSettings};
pub use response::{Material, collision_response, dry_friction};

use bevy_ecs::prelude::*;
use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::components::{EffectId, Position, PreviousPosition, Velocity};
use crate::effect::EffectTable;
use crate::integrate::IntegrationPasses;
use crate::parallel::{Parallelism, for_each_table, par_for_slices};
use crate::validate::Validator;

/// A collider of an effect, as written in presets.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum ColliderSettings {
    /// An infinite plane (default: the ground `y = 0`).
    Plane(PlaneSettings),
}

impl ColliderSettings {
    /// Checks the collider's parameters.
    pub fn validate(&self, v: &mut Validator) {
        match self {
            ColliderSettings::Plane(p) => p.validate(v),
        }
    }
}

/// An effect's colliders, ready for the per-particle loop.
#[derive(Clone, Debug, Default)]
pub struct CompiledColliders {
    /// Planes, resolved in order.
    pub planes: Vec<Plane>,
}

impl CompiledColliders {
    /// From settings.
    #[must_use]
    pub fn compile(colliders: &[ColliderSettings]) -> Self {
        let mut out = Self::default();
        for c in colliders {
            match c {
                ColliderSettings::Plane(p) => out.planes.push(Plane::new(p)),
            }
        }
        out
    }

    /// Whether there is nothing to collide with.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.planes.is_empty()
    }

    /// Numerical implementation 1 for one particle over a step of `dt` (s) from `x0`; updates
    /// the candidate position `x` and the stored velocity `v`. Returns whether any collider
    /// responded.
    ///
    /// `velocity_is_average`: the integrator's stored velocity is the step's average velocity
    /// (`x(t + dt) = x(t) + dt v(t + dt)`, as in symplectic Euler, velocity first). Then the
    /// stored velocity becomes the responded average exactly, rather than receiving the
    /// change `v' - v` computed from rounded positions (so a particle stopped by static
    /// friction reads exactly zero velocity). Otherwise it receives that change.
    #[inline]
    pub fn resolve(
        &self,
        x0: Vec3,
        x: &mut Vec3,
        v: &mut Vec3,
        dt: f32,
        velocity_is_average: bool,
    ) -> bool {
        let mut hit = false;
        for plane in &self.planes {
            let phi = plane.signed_distance(*x);
            if phi >= 0.0 {
                continue;
            }
            hit = true;
            let n = plane.normal;
            let avg = (*x - x0) / dt;
            let after = collision_response(avg, n, &plane.material);
            if velocity_is_average {
                *v = after;
            } else {
                *v += after - avg;
            }
            *x = x0 + dt * after;
            let phi = plane.signed_distance(*x);
            if phi < 0.0 {
                *x -= phi * n;
            }
        }
        hit
    }
}

/// Collide stage, built-in part. Reads previous position; writes position and velocity.
pub fn collide_particles(
    mut q: Query<(&mut Position, &PreviousPosition, &mut Velocity, &EffectId)>,
    table: Res<EffectTable>,
    passes: Res<IntegrationPasses>,
    par: Res<Parallelism>,
) {
    let table = &*table;
    let passes = &*passes;
    if table
        .iter()
        .all(|(_, slot)| slot.params.colliders.is_empty())
    {
        return;
    }
    for_each_table!(q, |(mut xs, x0s, mut vs, effects)| {
        let data = (&mut *xs, x0s, &mut *vs, effects);
        par_for_slices(par.parallel, data, |(xs, x0s, vs, effects)| {
            let mut lookup = table.lookup();
            for (((x, x0), v), e) in xs.iter_mut().zip(x0s).zip(vs.iter_mut()).zip(effects) {
                let Some(p) = lookup.params(*e) else {
                    continue;
                };
                // The effect's (sub)step length, if it steps in this substep.
                let Some(dt) = passes.steps(e.index()) else {
                    continue;
                };
                if dt <= 0.0 || p.colliders.is_empty() {
                    continue;
                }
                let average = p.integrator.velocity_is_average();
                p.colliders.resolve(x0.0, &mut x.0, &mut v.0, dt, average);
            }
        });
    });
}
