//! Integrate stage: advances velocity and position from `a = F / m`.
//!
//! The stage first saves `x(t)` in [`PreviousPosition`] (for the collide stage's average
//! velocity and for render interpolation), then applies the effect's [`Integrator`].
//!
//! Forces at other states. The two methods here evaluate forces once, at the current state, as
//! the force stages left them in [`Force`]. The built-in forces are also pure functions of the
//! particle's state ([`LinearForces::eval`](crate::forces::LinearForces::eval),
//! [`CompiledFields::force`](crate::fields::CompiledFields::force)), with their velocity
//! derivative, so a method can evaluate them at a predicted state. User force systems read the
//! live components; the multi-evaluation and implicit methods (a later step of Mote's plan)
//! will run the force stages again on a predicted state written into the live components and
//! restore the step's state afterwards, so user forces take part in every integrator without
//! the stage order changing.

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
