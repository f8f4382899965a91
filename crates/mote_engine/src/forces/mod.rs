//! Force stages: [`clear_forces`] zeroes the accumulator, then the accumulate stage adds each
//! effect's forces.
//!
//! Forces are kept as pure functions of a particle's state (`x`, `v`, `m`), compiled per effect
//! into [`LinearForces`], so an integrator can evaluate them at any state, not only the live
//! components, and can read their derivatives (here `dF/dv = -D I`, `dF/dx = 0`).

mod drag;
mod gravity;

pub use drag::drag_force;
pub use gravity::gravity_force;

use bevy_ecs::prelude::*;
use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::components::{EffectId, Force, Mass, Velocity};
use crate::effect::EffectTable;
use crate::parallel::{Parallelism, for_each_table, par_for_slices};
use crate::validate::Validator;

/// One force of an effect, as written in presets.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum ForceSettings {
    /// Uniform gravity `F = m g`; `g` in m/s^2, e.g. `(0.0, -9.81, 0.0)`.
    Gravity(Vec3),
    /// Linear drag `F = -D (v - v_wind)`.
    Drag {
        /// Drag coefficient `D` (kg/s), >= 0.
        coefficient: f32,
        /// Wind velocity `v_wind` (m/s). Default zero.
        #[serde(default)]
        wind: Vec3,
    },
}

impl ForceSettings {
    /// Checks the force's parameters.
    pub fn validate(&self, v: &mut Validator) {
        match *self {
            ForceSettings::Gravity(g) => {
                v.finite_vec3("Gravity", g);
            }
            ForceSettings::Drag { coefficient, wind } => {
                v.non_negative("coefficient", coefficient.into());
                v.finite_vec3("wind", wind);
            }
        }
    }
}

/// An effect's gravity and drag summed into one linear form:
///
/// `F(x, v, m) = m g - D v + D_w`, with `g = sum g_i`, `D = sum D_i`, `D_w = sum D_i w_i`,
///
/// which equals `sum m g_i - sum D_i (v - w_i)`. Stability (explicit Euler family): the drag
/// time scale is `m / D`; symplectic and forward Euler decay monotonically for
/// `dt D / m <= 1` and are stable for `dt D / m < 2`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LinearForces {
    /// Total gravitational acceleration `g` (m/s^2).
    pub gravity: Vec3,
    /// Total drag coefficient `D` (kg/s).
    pub drag: f32,
    /// `sum D_i w_i` (N): the drag force at rest.
    pub drag_wind: Vec3,
}

impl LinearForces {
    /// Sums the effect's force settings.
    #[must_use]
    pub fn compile(forces: &[ForceSettings]) -> Self {
        let mut out = Self::default();
        for force in forces {
            match *force {
                ForceSettings::Gravity(g) => out.gravity += g,
                ForceSettings::Drag { coefficient, wind } => {
                    out.drag += coefficient;
                    out.drag_wind += coefficient * wind;
                }
            }
        }
        out
    }

    /// The force on a particle of mass `m` (kg) moving at `v` (m/s), in newtons.
    #[must_use]
    #[inline]
    pub fn eval(&self, v: Vec3, m: f32) -> Vec3 {
        gravity_force(self.gravity, m) + self.drag_wind - self.drag * v
    }

    /// `dF/dv = -D` (times the identity), in kg/s, of these forces alone (a wind field adds its
    /// own `-D_f`): what implicit velocity solves need.
    #[must_use]
    #[inline]
    pub fn velocity_derivative(&self) -> f32 {
        -self.drag
    }
}

/// Clear-forces stage: `F = 0` for every particle.
pub fn clear_forces(mut q: Query<&mut Force>, par: Res<Parallelism>) {
    for_each_table!(q, |mut forces| {
        par_for_slices(par.parallel, &mut *forces, |forces| {
            forces.fill(Force(Vec3::ZERO));
        });
    });
}

/// Accumulate-forces stage, built-in part: adds each effect's [`LinearForces`] (gravity and
/// drag) in one pass. Reads velocity and mass; writes force.
pub fn accumulate_linear_forces(
    mut q: Query<(&mut Force, &Velocity, &Mass, &EffectId)>,
    table: Res<EffectTable>,
    par: Res<Parallelism>,
) {
    let table = &*table;
    for_each_table!(q, |(mut forces, velocities, masses, effects)| {
        let data = (&mut *forces, velocities, masses, effects);
        par_for_slices(
            par.parallel,
            data,
            |(forces, velocities, masses, effects)| {
                let mut lookup = table.lookup();
                for (((f, v), m), e) in forces.iter_mut().zip(velocities).zip(masses).zip(effects) {
                    if let Some(p) = lookup.params(*e) {
                        f.0 += p.forces.eval(v.0, m.0);
                    }
                }
            },
        );
    });
}
