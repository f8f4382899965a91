//! Effects: the settings that act on a group of particles, and the per-step table the stage
//! systems read them from.
//!
//! An effect is an entity with an [`Effect`] (its [`EffectSettings`]) and an [`EffectId`].
//! Particles and emitters carry the same `EffectId`. Several effects live in one world, each
//! with its own settings. Settings are replaced at run time (hot reload) with
//! [`Effect::set_settings`], which validates them first; the particles stay, and the emit stage
//! recompiles the effect's entry in [`EffectTable`] on the next step.

pub mod advisor;

use bevy_ecs::prelude::*;
use serde::{Deserialize, Serialize};

use crate::budget::Budget;
pub use crate::clock::{DEFAULT_DT, MAX_DT, MIN_DT};
use crate::collide::{ColliderSet, ColliderSettings, CollisionSettings, compile_colliders};
use crate::components::EffectId;
use crate::emit::EmitterSettings;
use crate::fields::{CompiledFields, FieldSettings};
use crate::forces::{ForceSettings, LinearForces};
use crate::integrate::{
    Integrator, Limit, Scheme, SolverSettings, StepLimits, StiffnessRates, Substeps,
};
use crate::validate::{ValidationErrors, Validator};

/// Default capacity of an effect (particles).
pub const DEFAULT_CAPACITY: u32 = 100_000;

/// Everything that describes one effect: what the RON preset files hold.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EffectSettings {
    /// Display name. Default empty.
    #[serde(default)]
    pub name: String,
    /// Seed of the effect's random streams (emitters). Default 0.
    #[serde(default)]
    pub seed: u64,
    /// Fixed time step the effect is authored for (s), in [1e-6, 10]. `mote run` and
    /// [`Simulation`](crate::Simulation)s built for one preset step with it. In a world with
    /// several effects every effect steps at the [`Simulation`](crate::Simulation)'s `dt`:
    /// validate an effect against the dt it will really run at. Default 1/60.
    #[serde(default = "default_dt")]
    pub dt: f64,
    /// How long `mote run` simulates it (s), > 0. Default 10.
    #[serde(default = "default_duration")]
    pub duration: f64,
    /// Time integrator. Default [`Integrator::SymplecticEuler`].
    #[serde(default)]
    pub integrator: Integrator,
    /// Tolerances and caps of the implicit integrators' solves. Default
    /// [`SolverSettings::default`].
    #[serde(default)]
    pub solver: SolverSettings,
    /// Substeps per step: `Fixed(n)` (default `Fixed(1)`) or `Auto(max: n)`, which keeps
    /// every substep below the integrator's stable limit.
    #[serde(default)]
    pub substeps: Substeps,
    /// Compensated state updates ([`crate::integrate::compensated`]): every `x += dx` and
    /// `v += dv` carries its exact f32 rounding error into the next, so total momentum under
    /// pair forces (springs, mutual gravity) stays within an ulp of its scale instead of
    /// random-walking by `sqrt(steps)` ulps, and long orbits keep their phase. Costs a few
    /// flops per particle per step. Default false.
    #[serde(default)]
    pub compensated: bool,
    /// Most particles alive at once (emission stops there; a lowered capacity culls the
    /// oldest). Default 100000.
    #[serde(default = "default_capacity")]
    pub capacity: u32,
    /// Emitters. Default none.
    #[serde(default)]
    pub emitters: Vec<EmitterSettings>,
    /// Forces, summed. Default none.
    #[serde(default)]
    pub forces: Vec<ForceSettings>,
    /// Velocity fields, each applied as its coupling says. Default none.
    #[serde(default)]
    pub fields: Vec<FieldSettings>,
    /// Colliders, resolved in order. Default none.
    #[serde(default)]
    pub colliders: Vec<ColliderSettings>,
    /// How collisions are detected (interference or continuous, the collision time step),
    /// and whether they are recorded as events. Default interference.
    #[serde(default)]
    pub collision: CollisionSettings,
    /// Ropes, cloths and orbiters, built when the effect first loads. Default none.
    #[serde(default)]
    pub structures: Vec<crate::forces::structures::StructureSettings>,
}

fn default_dt() -> f64 {
    DEFAULT_DT
}
fn default_duration() -> f64 {
    10.0
}
fn default_capacity() -> u32 {
    DEFAULT_CAPACITY
}

impl Default for EffectSettings {
    fn default() -> Self {
        Self {
            name: String::new(),
            seed: 0,
            dt: DEFAULT_DT,
            duration: default_duration(),
            integrator: Integrator::default(),
            solver: SolverSettings::default(),
            substeps: Substeps::default(),
            compensated: false,
            capacity: DEFAULT_CAPACITY,
            emitters: Vec::new(),
            forces: Vec::new(),
            fields: Vec::new(),
            colliders: Vec::new(),
            collision: CollisionSettings::default(),
            structures: Vec::new(),
        }
    }
}

