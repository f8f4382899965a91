//! Preset settings of the bounded colliders (sphere, solid or hollow; oriented box; capsule)
//! and their compiled form, a [`Shape`] with a [`Material`]. The geometry (signed distance,
//! normal, closest surface point) is in [`super::shapes`].

use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

use super::Material;
use super::shapes::{BoxShape, CapsuleShape, Shape, SphereShape};
use crate::validate::Validator;

/// A sphere collider: solid (particles stay outside, `phi = |x - c| - r`) or hollow (a
/// container that keeps particles inside, `phi = r - |x - c|`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SphereSettings {
    /// Centre (m).
    pub center: Vec3,
    /// Radius (m), > 0.
    pub radius: f32,
    /// Keep particles inside instead of outside. Default false.
    #[serde(default)]
    pub hollow: bool,
    /// Surface material. Default restitution 0.5, no friction.
    #[serde(default)]
    pub material: Material,
}

/// A box collider, axis-aligned or oriented: the solid `|R^-1 (x - c)|_i <= h_i`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxSettings {
    /// Centre (m).
    pub center: Vec3,
    /// Half the side lengths along the box's own axes (m), each > 0.
    pub half_extents: Vec3,
    /// Orientation as a quaternion `(x, y, z, w)`, non-zero (normalised on use). Default
    /// identity: axis-aligned.
    #[serde(default)]
    pub rotation: Quat,
    /// Surface material.
    #[serde(default)]
    pub material: Material,
}

/// A capsule collider: the points within `radius` of the segment `a b`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CapsuleSettings {
    /// One end of the axis (m).
    pub a: Vec3,
    /// The other end (m); may equal `a` (a sphere).
    pub b: Vec3,
    /// Radius (m), > 0.
    pub radius: f32,
    /// Surface material.
    #[serde(default)]
    pub material: Material,
}

impl SphereSettings {
    /// Checks centre, radius and material.
    pub fn validate(&self, v: &mut Validator) {
        v.finite_vec3("center", self.center);
        v.positive("radius", self.radius.into());
        v.field("material", |v| self.material.validate(v));
    }

    /// The shape.
    #[must_use]
    pub fn shape(&self) -> Shape {
        Shape::Sphere(SphereShape {
            center: self.center,
            radius: self.radius,
            hollow: self.hollow,
        })
    }
}

impl BoxSettings {
    /// Checks centre, half extents, rotation and material.
    pub fn validate(&self, v: &mut Validator) {
        v.finite_vec3("center", self.center);
        v.field("half_extents", |v| {
            v.positive("x", self.half_extents.x.into());
            v.positive("y", self.half_extents.y.into());
            v.positive("z", self.half_extents.z.into());
        });
        let q = self.rotation;
        if !q.is_finite() || q.length_squared() < 1e-12 {
            v.fail(
                "rotation",
                format!("rotation must be a finite, non-zero quaternion (got {q})"),
            );
        }
        v.field("material", |v| self.material.validate(v));
    }

    /// The shape (rotation normalised).
    #[must_use]
    pub fn shape(&self) -> Shape {
        Shape::Box(BoxShape {
            center: self.center,
            half_extents: self.half_extents,
            rotation: self.rotation.normalize(),
        })
    }
}

impl CapsuleSettings {
    /// Checks the ends, radius and material.
    pub fn validate(&self, v: &mut Validator) {
        v.finite_vec3("a", self.a);
        v.finite_vec3("b", self.b);
        v.positive("radius", self.radius.into());
        v.field("material", |v| self.material.validate(v));
    }

    /// The shape.
    #[must_use]
    pub fn shape(&self) -> Shape {
        Shape::Capsule(CapsuleShape {
            a: self.a,
            b: self.b,
            radius: self.radius,
        })
    }
}

/// A bounded collider ready for the collide stage: its shape and material.
#[derive(Clone, Debug, PartialEq)]
pub struct Solid {
    /// Geometry.
    pub shape: Shape,
    /// Surface material.
    pub material: Material,
}

impl Solid {
    /// A solid of `shape` and `material`.
    #[must_use]
    pub fn new(shape: Shape, material: Material) -> Self {
        Self { shape, material }
    }
}
