//! The explicit Euler family. `w = dt sqrt(K/m)` on the spring test `x'' = -(K/m) x`,
//! `d = dt D/m` on the damper test `v' = -(D/m) v`.

use glam::Vec3;

/// Forward Euler: `x(n+1) = x(n) + dt v(n)`, `v(n+1) = v(n) + dt a(n)`.
///
/// First order. Spring: amplitude grows by `sqrt(1 + w^2)` per step (never stable), energy
/// `K x^2 + v^2` by exactly `1 + w^2`; phase `atan(w)` per step. Damper: factor `1 - d`,
/// monotone for `d <= 1`, stable for `d < 2`. Under constant acceleration the position lags
/// the exact parabola by `a t dt / 2`.
#[must_use]
#[inline]
pub fn forward_euler(x: Vec3, v: Vec3, a: Vec3, dt: f32) -> (Vec3, Vec3) {
    (x + dt * v, v + dt * a)
}

/// Symplectic Euler, velocity first: `v(n+1) = v(n) + dt a(x(n), v(n))`,
/// `x(n+1) = x(n) + dt v(n+1)`.
///
/// First order. Spring: amplitude factor 1, stable for `w < 2`, phase `2 asin(w/2)` per step;
/// keeps `v^2 + (K/m) x^2 - dt (K/m) x v` exactly, so energy stays in a band. Damper: factor
/// `1 - d`, monotone for `d <= 1`. Spring and damper together: stable iff `w^2 + 2 d < 4`.
/// Under constant acceleration the position leads the exact parabola by `a t dt / 2`.
#[must_use]
#[inline]
pub fn symplectic_euler(x: Vec3, v: Vec3, a: Vec3, dt: f32) -> (Vec3, Vec3) {
    let v = v + dt * a;
    (x + dt * v, v)
}

/// Symplectic Euler, position first: `x(n+1) = x(n) + dt v(n)`,
/// `v(n+1) = v(n) + dt a(x(n+1), v(n))`; `a_new` is the acceleration at the new position
/// (the integrate stage evaluates the force systems there).
///
/// First order; the same spring and damper factors and limits as the velocity-first order
/// (the two are one method seen half a step apart). Under constant acceleration the position
/// lags the parabola by `a t dt / 2`.
#[must_use]
#[inline]
pub fn symplectic_euler_position_first(x: Vec3, v: Vec3, a_new: Vec3, dt: f32) -> (Vec3, Vec3) {
    (x + dt * v, v + dt * a_new)
}
