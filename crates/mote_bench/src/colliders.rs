//! The many-colliders benchmark: particles falling through a lattice of 1000 sphere pegs
//! (collider entities) onto the ground, with the broad phase's uniform grid and without it, by
//! interference and by continuous detection.
//!
//! The pegs: 10 x 10 x 10 spheres of radius 0.1 m, 0.4 m apart, filling the drag scene's
//! 4 m x 3 m x 4 m box of particles (which start uniform in it, up to 3 m/s per axis), plus the
//! ground plane; gravity and drag, symplectic Euler. Whole steps are timed (after 2 warm-up
//! steps), beside the same scene without pegs, so `collide = step - no pegs` is the collide
//! stage's share.

use std::time::Instant;

use glam::Vec3;
use mote_engine::collide::shapes::SphereShape;
use mote_engine::collide::{ColliderSet, WorldColliders};
use mote_engine::{
    Collider, CollisionSettings, Detection, Integrator, Material, MoteSystems, ParticleBundle,
    ParticleId, Simulation, StepConfig,
};
use serde::Serialize;

use crate::{BENCH_LIFETIME, initial_particles};

/// Pegs per axis of the lattice.
pub const PEGS_PER_AXIS: usize = 10;
/// Peg radius (m).
pub const PEG_RADIUS: f32 = 0.1;
/// Distance between neighbouring pegs (m).
pub const PEG_SPACING: f32 = 0.4;

/// The peg centres: `(-1.8 + 0.4 i, 0.2 + 0.3 j, -1.8 + 0.4 k)` for `i, j, k` in `0..10` (the
/// lattice is 0.3 m apart vertically to fill the 3 m height).
#[must_use]
pub fn peg_centers() -> Vec<Vec3> {
    let mut out = Vec::with_capacity(PEGS_PER_AXIS.pow(3));
    for k in 0..PEGS_PER_AXIS {
        for j in 0..PEGS_PER_AXIS {
            for i in 0..PEGS_PER_AXIS {
                out.push(Vec3::new(
                    -1.8 + PEG_SPACING * i as f32,
                    0.2 + 0.3 * j as f32,
                    -1.8 + PEG_SPACING * k as f32,
                ));
            }
        }
    }
    out
}

/// How the benchmark collides.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PegMode {
    /// No pegs: the scene's cost without them.
    NoPegs,
    /// The pegs with the grid, interference detection.
    Grid,
    /// The pegs with the grid, continuous detection.
    GridContinuous,
    /// The pegs without a grid (every particle tests every peg), interference detection.
    BruteForce,
}

impl PegMode {
    /// Every mode, in report order.
    pub const ALL: [PegMode; 4] = [
        PegMode::NoPegs,
        PegMode::Grid,
        PegMode::GridContinuous,
        PegMode::BruteForce,
    ];

    /// Name in reports.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            PegMode::NoPegs => "no_pegs",
            PegMode::Grid => "grid",
            PegMode::GridContinuous => "grid_continuous",
            PegMode::BruteForce => "brute_force",
        }
    }
}

/// The scene with `n` particles; one step has run, so the collider entities are compiled.
#[must_use]
pub fn peg_simulation(mode: PegMode, n: usize, parallel: bool) -> Simulation {
    let mut settings = crate::Scenario::Drag(Integrator::SymplecticEuler).settings(n);
    settings.colliders = mote_preset::fountain().colliders;
    settings.collision = CollisionSettings {
        detection: if mode == PegMode::GridContinuous {
            Detection::Continuous
        } else {
            Detection::Interference
        },
        ..CollisionSettings::default()
    };
    let mut sim = Simulation::new(StepConfig {
        dt: settings.dt,
        max_steps_per_frame: 8,
    })
    .expect("the fountain's dt is valid");
    let (_, effect) = sim.spawn_effect(settings).expect("valid bench scene");
    sim.set_parallel(parallel);
    sim.run_stage(MoteSystems::Emit);
    if mode != PegMode::NoPegs {
        let material = Material {
            restitution: 0.4,
            friction: 0.2,
            ..Material::default()
        };
        let pegs: Vec<Collider> = peg_centers()
            .into_iter()
            .map(|center| {
                Collider::new(
                    SphereShape {
                        center,
                        radius: PEG_RADIUS,
                        hollow: false,
                    },
                    material,
                )
            })
            .collect();
        sim.world_mut().spawn_batch(pegs);
    }
    let bundles: Vec<_> = initial_particles(n, 1)
        .into_iter()
        .enumerate()
        .map(|(i, (x, v, m))| {
            ParticleBundle::new(ParticleId(i as u64), effect, x, v, m, BENCH_LIFETIME)
        })
        .collect();
    sim.world_mut().spawn_batch(bundles);
    sim.step();
    if mode == PegMode::BruteForce {
        let mut world = sim.world_mut().resource_mut::<WorldColliders>();
        let list = world.set.colliders().to_vec();
        world.set = ColliderSet::without_grid(list);
    }
    sim
}

/// One many-colliders benchmark result.
#[derive(Clone, Debug, Serialize)]
pub struct PegRecord {
    /// [`PegMode::name`].
    pub mode: String,
    /// Collider entities (0 or 1000).
    pub colliders: usize,
    /// Particles.
    pub particles: usize,
    /// Threads.
    pub threads: usize,
    /// Whole step (ms).
    pub ms_per_step: f64,
    /// Whole step (ns per particle).
    pub ns_per_particle: f64,
}

/// Times `steps` steps of the scene (after 2 warm-ups).
#[must_use]
pub fn measure_pegs(mode: PegMode, n: usize, parallel: bool, steps: usize) -> PegRecord {
    let pool = mote_engine::parallel::init_compute_pool();
    let steps = steps.max(1);
    let mut sim = peg_simulation(mode, n, parallel);
    for _ in 0..2 {
        sim.step();
    }
    let start = Instant::now();
    for _ in 0..steps {
        sim.step();
    }
    let s = start.elapsed().as_secs_f64() / steps as f64;
    PegRecord {
        mode: mode.name().into(),
        colliders: sim.world().resource::<WorldColliders>().set.len(),
        particles: n,
        threads: if parallel { pool } else { 1 },
        ms_per_step: s * 1e3,
        ns_per_particle: s * 1e9 / n as f64,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The grid and the brute-force scan find the same collisions: after 10 steps every
    /// particle is bit-identical (the grid lists candidates in index order, as the scan does).
    #[test]
    fn grid_and_brute_force_agree() {
        let mut a = peg_simulation(PegMode::Grid, 3000, false);
        let mut b = peg_simulation(PegMode::BruteForce, 3000, false);
        assert!(a.world().resource::<WorldColliders>().set.has_grid());
        assert!(!b.world().resource::<WorldColliders>().set.has_grid());
        for _ in 0..10 {
            a.step();
            b.step();
        }
        let state = |sim: &mut Simulation| {
            let mut q = sim
                .world_mut()
                .query::<(&ParticleId, &mote_engine::Position)>();
            let mut v: Vec<(u64, Vec3)> = q.iter(sim.world()).map(|(i, x)| (i.0, x.0)).collect();
            v.sort_by_key(|p| p.0);
            v
        };
        let (sa, sb) = (state(&mut a), state(&mut b));
        assert_eq!(sa.len(), 3000);
        assert_eq!(sa, sb);
    }
}
