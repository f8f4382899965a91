//! A set of colliders ready for the per-particle loop, with its broad phase: a uniform grid
//! over the bounded colliders' boxes, so a particle tests the colliders near its step, not all
//! of them.
//!
//! The grid (built when a set has at least [`GRID_MIN_COLLIDERS`] bounded colliders): cubic
//! cells of side `c`, the larger of the median collider extent and `extent / 128` (doubled
//! while there are more than 64 cells per collider); each collider is listed in every cell
//! its box overlaps (its box swept back over the step when it moves). A query with the box of a particle's step visits the cells that box overlaps (when
//! they are more than [`MAX_QUERY_CELLS`], every collider instead), so its cost is the number
//! of colliders listed near the step. Unbounded colliders (planes, heightfields) and colliders
//! too large for the grid (more than [`MAX_COLLIDER_CELLS`] cells) are tested by every query.

use bevy_ecs::entity::Entity;
use glam::Vec3;

use super::Material;
use super::shapes::Shape;

/// Fewest bounded colliders for which a set builds a grid (below it, a query lists them all).
pub const GRID_MIN_COLLIDERS: usize = 8;
/// Most cells a query visits before it lists every collider instead.
pub const MAX_QUERY_CELLS: usize = 64;
/// Most cells one collider is listed in; a larger collider is tested by every query.
pub const MAX_COLLIDER_CELLS: usize = 512;
/// Most cells along one axis of the grid.
const MAX_AXIS_CELLS: f32 = 128.0;

/// Which collider something hit.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ColliderId {
    /// The effect's own collider: its index in the effect's `colliders`.
    Effect(u32),
    /// A collider entity ([`Collider`](super::Collider)).
    Entity(Entity),
}

/// One collider of a set: shape, material and velocity.
#[derive(Clone, Debug, PartialEq)]
pub struct CompiledCollider {
    /// Geometry, at its pose at the end of the current step.
    pub shape: Shape,
    /// Surface material.
    pub material: Material,
    /// Velocity over the current step (m/s); zero for a static collider. Its pose at time
    /// `t` inside a step ending at `T` is the shape moved by `-velocity (T - t)`.
    pub velocity: Vec3,
    /// Who it is (for events).
    pub id: ColliderId,
}

impl CompiledCollider {
    /// A collider of `shape` and `material` moving at `velocity`.
    #[must_use]
    pub fn new(shape: Shape, material: Material, velocity: Vec3, id: ColliderId) -> Self {
        Self {
            shape,
            material,
            velocity,
            id,
        }
    }

    /// The box the collider covers over a step of `dt` (s) ending at its pose.
    fn swept_aabb(&self, dt: f32) -> (Vec3, Vec3) {
        let (lo, hi) = self.shape.aabb();
        let back = -self.velocity * dt;
        (lo.min(lo + back), hi.max(hi + back))
    }
}

/// A uniform grid of collider indices (compressed rows: `items[starts[c]..starts[c + 1]]` are
/// the colliders listed in cell `c`).
#[derive(Clone, Debug, Default, PartialEq)]
struct Grid {
    origin: Vec3,
    inv_cell: f32,
    dims: [usize; 3],
    starts: Vec<u32>,
    items: Vec<u32>,
}

impl Grid {
    /// Cell range `[lo, hi]` (inclusive) overlapped by the box, clamped to the grid; `None`
    /// when the box misses the grid.
    fn range(&self, lo: Vec3, hi: Vec3) -> Option<([usize; 3], [usize; 3])> {
        let a = ((lo - self.origin) * self.inv_cell).floor();
        let b = ((hi - self.origin) * self.inv_cell).floor();
        let mut out = ([0; 3], [0; 3]);
        for k in 0..3 {
            let n = self.dims[k] as f32;
            // NaN compares false: a NaN box misses.
            if !(b[k] >= 0.0 && a[k] < n) {
                return None;
            }
            out.0[k] = a[k].max(0.0) as usize;
            out.1[k] = (b[k].min(n - 1.0)) as usize;
        }
        Some(out)
    }

    fn cell(&self, i: usize, j: usize, k: usize) -> usize {
        (k * self.dims[1] + j) * self.dims[0] + i
    }

