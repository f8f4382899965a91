//! The integrate stage's own data: each effect's compiled method ([`IntegrateParams`], in
//! [`PerEffect<IntegrateParams>`](crate::components::PerEffect)) and its solver counters
//! ([`SolverStats`], in `PerEffect<SolverStats>`), both owned by this stage, built by
//! [`IntegrateParams::compile`] when an effect is spawned or reloaded.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use super::{Integrator, Limit, Scheme, SolverSettings, StiffnessRates, Substeps};

/// What an effect's built-in per-particle forces declare to the implicit solves: their sums
/// in linear form, `F = m g - (s D + C) v + s D_w - K x + K_a` with the force stage's own
/// terms, plus the summed coupling of the wind fields. The Newton matrix takes
/// `dF/dx = -K I`, `dF/dv = -(s D + C + s D_f) I` from them, and the residual's scale their
/// magnitudes. Built by the force stage (`LinearForces::declared`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DeclaredForces {
    /// Total gravitational acceleration `g` (m/s^2).
    pub gravity: Vec3,
    /// Total air drag coefficient `D` (kg/s), scaled per particle by its cross-section `s`.
    pub drag: f32,
    /// `sum D_i w_i` (N): the drag force at rest (at cross-section 1).
    pub drag_wind: Vec3,
    /// Total damping `C` of the springs to fixed points (kg/s); not scaled.
    pub damping: f32,
    /// Total stiffness `K` of the springs to fixed points (N/m).
    pub stiffness: f32,
    /// `sum K_j p_j` (N): the spring force at the origin.
    pub stiffness_anchor: Vec3,
    /// Summed coupling `D_f` (kg/s) of the velocity fields acting as wind, scaled by `s`.
    pub wind_drag: f32,
}

impl DeclaredForces {
    /// The per-particle damping `s D + C` (kg/s) of the forces alone, at cross-section `s`.
    #[must_use]
    #[inline]
    pub fn drag_at(&self, s: f32) -> f32 {
        s * self.drag + self.damping
    }
}

/// An effect's settings compiled for the integrate stage (and the step planner).
#[derive(Clone, Debug, PartialEq)]
pub struct IntegrateParams {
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
    /// What the per-particle forces declare to the solves.
    pub declared: DeclaredForces,
    /// Whether the effect's particles carry the solve state ([`super::needs_solve_state`]).
    pub solve_state: bool,
    /// Set by a hot reload that switched between a staggered and a whole-step integrator: the
    /// particles' velocities are converted at the next emit stage
    /// ([`super::convert_staggered_velocities`]). `Some(true)`: now staggered.
    pub staggering_changed: Option<bool>,
}

/// The integrate stage's part of an effect's settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IntegrateSettings {
    /// Time integrator.
    pub integrator: Integrator,
    /// Solver tolerances.
    pub solver: SolverSettings,
    /// Substeps.
    pub substeps: Substeps,
    /// Compensated state updates.
    pub compensated: bool,
    /// The step the effect is authored for (s).
    pub dt: f64,
    /// Whether collisions run at a fixed time step of their own (each collision step needs
    /// the step's start state).
    pub collision_steps: bool,
}

impl IntegrateParams {
    /// Compiles the integrate stage's settings with the rates and declared forces the
    /// composer found (`previous`: the effect's entry before a hot reload, if any).
    #[must_use]
    pub fn compile(
        s: &IntegrateSettings,
        rates: StiffnessRates,
        declared: DeclaredForces,
        previous: Option<&Self>,
    ) -> Self {
        let staggered = s.integrator.is_staggered();
        Self {
            integrator: s.integrator,
            scheme: Scheme::of(s.integrator),
            solver: s.solver,
            substeps: s.substeps,
            compensated: s.compensated,
            dt: s.dt,
            rates,
            stable_cache: None,
            declared,
            solve_state: super::needs_solve_state(
                s.integrator,
                s.compensated,
                s.substeps,
                s.collision_steps,
            ),
            staggering_changed: previous
                .filter(|o| o.integrator.is_staggered() != staggered)
                .map(|_| staggered),
        }
    }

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
    pub(crate) fn record(&mut self, t: &super::solve::Tally, pass: u32) {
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
