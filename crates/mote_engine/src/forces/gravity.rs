//! Uniform gravity.

use glam::Vec3;

/// Uniform gravity `F = m g` (N), for mass `m` (kg) and acceleration `g` (m/s^2). Constant
/// acceleration: no stability limit of its own.
#[must_use]
#[inline]
pub fn gravity_force(g: Vec3, m: f32) -> Vec3 {
    m * g
}