impl EffectSettings {
    /// Checks every value: finite numbers, positive masses, lifetimes and dt, restitution in
    /// [0, 1], friction >= 0, points within the world bound ([`crate::bounds`]), the default
    /// [`Budget`], ... Each problem names its field path.
    pub fn validate(&self) -> Result<(), ValidationErrors> {
        self.validate_within(&Budget::default())
    }

    /// [`EffectSettings::validate`] against `budget` instead of the default one.
    pub fn validate_within(&self, budget: &Budget) -> Result<(), ValidationErrors> {
        let mut v = Validator::new();
        v.positive("dt", self.dt);
        if self.dt > 0.0 && self.dt.is_finite() && !(MIN_DT..=MAX_DT).contains(&self.dt) {
            v.fail(
                "dt",
                format!("dt must lie in [{MIN_DT}, {MAX_DT}] s (got {})", self.dt),
            );
        }
        v.positive("duration", self.duration);
        v.field("integrator", |v| self.integrator.validate(v));
        v.field("solver", |v| self.solver.validate(v));
        v.field("substeps", |v| self.substeps.validate(v));
        v.each("emitters", &self.emitters, |v, e| e.validate(v));
        v.each("forces", &self.forces, |v, f| f.validate(v));
        v.each("fields", &self.fields, |v, f| f.validate(v));
        v.each("colliders", &self.colliders, |v, c| c.validate(v));
        v.field("collision", |v| self.collision.validate(v));
        v.each("structures", &self.structures, |v, s| s.validate(v));
        let mutual = self
            .forces
            .iter()
            .filter(|f| matches!(f, ForceSettings::MutualGravity(_)))
            .count();
        if mutual > 1 {
            v.fail(
                "forces",
                format!("at most one MutualGravity per effect (got {mutual})"),
            );
        }
        if v.is_clean() {
            self.check_budget(&mut v, budget);
        }
        if v.is_clean() {
            // Each force is finite; their sums must be too (two stiffnesses of 3e38 are not).
            let f = LinearForces::compile(&self.forces);
            let finite = f.gravity.is_finite()
                && f.drag.is_finite()
                && f.drag_wind.is_finite()
                && f.damping.is_finite()
                && f.stiffness.is_finite()
                && f.stiffness_anchor.is_finite();
            if !finite {
                v.fail(
                    "forces",
                    "the forces' sum overflows f32 (a total is infinite)",
                );
            }
        }
        if v.is_clean() && self.dt.is_finite() && self.dt > 0.0 {
            let advice = self.stability(self.stiffness_rates());
            if !advice.limits.stable.allows(advice.substep_dt) {
                v.fail("dt", advice.unstable_message(self.integrator));
            }
        }
        v.finish()
    }

    /// Estimated resident bytes of the effect's particles at its capacity
    /// ([`Budget::estimated_bytes`]).
    #[must_use]
    pub fn estimated_bytes(&self) -> u64 {
        Budget::estimated_bytes(self.capacity.into(), self.needs_solve_state())
    }

    /// Whether the effect's particles carry the integrate stage's solve state
    /// ([`crate::integrate::needs_solve_state`]).
    #[must_use]
    pub fn needs_solve_state(&self) -> bool {
        crate::integrate::needs_solve_state(
            self.integrator,
            self.compensated,
            self.substeps,
            self.collision.dt_collision.is_some(),
        )
    }

