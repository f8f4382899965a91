//! Emission shapes: where a particle starts (relative to the emitter), the direction it leaves
//! in when the shape sets one (the cone), and the shape's outward normal there (for
//! [`VelocityMode::Normal`]). Every sampler is uniform over its volume, surface or curve. Flat
//! shapes (disc, ring) lie in the plane through the emitter perpendicular to its `direction`.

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
    /// Uniform on the sphere of `radius` (m) about the emitter; normal: outward.
    SphereSurface {
        /// Radius (m), > 0.
        radius: f32,
    },
    /// Uniform on the surface of an axis-aligned box (faces picked in proportion to their
    /// area, then a uniform point on the face); normal: the face's, outward.
    BoxSurface {
        /// Half extents along x, y, z (m), each >= 0, not all 0.
        half_extents: Vec3,
    },
    /// Uniform in a disc of `radius` (m) perpendicular to the emitter's direction:
    /// `r = R sqrt(u)`; normal: the direction.
    Disc {
        /// Radius (m), > 0.
        radius: f32,
    },
    /// Uniform on a circle of `radius` (m) perpendicular to the emitter's direction; normal:
    /// outward from the centre, in the circle's plane.
    Ring {
        /// Radius (m), > 0.
        radius: f32,
    },
    /// Uniform on the segment from `start` to `end`, offsets from the emitter (m); no normal
    /// (the direction is used).
    Segment {
        /// One end, relative to the emitter (m).
        start: Vec3,
        /// The other end, relative to the emitter (m).
        end: Vec3,
    },
}

/// Which way a particle leaves, before its speed is drawn.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum VelocityMode {
    /// Within `spread` of the emitter's `direction` (the cone's own ray for [`Shape::Cone`]).
    #[default]
    Directed,
    /// Within `spread` of the shape's outward normal at the spawn point (the direction where
    /// the shape has none: a point, a segment).
    Normal,
    /// Within `spread` of the ray from the emitter's position through the spawn point (the
    /// direction at the position itself).
    Radial,
}

/// What one draw of a shape gives.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShapeSample {
    /// Offset from the emitter position (m).
    pub offset: Vec3,
    /// The direction of travel the shape sets (the cone's ray), if any.
    pub direction: Option<Vec3>,
    /// The shape's outward unit normal at the point, if it has one.
    pub normal: Option<Vec3>,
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
            Shape::SphereSurface { radius } | Shape::Disc { radius } | Shape::Ring { radius } => {
                v.size("radius", radius.into());
            }
            Shape::BoxSurface { half_extents } => {
                if v.point("half_extents", half_extents)
                    && (half_extents.min_element() < 0.0 || half_extents.max_element() <= 0.0)
                {
                    v.fail(
                        "half_extents",
                        "half_extents must be >= 0 on every axis and > 0 on one",
                    );
                }
            }
            Shape::Segment { start, end } => {
                v.point("start", start);
                v.point("end", end);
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
            Shape::SphereSurface { radius } | Shape::Disc { radius } | Shape::Ring { radius } => {
                radius
            }
            Shape::BoxSurface { half_extents } => half_extents.length(),
            Shape::Segment { start, end } => start.length().max(end.length()),
        }
    }

    /// Samples an offset from the emitter position and, for shapes that set it, the direction
    /// of travel (`None`: use the emitter's direction and spread).
    pub fn sample(&self, axis: Vec3, rng: &mut impl Rng) -> (Vec3, Option<Vec3>) {
        let s = self.sample_full(axis, rng);
        (s.offset, s.direction)
    }

    /// Samples a point, with the direction the shape sets and its normal there; `axis`: the
    /// emitter's unit direction. Point, sphere, box and cone draw exactly as [`Shape::sample`]
    /// always did.
    pub fn sample_full(&self, axis: Vec3, rng: &mut impl Rng) -> ShapeSample {
        let plain = |offset: Vec3, direction: Option<Vec3>| ShapeSample {
            offset,
            direction,
            normal: None,
        };
        match *self {
            Shape::SphereSurface { radius } => {
                let n = unit_sphere(rng);
                ShapeSample {
                    offset: radius * n,
                    direction: None,
                    normal: Some(n),
                }
            }
            Shape::BoxSurface { half_extents: h } => {
                // Face pairs by area: x faces 4 h.y h.z each, ...
                let areas = [h.y * h.z, h.x * h.z, h.x * h.y];
                let total: f32 = areas.iter().sum();
                let mut pick = rng.random::<f32>() * total;
                let mut axis_i = 2;
                for (i, &a) in areas.iter().enumerate() {
                    if pick < a {
                        axis_i = i;
                        break;
                    }
                    pick -= a;
                }
                let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
                let mut u = Vec3::new(
                    rng.random_range(-1.0..=1.0),
                    rng.random_range(-1.0..=1.0),
                    rng.random_range(-1.0..=1.0),
                );
                u[axis_i] = sign;
                let mut n = Vec3::ZERO;
                n[axis_i] = sign;
                ShapeSample {
                    offset: u * h,
                    direction: None,
                    normal: Some(n),
                }
            }
            Shape::Disc { radius } => {
                let r = radius * rng.random::<f32>().sqrt();
                let phi = std::f32::consts::TAU * rng.random::<f32>();
                let (e1, e2) = axis.any_orthonormal_pair();
                ShapeSample {
                    offset: r * (phi.cos() * e1 + phi.sin() * e2),
                    direction: None,
                    normal: Some(axis),
                }
            }
            Shape::Ring { radius } => {
                let phi = std::f32::consts::TAU * rng.random::<f32>();
                let (e1, e2) = axis.any_orthonormal_pair();
                let out = phi.cos() * e1 + phi.sin() * e2;
                ShapeSample {
                    offset: radius * out,
                    direction: None,
                    normal: Some(out),
                }
            }
            Shape::Segment { start, end } => {
                let t = rng.random::<f32>();
                plain(start + t * (end - start), None)
            }
            Shape::Point => plain(Vec3::ZERO, None),
            Shape::Sphere { radius } => {
                let r = radius * rng.random::<f32>().cbrt();
                plain(r * unit_sphere(rng), None)
            }
            Shape::Box { half_extents } => {
                let u = Vec3::new(
                    rng.random_range(-1.0..=1.0),
                    rng.random_range(-1.0..=1.0),
                    rng.random_range(-1.0..=1.0),
                );
                plain(u * half_extents, None)
            }
            Shape::Cone { half_angle, height } => {
                let h = height * rng.random::<f32>().cbrt();
                let r = h * half_angle.tan() * rng.random::<f32>().sqrt();
                let phi = std::f32::consts::TAU * rng.random::<f32>();
                let (e1, e2) = axis.any_orthonormal_pair();
                let offset = h * axis + r * (phi.cos() * e1 + phi.sin() * e2);
                plain(offset, Some(offset.try_normalize().unwrap_or(axis)))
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