    /// Builds the grid over `boxes` (collider index, box); returns it and the colliders too
    /// large to list.
    fn build(boxes: &[(u32, Vec3, Vec3)]) -> (Self, Vec<u32>) {
        let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        let mut sizes: Vec<f32> = Vec::with_capacity(boxes.len());
        for &(_, a, b) in boxes {
            lo = lo.min(a);
            hi = hi.max(b);
            sizes.push((b - a).max_element());
        }
        sizes.sort_unstable_by(f32::total_cmp);
        let median = sizes[sizes.len() / 2];
        let extent = (hi - lo).max_element().max(f32::MIN_POSITIVE);
        let mut cell = median.max(extent / MAX_AXIS_CELLS).max(1e-6);
        // At most 64 cells per collider (and 4096 in all for small sets): coarser cells for
        // sparse sets rather than a mostly empty grid.
        let most = (64 * boxes.len()).max(4096) as f32;
        while (((hi - lo) / cell).floor() + Vec3::ONE).element_product() > most {
            cell *= 2.0;
        }
        let inv_cell = 1.0 / cell;
        let dims = ((hi - lo) * inv_cell).floor() + Vec3::ONE;
        let dims = [dims.x as usize, dims.y as usize, dims.z as usize];
        let mut grid = Grid {
            origin: lo,
            inv_cell,
            dims,
            starts: vec![0; dims[0] * dims[1] * dims[2] + 1],
            items: Vec::new(),
        };
        let mut large = Vec::new();
        let mut listed = Vec::new();
        for &(index, a, b) in boxes {
            // A box the grid cannot place (its extent overflowed f32) is tested by every
            // query: a collider is never dropped by its broad phase.
            let Some((r0, r1)) = grid.range(a, b) else {
                large.push(index);
                continue;
            };
            let cells = (0..3).map(|k| r1[k] - r0[k] + 1).product::<usize>();
            if cells > MAX_COLLIDER_CELLS {
                large.push(index);
                continue;
            }
            for k in r0[2]..=r1[2] {
                for j in r0[1]..=r1[1] {
                    for i in r0[0]..=r1[0] {
                        let c = grid.cell(i, j, k);
                        grid.starts[c + 1] += 1;
                        listed.push((c, index));
                    }
                }
            }
        }
        for c in 1..grid.starts.len() {
            grid.starts[c] += grid.starts[c - 1];
        }
        grid.items = vec![0; listed.len()];
        let mut fill = grid.starts.clone();
        for (c, index) in listed {
            grid.items[fill[c] as usize] = index;
            fill[c] += 1;
        }
        (grid, large)
    }
}

/// Colliders ready for the collide stage, with their broad phase.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ColliderSet {
    colliders: Vec<CompiledCollider>,
    /// Tested by every query: unbounded shapes, and colliders too large for the grid.
    always: Vec<u32>,
    /// Bounded colliders (listed in the grid when there is one).
    bounded: Vec<u32>,
    /// Every index, in order: the candidates when there is no grid.
    all: Vec<u32>,
    grid: Option<Grid>,
}

impl ColliderSet {
    /// A set of `colliders` whose moving members sweep their velocity over steps of up to `dt`
    /// (s).
    #[must_use]
    pub fn new(colliders: Vec<CompiledCollider>, dt: f32) -> Self {
        let mut always = Vec::new();
        let mut boxes = Vec::new();
        for (i, c) in colliders.iter().enumerate() {
            let (lo, hi) = c.swept_aabb(dt);
            if lo.is_finite() && hi.is_finite() {
                boxes.push((i as u32, lo, hi));
            } else {
                always.push(i as u32);
            }
        }
        let bounded: Vec<u32> = boxes.iter().map(|b| b.0).collect();
        let grid = (boxes.len() >= GRID_MIN_COLLIDERS).then(|| {
            let (grid, large) = Grid::build(&boxes);
            always.extend(large);
            grid
        });
        Self {
            all: (0..colliders.len() as u32).collect(),
            colliders,
            always,
            bounded,
            grid,
        }
    }

    /// A set of `colliders` without a grid: every query lists every collider. For
    /// comparisons (benchmarks, tests of the broad phase); [`ColliderSet::new`] is never
    /// slower.
    #[must_use]
    pub fn without_grid(colliders: Vec<CompiledCollider>) -> Self {
        let mut set = Self::new(Vec::new(), 0.0);
        for (i, c) in colliders.iter().enumerate() {
            let (lo, hi) = c.shape.aabb();
            if lo.is_finite() && hi.is_finite() {
                set.bounded.push(i as u32);
            } else {
                set.always.push(i as u32);
            }
        }
        set.all = (0..colliders.len() as u32).collect();
        set.colliders = colliders;
        set
    }

    /// Every collider's index, in order.
    #[must_use]
    #[inline]
    pub fn all(&self) -> &[u32] {
        &self.all
    }

    /// The colliders, in order.
    #[must_use]
    pub fn colliders(&self) -> &[CompiledCollider] {
        &self.colliders
    }

