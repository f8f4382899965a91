//! Advect stage: velocity fields `u(x)` and how they act on particles.
//!
//! A field is a sum of terms (superposition: divergence and curl add too):
//! - [`FieldTerm::Constant`]: `u(x) = c`;
//! - [`FieldTerm::Perlin`]: Perlin vector noise ([`PerlinSettings`]).
//!
//! How it acts ([`FieldCoupling`]):
//! - [`FieldCoupling::Wind`]: the field is air the particle is dragged by, the force
//!   `F = -D_f (v - u(x))` (N) with the field's own coefficient `D_f` (kg/s). Stable for
//!   explicit methods while `dt (D + D_f) / m < 2` (monotone for `<= 1`), `D` the effect's own
//!   drag.

mod perlin;

pub use perlin::{MAX_OCTAVES, PerlinSettings, PerlinVector};

use bevy_ecs::prelude::*;
use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::components::{CrossSection, EffectId, Force, Position, Velocity};
use crate::effect::EffectTable;
use crate::forces::drag_force;
use crate::integrate::IntegrationPasses;
use crate::parallel::{Parallelism, for_each_table, par_for_slices};
use crate::validate::Validator;

/// One term of a velocity field.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum FieldTerm {
    /// `u(x) = c` (m/s).
    Constant(Vec3),
    /// Perlin vector noise.
    Perlin(PerlinSettings),
}

/// How a field acts on the particles it covers.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum FieldCoupling {
    /// Drag toward the field's velocity: `F = -drag (v - u(x))`.
    Wind {
        /// Coupling coefficient `D_f` (kg/s), >= 0.
        drag: f32,
    },
}

impl Default for FieldCoupling {
    fn default() -> Self {
        Self::Wind { drag: 1.0 }
    }
}

/// A velocity field: the sum of its terms, and how it acts.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldSettings {
    /// Terms, summed.
    pub velocity: Vec<FieldTerm>,
    /// How the field acts. Default `Wind(drag: 1.0)`.
    #[serde(default)]
    pub acts: FieldCoupling,
}

impl FieldSettings {
    /// Checks the terms and the coupling.
    pub fn validate(&self, v: &mut Validator) {
        v.each("velocity", &self.velocity, |v, term| match term {
            FieldTerm::Constant(c) => {
                v.finite_vec3("Constant", *c);
            }
            FieldTerm::Perlin(p) => p.validate(v),
        });
        v.field("acts", |v| match self.acts {
            FieldCoupling::Wind { drag } => v.non_negative("drag", drag.into()),
        });
    }
}

/// A field with its generators built.
#[derive(Clone, Debug)]
pub struct CompiledField {
    constant: Vec3,
    noise: Vec<PerlinVector>,
    coupling: FieldCoupling,
}

impl CompiledField {
    /// Builds a field's generators.
    #[must_use]
    pub fn compile(s: &FieldSettings) -> Self {
        let mut out = Self {
            constant: Vec3::ZERO,
            noise: Vec::new(),
            coupling: s.acts,
        };
        for term in &s.velocity {
            match term {
                FieldTerm::Constant(c) => out.constant += *c,
                FieldTerm::Perlin(p) => out.noise.push(PerlinVector::new(p)),
            }
        }
        out
    }

    /// The field's velocity `u(x)` (m/s).
    #[must_use]
    #[inline]
    pub fn velocity(&self, x: Vec3) -> Vec3 {
        self.noise
            .iter()
            .fold(self.constant, |u, n| u + n.sample(x))
    }

    /// The force the field exerts on a particle at `x` moving at `v` (N), with drag factor
    /// `s` ([`CrossSection`]): wind drags as `-s D_f (v - u(x))`.
    #[must_use]
    #[inline]
    pub fn force(&self, x: Vec3, v: Vec3, s: f32) -> Vec3 {
        match self.coupling {
            FieldCoupling::Wind { drag } => drag_force(s * drag, v, self.velocity(x)),
        }
    }
}

/// All velocity fields of an effect.
#[derive(Clone, Debug, Default)]
pub struct CompiledFields {
    /// Fields in preset order.
    pub fields: Vec<CompiledField>,
}

impl CompiledFields {
    /// Builds every field.
    #[must_use]
    pub fn compile(fields: &[FieldSettings]) -> Self {
        Self {
            fields: fields.iter().map(CompiledField::compile).collect(),
        }
    }

    /// Total coupling coefficient `sum D_f` of the wind fields (kg/s): their force's velocity
    /// derivative is `-sum D_f I` (their position derivative, `D_f du/dx`, is not declared).
    #[must_use]
    #[inline]
    pub fn wind_drag(&self) -> f32 {
        self.fields
            .iter()
            .map(|f| match f.coupling {
                FieldCoupling::Wind { drag } => drag,
            })
            .sum()
    }

    /// Total force of the fields acting as wind on a particle of drag factor `s` (N).
    #[must_use]
    #[inline]
    pub fn force(&self, x: Vec3, v: Vec3, s: f32) -> Vec3 {
        self.fields
            .iter()
            .fold(Vec3::ZERO, |f, field| f + field.force(x, v, s))
    }
}

/// Advect stage, built-in part: adds each effect's wind fields' force. Reads position,
/// velocity and cross-section; writes force.
pub fn apply_velocity_fields(
    mut q: Query<(&mut Force, &Position, &Velocity, &CrossSection, &EffectId)>,
    table: Res<EffectTable>,
    passes: Res<IntegrationPasses>,
    par: Res<Parallelism>,
) {
    let table = &*table;
    let passes = &*passes;
    if table
        .iter()
        .all(|(_, slot)| slot.params.fields.fields.is_empty())
    {
        return;
    }
    for_each_table!(q, |(
        mut forces,
        positions,
        velocities,
        sections,
        effects,
    )| {
        let data = (&mut *forces, positions, velocities, sections, effects);
        par_for_slices(
            par.parallel,
            data,
            |(forces, positions, velocities, sections, effects)| {
                let mut lookup = table.lookup();
                let items = forces
                    .iter_mut()
                    .zip(positions)
                    .zip(velocities)
                    .zip(sections.iter().zip(effects));
                for (((f, x), v), (s, e)) in items {
                    if let Some(p) = lookup.params(*e)
                        && !p.fields.fields.is_empty()
                        && passes.wants_forces(e.index())
                    {
                        f.0 += p.fields.force(x.0, v.0, s.0);
                    }
                }
            },
        );
    });
}
