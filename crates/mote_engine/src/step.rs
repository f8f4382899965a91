//! The step driver: how one fixed step runs the stage schedule.
//!
//! The stage order is fixed; a step runs it in blocks, each a run of the schedule with a set of
//! active stages ([`ActiveStages`]):
//!
//! ```text
//! Emit                                     once
//! plan substeps (per effect)
//! for each substep:
//!     ClearForces -> AccumulateForces -> Advect -> Integrate          first force pass
//!     while an integrator needs forces at new iterates:
//!         ClearForces -> AccumulateForces -> Advect -> Integrate      another pass
//!     Collide
//! Lifecycle                                once
//! ```
//!
//! [`Simulation`](crate::Simulation) and `MotePlugin` (feature `bevy_app`) both step through
//! [`run_step`]; `run` runs the schedule once on the world.

use bevy_ecs::prelude::*;

use crate::clock::SimClock;
use crate::components::{CrossSection, EffectId, Mass};
use crate::effect::EffectTable;
use crate::integrate::{EffectPass, IntegrationPasses, StiffnessRates, Substeps};
use crate::network::{SpringNetwork, SpringNode};
use crate::schedule::{ActiveStages, MoteSystems};

/// Most force passes in one substep: a guard against a system that keeps an effect iterating
/// (the integrate stage itself stops at each effect's iteration cap).
pub const MAX_PASSES: u32 = 10_000;

fn set(world: &mut World, stages: ActiveStages) {
    world.insert_resource(stages);
}

/// The stiffest rates each live effect's particles have now, by effect index: the effect's
/// per-particle stiffness and damping over its lightest free particle, and for the nodes of its
/// spring networks the Gershgorin bound of springs plus per-particle terms over each node's own
/// mass. Rates that act on one particle add; the largest over particles is kept.
pub fn live_rates(world: &mut World) -> Vec<StiffnessRates> {
    let coeffs = effect_coefficients(world);
    live_rates_with(world, &coeffs)
}

fn live_rates_with(world: &mut World, coeffs: &[Option<(f64, f64, f64)>]) -> Vec<StiffnessRates> {
    let mut out = network_rates_with(world, coeffs);
    let mut free = world.query_filtered::<(&Mass, &CrossSection, &EffectId), Without<SpringNode>>();
    for (m, s, e) in free.iter(world) {
        if let Some(Some((k, d, c))) = coeffs.get(e.index()) {
            let m = f64::from(m.0);
            if m > 0.0 {
                let r = &mut out[e.index()];
                let d = f64::from(s.0) * d + c;
                *r = r.max(StiffnessRates::uniform(k / m, d / m));
            }
        }
    }
    out
}

/// The stiffest rates of each live effect's spring networks (the network part of
/// [`live_rates`]), by effect index: what the step driver checks every step, so that a
/// network made unstable by a hot reload or an attach is counted in
/// [`SolverStats::unstable_steps`](crate::SolverStats::unstable_steps).
pub fn network_rates(world: &mut World) -> Vec<StiffnessRates> {
    let coeffs = effect_coefficients(world);
    network_rates_with(world, &coeffs)
}

/// The stable-step advisor for a live effect at the world's step ([`SimClock::dt`]): the
/// stiffest rates of its settings, its live particles and its spring networks, the stable
/// and monotone limits of its integrator, and the substeps it runs. With `settings`, the
/// verdict is for those settings in place of the effect's own (a reload being checked),
/// with the live particles and networks as they are.
pub fn effect_stability(
    world: &mut World,
    effect: EffectId,
    settings: Option<&crate::effect::EffectSettings>,
) -> Option<crate::effect::Stability> {
    let dt = world
        .get_resource::<SimClock>()
        .map_or(crate::clock::DEFAULT_DT, |c| c.dt);
    let own = {
        let mut q = world.query::<(&crate::effect::Effect, &EffectId)>();
        q.iter(world)
            .find(|(_, e)| **e == effect)
            .map(|(s, _)| s.settings().clone())?
    };
    let settings = settings.unwrap_or(&own);
    let mut coeffs = vec![None; effect.index() + 1];
    coeffs[effect.index()] = Some(settings_coefficients(settings));
    let live = live_rates_with(world, &coeffs);
    let rates = live[effect.index()].max(settings.stiffness_rates());
    let mut verdict =
        crate::effect::Stability::assess(settings.integrator, settings.substeps, dt, rates);
    // Fixed collision time stepping runs at least one substep per collision step.
    let collision_steps = settings.collision.collision_steps(dt);
    if collision_steps > verdict.substeps {
        verdict.substeps = collision_steps;
        verdict.substep_dt = dt / f64::from(collision_steps);
    }
    Some(verdict)
}

/// `(K, D, C)` of settings: stiffness of the springs to fixed points, air drag with the
/// wind-field coupling, spring damping.
fn settings_coefficients(settings: &crate::effect::EffectSettings) -> (f64, f64, f64) {
    let f = crate::forces::LinearForces::compile(&settings.forces);
    (
        f64::from(f.stiffness),
        f64::from(f.drag) + settings.wind_drag(),
        f64::from(f.damping),
    )
}

/// Per effect: stiffness K, air drag D (wind fields included; scaled by each particle's
/// cross-section s) and spring damping C, so a particle's damping rate is (s D + C) / m.
fn effect_coefficients(world: &World) -> Vec<Option<(f64, f64, f64)>> {
    {
        let table = world.resource::<EffectTable>();
        (0..table.id_bound())
            .map(|i| {
                table.params(EffectId(i as u32)).map(|p| {
                    (
                        f64::from(p.forces.stiffness),
                        f64::from(p.forces.drag) + f64::from(p.fields.wind_drag()),
                        f64::from(p.forces.damping),
                    )
                })
            })
            .collect()
    }
}

