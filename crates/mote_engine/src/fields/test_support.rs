//! Helpers shared by the field modules' unit tests.

use glam::Vec3;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg32;

/// The tests' generator for `seed`.
pub fn rng(seed: u64) -> Pcg32 {
    Pcg32::seed_from_u64(seed)
}

/// A point uniform in the cube `[-half, half)^3` (m or lattice units, as the caller uses it).
pub fn random_point(r: &mut Pcg32, half: f32) -> Vec3 {
    Vec3::new(
        r.random_range(-half..half),
        r.random_range(-half..half),
        r.random_range(-half..half),
    )
}