    /// Whether there is nothing to collide with.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.colliders.is_empty()
    }

    /// Number of colliders.
    #[must_use]
    pub fn len(&self) -> usize {
        self.colliders.len()
    }

    /// Whether the set has a grid (at least [`GRID_MIN_COLLIDERS`] bounded colliders).
    #[must_use]
    pub fn has_grid(&self) -> bool {
        self.grid.is_some()
    }

    /// The planes of the set (for the repulsion forces).
    pub fn planes(&self) -> impl Iterator<Item = &super::shapes::PlaneShape> {
        self.colliders.iter().filter_map(|c| match &c.shape {
            Shape::Plane(p) => Some(p),
            _ => None,
        })
    }

    /// The indices, in increasing order and once each, of the colliders that may touch the
    /// box `[lo, hi]` (m): every unbounded one, and the bounded ones listed in the grid cells
    /// the box overlaps (all of them when the box covers more than [`MAX_QUERY_CELLS`]
    /// cells). Without a grid, every collider (no copy); with one, the list is built in
    /// `scratch`.
    pub fn candidates<'a>(&'a self, lo: Vec3, hi: Vec3, scratch: &'a mut Vec<u32>) -> &'a [u32] {
        let Some(grid) = &self.grid else {
            return &self.all;
        };
        let out = scratch;
        out.clear();
        out.extend_from_slice(&self.always);
        let Some((r0, r1)) = grid.range(lo, hi) else {
            return out;
        };
        let cells = (0..3).map(|k| r1[k] - r0[k] + 1).product::<usize>();
        if cells > MAX_QUERY_CELLS {
            out.extend_from_slice(&self.bounded);
        } else {
            for k in r0[2]..=r1[2] {
                for j in r0[1]..=r1[1] {
                    for i in r0[0]..=r1[0] {
                        let c = grid.cell(i, j, k);
                        let (a, b) = (grid.starts[c] as usize, grid.starts[c + 1] as usize);
                        out.extend_from_slice(&grid.items[a..b]);
                    }
                }
            }
        }
        if out.len() > 1 {
            out.sort_unstable();
            out.dedup();
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::collide::shapes::{PlaneShape, SphereShape};

    fn ball(i: u32, c: Vec3) -> CompiledCollider {
        CompiledCollider::new(
            Shape::Sphere(SphereShape {
                center: c,
                radius: 0.4,
                hollow: false,
            }),
            Material::default(),
            Vec3::ZERO,
            ColliderId::Effect(i),
        )
    }

    /// The grid lists exactly what a brute-force box test finds (and never misses a collider
    /// whose box overlaps the query), over a 20 x 20 x 5 lattice of balls and random boxes.
    #[test]
    fn grid_query_finds_every_overlapping_collider() {
        let mut cs = vec![CompiledCollider::new(
            Shape::Plane(PlaneShape {
                normal: Vec3::Y,
                offset: 0.0,
            }),
            Material::default(),
            Vec3::ZERO,
            ColliderId::Effect(0),
        )];
        for i in 0..2000u32 {
            let p = Vec3::new(
                (i % 20) as f32,
                ((i / 400) % 5) as f32,
                ((i / 20) % 20) as f32,
            );
            cs.push(ball(i + 1, p));
        }
        let set = ColliderSet::new(cs.clone(), 1.0 / 60.0);
        assert!(set.has_grid());
        let mut out = Vec::new();
        let mut state = 12345u32;
        let mut rnd = || {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (state >> 8) as f32 / (1u32 << 24) as f32
        };
        for _ in 0..500 {
            let c = Vec3::new(rnd() * 24.0 - 2.0, rnd() * 7.0 - 1.0, rnd() * 24.0 - 2.0);
            let h = Vec3::splat(rnd() * 0.8);
            let out = set.candidates(c - h, c + h, &mut out).to_vec();
            assert!(out.contains(&0), "the plane is always a candidate");
            for (i, col) in cs.iter().enumerate().skip(1) {
                let (lo, hi) = col.shape.aabb();
                let overlaps = (lo.cmple(c + h) & hi.cmpge(c - h)).all();
                if overlaps {
                    assert!(out.contains(&(i as u32)), "missed collider {i} near {c}");
                }
            }
            // Near: a listed collider's box overlaps a cell the query box overlaps, so it lies
            // within one cell (the median collider size, 0.8) of the query box.
            let grown = h + Vec3::splat(0.8 + 1e-3);
            for &i in out.iter().skip(1) {
                let (lo, hi) = cs[i as usize].shape.aabb();
                let near = (lo.cmple(c + grown) & hi.cmpge(c - grown)).all();
                assert!(near, "collider {i} listed for a query at {c} +- {h}");
            }
            assert!(out.windows(2).all(|w| w[0] < w[1]), "sorted and unique");
        }
    }

    /// Fewer than `GRID_MIN_COLLIDERS` bounded colliders: no grid, every collider listed.
    #[test]
    fn small_sets_list_everything() {
        let set = ColliderSet::new((0..3).map(|i| ball(i, Vec3::X * i as f32)).collect(), 0.1);
        assert!(!set.has_grid());
        let mut out = Vec::new();
        let out = set.candidates(Vec3::splat(100.0), Vec3::splat(101.0), &mut out);
        assert_eq!(out, &[0, 1, 2]);
    }
}
