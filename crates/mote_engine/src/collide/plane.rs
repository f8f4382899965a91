//! Infinite plane colliders.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use super::Material;
use super::shapes::PlaneShape;
use crate::validate::Validator;

/// The plane `n . x = offset`; the outside (where particles belong) is `n . x > offset`.
/// The default is the ground `y = 0`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlaneSettings {
    /// Outward normal (normalised on use). Default +y.
    #[serde(default = "up")]
    pub normal: Vec3,
    /// Signed distance of the plane from the origin along the normal (m). Default 0.
    #[serde(default)]
    pub offset: f32,
    /// Surface material. Default restitution 0.5, no friction.
    #[serde(default)]
    pub material: Material,
}

fn up() -> Vec3 {
    Vec3::Y
}

impl Default for PlaneSettings {
    fn default() -> Self {
        Self {
            normal: Vec3::Y,
            offset: 0.0,
            material: Material::default(),
        }
    }
}

impl PlaneSettings {
    /// Checks the normal, offset and material.
    pub fn validate(&self, v: &mut Validator) {
        v.direction("normal", self.normal);
        let bound = f64::from(crate::bounds::MAX_COORDINATE);
        v.in_range("offset", self.offset.into(), -bound, bound);
        v.field("material", |v| self.material.validate(v));
    }
}

impl PlaneSettings {
    /// The plane with its normal normalised (and the offset scaled with it, so it is the same
    /// set of points): `unit_plane`. Settings are validated first ([`Self::validate`]
    /// rejects a zero normal); an unvalidated zero normal gives the ground.
    #[must_use]
    pub fn plane(&self) -> PlaneShape {
        unit_plane(self.normal, self.offset).unwrap_or(PlaneShape {
            normal: Vec3::Y,
            offset: 0.0,
        })
    }
}

/// The plane `normal . x = offset` with its normal normalised and the offset scaled with it
/// (the same set of points), computed in f64 (the length of a huge f32 normal would overflow
/// f32); `None` when the normal is zero or the values are not finite.
#[must_use]
pub fn unit_plane(normal: Vec3, offset: f32) -> Option<PlaneShape> {
    let n = normal.as_dvec3();
    let len = n.length();
    (len > 0.0 && len.is_finite() && offset.is_finite()).then(|| PlaneShape {
        normal: (n / len).as_vec3(),
        offset: (f64::from(offset) / len) as f32,
    })
}
