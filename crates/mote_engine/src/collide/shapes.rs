//! Collider shapes: the geometry of the collide stage, as pure functions.
//!
//! Every shape describes a solid by a signed distance `phi(x)` (m): positive outside the
//! solid (where particles belong), zero on its surface, negative inside. Each provides
//!
//! - [`signed_distance`](Shape::signed_distance): `phi(x)`; the exact Euclidean signed
//!   distance for the plane, sphere, box and capsule; a first-order distance for the
//!   heightfield (see [`Heightfield::signed_distance`]);
//! - [`normal`](Shape::normal): the unit outward normal belonging to the closest surface
//!   point, i.e. the gradient of `phi` wherever it is differentiable, with a documented,
//!   finite choice on the degenerate sets (a sphere's centre, a box's medial axis, a
//!   capsule's segment);
//! - [`project`](Shape::project): the closest point on the surface, used to push a particle
//!   out (for the exact shapes it is `x - phi(x) n(x)`, and `phi` there is zero up to
//!   rounding);
//! - [`aabb`](Shape::aabb): an axis-aligned box `(min, max)` containing the solid
//!   `{phi <= 0}` (so a particle outside it has `phi > 0` and a broad phase may skip it).
//!   Unbounded solids (the half-space of a plane, the outside of a hollow sphere, the
//!   ground below a heightfield) return infinite bounds on their unbounded axes.
//!
//! [`Shape`] wraps them all and dispatches by `match`. Parameters are not checked here (the
//! shapes' validation lives elsewhere); on degenerate but finite parameters (zero radius,
//! zero half extents, a capsule with `a == b`) the functions stay finite.

use glam::{Mat3, Quat, Vec2, Vec3};
use serde::{Deserialize, Serialize};

/// `v / |v|`, computed without overflow or underflow (scaled by its largest component
/// first); `fallback` when `v` is zero or not finite.
#[inline]
fn unit_or(v: Vec3, fallback: Vec3) -> Vec3 {
    let m = v.abs().max_element();
    if m > 0.0 && m.is_finite() {
        let s = v / m;
        s / s.length()
    } else {
        fallback
    }
}

/// `+1` for `v >= 0` (including `-0.0`), `-1` otherwise.
#[inline]
fn sign(v: f32) -> f32 {
    if v < 0.0 { -1.0 } else { 1.0 }
}

/// The infinite bounding box, `(-inf, +inf)` on every axis.
const UNBOUNDED: (Vec3, Vec3) = (Vec3::NEG_INFINITY, Vec3::INFINITY);

// ---------------------------------------------------------------------------------------------
// Plane
// ---------------------------------------------------------------------------------------------

/// The half-space below the plane `n . x = offset`: `phi(x) = n . x - offset`, positive on
/// the side the normal points to.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlaneShape {
    /// Outward unit normal. It must be unit length: it is used as given (not normalised),
    /// so `phi` is a distance only for a unit normal.
    pub normal: Vec3,
    /// `n . x` on the plane (m): the plane's signed distance from the origin along `n`.
    pub offset: f32,
}

impl PlaneShape {
    /// `phi(x) = n . x - offset` (m), exact for a unit normal.
    #[must_use]
    #[inline]
    pub fn signed_distance(&self, x: Vec3) -> f32 {
        self.normal.dot(x) - self.offset
    }

    /// The outward normal `n`, the same at every point.
    #[must_use]
    #[inline]
    pub fn normal(&self, _x: Vec3) -> Vec3 {
        self.normal
    }

    /// The closest point of the plane, `x - phi(x) n`.
    #[must_use]
    #[inline]
    pub fn project(&self, x: Vec3) -> Vec3 {
        x - self.signed_distance(x) * self.normal
    }

    /// Bounds of the solid half-space `n . x <= offset`: infinite on every axis, except when
    /// the normal is exactly a coordinate axis (`+-X`, `+-Y`, `+-Z`), where the bound along
    /// that axis is the plane (`max.y = offset` for `n = +Y`, `min.y = -offset` for `-Y`).
    #[must_use]
    pub fn aabb(&self) -> (Vec3, Vec3) {
        let (mut min, mut max) = UNBOUNDED;
        let n = self.normal;
        for i in 0..3 {
            let others_zero = (0..3).all(|k| k == i || n[k] == 0.0);
            if others_zero && n[i] == 1.0 {
                max[i] = self.offset;
            } else if others_zero && n[i] == -1.0 {
                min[i] = -self.offset;
            }
        }
        (min, max)
    }
}

// ---------------------------------------------------------------------------------------------
// Sphere
// ---------------------------------------------------------------------------------------------

/// A ball of radius `r` about `c`, or (hollow) a spherical container that keeps particles
/// inside it.
///
/// - solid: `phi(x) = |x - c| - r`, the solid is the ball;
/// - hollow: `phi(x) = r - |x - c|`, the solid is everything outside the sphere.
///
/// At the centre, where every surface point is closest, the shape uses the direction
/// `u = +Y`: the closest point is `c + r Y`, the normal `+Y` (solid) or `-Y` (hollow).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SphereShape {
    /// Centre (m).
    pub center: Vec3,
    /// Radius (m), `>= 0`.
    pub radius: f32,
    /// A container (particles stay inside) rather than a ball (particles stay outside).
    /// Default `false`.
    #[serde(default)]
    pub hollow: bool,
}

impl SphereShape {
    /// Direction from the centre to `x`, `+Y` at the centre.
    #[inline]
    fn direction(&self, x: Vec3) -> Vec3 {
        unit_or(x - self.center, Vec3::Y)
    }

    /// `|x - c| - r` (solid) or `r - |x - c|` (hollow), in m; exact.
    #[must_use]
    #[inline]
    pub fn signed_distance(&self, x: Vec3) -> f32 {
        let d = (x - self.center).length() - self.radius;
        if self.hollow { -d } else { d }
    }

    /// `(x - c) / |x - c|` (solid) or its negative (hollow); `+Y` / `-Y` at the centre.
    #[must_use]
    #[inline]
    pub fn normal(&self, x: Vec3) -> Vec3 {
        let u = self.direction(x);
        if self.hollow { -u } else { u }
    }

    /// The closest point of the sphere, `c + r (x - c) / |x - c|` (`c + r Y` at the centre).
    #[must_use]
    #[inline]
    pub fn project(&self, x: Vec3) -> Vec3 {
        self.center + self.radius * self.direction(x)
    }