    /// What the settings would ask of `budget` (called on otherwise valid settings).
    fn check_budget(&self, v: &mut Validator, budget: &Budget) {
        let capacity = u64::from(self.capacity);
        if self.capacity > budget.max_particles {
            v.fail(
                "capacity",
                format!(
                    "capacity {} exceeds the budget's max_particles {} (raise \
                     Budget::max_particles to allow it)",
                    self.capacity, budget.max_particles
                ),
            );
        }
        let bytes = self.estimated_bytes();
        if bytes > budget.max_bytes {
            v.fail(
                "capacity",
                format!(
                    "capacity {} particles take about {} ({} B each, estimated), over the \
                     budget's max_bytes {}: lower the capacity or raise Budget::max_bytes",
                    self.capacity,
                    crate::budget::human_bytes(bytes),
                    crate::budget::particle_bytes_estimate(self.needs_solve_state()),
                    crate::budget::human_bytes(budget.max_bytes)
                ),
            );
        }
        let spawn = u64::from(budget.max_spawn_per_step);
        for (i, e) in self.emitters.iter().enumerate() {
            let per_step = (e.rate * self.dt).ceil();
            if per_step > spawn as f64 {
                v.fail(
                    &format!("emitters[{i}].rate"),
                    format!(
                        "rate {} particles/s spawns {per_step} per step of {} s, over the \
                         budget's max_spawn_per_step {spawn}",
                        e.rate, self.dt
                    ),
                );
            }
            for (j, b) in e.bursts.iter().enumerate() {
                if u64::from(b.count) > spawn {
                    v.fail(
                        &format!("emitters[{i}].bursts[{j}].count"),
                        format!(
                            "a burst of {} exceeds the budget's max_spawn_per_step {spawn}",
                            b.count
                        ),
                    );
                }
            }
        }
        let nodes: u64 = self.structures.iter().map(|s| s.node_count()).sum();
        if nodes > capacity {
            v.fail(
                "structures",
                format!(
                    "the structures build {nodes} particles, more than the capacity {capacity}: \
                     raise capacity to at least {nodes}"
                ),
            );
        }
        for (i, f) in self.forces.iter().enumerate() {
            if let ForceSettings::MutualGravity(g) = f
                && g.method == crate::forces::mutual::MutualGravityMethod::Direct
            {
                let pairs = Budget::direct_pairs(capacity);
                if pairs > budget.max_direct_pairs {
                    v.fail(
                        &format!("forces[{i}]"),
                        format!(
                            "direct mutual gravity at capacity {capacity} visits {pairs} pairs \
                             per force pass, over the budget's max_direct_pairs {}: use \
                             `method: Auto` or `BarnesHut(theta: 0.5)`, or a smaller capacity",
                            budget.max_direct_pairs
                        ),
                    );
                }
            }
        }
    }

    /// The stiffest rates any emitted particle can have from these settings: springs to fixed
    /// points `K/m` and all damping (drag, spring damping, wind-field coupling) `D/m`, over
    /// each emitter's lightest mass and largest cross-section. Zero without emitters (the masses are not known yet:
    /// [`Simulation::stability`](crate::Simulation::stability) uses the live particles' masses
    /// and adds the spring networks).
    #[must_use]
    pub fn stiffness_rates(&self) -> StiffnessRates {
        let structures = self
            .structures
            .iter()
            .fold(StiffnessRates::default(), |r, s| r.max(s.rates()));
        if self.emitters.is_empty() {
            return structures;
        }
        // The stiffest particle of each emitter: its lightest mass with its largest drag.
        self.emitters.iter().fold(structures, |r, e| {
            r.max(self.rates_at(f64::from(e.mass.min()), f64::from(e.cross_section.max())))
        })
    }

    /// The summed drag coefficient (kg/s) of the velocity fields acting as wind.
    #[must_use]
    pub fn wind_drag(&self) -> f64 {
        self.fields
            .iter()
            .map(|f| match f.acts {
                crate::fields::FieldCoupling::Wind { drag } => f64::from(drag),
                crate::fields::FieldCoupling::Kinematic { .. } => 0.0,
            })
            .sum()
    }

    /// The rates of these settings' forces on a particle of mass `m` (kg) and drag factor `s`
    /// ([`CrossSection`](crate::CrossSection)).
    #[must_use]
    pub fn rates_at(&self, m: f64, s: f64) -> StiffnessRates {
        let forces = LinearForces::compile(&self.forces);
        // Repulsion acts along a collider's normal, on top of the isotropic springs.
        let (penalty_k, penalty_d) = self
            .forces
            .iter()
            .filter_map(|f| match f {
                ForceSettings::Repulsion(p) if !self.colliders.is_empty() => {
                    Some((f64::from(p.stiffness_bound()), f64::from(p.damping())))
                }
                _ => None,
            })
            .fold((0.0, 0.0), |(k, d), (pk, pd)| (k + pk, d + pd));
        let wind = self.wind_drag();
        if !(m.is_finite() && m > 0.0) {
            return StiffnessRates::default();
        }
        let rates = StiffnessRates::uniform(
            f64::from(forces.stiffness) / m,
            (s * (f64::from(forces.drag) + wind) + f64::from(forces.damping)) / m,
        );
        if penalty_k > 0.0 || penalty_d > 0.0 {
            // Only the normal mode feels the penalty force's damping.
            StiffnessRates {
                omega2: rates.omega2 + penalty_k / m,
                damping: rates.damping + penalty_d / m,
                damping_min: rates.damping_min,
            }
        } else {
            rates
        }
    }

    /// The advisor's verdict for this effect's integrator, dt and substeps at `rates`.
    #[must_use]
    pub fn stability(&self, rates: StiffnessRates) -> Stability {
        Stability::assess(self.integrator, self.substeps, self.dt, rates)
    }

