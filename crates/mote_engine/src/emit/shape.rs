//! Emission shapes: where a particle starts (relative to the emitter) and the direction it
//! leaves in. Every sampler is uniform over its volume.

use glam::Vec3;
use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

use crate::validate::Validator;

/// The volume an emitter spawns particles in, centred on the emitter's position.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Shape {
    /// Every particle starts at the emitter's position.
    #[default]
    Point,
    /// Uniform in a ball of `radius` (m): `r = R cbrt(u)`, direction uniform on the sphere.
    Sphere {
        /// Radius (m), > 0.
        radius: f32,
    },
    /// Uniform in an axis-aligned box with the given half extents (m), each >= 0.
    Box {
        /// Half extents along x, y, z (m).
        half_extents: Vec3,
    },
    /// Uniform in a solid cone whose apex is the emitter's position and whose axis is the
    /// emitter's `direction`: axial distance `h = H cbrt(u1)` (volume grows as `h^3`), radial
    /// distance `h tan(a) sqrt(u2)`. Particles leave along the ray from the apex through their
    /// spawn point, so the cone's opening sets the spray's spread.
    Cone {
        /// Half opening angle `a` (rad), in (0, pi/2).
        half_angle: f32,
        /// Height `H` along the axis (m), > 0.
        height: f32,
    },
}

impl Shape {
    /// Checks the shape's parameters.
    pub fn validate(&self, v: &mut Validator) {
        match *self {
            Shape::Point => {}
            Shape::Sphere { radius } => v.size("radius", radius.into()),
            Shape::Box { half_extents } => {
                if v.point("half_extents", half_extents) && half_extents.min_element() < 0.0 {
                    v.fail("half_extents", "half_extents must be >= 0 on every axis");
                }
            }
            Shape::Cone { half_angle, height } => {
                if v.finite("half_angle", half_angle.into())
                    && !(half_angle > 0.0 && half_angle < std::f32::consts::FRAC_PI_2)
                {
                    v.fail(
                        "half_angle",
                        format!("half_angle must lie in (0, pi/2) rad (got {half_angle})"),
                    );
                }
                v.size("height", height.into());
            }
        }
    }

    /// The farthest the shape places a particle from the emitter position (m).
    #[must_use]
    pub fn extent(&self) -> f32 {
        match *self {
            Shape::Point => 0.0,
            Shape::Sphere { radius } => radius,
            Shape::Box { half_extents } => half_extents.length(),
            Shape::Cone { half_angle, height } => height / half_angle.cos(),
        }
    }

    /// Samples an offset from the emitter position and, for shapes that set it, the direction
    /// of travel (`None`: use the emitter's direction and spread).
    pub fn sample(&self, axis: Vec3, rng: &mut impl Rng) -> (Vec3, Option<Vec3>) {
        match *self {
            Shape::Point => (Vec3::ZERO, None),
            Shape::Sphere { radius } => {
                let r = radius * rng.random::<f32>().cbrt();
                (r * unit_sphere(rng), None)
            }
            Shape::Box { half_extents } => {
                let u = Vec3::new(
                    rng.random_range(-1.0..=1.0),
                    rng.random_range(-1.0..=1.0),
                    rng.random_range(-1.0..=1.0),
                );
                (u * half_extents, None)
            }
            Shape::Cone { half_angle, height } => {
                let h = height * rng.random::<f32>().cbrt();
                let r = h * half_angle.tan() * rng.random::<f32>().sqrt();
                let phi = std::f32::consts::TAU * rng.random::<f32>();
                let (e1, e2) = axis.any_orthonormal_pair();
                let offset = h * axis + r * (phi.cos() * e1 + phi.sin() * e2);
                (offset, Some(offset.try_normalize().unwrap_or(axis)))
            }
        }
    }
}

/// A direction uniform on the unit sphere: `z = 1 - 2u`, azimuth uniform.
pub fn unit_sphere(rng: &mut impl Rng) -> Vec3 {
    let z: f32 = rng.random_range(-1.0..=1.0);
    let phi = std::f32::consts::TAU * rng.random::<f32>();
    let s = (1.0 - z * z).max(0.0).sqrt();
    Vec3::new(s * phi.cos(), s * phi.sin(), z)
}

/// A direction uniform on the spherical cap of half-angle `spread` (rad) around the unit
/// vector `axis`: `cos(theta) = 1 - u (1 - cos(spread))`, azimuth uniform.
pub fn cone_direction(axis: Vec3, spread: f32, rng: &mut impl Rng) -> Vec3 {
    if spread <= 0.0 {
        return axis;
    }
    let cos_t = 1.0 - rng.random::<f32>() * (1.0 - spread.cos());
    let sin_t = (1.0 - cos_t * cos_t).max(0.0).sqrt();
    let phi = std::f32::consts::TAU * rng.random::<f32>();
    let (e1, e2) = axis.any_orthonormal_pair();
    cos_t * axis + sin_t * (phi.cos() * e1 + phi.sin() * e2)
}