    /// `c -+ r` for a solid sphere; unbounded for a hollow one (its solid is the outside).
    #[must_use]
    pub fn aabb(&self) -> (Vec3, Vec3) {
        if self.hollow {
            UNBOUNDED
        } else {
            let r = Vec3::splat(self.radius.abs());
            (self.center - r, self.center + r)
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Box
// ---------------------------------------------------------------------------------------------

/// An oriented box: `x = center + rotation * p` with the local point `p` in
/// `[-h, h]` (`h` the half extents); axis aligned for the identity rotation.
///
/// In the local frame, with `q = |p| - h` (component-wise),
/// `phi = |max(q, 0)| + min(max(q.x, q.y, q.z), 0)`: the exact Euclidean signed distance.
/// Outside, the normal points from the closest point (on a face, edge or corner) to `x`.
/// Inside or on the surface, it is the normal of the face of least penetration (the axis
/// `i` of the largest `q_i`, ties broken x before y before z; the sign of `p_i`, `+` for
/// `p_i = 0`), and the closest point is `p` moved onto that face. That choice is what
/// `phi`'s gradient is wherever it is unique; on the medial axis it is one of the valid
/// closest faces.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxShape {
    /// Centre (m).
    pub center: Vec3,
    /// Half extents along the local axes (m), each `>= 0`.
    pub half_extents: Vec3,
    /// Local-to-world rotation, a unit quaternion. Default identity.
    #[serde(default)]
    pub rotation: Quat,
}

/// A point in a box's local frame, with what the box's functions need of it.
struct BoxLocal {
    /// The local point `p`.
    p: Vec3,
    /// `q = |p| - h`.
    q: Vec3,
    /// `sign(p)`, `+1` for zero.
    s: Vec3,
}

impl BoxLocal {
    /// The axis of the largest `q_i` (ties: the lower axis).
    #[inline]
    fn face(&self) -> usize {
        let mut i = 0;
        if self.q.y > self.q[i] {
            i = 1;
        }
        if self.q.z > self.q[i] {
            i = 2;
        }
        i
    }

    /// Whether `p` is strictly outside the box.
    #[inline]
    fn outside(&self) -> bool {
        self.q.max_element() > 0.0
    }
}

impl BoxShape {
    #[inline]
    fn local(&self, x: Vec3) -> BoxLocal {
        let p = self.rotation.inverse() * (x - self.center);
        BoxLocal {
            p,
            q: p.abs() - self.half_extents,
            s: Vec3::new(sign(p.x), sign(p.y), sign(p.z)),
        }
    }

    /// `|max(q, 0)| + min(max(q.x, q.y, q.z), 0)` with `q = |p| - h` (m); exact.
    #[must_use]
    #[inline]
    pub fn signed_distance(&self, x: Vec3) -> f32 {
        let l = self.local(x);
        l.q.max(Vec3::ZERO).length() + l.q.max_element().min(0.0)
    }

    /// Outside: `R (sign(p) max(q, 0)) / |max(q, 0)|`; inside or on the surface: the face
    /// normal `R (sign(p_i) e_i)` of the face of least penetration `i`.
    #[must_use]
    #[inline]
    pub fn normal(&self, x: Vec3) -> Vec3 {
        let l = self.local(x);
        let n = if l.outside() {
            unit_or(l.s * l.q.max(Vec3::ZERO), Vec3::X)
        } else {
            let i = l.face();
            let mut n = Vec3::ZERO;
            n[i] = l.s[i];
            n
        };
        self.rotation * n
    }

    /// The closest surface point: outside, `p` clamped to `[-h, h]`; inside, `p` with its
    /// component `i` (the face of least penetration) set to `sign(p_i) h_i`.
    #[must_use]
    #[inline]
    pub fn project(&self, x: Vec3) -> Vec3 {
        let l = self.local(x);
        let h = self.half_extents;
        let c = if l.outside() {
            l.p.clamp(-h, h)
        } else {
            let i = l.face();
            let mut c = l.p;
            c[i] = l.s[i] * h[i];
            c
        };
        self.center + self.rotation * c
    }

    /// `center -+ |R| h`: the tight bounds of the rotated box.
    #[must_use]
    pub fn aabb(&self) -> (Vec3, Vec3) {
        let r = Mat3::from_quat(self.rotation);
        let h = self.half_extents.abs();
        let e = r.x_axis.abs() * h.x + r.y_axis.abs() * h.y + r.z_axis.abs() * h.z;
        (self.center - e, self.center + e)
    }
}

// ---------------------------------------------------------------------------------------------
// Capsule
// ---------------------------------------------------------------------------------------------

/// The points within `radius` of the segment `[a, b]`: `phi(x) = |x - s(x)| - r`, where `s(x)`
/// is the closest point of the segment (exact). With `a == b` it is a sphere. On the segment
/// itself, where a whole ring of surface points is closest, the normal is the fixed direction
/// perpendicular to the axis given by [`Vec3::any_orthonormal_vector`] of the unit axis
/// (`+Y` for `a == b`, whose perpendicular is then used).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CapsuleShape {
    /// One end of the axis segment (m).
    pub a: Vec3,
    /// The other end of the axis segment (m).
    pub b: Vec3,
    /// Radius (m), `>= 0`.
    pub radius: f32,
}

impl CapsuleShape {
    /// The closest point of the segment to `x`: `a + t (b - a)` with
    /// `t = clamp((x - a) . (b - a) / |b - a|^2, 0, 1)` (`t = 0` for `a == b`).
    #[must_use]
    #[inline]
    pub fn closest_on_segment(&self, x: Vec3) -> Vec3 {
        let ab = self.b - self.a;
        let len2 = ab.length_squared();
        let t = if len2 > 0.0 {
            let t = (x - self.a).dot(ab) / len2;
            if t.is_finite() {
                t.clamp(0.0, 1.0)
            } else {
                0.0
            }
        } else {
            0.0
        };
        self.a + t * ab
    }

    /// The outward direction from the segment point `s` to `x`, or the fixed perpendicular
    /// when `x` is on the segment.
    #[inline]
    fn direction(&self, x: Vec3, s: Vec3) -> Vec3 {
        let d = x - s;
        let m = d.abs().max_element();
        if m > 0.0 && m.is_finite() {
            unit_or(d, Vec3::Y)
        } else {
            unit_or(self.b - self.a, Vec3::Y).any_orthonormal_vector()
        }
    }

    /// `|x - s(x)| - r` (m); exact.
    #[must_use]
    #[inline]
    pub fn signed_distance(&self, x: Vec3) -> f32 {
        (x - self.closest_on_segment(x)).length() - self.radius
    }

    /// `(x - s(x)) / |x - s(x)|`; the fixed perpendicular on the segment.
    #[must_use]
    #[inline]
    pub fn normal(&self, x: Vec3) -> Vec3 {
        self.direction(x, self.closest_on_segment(x))
    }

    /// The closest surface point, `s(x) + r n(x)`.
    #[must_use]
    #[inline]
    pub fn project(&self, x: Vec3) -> Vec3 {
        let s = self.closest_on_segment(x);
        s + self.radius * self.direction(x, s)
    }

