//! Preset settings of the colliders other than the plane (sphere, solid or hollow; oriented
//! box; capsule; heightfield terrain), each compiled to a [`Shape`]. The geometry (signed
//! distance, normal, closest surface point) is in [`super::shapes`].

use glam::{Quat, Vec3};
use noise::{Fbm, MultiFractal, NoiseFn};
use serde::{Deserialize, Serialize};

use super::Material;
use super::shapes::{BoxShape, CapsuleShape, Heightfield, Shape, SphereShape};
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
        v.point("center", self.center);
        v.size("radius", self.radius.into());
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
        v.point("center", self.center);
        v.field("half_extents", |v| {
            v.size("x", self.half_extents.x.into());
            v.size("y", self.half_extents.y.into());
            v.size("z", self.half_extents.z.into());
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
        v.point("a", self.a);
        v.point("b", self.b);
        v.size("radius", self.radius.into());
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

/// A heightfield terrain collider: a grid of `(nx + 1) (nz + 1)` node heights over the
/// rectangle from `origin` to `origin + (nx cell, 0, nz cell)`, bilinear between nodes; the
/// solid is everything below the surface (beyond the footprint the edge heights continue).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeightfieldSettings {
    /// Grid corner at minimum x and z (m); its `y` is added to every height.
    pub origin: Vec3,
    /// Node spacing in x and z (m), > 0.
    pub cell: f32,
    /// Cells along x, in [1, 4096].
    pub nx: u32,
    /// Cells along z, in [1, 4096].
    pub nz: u32,
    /// Where the node heights come from.
    pub heights: Heights,
    /// Surface material.
    #[serde(default)]
    pub material: Material,
}

/// The node heights of a [`HeightfieldSettings`] (m, above `origin.y`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Heights {
    /// Given values, `(nx + 1) (nz + 1)` of them, row-major with x fastest.
    Values(Vec<f32>),
    /// Fractal Perlin noise (the `noise` crate's 2D fBm) at each node's world `(x, z)`:
    /// `h = amplitude fbm(frequency x, frequency z)`, with fBm in about [-1, 1].
    Perlin {
        /// Peak height (m), >= 0.
        amplitude: f32,
        /// Spatial frequency (1/m), > 0.
        frequency: f32,
        /// Octaves, in [1, 8]. Default 4.
        #[serde(default = "default_octaves")]
        octaves: u32,
        /// Noise seed. Default 0.
        #[serde(default)]
        seed: u32,
    },
}

fn default_octaves() -> u32 {
    4
}

/// Most cells of a heightfield along one axis.
pub const MAX_HEIGHTFIELD_CELLS: u32 = 4096;

impl HeightfieldSettings {
    /// Checks the grid, the heights and the material.
    pub fn validate(&self, v: &mut Validator) {
        v.point("origin", self.origin);
        v.size("cell", self.cell.into());
        let max = f64::from(MAX_HEIGHTFIELD_CELLS);
        v.in_range("nx", self.nx.into(), 1.0, max);
        v.in_range("nz", self.nz.into(), 1.0, max);
        if v.is_clean() {
            let far = self.origin + self.cell * Vec3::new(self.nx as f32, 0.0, self.nz as f32);
            if !crate::bounds::in_world(far) {
                v.fail(
                    "cell",
                    format!(
                        "the heightfield reaches {far} (origin + cell (nx, 0, nz)), beyond the \
                         world bound of {:e} m",
                        crate::bounds::MAX_COORDINATE
                    ),
                );
            }
        }
        match &self.heights {
            Heights::Values(values) => {
                // In u128: (nx + 1)(nz + 1) overflows 64 bits at nx = nz = u32::MAX.
                let want = (u128::from(self.nx) + 1) * (u128::from(self.nz) + 1);
                if values.len() as u128 != want {
                    v.fail(
                        "heights",
                        format!(
                            "a {}x{} heightfield needs (nx + 1)(nz + 1) = {want} heights (got {})",
                            self.nx,
                            self.nz,
                            values.len()
                        ),
                    );
                }
                v.field("heights", |v| {
                    for (i, h) in values.iter().enumerate() {
                        v.finite(&i.to_string(), (*h).into());
                    }
                });
            }
            Heights::Perlin {
                amplitude,
                frequency,
                octaves,
                ..
            } => v.field("heights", |v| {
                v.field("Perlin", |v| {
                    v.non_negative("amplitude", (*amplitude).into());
                    v.positive("frequency", (*frequency).into());
                    v.in_range("octaves", (*octaves).into(), 1.0, 8.0);
                });
            }),
        }
        v.field("material", |v| self.material.validate(v));
    }

    /// The shape, with the heights sampled (for [`Heights::Perlin`]).
    #[must_use]
    pub fn shape(&self) -> Shape {
        let (nx, nz) = (self.nx as usize, self.nz as usize);
        let field = match &self.heights {
            Heights::Values(values) => Heightfield {
                origin: self.origin,
                cell: self.cell,
                nx,
                nz,
                heights: values.clone(),
            },
            Heights::Perlin {
                amplitude,
                frequency,
                octaves,
                seed,
            } => {
                let fbm = Fbm::<crate::lattice::LatticePerlin>::new(*seed)
                    .set_octaves(*octaves as usize)
                    .set_frequency(f64::from(*frequency));
                let amplitude = f64::from(*amplitude);
                Heightfield::from_fn(self.origin, self.cell, nx, nz, |x, z| {
                    (amplitude * fbm.get([f64::from(x), f64::from(z)])) as f32
                })
            }
        };
        Shape::Heightfield(field)
    }
}
