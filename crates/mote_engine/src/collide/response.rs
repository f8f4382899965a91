//! Collision response under the impulse assumption: restitution in the normal direction, dry
//! (Coulomb) friction in the tangent plane.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::validate::Validator;

/// Surface material of a collider.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Material {
    /// Coefficient of restitution `eps` in [0, 1]: `vN' = -eps vN` (0 inelastic, 1 elastic).
    /// Default 0.5.
    #[serde(default = "half")]
    pub restitution: f32,
    /// Dry (Coulomb) friction coefficient `mu` >= 0 (static = kinetic under the impulse
    /// assumption). Default 0.
    #[serde(default)]
    pub friction: f32,
}

fn half() -> f32 {
    0.5
}

impl Default for Material {
    fn default() -> Self {
        Self {
            restitution: 0.5,
            friction: 0.0,
        }
    }
}

impl Material {
    /// Checks restitution in [0, 1] and friction >= 0.
    pub fn validate(&self, v: &mut Validator) {
        v.in_range("restitution", self.restitution.into(), 0.0, 1.0);
        v.non_negative("friction", self.friction.into());
    }
}

/// Dry collision friction, the notes' formula:
///
/// `vT' = max(0, 1 - mu |dvN| / |vT|) vT`
///
/// static (`vT' = 0`) when `|vT| <= mu |dvN|`, otherwise sliding: reduced in magnitude by
/// `mu |dvN|`, never reversed. `dvN` is the normal change of velocity of the collision (m/s).
#[must_use]
#[inline]
pub fn dry_friction(vt: Vec3, mu: f32, dvn: f32) -> Vec3 {
    let speed = vt.length();
    let cut = mu * dvn.abs();
    if speed <= cut {
        Vec3::ZERO
    } else {
        (1.0 - cut / speed) * vt
    }
}

/// Response of a velocity `v` (relative to the surface) hitting a surface of outward unit
/// normal `n`: when approaching (`vN = v.n < 0`), `vN' = -eps vN` with `dvN = (1 + eps)|vN|`
/// and [`dry_friction`] on `vT = v - vN n`. A separating velocity is returned unchanged.
#[must_use]
#[inline]
pub fn collision_response(v: Vec3, n: Vec3, material: &Material) -> Vec3 {
    let vn = v.dot(n);
    if vn >= 0.0 {
        return v;
    }
    let vt = v - vn * n;
    let dvn = (1.0 + material.restitution) * -vn;
    dry_friction(vt, material.friction, dvn) - material.restitution * vn * n
}
