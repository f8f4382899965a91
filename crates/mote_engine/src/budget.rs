//! The budget of a simulation: how much one [`Simulation`](crate::Simulation) may hold and do,
//! so that no preset, burst or gameplay request can exhaust the machine.
//!
//! | limit | default | checked where | over it |
//! |---|---|---|---|
//! | [`Budget::max_particles`] | 10,000,000 | validation (an effect's `capacity`); emit stage (all effects together) | a validation error naming `capacity`; at run time the spawn is refused, counted in [`EffectStats::refused_budget`](crate::EffectStats::refused_budget) |
//! | [`Budget::max_spawn_per_step`] | 4,000,000 | validation (an emitter's `rate dt`, the bursts due in one step); emit stage (all emitters together) | a validation error naming the emitter's field; at run time refused and counted as above |
//! | [`Budget::max_bytes`] | 4 GiB | validation: the estimate [`Budget::estimated_bytes`] at the effect's capacity | a validation error naming `capacity` with both numbers |
//! | [`Budget::max_direct_pairs`] | 50,000,000 | validation: `n (n - 1) / 2` pairs of direct mutual gravity at the effect's capacity | a validation error naming the force; use `BarnesHut` or `Auto` |
//!
//! A game that needs more raises the limits: `sim.set_budget(Budget { max_particles: 20_000_000,
//! ..Budget::default() })` (or insert the [`Budget`] resource on a Bevy app's world) before it
//! spawns its effects. [`EffectSettings::validate`](crate::EffectSettings::validate) checks a
//! preset against the default budget; [`spawn_effect`](crate::spawn_effect) and
//! [`reload_effect`](crate::reload_effect) against the world's.
//!
//! **Memory estimate.** A particle's components take [`PARTICLE_COMPONENT_BYTES`]; bevy's
//! tables grow by doubling, so a full table holds up to twice its rows, and each entity has
//! about 32 B of bookkeeping (its location and id). The estimate per particle is
//! `2 PARTICLE_COMPONENT_BYTES + 32` ([`PARTICLE_BYTES_ESTIMATE`]), and twice
//! [`SOLVE_STATE_BYTES`] more for the particles of an effect whose method needs the solve
//! state ([`particle_bytes_estimate`]); a burst holds its spawned particles once more while
//! they are being inserted.

use bevy_ecs::prelude::*;

/// Bytes of the components every particle carries ([`ParticleBundle`](crate::ParticleBundle)).
pub const PARTICLE_COMPONENT_BYTES: u64 =
    std::mem::size_of::<crate::components::ParticleBundle>() as u64;

/// Estimated resident bytes per particle at capacity: `2 PARTICLE_COMPONENT_BYTES + 32` (see
/// the [module docs](self)).
pub const PARTICLE_BYTES_ESTIMATE: u64 = 2 * PARTICLE_COMPONENT_BYTES + 32;

/// Bytes of the integrate stage's solve state ([`SolveScratch`](crate::components::SolveScratch)
/// and [`LastStep`](crate::components::LastStep)), carried only by the particles of effects
/// whose method needs it ([`crate::integrate::needs_solve_state`]).
pub const SOLVE_STATE_BYTES: u64 = (std::mem::size_of::<crate::components::SolveScratch>()
    + std::mem::size_of::<crate::components::LastStep>()) as u64;

/// [`PARTICLE_BYTES_ESTIMATE`], plus twice [`SOLVE_STATE_BYTES`] for a particle that carries
/// the solve state.
#[must_use]
pub const fn particle_bytes_estimate(solve_state: bool) -> u64 {
    if solve_state {
        PARTICLE_BYTES_ESTIMATE + 2 * SOLVE_STATE_BYTES
    } else {
        PARTICLE_BYTES_ESTIMATE
    }
}

/// Limits of one simulation (a resource). See the [module docs](self) for what each limit
/// guards and what happens over it.
#[derive(Resource, Clone, Copy, Debug, PartialEq, Eq)]
pub struct Budget {
    /// Most particles alive in the simulation, all effects together (and the largest capacity
    /// an effect may have). Default 10,000,000.
    pub max_particles: u32,
    /// Most particles spawned in one step, all emitters together. Default 4,000,000.
    pub max_spawn_per_step: u32,
    /// Most bytes the particles of one effect may take at its capacity, by
    /// [`Budget::estimated_bytes`]. Default 4 GiB.
    pub max_bytes: u64,
    /// Most particle pairs one force pass of direct mutual gravity may visit,
    /// `n (n - 1) / 2` at the effect's capacity. Default 50,000,000 (about 10,000 particles).
    pub max_direct_pairs: u64,
}

impl Default for Budget {
    fn default() -> Self {
        Self {
            max_particles: 10_000_000,
            max_spawn_per_step: 4_000_000,
            max_bytes: 4 << 30,
            max_direct_pairs: 50_000_000,
        }
    }
}

impl Budget {
    /// Estimated resident bytes of `particles` particles ([`particle_bytes_estimate`] each).
    #[must_use]
    pub fn estimated_bytes(particles: u64, solve_state: bool) -> u64 {
        particles.saturating_mul(particle_bytes_estimate(solve_state))
    }

    /// Pairs visited by one pass of direct mutual gravity over `n` particles: `n (n - 1) / 2`.
    #[must_use]
    pub fn direct_pairs(n: u64) -> u64 {
        n.saturating_mul(n.saturating_sub(1)) / 2
    }
}

/// `bytes` in human units (B, KiB, MiB, GiB), for messages.
#[must_use]
pub fn human_bytes(bytes: u64) -> String {
    const UNITS: [&str; 4] = ["B", "KiB", "MiB", "GiB"];
    let mut value = bytes as f64;
    let mut unit = 0;
    while value >= 1024.0 && unit + 1 < UNITS.len() {
        value /= 1024.0;
        unit += 1;
    }
    if unit == 0 {
        format!("{bytes} B")
    } else {
        format!("{value:.1} {}", UNITS[unit])
    }
}