    /// The fastest an emitted particle can move (m/s), an upper bound for the advisor: the
    /// emitters' largest speed plus gravity's pull over the longest lifetime, `v0 + |g| T`;
    /// when a ground plane (a plane collider facing up against gravity) lies below the
    /// emitter, energy bounds it too, `sqrt(v0^2 + 2 |g| h)` with `h` the emitter's height
    /// above that plane (a bounce gives no energy back); with air drag it is capped at the
    /// terminal speed `m |g| / (s D)` (when that exceeds `v0`), for the heaviest mass and
    /// smallest drag factor. Wind fields and springs are not counted. `None` without
    /// emitters.
    #[must_use]
    pub fn speed_bound(&self) -> Option<f64> {
        let forces = LinearForces::compile(&self.forces);
        let g = f64::from(forces.gravity.length());
        let drag = f64::from(forces.drag);
        let up = -forces.gravity.normalize_or_zero();
        // Ground planes: unit normal within 60 degrees of "up".
        let grounds: Vec<crate::collide::shapes::PlaneShape> = self
            .colliders
            .iter()
            .filter_map(|c| match c {
                ColliderSettings::Plane(p) => Some(p.plane()),
                _ => None,
            })
            .filter(|p| p.normal.dot(up) > 0.5)
            .collect();
        self.emitters
            .iter()
            .map(|e| {
                let v0 = f64::from(e.speed.max());
                let mut free = v0 + g * f64::from(e.lifetime.max());
                // The highest point the shape can place a particle, above each ground.
                let reach = f64::from(e.shape.extent());
                for p in &grounds {
                    let h = f64::from(p.normal.dot(e.position) - p.offset)
                        / f64::from(p.normal.dot(up))
                        + reach;
                    if h >= 0.0 {
                        free = free.min((v0 * v0 + 2.0 * g * h).sqrt());
                    }
                }
                let s = f64::from(e.cross_section.min());
                if drag > 0.0 && s > 0.0 {
                    let terminal = f64::from(e.mass.max()) * g / (s * drag);
                    free.min(v0.max(terminal))
                } else {
                    free
                }
            })
            .reduce(f64::max)
    }

    /// Advice for colliders thin enough that interference detection lets particles through:
    /// it sees a collision only when a step ends inside the collider, so it needs
    /// `v dt < w / 2` (`w` the collider's [thickness](ColliderSettings::thickness)); with the
    /// advisor's [`speed_bound`](Self::speed_bound) and the (collision) step, each collider
    /// that fails it gets a warning with the numbers and the fix.
    fn thin_collider_advisories(&self, out: &mut Vec<crate::validate::Issue>) {
        if self.collision.detection != crate::collide::Detection::Interference {
            return;
        }
        let Some(v) = self.speed_bound() else {
            return;
        };
        let steps = f64::from(self.collision.collision_steps(self.dt).max(1));
        let step = self.dt / steps;
        for (i, c) in self.colliders.iter().enumerate() {
            let Some(w) = c.thickness().map(f64::from) else {
                continue;
            };
            if v * step >= 0.5 * w {
                let fix = 0.5 * w / v;
                out.push(crate::validate::Issue {
                    path: format!("colliders[{i}]"),
                    message: format!(
                        "a collider {w:.4} m thick can be crossed in one step: particles reach \
                         about {v:.3} m/s, so v dt = {:.4} m >= w / 2 = {:.4} m under \
                         interference detection; use `collision: (detection: Continuous)`, or \
                         `dt_collision: Some(s)` with s < {fix:.6} s",
                        v * step,
                        0.5 * w
                    ),
                });
            }
        }
    }

    /// Advice that does not make the settings invalid: a (sub)step at which drag decay is not
    /// monotone (the velocity overshoots and oscillates in sign), and colliders thin enough for
    /// particles to pass through under interference detection, with the numbers.
    #[must_use]
    pub fn advisories(&self) -> Vec<crate::validate::Issue> {
        let mut out = Vec::new();
        self.thin_collider_advisories(&mut out);
        let advice = self.stability(self.stiffness_rates());
        if let Some(message) = advice.monotone_message(self.integrator) {
            out.push(crate::validate::Issue {
                path: "dt".into(),
                message,
            });
        }
        out
    }
}

/// The advisor's verdict on one effect: its step, substeps and limits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stability {
    /// The effect's step (s).
    pub dt: f64,
    /// Substeps it will run.
    pub substeps: u32,
    /// `dt / substeps` (s).
    pub substep_dt: f64,
    /// The stable and monotone limits of its integrator at its rates.
    pub limits: StepLimits,
}

impl Stability {
    /// The verdict for `integrator` stepping `dt` (s) with `substeps` at `rates`.
    #[must_use]
    pub fn assess(
        integrator: Integrator,
        substeps: Substeps,
        dt: f64,
        rates: StiffnessRates,
    ) -> Self {
        let limits = integrator.step_limits(rates);
        let n = substeps.count(dt, limits.stable);
        Self {
            dt,
            substeps: n,
            substep_dt: dt / f64::from(n),
            limits,
        }
    }