    /// `min(a, b) - r` to `max(a, b) + r`.
    #[must_use]
    pub fn aabb(&self) -> (Vec3, Vec3) {
        let r = Vec3::splat(self.radius.abs());
        (self.a.min(self.b) - r, self.a.max(self.b) + r)
    }
}

// ---------------------------------------------------------------------------------------------
// Heightfield
// ---------------------------------------------------------------------------------------------

/// Terrain: the solid below the surface `y = H(x, z) = origin.y + h(x, z)`, where `h` is the
/// bilinear interpolation of node heights on a square grid.
///
/// Node `(i, j)`, `0 <= i <= nx`, `0 <= j <= nz`, lies at
/// `(origin.x + i cell, origin.z + j cell)` and has height `heights[j (nx + 1) + i]`
/// (row-major, x fastest) above `origin.y`. Within a cell `h` is the bilinear patch of its
/// four nodes. Outside the grid's footprint the coordinates are clamped to it, so the terrain
/// continues at its edge heights (constant along the clamped axis) and `h`'s derivative along
/// a clamped axis is zero. On cell lines the gradient is that of the cell above (the last cell
/// at the far edge).
///
/// The signed distance is first order, not Euclidean: see
/// [`signed_distance`](Self::signed_distance). Valid data has `cell > 0` and
/// `heights.len() == (nx + 1) (nz + 1)`; the height functions index `heights` and panic if it
/// is shorter.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Heightfield {
    /// The grid corner at minimum x and z (m); its `y` is added to every height.
    pub origin: Vec3,
    /// Node spacing in x and z (m), `> 0`.
    pub cell: f32,
    /// Number of cells along x (`nx + 1` nodes).
    pub nx: usize,
    /// Number of cells along z (`nz + 1` nodes).
    pub nz: usize,
    /// Node heights above `origin.y` (m), `(nx + 1) (nz + 1)` of them, row-major, x fastest.
    pub heights: Vec<f32>,
}

/// A point located on a heightfield's grid.
struct Patch {
    /// Corner heights: `h[i][j]` at node offsets `(i, j)` in `{0, 1}^2`.
    h00: f32,
    h10: f32,
    h01: f32,
    h11: f32,
    /// Fractions across the cell in x and z, in `[0, 1]`.
    fu: f32,
    fv: f32,
    /// Whether x (z) lies outside the footprint and was clamped.
    clamped_x: bool,
    clamped_z: bool,
}

/// Cell index, fraction and "clamped" for one coordinate `t` on an axis of `n` cells.
#[inline]
fn grid_axis(t: f32, origin: f32, cell: f32, n: usize) -> (usize, f32, bool) {
    let u = if cell > 0.0 { (t - origin) / cell } else { 0.0 };
    let n_f = n as f32;
    let clamped = !(0.0..=n_f).contains(&u);
    let u = u.clamp(0.0, n_f);
    let i = (u.floor() as usize).min(n.saturating_sub(1));
    (i, u - i as f32, clamped)
}

impl Heightfield {
    /// A heightfield whose node heights (above `origin.y`) are `f(x, z)` sampled at the nodes'
    /// world coordinates `x = origin.x + i cell`, `z = origin.z + j cell`.
    #[must_use]
    pub fn from_fn(
        origin: Vec3,
        cell: f32,
        nx: usize,
        nz: usize,
        f: impl Fn(f32, f32) -> f32,
    ) -> Self {
        let mut heights = Vec::with_capacity((nx + 1) * (nz + 1));
        for j in 0..=nz {
            let z = origin.z + j as f32 * cell;
            for i in 0..=nx {
                heights.push(f(origin.x + i as f32 * cell, z));
            }
        }
        Self {
            origin,
            cell,
            nx,
            nz,
            heights,
        }
    }

    #[inline]
    fn node(&self, i: usize, j: usize) -> f32 {
        self.heights[j * (self.nx + 1) + i]
    }

    #[inline]
    fn patch(&self, x: f32, z: f32) -> Patch {
        let (i, fu, clamped_x) = grid_axis(x, self.origin.x, self.cell, self.nx);
        let (j, fv, clamped_z) = grid_axis(z, self.origin.z, self.cell, self.nz);
        let i1 = (i + 1).min(self.nx);
        let j1 = (j + 1).min(self.nz);
        Patch {
            h00: self.node(i, j),
            h10: self.node(i1, j),
            h01: self.node(i, j1),
            h11: self.node(i1, j1),
            fu,
            fv,
            clamped_x,
            clamped_z,
        }
    }

    /// The surface's world height `H(x, z) = origin.y + h(x, z)` (m), with `h` the bilinear
    /// interpolation `h00 (1-u)(1-v) + h10 u (1-v) + h01 (1-u) v + h11 u v` of the cell's
    /// nodes (`u, v` the fractions across the cell). At a node it is exactly
    /// `origin.y + heights[node]` (when the node's coordinates locate exactly, e.g. with
    /// power-of-two cell sizes). Outside the footprint, at the clamped coordinates.
    #[must_use]
    #[inline]
    pub fn height(&self, x: f32, z: f32) -> f32 {
        let p = self.patch(x, z);
        // `a (1 - t) + b t` (not `a + t (b - a)`): exact at both t = 0 and t = 1.
        let lerp = |a: f32, b: f32, t: f32| a * (1.0 - t) + b * t;
        let lo = lerp(p.h00, p.h10, p.fu);
        let hi = lerp(p.h01, p.h11, p.fu);
        self.origin.y + lerp(lo, hi, p.fv)
    }

    /// The gradient `(dh/dx, dh/dz)` of the bilinear patch (dimensionless):
    /// `dh/dx = ((h10 - h00)(1-v) + (h11 - h01) v) / cell`, `dh/dz` likewise. Zero along an
    /// axis on which `(x, z)` lies outside the footprint (the clamped surface is flat there).
    #[must_use]
    #[inline]
    pub fn gradient(&self, x: f32, z: f32) -> Vec2 {
        let p = self.patch(x, z);
        let inv = if self.cell > 0.0 {
            1.0 / self.cell
        } else {
            0.0
        };
        let gx = if p.clamped_x {
            0.0
        } else {
            ((p.h10 - p.h00) * (1.0 - p.fv) + (p.h11 - p.h01) * p.fv) * inv
        };
        let gz = if p.clamped_z {
            0.0
        } else {
            ((p.h01 - p.h00) * (1.0 - p.fu) + (p.h11 - p.h10) * p.fu) * inv
        };
        Vec2::new(gx, gz)
    }

