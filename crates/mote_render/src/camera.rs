//! A perspective (pinhole) camera: world points to pixels.
//!
//! # Formulas
//!
//! The camera sits at `e` and looks at `t`; with the world's up hint `u` (+y, or -z when the
//! view is vertical) its orthonormal frame is
//!
//! ```text
//! forward = (t - e) / |t - e|,   right = (forward x u) / |forward x u|,   up = right x forward
//! ```
//!
//! A world point `p` (m) has camera coordinates `x_c = (p - e) . right`,
//! `y_c = (p - e) . up`, `z_c = (p - e) . forward` (the depth, m, positive in front). Points
//! with `z_c < NEAR` ([`NEAR`] = 1 cm) are not projected. For an image `w x h` pixels and a
//! vertical field of view `fov_y`, the focal length in pixels is
//!
//! ```text
//! f = (h / 2) / tan(fov_y / 2)
//! px = w / 2 + f x_c / z_c,      py = h / 2 - f y_c / z_c
//! ```
//!
//! in continuous pixel coordinates: `px` grows to the right, `py` downwards, and pixel `(i, j)`
//! (column, row) covers `[i, i + 1) x [j, j + 1)` with its centre at `(i + 0.5, j + 0.5)`. The
//! horizontal field of view follows from the aspect: `tan(fov_x / 2) = (w / h) tan(fov_y / 2)`.
//!
//! A sphere of radius `r` (m) at depth `z_c` projects to a disc of radius `f r / z_c` pixels
//! ([`Camera::pixel_radius`]; exact at the image centre, and for a small sphere anywhere to
//! first order in `r / z_c`).
//!
//! # Fitting
//!
//! Without a preset `view:`, [`Camera::fit`] looks at the centre `c` of a bounding box from the
//! fixed direction `d = (cos(el) sin(az), sin(el), cos(el) cos(az))`, elevation
//! [`FIT_ELEVATION_DEG`] and azimuth [`FIT_AZIMUTH_DEG`], with `fov_y` = [`FIT_FOV_DEG`], at
//! the distance where the box's bounding sphere (radius `R = |max - min| / 2`, at least
//! [`FIT_MIN_RADIUS`]) just fills the narrower field of view:
//! `D = R / sin(min(fov_x, fov_y) / 2)`.

use glam::Vec3;
use mote_engine::appearance::ViewSettings;

use crate::RenderError;

/// Near plane (m): points closer than this in front of the camera, or behind it, are not drawn.
pub const NEAR: f32 = 0.01;

/// Largest image side (px).
pub const MAX_SIDE: u32 = 8192;

/// Elevation of the fitted camera above the box centre's horizontal plane (degrees).
pub const FIT_ELEVATION_DEG: f32 = 20.0;
/// Azimuth of the fitted camera about +y, from +z towards +x (degrees).
pub const FIT_AZIMUTH_DEG: f32 = 25.0;
/// Vertical field of view of the fitted camera (degrees).
pub const FIT_FOV_DEG: f32 = 45.0;
/// Smallest bounding-sphere radius [`Camera::fit`] frames (m), so a point-like effect is not
/// magnified without limit.
pub const FIT_MIN_RADIUS: f32 = 0.1;

/// A perspective camera with its image size. Build it with [`Camera::new`],
/// [`Camera::from_view`] or [`Camera::fit`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    position: Vec3,
    target: Vec3,
    forward: Vec3,
    right: Vec3,
    up: Vec3,
    fov_y: f32,
    width: u32,
    height: u32,
    focal: f32,
}

/// Checks an image size: each side in `1..=MAX_SIDE`.
pub fn check_size(width: u32, height: u32) -> Result<(), RenderError> {
    if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
        return Err(RenderError::Size { width, height });
    }
    Ok(())
}

impl Camera {
    /// A camera at `position` looking at `target`, with `up` the world's up hint (any vector
    /// not parallel to the view; if it is, -z, then +x, is used instead), vertical field of
    /// view `fov_y` (degrees, in (1, 170)), for a `width x height` image.
    pub fn new(
        position: Vec3,
        target: Vec3,
        up: Vec3,
        fov_y: f32,
        width: u32,
        height: u32,
    ) -> Result<Self, RenderError> {
        check_size(width, height)?;
        if !(position.is_finite() && target.is_finite() && up.is_finite()) {
            return Err(RenderError::Camera(format!(
                "position {position}, target {target} and up {up} must be finite"
            )));
        }
        let to = target - position;
        if to.length() < 1e-6 {
            return Err(RenderError::Camera(format!(
                "target {target} must differ from position {position}"
            )));
        }
        if !(fov_y.is_finite() && fov_y > 1.0 && fov_y < 170.0) {
            return Err(RenderError::Camera(format!(
                "fov_y must lie in (1, 170) degrees (got {fov_y})"
            )));
        }
        let forward = to.normalize();
        let right = [up, Vec3::NEG_Z, Vec3::X]
            .into_iter()
            .map(|u| forward.cross(u))
            .find(|r| r.length() > 1e-4)
            .unwrap_or(Vec3::X)
            .normalize();
        let up = right.cross(forward);
        let focal = 0.5 * height as f32 / (0.5 * fov_y.to_radians()).tan();
        Ok(Self {
            position,
            target,
            forward,
            right,
            up,
            fov_y,
            width,
            height,
            focal,
        })
    }

    /// The camera of a preset's `view:` section (up hint +y).
    pub fn from_view(view: &ViewSettings, width: u32, height: u32) -> Result<Self, RenderError> {
        Self::new(
            view.position,
            view.target,
            Vec3::Y,
            view.fov_y,
            width,
            height,
        )
    }

