//! Staggered methods: velocities live at half steps, `v(n+1/2)`, and steps may vary in length.
//!
//! With `t(n)` the time of step `n`, the kick spans `(t(n+1) - t(n-1)) / 2`, the average of the
//! two step lengths around `x(n)`; this is what keeps the method second order when `dt`
//! changes (the naive `v += dt(n) a` is first order). The first step from a whole-step
//! velocity `v0` kicks by half a step: `v(1/2) = v0 + (t1 - t0)/2 a(x0, v0)`.
//!
//! In Mote the [`Velocity`](crate::Velocity) of a particle moved by a staggered method is
//! `v(n+1/2)`: exactly the average velocity of the last step, `(x(n+1) - x(n)) / dt`, which
//! the collide stage responds on. The synchronised whole-step velocity is
//! [`synchronized_velocity`]. [`LastStep`](crate::components::LastStep) keeps each particle's
//! previous step length (0 before its first step, which makes the half kick).

use glam::Vec3;

/// The kick length `(t(n+1) - t(n-1)) / 2 = (dt_prev + dt) / 2`, or `dt / 2` on a particle's
/// first step (`dt_prev = 0`).
#[must_use]
#[inline]
pub fn kick_length(dt_prev: f32, dt: f32) -> f32 {
    if dt_prev > 0.0 {
        0.5 * (dt_prev + dt)
    } else {
        0.5 * dt
    }
}

/// Staggered symplectic Euler: `v(n+1/2) = v(n-1/2) + h a(x(n))`, `x(n+1) = x(n) + dt v(n+1/2)`
/// with `h` = [`kick_length`]. The acceleration is evaluated at `x(n)` and the stored velocity
/// `v(n-1/2)`.
///
/// Second order on position-dependent forces (first order with damping). Spring: amplitude
/// factor 1, stable for `w < 2`, phase `2 asin(w/2)`. Damper: factor `1 - d`, monotone for
/// `d <= 1`. Constant acceleration: exact, even with varying `dt`.
#[must_use]
#[inline]
pub fn staggered_symplectic_euler(x: Vec3, v_half: Vec3, a: Vec3, h: f32, dt: f32) -> (Vec3, Vec3) {
    let v = v_half + h * a;
    (x + dt * v, v)
}

/// The whole-step velocity `v(n+1) ~ v(n+1/2) + (dt/2) a` of a staggered particle, from its
/// stored half-step velocity `v_half` ([`Velocity`](crate::Velocity) after a step) and the
/// acceleration of that step, `a = F / m` with the [`Force`](crate::Force) left by the step
/// (the force at `x(n)`; the exact formula wants `a(x(n+1))`, which differs by `O(dt)`, so the
/// result is second-order accurate, and exact under constant acceleration). `dt` is the step
/// just taken.
#[must_use]
#[inline]
pub fn synchronized_velocity(v_half: Vec3, a: Vec3, dt: f32) -> Vec3 {
    v_half + 0.5 * dt * a
}
