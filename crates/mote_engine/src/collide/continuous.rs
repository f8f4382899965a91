//! Continuous collision detection: the particle's path over the step against each collider,
//! advanced to the earliest impact, responded, and continued for the rest of the step, up to
//! a cap of impacts (the notes' "exact collisions").
//!
//! **The path.** From the integrator's `x(t)`, candidate `x(t + dt)` and stored velocity
//! `v(t + dt)`: for integrators whose stored velocity is the step's average (symplectic Euler),
//! the line `x(t) + s v`; for the others the parabola through both positions that ends with the
//! stored velocity, `x(t) + w s + a s^2 / 2` with `a = 2 (v(t + dt) - v_avg) / dt` and
//! `w = v_avg - a dt / 2` (for constant forces it is the exact motion of velocity Verlet and
//! Runge-Kutta).
//!
//! **Times of impact** ([`super::toi`]), relative to each collider (its velocity `u` taken off
//! the path, its pose at the time of the remainder's start):
//! - planes and spheres: exact, the cancellation-free quadratic for lines, the quartic split at
//!   the roots of its derivative for parabolas;
//! - boxes and capsules: conservative advancement on their exact (1-Lipschitz) distance;
//! - heightfields: conservative advancement on `y - H(x, z)`, Lipschitz `sqrt(1 + L^2)` for a
//!   terrain slope bound `L`.
//!
//! An impact counts when the path is entering (`(w - u) . n < 0`, or touching with `a . n < 0`).
//!
//! **The response** at an impact is the notes' formulas ([`collision_response`]) on the
//! velocity relative to the collider at that instant. When the approach is slower than the
//! material's bounce threshold and the acceleration presses the particle onto the surface,
//! the impact is a *contact*: for the rest of the step the particle moves along the surface
//! with the velocity it would have reached, responded with the normal impulse that keeps it
//! there (the impulse assumption over the remaining time `r`: `dvN = |(w - u + a r) . n|`,
//! hence Coulomb friction from the normal force `m |a . n|`).
//!
//! After the cap of impacts the particle goes on without further detection, and a final pass
//! moves any particle left inside a collider (rounding, the cap) to its surface.

use glam::Vec3;

use super::response::{Material, OnHit, collision_response};
use super::set::{ColliderSet, CompiledCollider};
use super::shapes::Shape;
use super::toi::{Path, conservative_advancement, conservative_advancement_lipschitz};
use super::{Hit, ParticleStep};

/// Most evaluations of one conservative advancement.
const ADVANCEMENT_ITERATIONS: u32 = 64;

/// Normal speeds below this (m/s) count as tangential: a path that rounding leaves a hair
/// into a surface it slides along is not a new impact.
const TANGENT_SPEED: f32 = 1e-5;

fn path_of(x0: Vec3, v: Vec3, a: Vec3) -> Path {
    if a == Vec3::ZERO {
        Path::Linear { x0, v }
    } else {
        Path::Parabolic { x0, v, a }
    }
}

/// A time of impact within `limit` (s) of `path` (relative to `c`): `(t, settled)`, where an
/// unsettled time (conservative advancement ran out of iterations) is only a time the path
/// provably reaches without contact.
fn toi(c: &CompiledCollider, path: &Path, limit: f32, tolerance: f32) -> Option<(f32, bool)> {
    let at = |t: f32| path.at(t);
    let bound = path.speed_bound(limit);
    match &c.shape {
        Shape::Plane(pl) => path
            .toi_plane(pl.normal, pl.offset, limit)
            .map(|t| (t, true)),
        Shape::Sphere(s) => path
            .toi_sphere(s.center, s.radius, s.hollow, limit)
            .map(|t| (t, true)),
        Shape::Heightfield(h) => {
            let phi = |x: Vec3| x.y - h.height(x.x, x.z);
            let t = conservative_advancement_lipschitz(
                at,
                bound,
                phi,
                c.lipschitz,
                limit,
                tolerance,
                ADVANCEMENT_ITERATIONS,
            )?;
            Some((t, phi(path.at(t)) < tolerance))
        }
        shape => {
            let phi = |x: Vec3| shape.signed_distance(x);
            let t =
                conservative_advancement(at, bound, phi, limit, tolerance, ADVANCEMENT_ITERATIONS)?;
            Some((t, phi(path.at(t)) < tolerance))
        }
    }
}

/// The earliest impact found: time, set, collider, settled.
type Best = (f32, usize, usize, bool);