    /// `phi(x) = (y - H(x, z)) / sqrt(1 + |grad h(x, z)|^2)` (m): the vertical height above
    /// the surface, scaled to the distance from the surface's tangent plane at `(x, z)`.
    ///
    /// This is a first-order distance: exact (the Euclidean distance) for a planar
    /// heightfield (heights linear in x and z, inside the footprint), accurate to second
    /// order in `phi` on smooth terrain, and always of the right sign (zero exactly on the
    /// surface). It is not 1-Lipschitz in general: it jumps in slope across cell lines.
    #[must_use]
    #[inline]
    pub fn signed_distance(&self, x: Vec3) -> f32 {
        let g = self.gradient(x.x, x.z);
        (x.y - self.height(x.x, x.z)) / (1.0 + g.length_squared()).sqrt()
    }

    /// The surface normal at `(x, z)`, `(-dh/dx, 1, -dh/dz) / sqrt(1 + |grad h|^2)`: the
    /// gradient of `y - H(x, z)`, normalised (always has a positive y component).
    #[must_use]
    #[inline]
    pub fn normal(&self, x: Vec3) -> Vec3 {
        let g = self.gradient(x.x, x.z);
        unit_or(Vec3::new(-g.x, 1.0, -g.y), Vec3::Y)
    }

    /// An approximately closest point on the surface; it lies exactly on the surface
    /// (`phi = 0`). Of two surface points it returns the one nearer `x`: the vertical
    /// projection `(x, H(x, z), z)`, and the tangent-plane projection `x - phi(x) n(x)`
    /// moved vertically onto the surface. The second is the exact closest point on a planar
    /// heightfield; the first guards against large lateral steps on curved terrain. Never
    /// farther from `x` than the vertical projection.
    #[must_use]
    #[inline]
    pub fn project(&self, x: Vec3) -> Vec3 {
        let vertical = Vec3::new(x.x, self.height(x.x, x.z), x.z);
        let mut tangent = x - self.signed_distance(x) * self.normal(x);
        tangent.y = self.height(tangent.x, tangent.z);
        if (tangent - x).length_squared() < (vertical - x).length_squared() {
            tangent
        } else {
            vertical
        }
    }

    /// Bounds of the solid below the surface: unbounded in x and z (the clamped terrain
    /// continues beyond the footprint) and below; above, `origin.y + max(heights)` (bilinear
    /// interpolation stays within the node heights). `-inf` for empty heights.
    #[must_use]
    pub fn aabb(&self) -> (Vec3, Vec3) {
        let top = self
            .heights
            .iter()
            .copied()
            .fold(f32::NEG_INFINITY, f32::max);
        let (min, mut max) = UNBOUNDED;
        max.y = self.origin.y + top;
        (min, max)
    }
}

// ---------------------------------------------------------------------------------------------
// Shape
// ---------------------------------------------------------------------------------------------

/// Any collider shape; its methods dispatch to the shape's own (see the module docs for the
/// conventions they share). `Clone` but not `Copy`: a heightfield owns its heights.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Shape {
    /// A half-space.
    Plane(PlaneShape),
    /// A ball or a spherical container.
    Sphere(SphereShape),
    /// An oriented box.
    Box(BoxShape),
    /// A capsule around a segment.
    Capsule(CapsuleShape),
    /// Terrain.
    Heightfield(Heightfield),
}

impl Shape {
    /// Signed distance `phi(x)` (m), positive outside the solid.
    #[must_use]
    #[inline]
    pub fn signed_distance(&self, x: Vec3) -> f32 {
        match self {
            Self::Plane(s) => s.signed_distance(x),
            Self::Sphere(s) => s.signed_distance(x),
            Self::Box(s) => s.signed_distance(x),
            Self::Capsule(s) => s.signed_distance(x),
            Self::Heightfield(s) => s.signed_distance(x),
        }
    }

    /// Unit outward normal belonging to the closest surface point.
    #[must_use]
    #[inline]
    pub fn normal(&self, x: Vec3) -> Vec3 {
        match self {
            Self::Plane(s) => s.normal(x),
            Self::Sphere(s) => s.normal(x),
            Self::Box(s) => s.normal(x),
            Self::Capsule(s) => s.normal(x),
            Self::Heightfield(s) => s.normal(x),
        }
    }

    /// The closest point on the surface (approximately closest for a heightfield).
    #[must_use]
    #[inline]
    pub fn project(&self, x: Vec3) -> Vec3 {
        match self {
            Self::Plane(s) => s.project(x),
            Self::Sphere(s) => s.project(x),
            Self::Box(s) => s.project(x),
            Self::Capsule(s) => s.project(x),
            Self::Heightfield(s) => s.project(x),
        }
    }

    /// Bounds `(min, max)` of the solid `{phi <= 0}`, infinite on unbounded axes.
    #[must_use]
    pub fn aabb(&self) -> (Vec3, Vec3) {
        match self {
            Self::Plane(s) => s.aabb(),
            Self::Sphere(s) => s.aabb(),
            Self::Box(s) => s.aabb(),
            Self::Capsule(s) => s.aabb(),
            Self::Heightfield(s) => s.aabb(),
        }
    }

    /// Whether `signed_distance` is the exact Euclidean signed distance (everything but the
    /// heightfield).
    #[must_use]
    pub fn is_exact(&self) -> bool {
        !matches!(self, Self::Heightfield(_))
    }
}

impl From<PlaneShape> for Shape {
    fn from(s: PlaneShape) -> Self {
        Self::Plane(s)
    }
}

impl From<SphereShape> for Shape {
    fn from(s: SphereShape) -> Self {
        Self::Sphere(s)
    }
}

impl From<BoxShape> for Shape {
    fn from(s: BoxShape) -> Self {
        Self::Box(s)
    }
}

impl From<CapsuleShape> for Shape {
    fn from(s: CapsuleShape) -> Self {
        Self::Capsule(s)
    }
}

