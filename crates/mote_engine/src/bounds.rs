//! The world bound and usable particle state: the one definition every stage gates on.
//!
//! Mote's state is f32. Beyond about `1e6` m an f32 coordinate resolves no better than 6 cm,
//! and far beyond it values stop meaning anything (the spacing of f32 at `1e20` is `1e13` m),
//! so Mote bounds the world at [`MAX_COORDINATE`] on every axis:
//!
//! - **presets and settings**: every point (emitter positions, collider centres and
//!   offsets, field centres, anchors, structure corners) must lie within the bound, and every
//!   size (radii, half extents, cells) must be at most the bound; validation names the field
//!   ([`Validator::point`](crate::validate::Validator::point));
//! - **particles**: the lifecycle stage removes a particle whose state is not finite or whose
//!   mass is not > 0 ([`state_is_finite`]), counted in
//!   [`EffectStats::invalid`](crate::EffectStats::invalid). Every kernel takes any finite
//!   value (Perlin noise reduces its coordinates to its lattice period, the broad phase clamps
//!   its cell ranges), so a particle far outside the bound, or diverging, is stepped like any
//!   other and never crashes a stage;
//! - **coupled particles** (the nodes of a spring network, solved together): a node is usable
//!   ([`coupled_state_is_usable`]) when its state is finite, its position within the bound,
//!   and one step cannot carry it out of the world (`dt |v| + dt^2 |F| / m <= MAX_COORDINATE`,
//!   per axis). A node that is not is left out of its network's forces and solve (so it cannot
//!   drag its neighbours to infinity: one node under a 1e30 N force, or with a NaN velocity,
//!   is the only one lost) and removed by the lifecycle stage, counted as invalid;
//! - **collider entities** outside the bound are left out with the reason
//!   ([`WorldColliders::invalid`](crate::collide::WorldColliders::invalid)).
//!
//! A game with a larger world keeps its particles near the origin (a floating origin, as
//! large-world engines do) and moves the origin between steps.

use glam::Vec3;

/// Largest coordinate Mote accepts on any axis (m): `1e6`.
pub const MAX_COORDINATE: f32 = 1e6;

/// Whether `x` lies within the world bound on every axis (`false` for NaN and infinities).
#[must_use]
#[inline]
pub fn in_world(x: Vec3) -> bool {
    // Per lane: `max_element` would skip a NaN lane (f32::max ignores NaN).
    x.abs().cmple(Vec3::splat(MAX_COORDINATE)).all()
}

/// Whether a particle's state can be stepped at all: position, velocity and force finite,
/// mass finite and > 0.
#[must_use]
#[inline]
pub fn state_is_finite(x: Vec3, v: Vec3, f: Vec3, m: f32) -> bool {
    // `a * 0` is 0 (or -0) for finite `a` and NaN for an infinite or NaN one, and a sum of
    // zeros is zero: one vector test for all ten numbers (no lane can overflow, unlike a sum
    // of the values themselves).
    let zeros = x * 0.0 + v * 0.0 + f * 0.0 + Vec3::splat(m * 0.0);
    zeros.cmpeq(Vec3::ZERO).all() && m > 0.0
}

/// Whether a node of a coupled solve (a spring network) may take part in it at step `dt`
/// (s): its state finite, its position within the world bound, and the step's reach
/// `dt |v| + dt^2 |F| / m` (per axis) within the bound. See the [module docs](self).
#[must_use]
#[inline]
pub fn coupled_state_is_usable(x: Vec3, v: Vec3, f: Vec3, m: f32, dt: f32) -> bool {
    if !(state_is_finite(x, v, f, m) && in_world(x)) {
        return false;
    }
    let reach = v.abs() * dt + f.abs() * (dt * dt / m);
    reach.cmple(Vec3::splat(MAX_COORDINATE)).all()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The one-vector test agrees with the plain per-number one for every slot of the state
    /// and every kind of value, the largest finite ones included (their sum would overflow).
    #[test]
    fn state_is_finite_matches_plain_test() {
        let values = [
            0.0,
            -0.0,
            1.0,
            -3.5e-42,
            f32::MAX,
            -f32::MAX,
            f32::MIN_POSITIVE,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
        ];
        let plain = |s: &[f32; 10]| s.iter().all(|a| a.is_finite()) && s[9] > 0.0;
        for slot in 0..10 {
            for &a in &values {
                for &rest in &[1.0f32, f32::MAX, -f32::MAX] {
                    let mut s = [rest; 10];
                    s[slot] = a;
                    let got = state_is_finite(
                        Vec3::new(s[0], s[1], s[2]),
                        Vec3::new(s[3], s[4], s[5]),
                        Vec3::new(s[6], s[7], s[8]),
                        s[9],
                    );
                    assert_eq!(got, plain(&s), "slot {slot}, value {a}, others {rest}");
                }
            }
        }
    }

    #[test]
    fn bound_and_reach() {
        let dt = 1.0 / 60.0;
        for bad in [f32::NAN, f32::INFINITY, 2e6] {
            for axis in 0..3 {
                let mut x = Vec3::ZERO;
                x[axis] = bad;
                assert!(!in_world(x), "{x}");
            }
        }
        assert!(coupled_state_is_usable(
            Vec3::ZERO,
            Vec3::X,
            Vec3::Y,
            1.0,
            dt
        ));
        assert!(coupled_state_is_usable(
            Vec3::splat(MAX_COORDINATE),
            Vec3::ZERO,
            Vec3::ZERO,
            1.0,
            dt
        ));
        assert!(!coupled_state_is_usable(
            Vec3::new(2e6, 0.0, 0.0),
            Vec3::ZERO,
            Vec3::ZERO,
            1.0,
            dt
        ));
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            let b = Vec3::new(0.0, bad, 0.0);
            assert!(!coupled_state_is_usable(b, Vec3::ZERO, Vec3::ZERO, 1.0, dt));
            assert!(!coupled_state_is_usable(Vec3::ZERO, b, Vec3::ZERO, 1.0, dt));
            assert!(!coupled_state_is_usable(Vec3::ZERO, Vec3::ZERO, b, 1.0, dt));
            assert!(!coupled_state_is_usable(
                Vec3::ZERO,
                Vec3::ZERO,
                Vec3::ZERO,
                bad,
                dt
            ));
        }
        for m in [0.0, -1.0] {
            assert!(!coupled_state_is_usable(
                Vec3::ZERO,
                Vec3::ZERO,
                Vec3::ZERO,
                m,
                dt
            ));
        }
        // 1e30 N on 10 g would move the particle 2.8e28 m in one step at 60 Hz.
        assert!(!coupled_state_is_usable(
            Vec3::ZERO,
            Vec3::ZERO,
            Vec3::splat(1e30),
            0.01,
            dt
        ));
        // The largest force that keeps the reach in bound: m MAX / dt^2.
        let f = 0.01 * MAX_COORDINATE / (dt * dt) * 0.99;
        assert!(coupled_state_is_usable(
            Vec3::ZERO,
            Vec3::ZERO,
            Vec3::splat(f),
            0.01,
            dt
        ));
    }
}