/// Continuous detection for one particle against `sets` with at most `max_impacts` responses.
/// `scratch` holds candidate lists; `hit` receives each collision. Leaves `x` and `v`
/// untouched when nothing was hit and nothing was inside. Returns whether a
/// [`OnHit::Kill`] collider was hit.
pub fn resolve_continuous(
    sets: &[&ColliderSet],
    p: &mut ParticleStep,
    max_impacts: u32,
    scratch: &mut Vec<u32>,
    hit: &mut impl FnMut(Hit),
) -> bool {
    let dt = p.dt;
    let avg = p.average_velocity();
    let a = if p.velocity_is_average {
        Vec3::ZERO
    } else {
        2.0 * (p.v - avg) / dt
    };
    let mut start = p.x0;
    let mut w = avg - (0.5 * dt) * a;
    let mut accel = a;
    let mut elapsed = 0.0_f32;
    let mut moved = false;
    let mut impacts = 0;
    while impacts < max_impacts && elapsed < dt {
        let rem = dt - elapsed;
        let path = path_of(start, w, accel);
        let reach = Vec3::splat(path.speed_bound(rem) * rem);
        let tolerance = 1e-5_f32.max(4e-7 * start.abs().max_element());
        let mut best: Option<Best> = None;
        for (k, set) in sets.iter().enumerate() {
            for &i in set.candidates(start - reach, start + reach, scratch) {
                let c = &set.colliders()[i as usize];
                let shift = c.velocity * (p.lag + rem);
                let rel = path_of(start + shift, w - c.velocity, accel);
                let limit = best.map_or(rem, |b| b.0);
                let Some((t, settled)) = toi(c, &rel, limit, tolerance) else {
                    continue;
                };
                if settled {
                    let n = c.shape.normal(rel.at(t));
                    let vn = rel.velocity(t).dot(n);
                    let entering =
                        vn < -TANGENT_SPEED || (vn < TANGENT_SPEED && accel.dot(n) < 0.0);
                    if !entering {
                        continue;
                    }
                }
                if best.is_none_or(|b| t < b.0) {
                    best = Some((t, k, i as usize, settled));
                }
            }
        }
        let Some((t, k, i, settled)) = best else {
            break;
        };
        impacts += 1;
        moved = true;
        let q = path.at(t);
        let w_hit = path.velocity(t);
        elapsed += t;
        start = q;
        w = w_hit;
        if !settled {
            // Advanced as far as provably free; look again from there.
            continue;
        }
        let c = &sets[k].colliders()[i];
        let rem = dt - elapsed;
        let n = c.shape.normal(q + c.velocity * (p.lag + rem));
        let rel = w_hit - c.velocity;
        let contact = c.material.on_hit == OnHit::Bounce
            && -rel.dot(n) < c.material.bounce_threshold
            && accel.dot(n) < 0.0;
        if contact {
            let end = rel + accel * rem;
            let no_bounce = Material {
                restitution: 0.0,
                ..c.material
            };
            w = c.velocity + collision_response(end, n, &no_bounce);
            accel = Vec3::ZERO;
        } else {
            w = c.velocity + collision_response(rel, n, &c.material);
            if c.material.on_hit != OnHit::Bounce {
                accel = Vec3::ZERO;
            }
        }
        hit(Hit {
            collider: c.id,
            time: elapsed,
            point: q,
            normal: n,
            dv: w - w_hit,
            on_hit: c.material.on_hit,
        });
        if c.material.on_hit == OnHit::Kill {
            p.x = q;
            p.v = w;
            return true;
        }
    }
    if moved {
        let path = path_of(start, w, accel);
        let rem = (dt - elapsed).max(0.0);
        p.x = path.at(rem);
        p.v = path.velocity(rem);
    }
    push_out(sets, p, scratch);
    false
}

/// Moves a particle left inside any collider to its closest surface point, and takes off its
/// velocity into that surface (relative to the collider).
pub fn push_out(sets: &[&ColliderSet], p: &mut ParticleStep, scratch: &mut Vec<u32>) {
    for set in sets {
        for &i in set.candidates(p.x, p.x, scratch) {
            let c = &set.colliders()[i as usize];
            let shift = c.velocity * p.lag;
            let xr = p.x + shift;
            if c.shape.signed_distance(xr) < 0.0 {
                p.x = c.shape.project(xr) - shift;
                let n = c.shape.normal(p.x + shift);
                let vn = (p.v - c.velocity).dot(n);
                if vn < 0.0 {
                    p.v -= vn * n;
                }
            }
        }
    }
}
