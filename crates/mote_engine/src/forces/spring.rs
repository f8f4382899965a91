//! Springs: the zero-rest-length spring to a fixed point (a per-particle force), and the
//! formulas of springs between two particles (used by [`SpringNetwork`](super::SpringNetwork)).
//!
//! `K` is the stiffness (N/m, or N for the strain form), `L` the rest length (m), `D` the
//! damping coefficient (kg/s). Time scale `1 / sqrt(K/m)`: explicit methods of the symplectic
//! Euler family are stable for `w = dt sqrt(K/m) < 2`. Critical damping `D = 2 sqrt(m K)`
//! (the reduced mass `m1 m2 / (m1 + m2)` for two particles).

use glam::{Mat3, Vec3};

/// Zero-rest-length spring to a fixed point `x0`: `F = -K (x - x0)` (N).
/// Derivative `dF/dx = -K I`.
#[must_use]
#[inline]
pub fn anchor_spring_force(k: f32, x: Vec3, x0: Vec3) -> Vec3 {
    -k * (x - x0)
}

/// Force on particle `a` from a spring to particle `b` (the force on `b` is its negative, so
/// momentum is conserved), with `d = x_a - x_b`, `u = d / |d|`, relative velocity
/// `w = v_a - v_b`:
///
/// - rest length `L > 0`, the notes' strain form: `F = -K (|d| / L - 1) u - D (w . u) u`
///   (damping along the spring only, so rotation is not damped);
/// - `L = 0`: `F = -K d - D w` (simple damping).
///
/// A spring of rest length `L > 0` whose ends coincide exerts no force (no direction).
#[must_use]
#[inline]
pub fn pair_spring_force(k: f32, rest: f32, damping: f32, d: Vec3, w: Vec3) -> Vec3 {
    if rest <= 0.0 {
        return -k * d - damping * w;
    }
    let len = d.length();
    if len <= f32::MIN_POSITIVE {
        return Vec3::ZERO;
    }
    let u = d / len;
    -(k * (len / rest - 1.0) + damping * w.dot(u)) * u
}

/// Derivatives of [`pair_spring_force`] (on `a`) with respect to `x_a` and `v_a`, as the
/// positive semi-definite blocks `H = -dF/dx_a` and `C = -dF/dv_a` (the blocks for `x_b`,
/// `v_b` are `+H`, `+C`):
///
/// - `L = 0`: `H = K I`, `C = D I`;
/// - `L > 0`: `H = (K / L) u u^T + K max(0, 1/L - 1/|d|) (I - u u^T)`, `C = D u u^T`.
///
/// The exact `H` has the transverse term `K (1/L - 1/|d|)`, negative while the spring is
/// compressed; it is clamped at zero so that implicit solves stay symmetric positive definite
/// (conjugate gradients need that). Newton's method then uses an approximate Jacobian for
/// compressed springs and still converges to the exact step, judged on the full residual.
/// The damping block leaves out the change of `u` with position.
#[must_use]
pub fn pair_spring_jacobian(k: f32, rest: f32, damping: f32, d: Vec3) -> (Mat3, Mat3) {
    if rest <= 0.0 {
        return (
            Mat3::from_diagonal(Vec3::splat(k)),
            Mat3::from_diagonal(Vec3::splat(damping)),
        );
    }
    let len = d.length();
    if len <= f32::MIN_POSITIVE {
        return (Mat3::from_diagonal(Vec3::splat(k / rest)), Mat3::ZERO);
    }
    let u = d / len;
    let uu = Mat3::from_cols(u * u.x, u * u.y, u * u.z);
    let transverse = (k * (1.0 / rest - 1.0 / len)).max(0.0);
    let h = uu * (k / rest) + (Mat3::IDENTITY - uu) * transverse;
    (h, uu * damping)
}

/// Critical damping `D = 2 sqrt(m K)` (kg/s) of a mass `m` (kg) on a spring of stiffness `K`
/// (N/m): the smallest damping with no overshoot (the motion `x'' = -(K/m) x - (D/m) x'`
/// has the double root `-sqrt(K/m)`).
#[must_use]
pub fn critical_damping(m: f32, k: f32) -> f32 {
    2.0 * (m * k).max(0.0).sqrt()
}

/// Critical damping of a spring between two particles: `2 sqrt(mu K)` with the reduced mass
/// `mu = m1 m2 / (m1 + m2)` (their separation obeys `mu d'' = -K d - D d'`).
#[must_use]
pub fn critical_damping_pair(m1: f32, m2: f32, k: f32) -> f32 {
    let mu = m1 * m2 / (m1 + m2);
    critical_damping(mu, k)
}