    /// Whether each substep is stable.
    #[must_use]
    pub fn is_stable(&self) -> bool {
        self.limits.stable.allows(self.substep_dt)
    }

    /// Whether drag decays monotonically at each substep.
    #[must_use]
    pub fn is_monotone(&self) -> bool {
        self.limits.monotone.allows(self.substep_dt)
    }

    fn rates_text(&self) -> String {
        let r = self.limits.rates;
        format!(
            "stiffest K/m = {:.4e} 1/s^2 (w = dt sqrt(K/m) = {:.4}), D/m = {:.4e} 1/s \
             (d = dt D/m = {:.4})",
            r.omega2,
            self.substep_dt * r.omega2.sqrt(),
            r.damping,
            self.substep_dt * r.damping
        )
    }

    /// The message for an unstable step, with the numbers.
    #[must_use]
    pub fn unstable_message(&self, integrator: Integrator) -> String {
        let step = if self.substeps > 1 {
            format!(
                "substep dt = {:.6} s ({} substeps)",
                self.substep_dt, self.substeps
            )
        } else {
            format!("dt = {} s", self.dt)
        };
        let fix = match self.limits.stable {
            Limit::Below(max) => format!(
                "largest stable dt {max:.6} s; use a smaller dt, `substeps: Auto(max: {})`, \
                 or an unconditionally stable integrator (BackwardEuler, Trapezoidal, \
                 ImplicitCompromise)",
                ((self.dt / max).ceil() as u64).max(2)
            ),
            Limit::Never => "it is stable at no dt here; choose another integrator".into(),
            Limit::Unconditional => String::new(),
        };
        format!(
            "{step} is unstable for {}: {}; {fix}",
            integrator.name(),
            self.rates_text()
        )
    }

    /// A warning when drag decay is not monotone at this step.
    #[must_use]
    pub fn monotone_message(&self, integrator: Integrator) -> Option<String> {
        if self.is_monotone() {
            return None;
        }
        let max = match self.limits.monotone {
            Limit::Below(max) => format!("largest monotone dt {max:.6} s"),
            _ => "monotone at no dt".into(),
        };
        Some(format!(
            "dt = {:.6} s: drag decay is not monotone for {} (the velocity overshoots and \
             flips sign each step): {}; {max}",
            self.substep_dt,
            integrator.name(),
            self.rates_text()
        ))
    }
}

/// The effect component: its settings, only replaceable through validation.
#[derive(Component, Clone, Debug)]
pub struct Effect {
    settings: EffectSettings,
    /// Unique to each value of the settings (every [`Effect::new`] and every replacement draws
    /// a fresh one): the emit stage recompiles the effect's table entry when it differs from
    /// the one compiled, so replacing the whole component is seen too.
    generation: u64,
}

/// Source of [`Effect`] generations.
static GENERATIONS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

fn next_generation() -> u64 {
    GENERATIONS.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
}

impl Effect {
    /// An effect from valid settings.
    pub fn new(settings: EffectSettings) -> Result<Self, ValidationErrors> {
        settings.validate()?;
        Ok(Self {
            settings,
            generation: next_generation(),
        })
    }

    /// The current settings.
    #[must_use]
    pub fn settings(&self) -> &EffectSettings {
        &self.settings
    }

    /// Replaces the settings (hot reload) after validating them; on error nothing changes.
    /// Particles are kept; emitters keep their state by index. This sees the settings only:
    /// [`reload_effect`] also checks them against the world's budget and the effect's live
    /// spring networks. Settings that are unstable for the live networks (set here) still
    /// run, and every such step is counted in
    /// [`SolverStats::unstable_steps`](crate::SolverStats::unstable_steps).
    pub fn set_settings(&mut self, settings: EffectSettings) -> Result<(), ValidationErrors> {
        settings.validate()?;
        self.replace(settings);
        Ok(())
    }

    /// Replaces already validated settings.
    pub(crate) fn replace(&mut self, settings: EffectSettings) {
        self.settings = settings;
        self.generation = next_generation();
    }
}

/// Counters of an effect's integrator solves. A step that could not converge is accepted and
/// counted here, never silently.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SolverStats {
    /// Force passes run after the first one of each (sub)step, in total.
    pub extra_force_passes: u64,
    /// Particle (or network) steps accepted at the Newton iteration cap without reaching the
    /// tolerance.
    pub unconverged: u64,
    /// Most Newton iterations a particle needed in the last pass that finished one.
    pub last_iterations: u32,
    /// Largest relative Newton residual accepted in the last pass that finished a particle.
    pub last_residual: f32,
    /// Conjugate-gradient solves.
    pub cg_solves: u64,
    /// Conjugate-gradient iterations, in total.
    pub cg_iterations: u64,
    /// Conjugate-gradient solves that stopped at their cap above the tolerance.
    pub cg_unconverged: u64,
    /// Largest relative conjugate-gradient residual of the last pass that ran one.
    pub last_cg_residual: f32,
    /// Substeps of the last step.
    pub substeps: u32,
    /// Steps whose automatic substeps could not reach a stable substep (the method is stable
    /// at no step, or `max` substeps are too few): the step ran, likely diverging.
    pub unstable_steps: u64,
    /// Particle (or network) steps where Newton stopped because its correction fell below the
    /// f32 resolution of the state, with the residual still above the tolerance (stiff
    /// springs: the residual is then round-off).
    pub resolution_stops: u64,
}

