//! The floors do the scenes' physics: every floor agrees with Mote's own simulation of its
//! scene, particle by particle, and the staged and fused floors agree with each other bit for
//! bit, on one thread and on several.
//!
//! Tolerance of the cross-check with Mote: the floors follow the engine's arithmetic operation
//! by operation (same sums in the same order, no fused multiply-adds, the same closed forms,
//! the same noise functions), so in practice they agree to the bit. The test still allows a
//! reassociation of the engine's sums: each step rounds each coordinate a handful of times
//! (force sum, `a = F / m`, the velocity and position updates), each rounding at most half an
//! ulp; evaluated in another order the results may differ by a few ulps per step, which over
//! 30 steps (the forces here are contractive: drag, no springs) stays below `30 * 4 = 120`
//! ulps of the quantity's scale. [`TOLERANCE`] is 2^-16 of `max(1, |value|)` (1.5e-5 m at
//! 1 m, 128 ulps of a value in [1, 2)).

use mote_bench::floors::{Floor, FloorKind, FloorParticle};
use mote_bench::{Scenario, build_simulation, steady};
use mote_engine::Vec3;
use mote_engine::snapshot::{ParticleRecord, particles_by_id};

/// Particles per test: above 2 x 4096, so the parallel runs really split.
const N: usize = 10_003;
/// Steps per test.
const STEPS: usize = 30;
/// Relative tolerance of the cross-check with Mote (see the module docs).
const TOLERANCE: f32 = 1.0 / 65_536.0;

fn mote(scenario: Scenario, n: usize, steps: usize) -> Vec<ParticleRecord> {
    mote_engine::parallel::init_compute_pool();
    let mut sim = build_simulation(scenario, n, false);
    for _ in 0..steps {
        sim.step();
    }
    particles_by_id(sim.world_mut())
}

fn floor(scenario: Scenario, n: usize, kind: FloorKind, parallel: bool, steps: usize) -> Floor {
    mote_engine::parallel::init_compute_pool();
    let mut f = Floor::new(scenario, n, kind);
    for _ in 0..steps {
        f.step(parallel);
    }
    f
}

fn close(a: Vec3, b: Vec3) -> bool {
    (a - b)
        .abs()
        .cmple(TOLERANCE * a.abs().max(b.abs()).max(Vec3::ONE))
        .all()
}

/// Largest difference, relative to `max(1, |value|)`, over every coordinate.
fn rel(a: Vec3, b: Vec3) -> f32 {
    ((a - b).abs() / a.abs().max(b.abs()).max(Vec3::ONE)).max_element()
}

/// Compares a floor's particles with Mote's (both by id); returns the largest relative
/// difference.
fn compare(name: &str, mote: &[ParticleRecord], floor: &[FloorParticle]) -> f32 {
    assert_eq!(mote.len(), floor.len(), "{name}: particle counts");
    let mut worst = 0.0f32;
    for (m, f) in mote.iter().zip(floor) {
        assert_eq!(m.id, f.id, "{name}: ids");
        assert_eq!(m.age, f.age, "{name}: age of {}", m.id);
        assert_eq!(m.mass, f.mass, "{name}: mass of {}", m.id);
        for (what, a, b) in [
            ("position", m.position, f.position),
            ("velocity", m.velocity, f.velocity),
            ("previous position", m.previous, f.previous),
        ] {
            assert!(
                close(a, b),
                "{name}: {what} of particle {}: Mote {a}, floor {b}",
                m.id
            );
            worst = worst.max(rel(a, b));
        }
    }
    worst
}

/// Every per-particle scene: both floors, on one thread, against Mote after 30 steps.
#[test]
fn every_floor_agrees_with_mote() {
    for scenario in Scenario::ALL {
        if scenario == Scenario::FountainSteady {
            continue;
        }
        let name = scenario.name();
        let reference = mote(scenario, N, STEPS);
        for kind in [FloorKind::Staged, FloorKind::Fused] {
            let f = floor(scenario, N, kind, false, STEPS);
            assert_eq!(f.alive(), N, "{name}: the lifecycle check counts everyone");
            let worst = compare(name, &reference, &f.particles_by_id());
            println!("{name} {kind:?}: largest relative difference {worst:e}");
        }
    }
}

/// Staged and fused floors give the same bits, on one thread and split over the pool.
#[test]
fn staged_and_fused_floors_agree_bitwise() {
    let bits = |p: &FloorParticle| {
        [p.position, p.previous, p.velocity]
            .map(|v| v.to_array().map(f32::to_bits))
            .concat()
    };
    for scenario in Scenario::ALL {
        let name = scenario.name();
        let base = floor(scenario, N, FloorKind::Staged, false, STEPS).particles_by_id();
        for (kind, parallel) in [
            (FloorKind::Staged, true),
            (FloorKind::Fused, false),
            (FloorKind::Fused, true),
        ] {
            let other = floor(scenario, N, kind, parallel, STEPS).particles_by_id();
            assert_eq!(base.len(), other.len(), "{name}");
            for (a, b) in base.iter().zip(&other) {
                assert_eq!(a.id, b.id, "{name}");
                assert_eq!(
                    bits(a),
                    bits(b),
                    "{name} {kind:?} parallel {parallel}: particle {}",
                    a.id
                );
                assert_eq!(a.age.to_bits(), b.age.to_bits(), "{name}");
            }
        }
    }
}