fn network_rates_with(
    world: &mut World,
    coeffs: &[Option<(f64, f64, f64)>],
) -> Vec<StiffnessRates> {
    let mut out = vec![StiffnessRates::default(); coeffs.len()];
    let mut q = world.query::<(&SpringNetwork, &EffectId)>();
    let mut nodes = world.query::<(&Mass, &CrossSection)>();
    for (net, e) in q.iter(world) {
        let Some(Some((k, d, c))) = coeffs.get(e.index()) else {
            continue;
        };
        let (m, s): (Vec<f32>, Vec<f32>) = net
            .nodes()
            .iter()
            .map(|&n| nodes.get(world, n).map_or((0.0, 1.0), |(m, s)| (m.0, s.0)))
            .unzip();
        // The bound takes one per-particle damping for all nodes: the largest (an upper bound).
        let s_max = s.iter().copied().fold(0.0f32, f32::max);
        let s_min = s.iter().copied().fold(f32::INFINITY, f32::min);
        let (omega2, damping) = net.rate_bounds(&m, *k, f64::from(s_max) * d + c);
        // Every node feels at least the per-particle damping; the springs' own may miss modes.
        let heaviest = m.iter().copied().fold(0.0f32, f32::max);
        let damping_min = if heaviest > 0.0 && s_min.is_finite() {
            (f64::from(s_min) * d + c) / f64::from(heaviest)
        } else {
            0.0
        };
        let r = &mut out[e.index()];
        *r = r.max(StiffnessRates {
            omega2,
            damping,
            damping_min: damping_min.min(damping),
        });
    }
    out
}

/// Plans the step: each live effect's substeps and substep length. Returns the most substeps
/// of any effect (at least 1).
pub fn plan_step(world: &mut World) -> u32 {
    let dt = world.resource::<SimClock>().dt;
    let needs_rates = world
        .resource::<EffectTable>()
        .iter()
        .any(|(_, s)| matches!(s.params.substeps, Substeps::Auto { .. }));
    // Automatic substeps follow every live particle; fixed ones are checked against the
    // networks (the settings' own rates were checked by validation).
    let live = if needs_rates {
        live_rates(world)
    } else {
        network_rates(world)
    };
    let mut plans = Vec::new();
    {
        let mut table = world.resource_mut::<EffectTable>();
        let bound = table.id_bound();
        plans.resize(bound, EffectPass::default());
        let ids: Vec<EffectId> = table.iter().map(|(id, _)| id).collect();
        for id in ids {
            let slot = table.slot_mut(id).expect("live effect");
            let p = &slot.params;
            let rates = live
                .get(id.index())
                .map_or(p.rates, |live| p.rates.max(*live));
            let substeps = p.substeps;
            let stable = slot.params.cached_stable_limit(rates);
            // Fixed collision time stepping: at least one substep per collision step.
            let n = substeps
                .count(dt, stable)
                .max(slot.params.collision.collision_steps(dt));
            if !stable.allows(dt / f64::from(n)) {
                // Unstable at the substeps it runs (fixed ones too small, or not even the
                // most automatic ones enough): the step runs, counted, never silent.
                slot.stats.solver.unstable_steps += 1;
            }
            slot.stats.solver.substeps = n;
            plans[id.index()] = EffectPass {
                substeps: n,
                dt: (dt / f64::from(n)) as f32,
                ..EffectPass::default()
            };
        }
    }
    let most = plans.iter().map(|p| p.substeps).max().unwrap_or(1).max(1);
    let mut passes = world.resource_mut::<IntegrationPasses>();
    passes.effects = plans;
    passes.substeps = most;
    passes.substep = 0;
    passes.pass = 0;
    passes.in_step = true;
    most
}

/// Runs force passes until no effect needs forces at new iterates.
fn iterate(world: &mut World, run: &mut dyn FnMut(&mut World)) {
    let mut passes = 0;
    while world.resource::<IntegrationPasses>().needs_forces() && passes < MAX_PASSES {
        set(world, ActiveStages::FORCES.with(MoteSystems::Integrate));
        run(world);
        passes += 1;
    }
}

/// Runs one full step (every stage, with the force passes and substeps the effects need). The
/// caller advances [`SimClock`] afterwards.
pub fn run_step(world: &mut World, run: &mut dyn FnMut(&mut World)) {
    set(world, ActiveStages::only(MoteSystems::Emit));
    run(world);
    let substeps = plan_step(world);
    for s in 0..substeps {
        world.resource_mut::<IntegrationPasses>().begin_substep(s);
        set(world, ActiveStages::FORCES.with(MoteSystems::Integrate));
        run(world);
        iterate(world, run);
        let last = s + 1 == substeps;
        set(
            world,
            if last {
                ActiveStages::only(MoteSystems::Collide).with(MoteSystems::Lifecycle)
            } else {
                ActiveStages::only(MoteSystems::Collide)
            },
        );
        run(world);
    }
    world.resource_mut::<IntegrationPasses>().in_step = false;
    set(world, ActiveStages::ALL);
}

/// Runs one stage for headless tests. The integrate stage runs its first pass on the forces
/// already in the components and then the force passes its methods need; with substeps it
/// integrates the first substep only.
pub fn run_one_stage(world: &mut World, stage: MoteSystems, run: &mut dyn FnMut(&mut World)) {
    if stage != MoteSystems::Emit {
        plan_step(world);
        world.resource_mut::<IntegrationPasses>().begin_substep(0);
    }
    set(world, ActiveStages::only(stage));
    run(world);
    if stage == MoteSystems::Integrate {
        iterate(world, run);
    }
    world.resource_mut::<IntegrationPasses>().in_step = false;
    set(world, ActiveStages::ALL);
}