impl SolverStats {
    pub(crate) fn record(&mut self, t: &crate::integrate::solve::Tally, pass: u32) {
        if pass > 1 {
            self.extra_force_passes += 1;
        }
        self.unconverged += u64::from(t.unconverged);
        self.resolution_stops += u64::from(t.resolution_stops);
        if t.iterations > 0 || t.residual > 0.0 {
            self.last_iterations = t.iterations;
            self.last_residual = t.residual;
        }
        self.cg_solves += u64::from(t.cg_solves);
        self.cg_iterations += u64::from(t.cg_iterations);
        self.cg_unconverged += u64::from(t.cg_unconverged);
        if t.cg_solves > 0 {
            self.last_cg_residual = t.cg_residual;
        }
    }
}

/// Counters of one effect, kept by the emit, integrate and lifecycle stages.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EffectStats {
    /// Particles alive after the last stage that changed the count.
    pub alive: u32,
    /// Particles that joined the effect: emitted, built by a structure, or spawned by the game
    /// ([`crate::lifecycle::census`]).
    pub spawned: u64,
    /// Particles despawned at the end of their lifetime.
    pub expired: u64,
    /// Particles despawned because the effect was over capacity (oldest first).
    pub culled: u64,
    /// Particles removed because their state was not usable: a position, velocity or force
    /// that is not finite, a mass or lifetime that is not > 0, or a spring-network node whose
    /// state would poison its network's solve ([`crate::bounds`]).
    pub invalid: u64,
    /// Particles the game removed itself (despawned, or their `ParticleId` removed), counted
    /// when it happens ([`crate::lifecycle::census`]).
    pub removed_by_game: u64,
    /// Particles not emitted because the effect was at capacity.
    pub refused: u64,
    /// Particles not emitted because the simulation's [`Budget`] was reached: all effects
    /// together at [`Budget::max_particles`], or [`Budget::max_spawn_per_step`] spawned in the
    /// step.
    pub refused_budget: u64,
    /// The integrator's solves.
    pub solver: SolverStats,
}

impl EffectStats {
    /// All particles despawned for any reason: between steps `spawned - despawned() == alive`.
    #[must_use]
    pub fn despawned(&self) -> u64 {
        self.expired + self.culled + self.invalid + self.removed_by_game
    }
}

/// An effect's settings compiled for the per-particle systems.
#[derive(Clone, Debug)]
pub struct EffectParams {
    /// Time integrator.
    pub integrator: Integrator,
    /// The integrator in the uniform form the integrate stage runs.
    pub scheme: Scheme,
    /// Solver tolerances.
    pub solver: SolverSettings,
    /// Substeps.
    pub substeps: Substeps,
    /// Compensated state updates.
    pub compensated: bool,
    /// The step the effect is authored for (s).
    pub dt: f64,
    /// Stiffest rates of the settings' own forces.
    pub rates: StiffnessRates,
    /// Last stable limit computed (for automatic substeps).
    pub stable_cache: Option<(StiffnessRates, Limit)>,
    /// Capacity (particles).
    pub capacity: u32,
    /// The force stage's forces in linear form `F = m g - D v + D w`.
    pub forces: LinearForces,
    /// Point gravity wells.
    pub point_gravity: Vec<crate::forces::PointGravity>,
    /// Repulsion forces from the colliders.
    pub repulsion: Vec<crate::forces::penalty::PenaltyForm>,
    /// Mutual gravity between the effect's particles, if any.
    pub mutual_gravity: Option<crate::forces::MutualGravitySettings>,
    /// Velocity fields with their noise generators built.
    pub fields: CompiledFields,
    /// The effect's own colliders.
    pub colliders: ColliderSet,
    /// Detection mode, impact cap, collision time step, events.
    pub collision: CollisionSettings,
    /// Whether the effect's particles carry the integrate stage's solve state
    /// ([`crate::integrate::needs_solve_state`]).
    pub solve_state: bool,
}

impl EffectParams {
    /// The stable-step limit of the integrator at `rates`, cached for the last rates asked.
    pub fn cached_stable_limit(&mut self, rates: StiffnessRates) -> Limit {
        match self.stable_cache {
            Some((r, limit)) if r == rates => limit,
            _ => {
                let limit = self.integrator.step_limits(rates).stable;
                self.stable_cache = Some((rates, limit));
                limit
            }
        }
    }

