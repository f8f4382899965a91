//! Colliders drawn for context, as thin lines added (linear light) to the background: they
//! are not depth-tested, every particle is drawn over them.
//!
//! - **plane**: a square grid on the plane around the point of it nearest the camera's
//!   target, [`GRID_LINES`] cells each way from the centre line, of spacing the power of ten
//!   times 1, 2 or 5 nearest below a tenth of the camera-to-target distance; each cell edge
//!   fades linearly with its distance from the centre, to nothing at the grid's edge;
//! - **box**: its 12 edges (rotated);
//! - **sphere**: its silhouette seen from the camera (the circle where the tangent cone from
//!   the camera touches it: centre `c - (R^2 / D^2)(c - e)`, radius `R sqrt(1 - R^2 / D^2)`
//!   with `D = |c - e|`), or three great circles when the camera is inside it (a container);
//! - **capsule**: the silhouettes of its end spheres and the two side lines offset by `+-R`
//!   across the axis and the view;
//! - **heightfield**: a wireframe of its node rows and columns, at most
//!   [`HEIGHTFIELD_LINES`] each way (every k-th node).
//!
//! Lines are clipped to the near plane in camera space, projected, clipped to the image and
//! drawn with Xiaolin Wu's antialiasing (a 1 px line split between the two pixels nearest its
//! centre along the minor axis, by distance).

use glam::{Quat, Vec3};
use mote_engine::collide::ColliderSettings;
use mote_engine::collide::shapes::Shape;

use crate::camera::{Camera, NEAR};

/// Cells of a ground grid from its centre to its edge.
pub const GRID_LINES: i32 = 12;
/// Most lines of a heightfield's wireframe along each axis.
pub const HEIGHTFIELD_LINES: usize = 48;
/// Segments of a drawn circle.
const CIRCLE_SEGMENTS: usize = 96;

/// Line colours (linear RGB).
const GRID: [f32; 3] = [0.035, 0.04, 0.05];
const SOLID: [f32; 3] = [0.10, 0.11, 0.13];
const TERRAIN: [f32; 3] = [0.04, 0.055, 0.045];

/// A linear-RGB canvas of `camera`'s size.
struct Canvas<'a> {
    cam: &'a Camera,
    buf: &'a mut [f32],
}

/// Adds the colliders' lines to `buf` (linear RGB, the camera's size).
pub fn draw_colliders(cam: &Camera, colliders: &[ColliderSettings], buf: &mut [f32]) {
    let mut c = Canvas { cam, buf };
    for collider in colliders {
        match collider.compile().0 {
            Shape::Plane(p) => c.grid(p.normal, p.offset),
            Shape::Box(b) => c.cuboid(b.center, b.half_extents, b.rotation),
            Shape::Sphere(s) => c.sphere(s.center, s.radius),
            Shape::Capsule(s) => c.capsule(s.a, s.b, s.radius),
            Shape::Heightfield(h) => {
                let stride = (h.nx.max(h.nz)).div_ceil(HEIGHTFIELD_LINES).max(1);
                let node = |i: usize, j: usize| {
                    let (i, j) = (i.min(h.nx), j.min(h.nz));
                    let x = h.origin + h.cell * Vec3::new(i as f32, 0.0, j as f32);
                    Vec3::new(x.x, h.origin.y + h.heights[j * (h.nx + 1) + i], x.z)
                };
                let steps = |n: usize| (0..=n.div_ceil(stride)).map(move |k| (k * stride).min(n));
                for j in steps(h.nz) {
                    let row: Vec<Vec3> = steps(h.nx).map(|i| node(i, j)).collect();
                    c.polyline(&row, TERRAIN);
                }
                for i in steps(h.nx) {
                    let col: Vec<Vec3> = steps(h.nz).map(|j| node(i, j)).collect();
                    c.polyline(&col, TERRAIN);
                }
            }
        }
    }
}

/// The largest of 1, 2, 5 times a power of ten at most `x` (> 0).
fn nice_below(x: f32) -> f32 {
    let p = 10f32.powf(x.log10().floor());
    [5.0, 2.0, 1.0]
        .into_iter()
        .map(|m| m * p)
        .find(|&s| s <= x)
        .unwrap_or(p)
}

