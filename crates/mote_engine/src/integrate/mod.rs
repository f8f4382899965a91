//! Integrate stage: advances velocity and position from `a = F / m`.
//!
//! The stage first saves `x(t)` in [`PreviousPosition`] (for the collide stage's average
//! velocity and for render interpolation), then applies the effect's [`Integrator`].
//!
//! Methods that need forces at a state other than the current one (predictor steps, implicit
//! solves) evaluate the effect's force kernels (pure functions of `x`, `v`, `m`, see
//! [`LinearForces`](crate::forces::LinearForces)) at that state; the stage order does not
//! change.

mod euler;

pub use euler::{forward_euler, symplectic_euler};

use bevy_ecs::prelude::*;
use serde::{Deserialize, Serialize};

use crate::components::{EffectId, Force, Mass, Position, PreviousPosition, Velocity};
use crate::effect::EffectTable;
use crate::parallel::{Parallelism, for_each_table, par_for_slices};
use crate::simulation::SimClock;

/// Time integrator of an effect.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Integrator {
    /// Symplectic Euler, velocity first ([`symplectic_euler`]).
    #[default]
    SymplecticEuler,
    /// Forward Euler ([`forward_euler`]).
    ForwardEuler,
}

impl Integrator {
    /// Every integrator.
    pub const ALL: [Integrator; 2] = [Integrator::SymplecticEuler, Integrator::ForwardEuler];

    /// Whether the velocity the method stores after a step is the step's average velocity
    /// `(x(t + dt) - x(t)) / dt` (the collide stage then responds on it directly).
    #[must_use]
    pub fn velocity_is_average(self) -> bool {
        match self {
            Integrator::SymplecticEuler => true,
            Integrator::ForwardEuler => false,
        }
    }
}

/// Integrate stage, built-in part. Reads force and mass; writes position, previous position and
/// velocity.
pub fn integrate_particles(
    mut q: Query<(
        &mut Position,
        &mut PreviousPosition,
        &mut Velocity,
        &Force,
        &Mass,
        &EffectId,
    )>,
    table: Res<EffectTable>,
    clock: Res<SimClock>,
    par: Res<Parallelism>,
) {
    let table = &*table;
    let dt = clock.dt as f32;
    for_each_table!(q, |(mut xs, mut prevs, mut vs, fs, ms, effects)| {
        let data = (&mut *xs, &mut *prevs, &mut *vs, fs, ms, effects);
        par_for_slices(par.parallel, data, |(xs, prevs, vs, fs, ms, effects)| {
            let mut lookup = table.lookup();
            let items = xs.iter_mut().zip(prevs.iter_mut()).zip(vs.iter_mut());
            for ((((x, prev), v), (f, m)), e) in items.zip(fs.iter().zip(ms)).zip(effects) {
                let Some(p) = lookup.params(*e) else {
                    continue;
                };
                prev.0 = x.0;
                let a = f.0 / m.0;
                let (nx, nv) = match p.integrator {
                    Integrator::SymplecticEuler => symplectic_euler(x.0, v.0, a, dt),
                    Integrator::ForwardEuler => forward_euler(x.0, v.0, a, dt),
                };
                x.0 = nx;
                v.0 = nv;
            }
        });
    });
}