/// The steady fountain: births equal deaths from the first step; the floors keep the count
/// Mote keeps, step by step, and their pre-populated particles agree with Mote's.
#[test]
fn steady_floors_keep_motes_count_and_states() {
    mote_engine::parallel::init_compute_pool();
    let n = 6_000;
    let mut sim = build_simulation(Scenario::FountainSteady, n, false);
    let mut floors = [
        Floor::new(Scenario::FountainSteady, n, FloorKind::Staged),
        Floor::new(Scenario::FountainSteady, n, FloorKind::Fused),
    ];
    let births = steady::births_per_step(n);
    assert!((births - 40.0).abs() < 1e-3, "{births} births per step");
    for step in 1..=STEPS {
        sim.step();
        let count = particles_by_id(sim.world_mut()).len();
        for f in &mut floors {
            f.step(step % 2 == 0);
            assert_eq!(f.len(), count, "step {step}: {:?} vs Mote", f.kind());
            assert_eq!(f.alive(), f.len(), "step {step}: survivors are those kept");
        }
        // Steady: the count stays within a few percent of n.
        assert!(
            count.abs_diff(n) < n / 50,
            "step {step}: {count} alive of {n}"
        );
    }
    let reference = particles_by_id(sim.world_mut());
    let born = reference.iter().filter(|p| p.id >= n as u64).count();
    let died = n + born - reference.len();
    assert!(
        born == 40 * STEPS && died > 0,
        "{born} born, {died} died in {STEPS} steps"
    );
    // The pre-populated survivors: the same physics.
    let old: Vec<ParticleRecord> = reference
        .iter()
        .copied()
        .filter(|p| p.id < n as u64)
        .collect();
    for f in &floors {
        let mine = f.particles_by_id();
        let (survivors, newborn): (Vec<FloorParticle>, Vec<FloorParticle>) =
            mine.into_iter().partition(|p| p.id < n as u64);
        compare(&format!("fountain_steady {:?}", f.kind()), &old, &survivors);
        assert_eq!(newborn.len(), born);
        // Births of this run: aged at most the run, masses from the emitter's range.
        for p in &newborn {
            assert!(p.age > 0.0 && p.age <= STEPS as f64 / 60.0 + 1e-6);
            assert!(p.mass >= 0.01 && p.mass <= 0.02);
        }
    }
}

/// The steady scene's pre-population: lifetimes in [2, 3] s, ages below them, and the mean
/// of 1/L (the death rate per particle) equal to 1/2.5 s, so deaths match births.
#[test]
fn steady_population_is_in_its_steady_state() {
    let p = steady::particles(200_000, 1);
    assert!(p.iter().all(|p| (2.0..=3.0).contains(&p.lifetime)
        && p.age >= 0.0
        && p.age < f64::from(p.lifetime)));
    let rate: f64 = p.iter().map(|p| 1.0 / f64::from(p.lifetime)).sum::<f64>() / p.len() as f64;
    assert!((rate * 2.5 - 1.0).abs() < 2e-3, "mean 1/L = {rate}");
    // Ages uniform over their lifetimes: the age fraction has mean 1/2.
    let frac: f64 = p.iter().map(|p| p.age / f64::from(p.lifetime)).sum::<f64>() / p.len() as f64;
    assert!((frac - 0.5).abs() < 3e-3, "mean age fraction {frac}");
}

/// The record: every key, the floors' figures positive, resident bytes measured, the spawn cost
/// only for the steady scene.
#[test]
fn bench_records_carry_the_floors() {
    let r = mote_bench::measure(Scenario::FountainNoiseless, 20_000, false, 2);
    assert!(r.staged_floor_ns_per_particle_step > 0.0 && r.fused_floor_ns_per_particle_step > 0.0);
    assert!(r.ratio_to_staged_floor > 0.0 && r.spawn_ns_per_particle.is_none());
    if cfg!(target_os = "linux") {
        assert!(r.resident_bytes_per_particle.is_some());
        assert!(mote_bench::resident_bytes().is_some_and(|b| b > 0));
    }
    let json = serde_json::to_value(&r).unwrap();
    for key in [
        "scenario",
        "particles",
        "threads",
        "mote_ns_per_particle_step",
        "baseline_ns_per_particle_step",
        "ratio",
        "staged_floor_ns_per_particle_step",
        "fused_floor_ns_per_particle_step",
        "ratio_to_staged_floor",
        "ratio_to_fused_floor",
        "resident_bytes_per_particle",
        "spawn_ns_per_particle",
    ] {
        assert!(json.get(key).is_some(), "{key} missing from {json}");
    }
    let steady = mote_bench::measure(Scenario::FountainSteady, 12_000, false, 2);
    assert!(steady.spawn_ns_per_particle.is_some_and(f64::is_finite));
}