/// Two unit vectors spanning the plane orthogonal to `n` (unit).
fn basis(n: Vec3) -> (Vec3, Vec3) {
    let seed = if n.x.abs() < 0.9 { Vec3::X } else { Vec3::Z };
    let u = n.cross(seed).normalize();
    (u, n.cross(u))
}

impl Canvas<'_> {
    fn grid(&mut self, normal: Vec3, offset: f32) {
        let target = self.cam.target();
        let centre = target - (normal.dot(target) - offset) * normal;
        let distance = self.cam.position().distance(target).max(1e-3);
        let spacing = nice_below(distance / 10.0);
        // Keep the grid lines aligned to world multiples of the spacing when the plane is
        // axis-aligned (the usual ground), so it does not slide with the target.
        let (u, v) = if normal.abs_diff_eq(Vec3::Y, 1e-6) {
            (Vec3::X, Vec3::Z)
        } else {
            basis(normal)
        };
        let cu = (centre.dot(u) / spacing).round() * spacing;
        let cv = (centre.dot(v) / spacing).round() * spacing;
        let origin = centre + (cu - centre.dot(u)) * u + (cv - centre.dot(v)) * v;
        let n = GRID_LINES;
        let at = |i: i32, j: i32| origin + spacing * (i as f32 * u + j as f32 * v);
        let fade = |i: f32, j: f32| (1.0 - (i * i + j * j).sqrt() / n as f32).max(0.0);
        for a in -n..=n {
            for b in -n..n {
                // Edge along u at row a, and along v at column a, from b to b + 1.
                let f = fade(b as f32 + 0.5, a as f32);
                if f > 0.0 {
                    let col = GRID.map(|c| c * f);
                    self.line(at(b, a), at(b + 1, a), col);
                    self.line(at(a, b), at(a, b + 1), col);
                }
            }
        }
    }

    fn cuboid(&mut self, centre: Vec3, half: Vec3, rotation: Quat) {
        let corner = |i: usize| {
            let s = Vec3::new(
                if i & 1 == 0 { -1.0 } else { 1.0 },
                if i & 2 == 0 { -1.0 } else { 1.0 },
                if i & 4 == 0 { -1.0 } else { 1.0 },
            );
            centre + rotation * (s * half)
        };
        for i in 0..8usize {
            for bit in [1, 2, 4] {
                if i & bit == 0 {
                    self.line(corner(i), corner(i | bit), SOLID);
                }
            }
        }
    }

    fn circle(&mut self, centre: Vec3, radius: f32, normal: Vec3, col: [f32; 3]) {
        let (u, v) = basis(normal.normalize());
        let pts: Vec<Vec3> = (0..=CIRCLE_SEGMENTS)
            .map(|k| {
                let t = k as f32 / CIRCLE_SEGMENTS as f32 * std::f32::consts::TAU;
                centre + radius * (t.cos() * u + t.sin() * v)
            })
            .collect();
        self.polyline(&pts, col);
    }

    fn sphere(&mut self, centre: Vec3, radius: f32) {
        let to_centre = centre - self.cam.position();
        let d2 = to_centre.length_squared();
        let r2 = radius * radius;
        if d2 > r2 * 1.0001 {
            let k = r2 / d2;
            self.circle(
                centre - k * to_centre,
                radius * (1.0 - k).sqrt(),
                to_centre,
                SOLID,
            );
        } else {
            for n in [Vec3::X, Vec3::Y, Vec3::Z] {
                self.circle(centre, radius, n, SOLID);
            }
        }
    }

    fn capsule(&mut self, a: Vec3, b: Vec3, radius: f32) {
        self.sphere(a, radius);
        self.sphere(b, radius);
        let axis = b - a;
        let view = 0.5 * (a + b) - self.cam.position();
        let side = axis.cross(view);
        if side.length() > 1e-6 {
            let side = radius * side.normalize();
            self.line(a + side, b + side, SOLID);
            self.line(a - side, b - side, SOLID);
        }
    }

    fn polyline(&mut self, pts: &[Vec3], col: [f32; 3]) {
        for w in pts.windows(2) {
            self.line(w[0], w[1], col);
        }
    }

    /// A world-space segment: clipped to the near plane, projected, drawn.
    fn line(&mut self, p: Vec3, q: Vec3, col: [f32; 3]) {
        let (mut a, mut b) = (self.cam.to_camera(p), self.cam.to_camera(q));
        match (a.z >= NEAR, b.z >= NEAR) {
            (false, false) => return,
            (true, false) => b = a + (b - a) * ((NEAR - a.z) / (b.z - a.z)),
            (false, true) => a = b + (a - b) * ((NEAR - b.z) / (a.z - b.z)),
            (true, true) => {}
        }
        let (Some(a), Some(b)) = (self.cam.project_camera(a), self.cam.project_camera(b)) else {
            return;
        };
        self.line_2d((a.0, a.1), (b.0, b.1), col);
    }

    /// An image-space segment (px): clipped to the image (Liang-Barsky), then Wu's line.
    fn line_2d(&mut self, p: (f32, f32), q: (f32, f32), col: [f32; 3]) {
        let (w, h) = (self.cam.width() as f32, self.cam.height() as f32);
        let (dx, dy) = (q.0 - p.0, q.1 - p.1);
        let (mut t0, mut t1) = (0.0f32, 1.0f32);
        for (den, num) in [
            (-dx, p.0 + 1.0),
            (dx, w + 1.0 - p.0),
            (-dy, p.1 + 1.0),
            (dy, h + 1.0 - p.1),
        ] {
            if den == 0.0 {
                if num < 0.0 {
                    return;
                }
            } else {
                let t = num / den;
                if den < 0.0 {
                    t0 = t0.max(t);
                } else {
                    t1 = t1.min(t);
                }
            }
        }
        if t0.is_nan() || t1.is_nan() || t0 > t1 {
            return;
        }
        let (x0, y0) = (p.0 + t0 * dx - 0.5, p.1 + t0 * dy - 0.5);
        let (x1, y1) = (p.0 + t1 * dx - 0.5, p.1 + t1 * dy - 0.5);
        // In pixel-centre coordinates now: pixel i's centre is at i.
        let steep = (y1 - y0).abs() > (x1 - x0).abs();
        let (mut a0, mut b0, mut a1, mut b1) = if steep {
            (y0, x0, y1, x1)
        } else {
            (x0, y0, x1, y1)
        };
        if a0 > a1 {
            std::mem::swap(&mut a0, &mut a1);
            std::mem::swap(&mut b0, &mut b1);
        }
        let slope = if a1 - a0 > 1e-6 {
            (b1 - b0) / (a1 - a0)
        } else {
            0.0
        };
        let first = a0.round() as i64;
        let last = a1.round() as i64;
        for major in first..=last {
            let minor = b0 + slope * (major as f32 - a0);
            let base = minor.floor();
            let frac = minor - base;
            for (m, weight) in [(base as i64, 1.0 - frac), (base as i64 + 1, frac)] {
                let (x, y) = if steep { (m, major) } else { (major, m) };
                self.add(x, y, col, weight);
            }
        }
    }

    fn add(&mut self, x: i64, y: i64, col: [f32; 3], weight: f32) {
        let (w, h) = (i64::from(self.cam.width()), i64::from(self.cam.height()));
        if x < 0 || y < 0 || x >= w || y >= h || weight <= 0.0 {
            return;
        }
        let i = ((y * w + x) * 3) as usize;
        for (p, c) in self.buf[i..i + 3].iter_mut().zip(col) {
            *p += c * weight;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nice_steps() {
        assert_eq!(nice_below(0.7), 0.5);
        assert_eq!(nice_below(1.0), 1.0);
        assert_eq!(nice_below(3.9), 2.0);
        assert_eq!(nice_below(12.0), 10.0);
    }

    #[test]
    fn a_ground_grid_is_drawn_below_a_camera_above_it() {
        let cam = Camera::new(Vec3::new(0.0, 2.0, 6.0), Vec3::ZERO, Vec3::Y, 45.0, 64, 48).unwrap();
        let mut buf = vec![0.0; 64 * 48 * 3];
        draw_colliders(
            &cam,
            &[ColliderSettings::Plane(Default::default())],
            &mut buf,
        );
        let lit = |rows: std::ops::Range<usize>| {
            rows.flat_map(|y| (0..64).map(move |x| (y * 64 + x) * 3))
                .filter(|&i| buf[i] > 0.0)
                .count()
        };
        // The ground y = 0 is seen below the horizon (the image's upper part stays empty).
        assert!(lit(30..48) > 100, "{}", lit(30..48));
        assert_eq!(lit(0..10), 0);
    }
}