    /// Compiles validated settings.
    #[must_use]
    pub fn compile(settings: &EffectSettings) -> Self {
        Self {
            integrator: settings.integrator,
            scheme: Scheme::of(settings.integrator),
            solver: settings.solver,
            substeps: settings.substeps,
            compensated: settings.compensated,
            dt: settings.dt,
            rates: settings.stiffness_rates(),
            stable_cache: None,
            capacity: settings.capacity,
            forces: LinearForces::compile(&settings.forces),
            point_gravity: settings
                .forces
                .iter()
                .filter_map(|f| match f {
                    ForceSettings::PointGravity(p) => Some(*p),
                    _ => None,
                })
                .collect(),
            mutual_gravity: settings.forces.iter().find_map(|f| match f {
                ForceSettings::MutualGravity(g) => Some(*g),
                _ => None,
            }),
            repulsion: settings
                .forces
                .iter()
                .filter_map(|f| match f {
                    ForceSettings::Repulsion(p) => Some(*p),
                    _ => None,
                })
                .collect(),
            fields: CompiledFields::compile_with_colliders(&settings.fields, &settings.colliders),
            colliders: compile_colliders(&settings.colliders),
            collision: settings.collision,
            solve_state: settings.needs_solve_state(),
        }
    }
}

/// One effect's entry in the table.
#[derive(Debug)]
pub struct EffectSlot {
    /// The effect entity.
    pub entity: Entity,
    /// Compiled settings.
    pub params: EffectParams,
    /// Counters.
    pub stats: EffectStats,
    /// Set by a hot reload that switched between a staggered and a whole-step integrator: the
    /// particles' velocities are converted at the next emit stage
    /// ([`crate::integrate::convert_staggered_velocities`]). `Some(true)`: now staggered.
    pub staggering_changed: Option<bool>,
    /// The [`Effect`]'s generation the parameters were compiled from.
    generation: u64,
}

/// Dense per-effect table, indexed by [`EffectId`]: what the per-particle systems read.
///
/// Rebuilt for an effect when its [`Effect`] changes; emptied when the effect entity is gone
/// (its final counters stay readable in [`EffectTable::retired`]).
#[derive(Resource, Debug, Default)]
pub struct EffectTable {
    slots: Vec<Option<EffectSlot>>,
    retired: Vec<(EffectId, EffectStats)>,
    next_id: u32,
}

impl EffectTable {
    /// Compiles `effect` into its slot, keeping the counters of the same effect entity's
    /// earlier entry.
    fn compile_slot(&mut self, id: EffectId, entity: Entity, effect: &Effect) {
        let i = id.index();
        if i >= self.slots.len() {
            self.slots.resize_with(i + 1, || None);
        }
        let old = self.slots[i].take();
        let params = EffectParams::compile(effect.settings());
        let staggered = params.integrator.is_staggered();
        let staggering_changed = old
            .as_ref()
            .filter(|o| o.entity == entity && o.params.integrator.is_staggered() != staggered)
            .map(|_| staggered);
        self.slots[i] = Some(EffectSlot {
            entity,
            params,
            stats: old
                .filter(|o| o.entity == entity)
                .map(|s| s.stats)
                .unwrap_or_default(),
            staggering_changed,
            generation: effect.generation,
        });
    }

    /// Reserves a new effect id.
    pub fn allocate_id(&mut self) -> EffectId {
        let id = EffectId(self.next_id);
        self.next_id += 1;
        id
    }

    /// The compiled settings of a live effect.
    #[must_use]
    #[inline]
    pub fn params(&self, id: EffectId) -> Option<&EffectParams> {
        self.slot(id).map(|s| &s.params)
    }

    /// The slot of a live effect.
    #[must_use]
    #[inline]
    pub fn slot(&self, id: EffectId) -> Option<&EffectSlot> {
        self.slots.get(id.index()).and_then(Option::as_ref)
    }

    /// The slot of a live effect, mutably.
    #[inline]
    pub fn slot_mut(&mut self, id: EffectId) -> Option<&mut EffectSlot> {
        self.slots.get_mut(id.index()).and_then(Option::as_mut)
    }

    /// Whether the effect is live.
    #[must_use]
    pub fn is_live(&self, id: EffectId) -> bool {
        self.slot(id).is_some()
    }

    /// Counters of a live effect.
    #[must_use]
    pub fn stats(&self, id: EffectId) -> Option<EffectStats> {
        self.slot(id).map(|s| s.stats)
    }

    /// Live effects, in id order.
    pub fn iter(&self) -> impl Iterator<Item = (EffectId, &EffectSlot)> {
        self.slots
            .iter()
            .enumerate()
            .filter_map(|(i, s)| s.as_ref().map(|s| (EffectId(i as u32), s)))
    }