impl From<Heightfield> for Shape {
    fn from(s: Heightfield) -> Self {
        Self::Heightfield(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::EulerRot;
    use rand::{RngExt, SeedableRng};
    use rand_pcg::Pcg32;

    /// Random points per shape and property.
    const N: usize = 4000;

    fn rng(seed: u64) -> Pcg32 {
        Pcg32::seed_from_u64(seed)
    }

    fn random_point(rng: &mut Pcg32, r: f32) -> Vec3 {
        Vec3::new(
            rng.random_range(-r..r),
            rng.random_range(-r..r),
            rng.random_range(-r..r),
        )
    }

    fn terrain(x: f32, z: f32) -> f32 {
        0.4 * (1.3 * x).sin() * (0.9 * z).cos() + 0.1 * x - 0.05 * z
    }

    fn heightfield() -> Heightfield {
        Heightfield::from_fn(Vec3::new(-3.0, -0.2, -2.5), 0.5, 12, 10, terrain)
    }

    /// An independent "strictly inside the solid" test.
    type Inside = Box<dyn Fn(Vec3) -> bool>;

    /// The test shapes: name, shape, inside test.
    fn shapes() -> Vec<(&'static str, Shape, Inside)> {
        let plane = PlaneShape {
            normal: Vec3::new(1.0, 2.0, -0.5).normalize(),
            offset: 0.3,
        };
        let ground = PlaneShape {
            normal: Vec3::Y,
            offset: -0.5,
        };
        let ball = SphereShape {
            center: Vec3::new(0.5, -0.2, 0.3),
            radius: 1.3,
            hollow: false,
        };
        let bowl = SphereShape {
            center: Vec3::new(0.1, 0.2, -0.3),
            radius: 2.5,
            hollow: true,
        };
        let aligned = BoxShape {
            center: Vec3::new(0.2, 0.1, -0.4),
            half_extents: Vec3::new(1.0, 0.5, 0.75),
            rotation: Quat::IDENTITY,
        };
        let rotated = BoxShape {
            center: Vec3::new(-0.3, 0.4, 0.2),
            half_extents: Vec3::new(0.8, 1.2, 0.4),
            rotation: Quat::from_euler(EulerRot::XYZ, 0.4, -0.7, 1.1),
        };
        let capsule = CapsuleShape {
            a: Vec3::new(-1.0, 0.2, 0.3),
            b: Vec3::new(0.8, -0.5, 1.0),
            radius: 0.6,
        };
        let hf = heightfield();
        let hf_inside = {
            let hf = hf.clone();
            // Bilinear interpolation written out from the definition, with clamping.
            move |x: Vec3| {
                let u = ((x.x - hf.origin.x) / hf.cell).clamp(0.0, hf.nx as f32);
                let v = ((x.z - hf.origin.z) / hf.cell).clamp(0.0, hf.nz as f32);
                let i = (u.floor() as usize).min(hf.nx - 1);
                let j = (v.floor() as usize).min(hf.nz - 1);
                let (fu, fv) = (u - i as f32, v - j as f32);
                let at = |i: usize, j: usize| hf.heights[j * (hf.nx + 1) + i];
                let h = at(i, j) * (1.0 - fu) * (1.0 - fv)
                    + at(i + 1, j) * fu * (1.0 - fv)
                    + at(i, j + 1) * (1.0 - fu) * fv
                    + at(i + 1, j + 1) * fu * fv;
                x.y < hf.origin.y + h
            }
        };
        let box_inside = |b: BoxShape| {
            let m = Mat3::from_quat(b.rotation).transpose();
            move |x: Vec3| {
                let p = m * (x - b.center);
                p.abs().cmplt(b.half_extents).all()
            }
        };
        let c = capsule;
        let capsule_inside = move |x: Vec3| {
            // Union of the two end balls and the finite cylinder.
            let r2 = c.radius * c.radius;
            let axis = c.b - c.a;
            let t = (x - c.a).dot(axis) / axis.length_squared();
            let radial = (x - c.a) - t * axis;
            (x - c.a).length_squared() < r2
                || (x - c.b).length_squared() < r2
                || ((0.0..=1.0).contains(&t) && radial.length_squared() < r2)
        };
        vec![
            (
                "plane",
                plane.into(),
                Box::new(move |x: Vec3| x.dot(plane.normal) < plane.offset),
            ),
            ("ground", ground.into(), Box::new(move |x: Vec3| x.y < -0.5)),
            (
                "ball",
                ball.into(),
                Box::new(move |x: Vec3| (x - ball.center).length_squared() < 1.3 * 1.3),
            ),
            (
                "bowl",
                bowl.into(),
                Box::new(move |x: Vec3| (x - bowl.center).length_squared() > 2.5 * 2.5),
            ),
            ("aligned box", aligned.into(), Box::new(box_inside(aligned))),
            ("rotated box", rotated.into(), Box::new(box_inside(rotated))),
            ("capsule", capsule.into(), Box::new(capsule_inside)),
            ("heightfield", hf.into(), Box::new(hf_inside)),
        ]
    }

    /// Random points: uniform in a wide cube about the shapes, uniform in a small one (where
    /// the bounded shapes are), and near the surface.
    fn sample(rng: &mut Pcg32, shape: &Shape) -> Vec3 {
        let pick: f32 = rng.random_range(0.0..3.0);
        if pick < 1.0 {
            random_point(rng, 4.0)
        } else if pick < 2.0 {
            random_point(rng, 1.5)
        } else {
            let y = shape.project(random_point(rng, 4.0));
            y + rng.random_range(-0.2..0.2) * shape.normal(y)
        }
    }

    #[test]
    fn normals_are_unit_for_every_shape() {
        for (name, shape, _) in shapes() {
            let mut rng = rng(1);
            for _ in 0..N {
                let x = sample(&mut rng, &shape);
                let n = shape.normal(x);
                assert!((n.length() - 1.0).abs() <= 1e-5, "{name}: |n({x})| = {n}");
            }
        }
    }

    #[test]
    fn project_lands_on_the_surface_for_every_shape() {
        for (name, shape, _) in shapes() {
            let mut rng = rng(2);
            for _ in 0..N {
                let x = sample(&mut rng, &shape);
                let y = shape.project(x);
                let phi = shape.signed_distance(y);
                let tol = 1e-5 * x.length().max(1.0);
                assert!(phi.abs() <= tol, "{name}: phi(project({x})) = {phi}");
                // Pushing out: never noticeably inside afterwards.
                assert!(phi >= -1e-6 * x.length().max(1.0), "{name}: {phi}");
            }
        }
    }

    #[test]
    fn closest_point_is_x_minus_phi_n_for_exact_shapes() {
        for (name, shape, _) in shapes() {
            if !shape.is_exact() {
                continue;
            }
            let mut rng = rng(3);
            for _ in 0..N {
                let x = sample(&mut rng, &shape);
                let expect = x - shape.signed_distance(x) * shape.normal(x);
                let got = shape.project(x);
                assert!(
                    (got - expect).length() <= 1e-4,
                    "{name}: x = {x}: project {got}, x - phi n = {expect}"
                );
                // And it is no farther than |phi| (it is a closest point).
                let d = (got - x).length();
                assert!((d - shape.signed_distance(x).abs()).abs() <= 1e-4, "{name}");
            }
        }
    }

    #[test]
    fn exact_distances_are_1_lipschitz() {
        for (name, shape, _) in shapes() {
            if !shape.is_exact() {
                continue;
            }
            let mut rng = rng(4);
            for k in 0..N {
                let x = sample(&mut rng, &shape);
                // Far pairs and near pairs.
                let y = if k % 2 == 0 {
                    sample(&mut rng, &shape)
                } else {
                    x + random_point(&mut rng, 0.05)
                };
                let dphi = (shape.signed_distance(x) - shape.signed_distance(y)).abs();
                assert!(
                    dphi <= (x - y).length() + 1e-5,
                    "{name}: |phi({x}) - phi({y})| = {dphi} > {}",
                    (x - y).length()
                );
            }
        }
    }

    #[test]
    fn sign_agrees_with_independent_inside_tests() {
        for (name, shape, inside) in shapes() {
            let mut rng = rng(5);
            let mut counts = [0usize; 2];
            for _ in 0..N {
                let x = sample(&mut rng, &shape);
                let phi = shape.signed_distance(x);
                if phi.abs() < 1e-5 {
                    continue; // On the surface, up to rounding.
                }
                let is_inside = inside(x);
                counts[usize::from(is_inside)] += 1;
                assert_eq!(phi < 0.0, is_inside, "{name}: x = {x}, phi = {phi}");
            }
            // Both sides were exercised.
            assert!(
                counts[0] > N / 50 && counts[1] > N / 50,
                "{name}: {counts:?}"
            );
        }
    }

    #[test]
    fn sphere_distance_at_known_points() {
        let c = Vec3::new(1.0, 2.0, 3.0);
        let s = SphereShape {
            center: c,
            radius: 2.0,
            hollow: false,
        };
        let h = SphereShape { hollow: true, ..s };
        let diag = Vec3::ONE.normalize();
        for (x, phi, n) in [
            (c + Vec3::new(3.0, 0.0, 0.0), 1.0, Vec3::X),
            (c + Vec3::new(0.0, 0.0, -2.0), 0.0, Vec3::NEG_Z),
            (c + 5.0 * diag, 3.0, diag),
            (c + Vec3::new(0.0, -0.5, 0.0), -1.5, Vec3::NEG_Y),
        ] {
            assert!((s.signed_distance(x) - phi).abs() <= 1e-6, "{x}");
            assert!((h.signed_distance(x) + phi).abs() <= 1e-6, "{x}");
            assert!((s.normal(x) - n).length() <= 1e-6);
            assert!((h.normal(x) + n).length() <= 1e-6);
            assert!((s.project(x) - (c + 2.0 * n)).length() <= 1e-6);
            assert_eq!(s.project(x), h.project(x));
        }
        // The centre: the documented +Y choice.
        assert_eq!(s.signed_distance(c), -2.0);
        assert_eq!(h.signed_distance(c), 2.0);
        assert_eq!(s.normal(c), Vec3::Y);
        assert_eq!(h.normal(c), Vec3::NEG_Y);
        assert_eq!(s.project(c), c + Vec3::new(0.0, 2.0, 0.0));
        assert_eq!(s.aabb(), (c - 2.0, c + 2.0));
        assert_eq!(h.aabb(), UNBOUNDED);
    }

    #[test]
    fn rotated_box_distance_along_rotated_face_normals() {
        let rotation = Quat::from_axis_angle(Vec3::new(1.0, 1.0, 0.3).normalize(), 0.9);
        let c = Vec3::new(0.5, -1.0, 2.0);
        let h = Vec3::new(1.0, 0.5, 2.0);
        let b = BoxShape {
            center: c,
            half_extents: h,
            rotation,
        };
        for i in 0..3 {
            for s in [1.0, -1.0] {
                let mut e = Vec3::ZERO;
                e[i] = s;
                let n = rotation * e;
                // Outside along the face normal, on the face, inside by less than the
                // other faces' depths.
                for (along, phi) in [(h[i] + 0.7, 0.7), (h[i], 0.0), (h[i] - 0.2, -0.2)] {
                    let x = c + along * n;
                    assert!(
                        (b.signed_distance(x) - phi).abs() <= 1e-5,
                        "{i} {s} {along}"
                    );
                    assert!((b.normal(x) - n).length() <= 1e-5, "{i} {s} {along}");
                    assert!((b.project(x) - (c + h[i] * n)).length() <= 1e-5);
                }
            }
        }
        // Beyond a corner: the distance to the corner.
        let off = Vec3::new(0.3, 0.4, 0.0);
        let x = c + rotation * (h + off);
        assert!((b.signed_distance(x) - 0.5).abs() <= 1e-5);
        assert!((b.normal(x) - rotation * off / 0.5).length() <= 1e-5);
        assert!((b.project(x) - (c + rotation * h)).length() <= 1e-5);
        // The centre: least penetration is the thinnest axis (y), + side.
        assert!((b.signed_distance(c) + 0.5).abs() <= 1e-6);
        assert!((b.normal(c) - rotation * Vec3::Y).length() <= 1e-6);
    }

    #[test]
    fn box_inside_normal_is_face_of_least_penetration() {
        let b = BoxShape {
            center: Vec3::ZERO,
            half_extents: Vec3::new(2.0, 1.0, 3.0),
            rotation: Quat::IDENTITY,
        };
        // Depths below the faces: x 2 - 1.5 = 0.5, y 1 - 0.2 = 0.8, z 3 - 2.9 = 0.1.
        let x = Vec3::new(-1.5, 0.2, 2.9);
        assert!((b.signed_distance(x) + 0.1).abs() <= 1e-6);
        assert_eq!(b.normal(x), Vec3::Z);
        assert_eq!(b.project(x), Vec3::new(-1.5, 0.2, 3.0));
        let x = Vec3::new(-1.9, 0.2, 0.0);
        assert!((b.signed_distance(x) + 0.1).abs() <= 1e-6);
        assert_eq!(b.normal(x), Vec3::NEG_X);
        // A tie (the medial axis): x before y before z.
        let x = Vec3::new(1.5, 0.5, 0.0);
        assert_eq!(b.normal(x), Vec3::X);
    }

    #[test]
    fn capsule_distance_is_distance_to_segment_minus_radius() {
        let c = CapsuleShape {
            a: Vec3::ZERO,
            b: Vec3::new(2.0, 0.0, 0.0),
            radius: 0.5,
        };
        for (x, phi, n) in [
            (Vec3::new(1.0, 3.0, 0.0), 2.5, Vec3::Y),
            (Vec3::new(-3.0, 4.0, 0.0), 4.5, Vec3::new(-0.6, 0.8, 0.0)),
            (Vec3::new(4.0, 0.0, 0.0), 1.5, Vec3::X),
            (Vec3::new(1.0, 0.0, -0.2), -0.3, Vec3::NEG_Z),
        ] {
            assert!((c.signed_distance(x) - phi).abs() <= 1e-6, "{x}");
            assert!((c.normal(x) - n).length() <= 1e-6, "{x}");
        }
        // Against a brute-force distance to the segment, for a general capsule.
        let c = CapsuleShape {
            a: Vec3::new(-1.0, 0.2, 0.3),
            b: Vec3::new(0.8, -0.5, 1.0),
            radius: 0.6,
        };
        let mut rng = rng(6);
        for _ in 0..500 {
            let x = random_point(&mut rng, 3.0);
            let brute = (0..=20_000)
                .map(|k| (x - c.a.lerp(c.b, k as f32 / 20_000.0)).length())
                .fold(f32::INFINITY, f32::min);
            let d = c.signed_distance(x) + c.radius;
            assert!(
                d <= brute + 1e-5 && brute - d <= 1e-4,
                "{x}: {d} vs {brute}"
            );
        }
    }

    #[test]
    fn heightfield_reproduces_node_heights() {
        // Power-of-two cell and origin: node coordinates locate exactly.
        let hf = Heightfield::from_fn(Vec3::new(-2.0, 0.5, -1.5), 0.25, 9, 7, terrain);
        assert_eq!(hf.heights.len(), 10 * 8);
        for j in 0..=hf.nz {
            for i in 0..=hf.nx {
                let x = -2.0 + i as f32 * 0.25;
                let z = -1.5 + j as f32 * 0.25;
                let h = hf.heights[j * 10 + i];
                assert_eq!(h, terrain(x, z));
                assert_eq!(hf.height(x, z), 0.5 + h, "node ({i}, {j})");
                // On the surface phi is zero.
                assert_eq!(hf.signed_distance(Vec3::new(x, 0.5 + h, z)), 0.0);
            }
        }
        // Midpoint of a cell: the mean of its corners.
        let m = hf.height(-2.0 + 0.125, -1.5 + 0.125);
        let mean = (hf.heights[0] + hf.heights[1] + hf.heights[10] + hf.heights[11]) / 4.0;
        assert!((m - 0.5 - mean).abs() <= 1e-6);
    }

    #[test]
    fn planar_heightfield_gives_exact_plane_distance() {
        let (a, b, c) = (0.3, -0.2, 0.1);
        let origin = Vec3::new(-4.0, 0.25, -3.0);
        let hf = Heightfield::from_fn(origin, 0.7, 11, 9, |x, z| a * x + b * z + c);
        let plane = PlaneShape {
            normal: Vec3::new(-a, 1.0, -b).normalize(),
            offset: (origin.y + c) / Vec3::new(-a, 1.0, -b).length(),
        };
        let mut rng = rng(7);
        for _ in 0..N {
            // Inside the footprint with a margin, so the projection stays on the grid.
            let x = Vec3::new(
                rng.random_range(-2.5..2.2),
                rng.random_range(-2.0..2.0),
                rng.random_range(-1.5..1.8),
            );
            assert!(
                (hf.signed_distance(x) - plane.signed_distance(x)).abs() <= 2e-5,
                "{x}"
            );
            assert!((hf.normal(x) - plane.normal).length() <= 1e-5);
            let g = hf.gradient(x.x, x.z);
            assert!((g - Vec2::new(a, b)).length() <= 1e-5, "{g}");
            assert!((hf.project(x) - plane.project(x)).length() <= 1e-4, "{x}");
        }
    }

    #[test]
    fn heightfield_clamps_outside_the_footprint() {
        let hf = heightfield();
        let (x1, z1) = (-3.0 + 12.0 * 0.5, -2.5 + 10.0 * 0.5);
        for (x, z, xc, zc, gx0, gz0) in [
            (-10.0, 0.3, -3.0, 0.3, true, false),
            (9.0, 0.3, x1, 0.3, true, false),
            (0.7, -8.0, 0.7, -2.5, false, true),
            (0.7, 7.0, 0.7, z1, false, true),
            (-10.0, 7.0, -3.0, z1, true, true),
        ] {
            assert_eq!(hf.height(x, z), hf.height(xc, zc), "({x}, {z})");
            let g = hf.gradient(x, z);
            assert_eq!(g.x == 0.0, gx0, "({x}, {z}): {g}");
            assert_eq!(g.y == 0.0, gz0, "({x}, {z}): {g}");
        }
        let (min, max) = hf.aabb();
        assert_eq!(min, Vec3::NEG_INFINITY);
        assert_eq!((max.x, max.z), (f32::INFINITY, f32::INFINITY));
        let top = hf.heights.iter().copied().fold(f32::MIN, f32::max);
        assert_eq!(max.y, -0.2 + top);
    }

    #[test]
    fn heightfield_gradient_matches_finite_differences() {
        let hf = heightfield();
        let mut rng = rng(8);
        let e = 1e-3;
        for _ in 0..N {
            let x: f32 = rng.random_range(-2.9..2.9);
            let z: f32 = rng.random_range(-2.4..2.4);
            let (u, v) = ((x + 3.0) / 0.5, (z + 2.5) / 0.5);
            // Away from cell lines, where the gradient jumps.
            if (u - u.round()).abs() < 0.01 || (v - v.round()).abs() < 0.01 {
                continue;
            }
            let fd = Vec2::new(
                (hf.height(x + e, z) - hf.height(x - e, z)) / (2.0 * e),
                (hf.height(x, z + e) - hf.height(x, z - e)) / (2.0 * e),
            );
            let g = hf.gradient(x, z);
            assert!((g - fd).length() <= 2e-3, "({x}, {z}): {g} vs {fd}");
        }
    }

    #[test]
    fn normal_matches_central_difference_gradient() {
        let e = 1e-3;
        let gradient = |shape: &Shape, x: Vec3| {
            let d = |v: Vec3| {
                (shape.signed_distance(x + e * v) - shape.signed_distance(x - e * v)) / (2.0 * e)
            };
            Vec3::new(d(Vec3::X), d(Vec3::Y), d(Vec3::Z))
        };
        for (name, shape, _) in shapes() {
            let mut rng = rng(9);
            let mut checked = 0;
            for _ in 0..N {
                let mut x = sample(&mut rng, &shape);
                // Keep away from each shape's degenerate (non-differentiable) set.
                let smooth = match &shape {
                    Shape::Plane(_) => true,
                    Shape::Sphere(s) => (x - s.center).length() > 0.1,
                    Shape::Capsule(c) => (x - c.closest_on_segment(x)).length() > 0.1,
                    Shape::Box(b) => {
                        let l = b.local(x);
                        let mut q = l.q.to_array();
                        q.sort_by(f32::total_cmp);
                        // Off the surface's edges, and (inside) off the medial axis.
                        let phi = shape.signed_distance(x);
                        phi.abs() > 0.1 && (phi > 0.0 || q[2] - q[1] > 0.05)
                    }
                    Shape::Heightfield(hf) => {
                        // The first-order distance's gradient is the normal on the surface:
                        // compare close to it, inside cells, inside the footprint.
                        x.x = x.x.clamp(-2.9, 2.9);
                        x.z = x.z.clamp(-2.4, 2.4);
                        x.y = hf.height(x.x, x.z) + rng.random_range(-0.05..0.05);
                        let (u, v) = ((x.x + 3.0) / 0.5, (x.z + 2.5) / 0.5);
                        (u - u.round()).abs() > 0.02 && (v - v.round()).abs() > 0.02
                    }
                };
                if !smooth {
                    continue;
                }
                checked += 1;
                let g = gradient(&shape, x);
                let n = shape.normal(x);
                assert!(
                    (g - n).length() <= 1e-2,
                    "{name}: x = {x}: n = {n}, grad = {g}"
                );
            }
            assert!(checked > N / 4, "{name}: only {checked} points checked");
        }
    }

    #[test]
    fn aabb_contains_surface_points() {
        for (name, shape, _) in shapes() {
            let (min, max) = shape.aabb();
            assert!(min.cmple(max).all(), "{name}");
            let mut rng = rng(10);
            for _ in 0..N {
                let y = shape.project(random_point(&mut rng, 6.0));
                let tol = Vec3::splat(1e-5 * y.length().max(1.0));
                assert!(
                    (y + tol).cmpge(min).all() && (y - tol).cmple(max).all(),
                    "{name}: {y} outside [{min}, {max}]"
                );
            }
        }
        // Bounded shapes are bounded, and tight for the box.
        let b = BoxShape {
            center: Vec3::new(1.0, 0.0, 0.0),
            half_extents: Vec3::new(1.0, 2.0, 3.0),
            rotation: Quat::from_rotation_z(std::f32::consts::FRAC_PI_2),
        };
        let (min, max) = b.aabb();
        assert!((min - Vec3::new(-1.0, -1.0, -3.0)).length() <= 1e-6);
        assert!((max - Vec3::new(3.0, 1.0, 3.0)).length() <= 1e-6);
        let ground = PlaneShape {
            normal: Vec3::Y,
            offset: 2.0,
        };
        assert_eq!(
            ground.aabb(),
            (
                Vec3::NEG_INFINITY,
                Vec3::new(f32::INFINITY, 2.0, f32::INFINITY)
            )
        );
        let ceiling = PlaneShape {
            normal: Vec3::NEG_Y,
            offset: 2.0,
        };
        assert_eq!(ceiling.aabb().0.y, -2.0);
        let tilted = PlaneShape {
            normal: Vec3::new(0.6, 0.8, 0.0),
            offset: 2.0,
        };
        assert_eq!(tilted.aabb(), UNBOUNDED);
    }

    #[test]
    fn degenerate_inputs_stay_finite() {
        let finite = |name: &str, shape: Shape, x: Vec3| {
            let phi = shape.signed_distance(x);
            let n = shape.normal(x);
            let p = shape.project(x);
            assert!(phi.is_finite() && n.is_finite() && p.is_finite(), "{name}");
            assert!((n.length() - 1.0).abs() <= 1e-5, "{name}: {n}");
            let (min, max) = shape.aabb();
            assert!(!min.is_nan() && !max.is_nan(), "{name}");
            (phi, n, p)
        };
        let c = Vec3::new(0.3, -0.1, 0.2);
        for hollow in [false, true] {
            let s = SphereShape {
                center: c,
                radius: 0.0,
                hollow,
            };
            let (phi, _, p) = finite("zero sphere", s.into(), c);
            assert_eq!((phi, p), (0.0, c));
            finite("zero sphere, off centre", s.into(), c + Vec3::X);
            // A tiny offset from the centre: no underflow in the normal.
            let unit = SphereShape {
                center: Vec3::ZERO,
                radius: 1.0,
                hollow,
            };
            let (_, n, _) = finite("tiny offset", unit.into(), Vec3::splat(1e-30));
            assert!(
                (n - Vec3::splat(if hollow { -1.0 } else { 1.0 }).normalize()).length() <= 1e-6
            );
        }
        let point_box = BoxShape {
            center: c,
            half_extents: Vec3::ZERO,
            rotation: Quat::IDENTITY,
        };
        let (phi, _, p) = finite("point box", point_box.into(), c);
        assert_eq!((phi, p), (0.0, c));
        finite(
            "point box, off",
            point_box.into(),
            c + Vec3::new(0.0, 0.0, -1.0),
        );
        let flat_box = BoxShape {
            half_extents: Vec3::new(1.0, 0.0, 1.0),
            ..point_box
        };
        finite("flat box", flat_box.into(), c);
        // A capsule at a point on its segment, a zero-length capsule, a zero radius.
        let cap = CapsuleShape {
            a: Vec3::ZERO,
            b: Vec3::new(0.0, 2.0, 0.0),
            radius: 0.5,
        };
        let (phi, n, p) = finite("capsule on axis", cap.into(), Vec3::new(0.0, 1.0, 0.0));
        assert_eq!(phi, -0.5);
        assert!(n.dot(Vec3::Y).abs() <= 1e-6);
        assert!((p - Vec3::new(0.0, 1.0, 0.0) - 0.5 * n).length() <= 1e-6);
        let dot = CapsuleShape { b: cap.a, ..cap };
        finite("point capsule", dot.into(), cap.a);
        finite("point capsule, off", dot.into(), Vec3::ONE);
        let line = CapsuleShape { radius: 0.0, ..cap };
        finite("segment", line.into(), Vec3::new(0.0, 1.0, 0.0));
        // A heightfield of one node, and one of a single row.
        let node = Heightfield::from_fn(c, 1.0, 0, 0, |_, _| 0.5);
        let (phi, n, _) = finite("one node", node.clone().into(), Vec3::new(5.0, 1.0, -4.0));
        assert!((phi - (1.0 - (c.y + 0.5))).abs() <= 1e-6);
        assert_eq!(n, Vec3::Y);
        let row = Heightfield::from_fn(c, 1.0, 4, 0, |x, _| x);
        finite("one row", row.into(), Vec3::new(1.5, 0.0, 3.0));
    }

    #[test]
    fn shape_dispatches_to_its_variant() {
        let s = SphereShape {
            center: Vec3::ZERO,
            radius: 1.0,
            hollow: false,
        };
        let shape = Shape::from(s);
        let x = Vec3::new(0.5, 2.0, -1.0);
        assert_eq!(shape.signed_distance(x), s.signed_distance(x));
        assert_eq!(shape.normal(x), s.normal(x));
        assert_eq!(shape.project(x), s.project(x));
        assert_eq!(shape.aabb(), s.aabb());
        assert!(shape.is_exact());
        assert!(!Shape::from(heightfield()).is_exact());
    }
}
