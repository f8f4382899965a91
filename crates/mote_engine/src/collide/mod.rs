//! Collide stage: interference detection against the effect's colliders (planes, then
//! spheres, boxes and capsules: [`ColliderSettings`], geometry in [`shapes`]) and the collision
//! response, by the notes' numerical implementation 1:
//!
//! 1. the integrator has produced the candidate `x(t + dt)` (and saved `x(t)`);
//! 2. if `x(t + dt)` is inside a collider (`phi < 0`), take the normal `n` there (for
//!    spheres, boxes and capsules: where the step's segment entered, see `entry_point`);
//! 3. apply the response formulas ([`collision_response`]: restitution, dry friction) to the
//!    step's average velocity `v = (x(t + dt) - x(t)) / dt`;
//! 4. replay `x(t + dt) = x(t) + dt v'`.
//!
//! The stored velocity gets the same change `v' - v` (for symplectic Euler it equals the
//! average velocity; for forward Euler it does not). If the replayed position is still inside
//! (the particle started inside, or a curved surface was crossed), it is moved to the
//! closest surface point, so after this stage no particle is inside a collider (colliders that
//! overlap are resolved one after another; a push out of one may end inside the next).
//! Interference detection works while `v dt < w / 2` for an obstacle of width `w`: fine for the
//! ground, thick objects and slow particles. Its error is O(dt): particles bounce from slightly
//! off the surface.

mod plane;
mod response;
pub mod shapes;
mod solids;
pub mod toi;

pub use plane::{Plane, PlaneSettings};
pub use response::{
    Material, collision_response, dry_friction, dry_friction_static_kinetic, wet_friction,
};
pub use solids::{BoxSettings, CapsuleSettings, Solid, SphereSettings};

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
    /// A sphere, solid or hollow (a container).
    Sphere(SphereSettings),
    /// A box, axis-aligned or oriented.
    Box(BoxSettings),
    /// A capsule (a segment with a radius).
    Capsule(CapsuleSettings),
}

impl ColliderSettings {
    /// Checks the collider's parameters.
    pub fn validate(&self, v: &mut Validator) {
        match self {
            ColliderSettings::Plane(p) => p.validate(v),
            ColliderSettings::Sphere(s) => s.validate(v),
            ColliderSettings::Box(b) => b.validate(v),
            ColliderSettings::Capsule(c) => c.validate(v),
        }
    }
}

/// An effect's colliders, ready for the per-particle loop.
#[derive(Clone, Debug, Default)]
pub struct CompiledColliders {
    /// Planes, resolved first, in order.
    pub planes: Vec<Plane>,
    /// Bounded colliders (spheres, boxes, capsules), resolved after the planes, in order.
    pub solids: Vec<Solid>,
}

impl CompiledColliders {
    /// From settings.
    #[must_use]
    pub fn compile(colliders: &[ColliderSettings]) -> Self {
        let mut out = Self::default();
        for c in colliders {
            match c {
                ColliderSettings::Plane(p) => out.planes.push(Plane::new(p)),
                ColliderSettings::Sphere(s) => out.solids.push(Solid::new(s.shape(), s.material)),
                ColliderSettings::Box(b) => out.solids.push(Solid::new(b.shape(), b.material)),
                ColliderSettings::Capsule(c) => {
                    out.solids.push(Solid::new(c.shape(), c.material));
                }
            }
        }
        out
    }

    /// Whether there is nothing to collide with.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.planes.is_empty() && self.solids.is_empty()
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
            if plane.signed_distance(*x) >= 0.0 {
                continue;
            }
            hit = true;
            let n = plane.normal;
            replay(x0, x, v, dt, n, &plane.material, velocity_is_average);
            let phi = plane.signed_distance(*x);
            if phi < 0.0 {
                *x -= phi * n;
            }
        }
        for solid in &self.solids {
            if solid.shape.signed_distance(*x) >= 0.0 {
                continue;
            }
            hit = true;
            let n = solid.shape.normal(entry_point(&solid.shape, x0, *x));
            replay(x0, x, v, dt, n, &solid.material, velocity_is_average);
            if solid.shape.signed_distance(*x) < 0.0 {
                // Started inside, or the replay ended inside a curved surface: the closest
                // surface point.
                *x = solid.shape.project(*x);
            }
        }
        hit
    }
}

/// Steps 3 and 4 of implementation 1 for one collider of normal `n`: responds on the step's
/// average velocity `(x - x0) / dt`, gives the stored velocity the responded average (or its
/// change, see [`CompiledColliders::resolve`]) and replays `x = x0 + dt v'`.
#[inline]
fn replay(
    x0: Vec3,
    x: &mut Vec3,
    v: &mut Vec3,
    dt: f32,
    n: Vec3,
    material: &Material,
    velocity_is_average: bool,
) {
    let avg = (*x - x0) / dt;
    let after = collision_response(avg, n, material);
    if velocity_is_average {
        *v = after;
    } else {
        *v += after - avg;
    }
    *x = x0 + dt * after;
}

/// Halvings of the step's segment when looking for where it entered a solid: the crossing is
/// then located to `|x - x0| / 2^16` (about 1 um for a 6 cm step).
const ENTRY_HALVINGS: u32 = 16;

/// Where the segment from `x0` (outside, `phi >= 0`) to `x` (inside) crosses the surface of
/// `shape`, by bisection on `phi`; `x` itself when `x0` is not outside (the particle started
/// inside).
///
/// Why not the normal at `x` itself, as the notes' implementation 1 says: for a box, the
/// normal at an inside point is that of the face of least penetration, and a fast particle
/// landing near an edge is nearer the side face than the face it came through, so it would be
/// turned sideways and pushed into a neighbouring collider (sparks falling onto a stair would
/// slip into the gap between two steps). The normal where the path entered is the right one;
/// for planes it is the same normal, for curved surfaces it differs from the notes' by O(dt).
fn entry_point(shape: &shapes::Shape, x0: Vec3, x: Vec3) -> Vec3 {
    if shape.signed_distance(x0) < 0.0 {
        return x;
    }
    let (mut outside, mut inside) = (x0, x);
    for _ in 0..ENTRY_HALVINGS {
        let mid = 0.5 * (outside + inside);
        if shape.signed_distance(mid) < 0.0 {
            inside = mid;
        } else {
            outside = mid;
        }
    }
    inside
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