    /// A camera framing the box `[min, max]` (see the module doc: the box centre from a fixed
    /// elevation and azimuth, at the distance where the bounding sphere fills the view).
    pub fn fit(min: Vec3, max: Vec3, width: u32, height: u32) -> Result<Self, RenderError> {
        check_size(width, height)?;
        if !(min.is_finite() && max.is_finite() && min.cmple(max).all()) {
            return Err(RenderError::Camera(format!(
                "bounds {min} .. {max} must be finite with min <= max"
            )));
        }
        let centre = 0.5 * (min + max);
        let radius = (0.5 * (max - min).length()).max(FIT_MIN_RADIUS);
        let half_y = 0.5 * FIT_FOV_DEG.to_radians();
        let half_x = (half_y.tan() * width as f32 / height as f32).atan();
        let distance = radius / half_x.min(half_y).sin();
        let (el, az) = (FIT_ELEVATION_DEG.to_radians(), FIT_AZIMUTH_DEG.to_radians());
        let dir = Vec3::new(el.cos() * az.sin(), el.sin(), el.cos() * az.cos());
        Self::new(
            centre + distance * dir,
            centre,
            Vec3::Y,
            FIT_FOV_DEG,
            width,
            height,
        )
    }

    /// Image width (px).
    #[must_use]
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Image height (px).
    #[must_use]
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Camera position (m).
    #[must_use]
    pub fn position(&self) -> Vec3 {
        self.position
    }

    /// The point looked at (m).
    #[must_use]
    pub fn target(&self) -> Vec3 {
        self.target
    }

    /// Unit view direction.
    #[must_use]
    pub fn forward(&self) -> Vec3 {
        self.forward
    }

    /// Unit right vector of the image plane.
    #[must_use]
    pub fn right(&self) -> Vec3 {
        self.right
    }

    /// Unit up vector of the image plane.
    #[must_use]
    pub fn up(&self) -> Vec3 {
        self.up
    }

    /// Vertical field of view (degrees).
    #[must_use]
    pub fn fov_y(&self) -> f32 {
        self.fov_y
    }

    /// Focal length in pixels, `f = (h / 2) / tan(fov_y / 2)`.
    #[must_use]
    pub fn focal(&self) -> f32 {
        self.focal
    }

    /// Camera coordinates `(x_c, y_c, z_c)` of a world point (m).
    #[must_use]
    #[inline]
    pub fn to_camera(&self, p: Vec3) -> Vec3 {
        let q = p - self.position;
        Vec3::new(q.dot(self.right), q.dot(self.up), q.dot(self.forward))
    }

    /// The pixel position `(px, py)` and depth `z_c` (m) of a point given in camera
    /// coordinates; `None` when `z_c < NEAR` (or not finite).
    #[must_use]
    #[inline]
    pub fn project_camera(&self, c: Vec3) -> Option<(f32, f32, f32)> {
        // `is_finite` first: a NaN depth is not projected.
        if !c.is_finite() || c.z < NEAR {
            return None;
        }
        let s = self.focal / c.z;
        Some((
            0.5 * self.width as f32 + s * c.x,
            0.5 * self.height as f32 - s * c.y,
            c.z,
        ))
    }

    /// The pixel position `(px, py)` and depth (m) of a world point; `None` behind the near
    /// plane.
    #[must_use]
    #[inline]
    pub fn project(&self, p: Vec3) -> Option<(f32, f32, f32)> {
        self.project_camera(self.to_camera(p))
    }

    /// The radius in pixels, `f r / z`, of a sphere of radius `world_radius` (m) at depth
    /// `depth` (m, >= [`NEAR`]).
    #[must_use]
    #[inline]
    pub fn pixel_radius(&self, world_radius: f32, depth: f32) -> f32 {
        self.focal * world_radius / depth.max(NEAR)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fit_puts_the_box_centre_at_the_image_centre_and_the_sphere_inside() {
        let (min, max) = (Vec3::new(-1.0, 0.0, -2.0), Vec3::new(3.0, 2.0, 2.0));
        let cam = Camera::fit(min, max, 800, 600).unwrap();
        let (px, py, _) = cam.project(0.5 * (min + max)).unwrap();
        assert!(
            (px - 400.0).abs() < 1e-3 && (py - 300.0).abs() < 1e-3,
            "{px} {py}"
        );
        // Every corner of the box lies inside the bounding sphere, hence in the image.
        for i in 0..8 {
            let c = Vec3::new(
                if i & 1 == 0 { min.x } else { max.x },
                if i & 2 == 0 { min.y } else { max.y },
                if i & 4 == 0 { min.z } else { max.z },
            );
            let (px, py, _) = cam.project(c).unwrap();
            assert!((0.0..=800.0).contains(&px) && (0.0..=600.0).contains(&py));
        }
    }

    #[test]
    fn bad_cameras_are_errors() {
        assert!(Camera::new(Vec3::ZERO, Vec3::ZERO, Vec3::Y, 45.0, 10, 10).is_err());
        assert!(Camera::new(Vec3::ZERO, Vec3::X, Vec3::Y, 0.5, 10, 10).is_err());
        assert!(Camera::new(Vec3::ZERO, Vec3::X, Vec3::Y, 45.0, 0, 10).is_err());
        assert!(Camera::fit(Vec3::ONE, Vec3::ZERO, 10, 10).is_err());
        // Looking straight down is fine (another up hint is taken).
        let down = Camera::new(Vec3::Y, Vec3::ZERO, Vec3::Y, 45.0, 10, 10).unwrap();
        assert!(down.right().is_finite() && (down.up().length() - 1.0).abs() < 1e-5);
    }
}
