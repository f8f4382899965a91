//! The bookkeeping of force passes and substeps inside one step (see [`crate::integrate`]).

use bevy_ecs::prelude::*;

/// Most substeps of one step, for the integrator's substeps and fixed collision time
/// stepping alike.
pub const MAX_SUBSTEPS: u32 = 10_000;

/// Where one effect stands in the current substep.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PassStatus {
    /// Not stepping in this substep (it has fewer substeps, or is not planned).
    #[default]
    Idle,
    /// The next integrate pass is the substep's first: forces are at the start state.
    Start,
    /// Particles are iterating: the next pass re-evaluates forces at their iterates.
    Iterating,
    /// Every particle has its final state for this substep.
    Done,
}

/// One effect's plan and progress.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EffectPass {
    /// Substeps this step.
    pub substeps: u32,
    /// Substep length (s).
    pub dt: f32,
    /// Progress in the current substep.
    pub status: PassStatus,
    /// Particles (or networks) still iterating after the last pass.
    pub pending: u32,
}

/// Progress of the current step's force passes, read by the integrate and collide stages and
/// by the step driver.
#[derive(Resource, Clone, Debug, Default, PartialEq)]
pub struct IntegrationPasses {
    /// Current substep (0-based).
    pub substep: u32,
    /// Most substeps of any effect this step.
    pub substeps: u32,
    /// Force passes run in the current substep.
    pub pass: u32,
    /// Per effect, by [`EffectId`](crate::EffectId) index.
    pub effects: Vec<EffectPass>,
    /// Whether a step (or a single stage) is being driven: set by the planner, cleared when
    /// the driver returns.
    pub in_step: bool,
}

impl IntegrationPasses {
    /// The plan of an effect, if any.
    #[must_use]
    #[inline]
    pub fn effect(&self, index: usize) -> Option<&EffectPass> {
        self.effects.get(index)
    }

    /// Whether an effect steps in the current substep (collide stage).
    #[must_use]
    #[inline]
    pub fn steps(&self, index: usize) -> Option<f32> {
        self.effects
            .get(index)
            .filter(|e| e.status != PassStatus::Idle)
            .map(|e| e.dt)
    }

    /// Whether the force stages must evaluate the particles of effect `index` in the current
    /// pass: always outside a driven step; inside one, unless the effect is idle in this
    /// substep or already done with it (its forces then stay as last evaluated). Built-in force
    /// systems skip the others; a costly user force system can do the same.
    #[must_use]
    #[inline]
    pub fn wants_forces(&self, index: usize) -> bool {
        !self.in_step
            || self
                .effects
                .get(index)
                .is_none_or(|e| matches!(e.status, PassStatus::Start | PassStatus::Iterating))
    }

    /// Whether every effect wants forces this pass (the fast path of the force systems).
    #[must_use]
    pub fn all_want_forces(&self) -> bool {
        !self.in_step
            || self.effects.iter().all(|e| {
                e.substeps == 0 || matches!(e.status, PassStatus::Start | PassStatus::Iterating)
            })
    }

    /// Whether any effect needs forces at new iterates.
    #[must_use]
    pub fn needs_forces(&self) -> bool {
        self.effects
            .iter()
            .any(|e| e.status == PassStatus::Iterating)
    }

    /// Marks the effects that step in `substep` as starting it.
    pub fn begin_substep(&mut self, substep: u32) {
        self.substep = substep;
        self.pass = 0;
        for e in &mut self.effects {
            e.pending = 0;
            e.status = if substep < e.substeps {
                PassStatus::Start
            } else {
                PassStatus::Idle
            };
        }
    }
}

/// Particles a stage found unusable and left alone (spring-network nodes whose state would
/// poison their network's solve, [`crate::bounds::coupled_state_is_usable`]): the lifecycle
/// stage removes them, counted as invalid.
#[derive(Resource, Clone, Debug, Default)]
pub struct Condemned(pub bevy_ecs::entity::EntityHashSet);
