//! Linear (air) drag.

use glam::Vec3;

/// Linear drag `F = -D (v - v_wind)` (N), with coefficient `D` (kg/s), particle velocity `v`
/// and wind `v_wind` (m/s). `D` stands for the cross-section the particle shows the air.
/// Time scale `m / D`: explicit methods are stable for `dt D / m < 2`, monotone for `<= 1`.
#[must_use]
#[inline]
pub fn drag_force(d: f32, v: Vec3, wind: Vec3) -> Vec3 {
    -d * (v - wind)
}