    /// Live effects, in id order, mutably.
    pub fn iter_mut(&mut self) -> impl Iterator<Item = (EffectId, &mut EffectSlot)> {
        self.slots
            .iter_mut()
            .enumerate()
            .filter_map(|(i, s)| s.as_mut().map(|s| (EffectId(i as u32), s)))
    }

    /// Final counters of effects whose entity was despawned.
    #[must_use]
    pub fn retired(&self) -> &[(EffectId, EffectStats)] {
        &self.retired
    }

    /// Number of id slots (live or not): a bound for dense per-effect arrays.
    #[must_use]
    pub fn id_bound(&self) -> usize {
        self.slots.len()
    }
}

/// First system of the emit stage: compiles the settings of new and changed effects into the
/// table and retires the entries of effects whose entity is gone.
pub fn sync_effect_table(
    mut table: ResMut<EffectTable>,
    effects: Query<(Entity, &EffectId, &Effect)>,
) {
    let mut seen = vec![false; table.slots.len()];
    for (entity, &id, effect) in &effects {
        let i = id.index();
        if i >= table.slots.len() {
            table.slots.resize_with(i + 1, || None);
            seen.resize(i + 1, false);
        }
        seen[i] = true;
        let stale = match &table.slots[i] {
            Some(slot) => slot.entity != entity || slot.generation != effect.generation,
            None => true,
        };
        if stale {
            table.compile_slot(id, entity, effect);
        }
    }
    for (i, seen) in seen.into_iter().enumerate() {
        if !seen && let Some(slot) = table.slots[i].take() {
            table.retired.push((EffectId(i as u32), slot.stats));
        }
    }
}

/// Spawns an effect entity from settings (validated first, against the world's [`Budget`]) and
/// returns its entity and id.
/// Its emitters appear at the next emit stage.
pub fn spawn_effect(
    world: &mut World,
    settings: EffectSettings,
) -> Result<(Entity, EffectId), ValidationErrors> {
    let budget = world.get_resource::<Budget>().copied().unwrap_or_default();
    settings.validate_within(&budget)?;
    let effect = Effect {
        settings,
        generation: next_generation(),
    };
    let id = world.get_resource_or_init::<EffectTable>().allocate_id();
    let entity = world.spawn(id).id();
    // The table entry exists from the start: stats, and particles the game spawns into the
    // effect before its first step, are counted.
    world
        .resource_mut::<EffectTable>()
        .compile_slot(id, entity, &effect);
    world.entity_mut(entity).insert(effect);
    Ok((entity, id))
}

/// Replaces the settings of the live effect `effect` (hot reload), checked as
/// [`spawn_effect`] checks new ones (against the world's [`Budget`]) and, beyond what
/// [`Effect::set_settings`] can see, against the effect's live particles and spring
/// networks: a reload whose integrator and step are unstable for them (a cloth's springs under
/// an explicit method, say, after a reload that dropped its `structures:`) is refused with the
/// numbers, under the path `integrator`. On error nothing changes. Particles stay; emitters
/// keep their state.
pub fn reload_effect(
    world: &mut World,
    effect: EffectId,
    settings: EffectSettings,
) -> Result<(), ValidationErrors> {
    let budget = world.get_resource::<Budget>().copied().unwrap_or_default();
    settings.validate_within(&budget)?;
    let entity = {
        let mut q = world.query::<(Entity, &EffectId, &Effect)>();
        q.iter(world)
            .find(|(_, e, _)| **e == effect)
            .map(|(e, ..)| e)
    };
    let Some(entity) = entity else {
        return Err(ValidationErrors(vec![crate::validate::Issue {
            path: String::new(),
            message: format!("effect {} is not live", effect.0),
        }]));
    };
    // Network nodes are never culled: the live ones must fit the new capacity.
    let nodes = world
        .query_filtered::<&EffectId, With<crate::network::SpringNode>>()
        .iter(world)
        .filter(|e| **e == effect)
        .count() as u64;
    if nodes > u64::from(settings.capacity) {
        return Err(ValidationErrors(vec![crate::validate::Issue {
            path: "capacity".into(),
            message: format!(
                "capacity {} is below the effect's {nodes} live spring-network nodes, which are \
                 never culled",
                settings.capacity
            ),
        }]));
    }
    let verdict = advisor::effect_stability(world, effect, Some(&settings));
    if let Some(v) = verdict
        && !v.is_stable()
    {
        return Err(ValidationErrors(vec![crate::validate::Issue {
            path: "integrator".into(),
            message: format!(
                "with the effect's live particles and spring networks, {}",
                v.unstable_message(settings.integrator)
            ),
        }]));
    }
    if let Some(mut e) = world.get_mut::<Effect>(entity) {
        e.replace(settings);
    }
    Ok(())
}
