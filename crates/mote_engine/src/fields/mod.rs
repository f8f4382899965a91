//! Advect stage: velocity fields `u(x, t)` and how they act on particles.
//!
//! A field ([`FieldSettings`]) is a sum of terms (superposition: divergence and curl add too),
//! times a [`Strength`] `s(t)`, restricted to an optional [`Region`]:
//! - [`FieldTerm::Constant`]: `u(x) = c`;
//! - [`FieldTerm::Expansion`]: `u = k f(r) (x - x0)` ([`ExpansionSettings`]);
//! - [`FieldTerm::Rotation`]: `u = f(r) omega x (x - x0)` ([`RotationSettings`]);
//! - [`FieldTerm::Perlin`]: Perlin vector noise ([`PerlinSettings`]);
//! - [`FieldTerm::Fourier`]: band-limited Fourier noise, exactly periodic, optionally
//!   divergence-free ([`fourier::FourierSettings`]);
//! - [`FieldTerm::CurlNoise`]: curl noise, the curl of a Perlin vector potential
//!   (divergence-free: no sinks where particles pile up), bent around [`curl::Ramp`]s so the
//!   flow does not enter solids ([`curl::CurlNoiseSettings`]; the Perlin with an analytic
//!   gradient it needs is [`gradient::GradientPerlin`]).
//!
//! `f` is a [`Falloff`] of the distance `r = |x - x0|` (none, linear, smooth with compact
//! support, inverse power); [`analytic`] has the formulas and their divergences and curls.
//!
//! How a field acts ([`FieldCoupling`], chosen per field):
//! - [`FieldCoupling::Wind`]: the field is air the particle is dragged by, the force
//!   `F = -s D_f (v - u(x, t))` (N) with the field's own coefficient `D_f` (kg/s) and the
//!   particle's [`CrossSection`] `s`. Stable for explicit methods while
//!   `dt (D + D_f) s / m < 2` (monotone for `<= 1`), `D` the effect's own drag. Outside its
//!   region a wind field exerts no force (the effect's own `Drag` is the still air).
//! - [`FieldCoupling::Kinematic`]: the particle moves with the field (smoke, dust, tracers):
//!   once per (sub)step, before the integrator, its velocity is set to the flow's average
//!   velocity over the step, `v = (Phi_dt(x) - x) / dt`, with `Phi_dt` the flow map of the sum
//!   of the effect's kinematic fields from `t` to `t + dt` by an [`AdvectionScheme`] (Euler,
//!   midpoint or RK4). With no forces, every integrator then moves the particle exactly to
//!   `Phi_dt(x)`; forces of the step act on top (their effect on velocity lasts one step, as
//!   a tracer's should). Outside its region a kinematic field moves nothing.

pub mod analytic;
pub mod baked;
pub mod batch;
pub mod curl;
pub mod fourier;
pub mod gradient;
pub(crate) mod perlin;
#[cfg(test)]
mod test_support;

pub use analytic::{ExpansionSettings, Falloff, Region, RotationSettings, Strength};
pub use baked::{BakeSettings, BakedGrid};
pub use perlin::{MAX_OCTAVES, PerlinSettings, PerlinVector};

use bevy_ecs::prelude::*;
use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::clock::SimClock;
use crate::collide::ColliderSettings;
use crate::components::{CrossSection, EffectId, Force, PerEffect, Position, Velocity};
use crate::forces::drag_force;
use crate::parallel::{Parallelism, for_each_table, par_for_slices};
use crate::plan::{IntegrationPasses, PassStatus};
use crate::validate::Validator;

/// One term of a velocity field.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum FieldTerm {
    /// `u(x) = c` (m/s).
    Constant(Vec3),
    /// Expansion or contraction `k f(r) (x - x0)`.
    Expansion(ExpansionSettings),
    /// Rotation `f(r) omega x (x - x0)`.
    Rotation(RotationSettings),
    /// Perlin vector noise.
    Perlin(PerlinSettings),
    /// Band-limited Fourier noise, exactly periodic ([`fourier::FourierSettings`]).
    Fourier(fourier::FourierSettings),
    /// Curl noise: the curl of a Perlin vector potential, divergence-free
    /// ([`curl::CurlNoiseSettings`]); bent around the field's `ramps`.
    CurlNoise(curl::CurlNoiseSettings),
}

/// How a kinematic field's flow map `Phi_dt(x)` (the solution of `x' = u(x, t)` over one
/// step) is computed. On a rigid rotation at `z = omega dt` per step the radius changes per
/// step by exactly `sqrt(1 + z^2)` (Euler), `sqrt(1 + z^4/4)` (midpoint) and
/// `sqrt(1 - z^6/72 + z^8/576)` (RK4).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum AdvectionScheme {
    /// `x + dt u(x, t)`: first order, one field sample.
    Euler,
    /// `x + dt u(x + dt/2 u(x, t), t + dt/2)`: second order, two samples.
    #[default]
    Midpoint,
    /// Classical Runge-Kutta: fourth order, four samples.
    Rk4,
}

/// How a field acts on the particles it covers.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum FieldCoupling {
    /// Drag toward the field's velocity: `F = -s drag (v - u(x, t))`.
    Wind {
        /// Coupling coefficient `D_f` (kg/s), >= 0.
        drag: f32,
    },
    /// The particle moves with the field: `v = (Phi_dt(x) - x) / dt` each (sub)step.
    Kinematic {
        /// How the flow map is integrated. Default `Midpoint`.
        #[serde(default)]
        scheme: AdvectionScheme,
    },
}

impl Default for FieldCoupling {
    fn default() -> Self {
        Self::Wind { drag: 1.0 }
    }
}

/// How a field's terms are evaluated.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub enum Sampling {
    /// Exactly, term by term, at every sample.
    #[default]
    Direct,
    /// From a grid the terms are baked onto ([`baked::BakedGrid`], trilinear), inside its
    /// bounds; exactly outside them. The grid is baked when the effect loads and, for terms
    /// that change over time, again every `refresh` seconds. Interpolation error
    /// `h^2/8 sum |d^2u/dx_i^2|` (`h` the cell size); trilinear sampling does not keep a
    /// divergence-free field exactly divergence-free at the cell scale.
    Baked(baked::BakeSettings),
}

/// A velocity field: the sum of its terms times its strength, within its region, and how it
/// acts.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldSettings {
    /// Terms, summed.
    pub velocity: Vec<FieldTerm>,
    /// How the field acts. Default `Wind(drag: 1.0)`.
    #[serde(default)]
    pub acts: FieldCoupling,
    /// Where the field acts. Default everywhere.
    #[serde(default)]
    pub region: Option<Region>,
    /// Strength over time, multiplying the velocity. Default `Constant(1.0)`.
    #[serde(default)]
    pub strength: Strength,
    /// Direct evaluation or a baked grid. Default `Direct`.
    #[serde(default)]
    pub sampling: Sampling,
    /// Solids the field's curl noise flows around and never into (Bridson's ramp: within
    /// `length` of a solid the potential's tangential part fades, so the velocity's normal
    /// part is 0 on the surface and the field stays divergence-free). Default none.
    #[serde(default)]
    pub ramps: Vec<curl::Ramp>,
    /// Also ramp the curl noise within this distance (m) of each of the effect's planes and
    /// solid spheres (boxes, capsules and hollow spheres have no ramp shape yet). Default none.
    #[serde(default)]
    pub collider_ramp: Option<f32>,
}

impl FieldSettings {
    /// Checks the terms, the coupling, the region and the strength.
    pub fn validate(&self, v: &mut Validator) {
        v.each("velocity", &self.velocity, |v, term| match term {
            FieldTerm::Constant(c) => {
                v.finite_vec3("Constant", *c);
            }
            FieldTerm::Expansion(e) => v.field("Expansion", |v| e.validate(v)),
            FieldTerm::Rotation(r) => v.field("Rotation", |v| r.validate(v)),
            FieldTerm::Perlin(p) => p.validate(v),
            FieldTerm::Fourier(f) => v.field("Fourier", |v| f.validate(v)),
            FieldTerm::CurlNoise(c) => v.field("CurlNoise", |v| c.validate(v)),
        });
        v.each("ramps", &self.ramps, |v, r| r.validate(v));
        if let Some(length) = self.collider_ramp {
            v.positive("collider_ramp", length.into());
        }
        v.field("acts", |v| match self.acts {
            FieldCoupling::Wind { drag } => v.non_negative("drag", drag.into()),
            FieldCoupling::Kinematic { .. } => {}
        });
        if let Some(region) = &self.region {
            v.field("region", |v| region.validate(v));
        }
        v.field("strength", |v| self.strength.validate(v));
        if let Sampling::Baked(b) = &self.sampling {
            v.field("sampling", |v| v.field("Baked", |v| b.validate(v)));
        }
    }
}

/// A field with its generators built.
#[derive(Clone, Debug)]
pub struct CompiledField {
    constant: Vec3,
    shaped: Vec<FieldTerm>,
    noise: Vec<PerlinVector>,
    fourier: Vec<fourier::FourierNoise>,
    curl: Vec<curl::CurlNoise>,
    ramps: Vec<curl::Ramp>,
    coupling: FieldCoupling,
    region: Option<Region>,
    strength: Strength,
    baked: Option<baked::BakedGrid>,
    /// Simulated time of the last bake (s).
    baked_at: f64,
}

impl CompiledField {
    /// Builds a field's generators.
    #[must_use]
    pub fn compile(s: &FieldSettings) -> Self {
        let mut out = Self {
            constant: Vec3::ZERO,
            shaped: Vec::new(),
            noise: Vec::new(),
            fourier: Vec::new(),
            curl: Vec::new(),
            ramps: s.ramps.clone(),
            coupling: s.acts,
            region: s.region,
            strength: s.strength.clone(),
            baked: None,
            baked_at: 0.0,
        };
        for term in &s.velocity {
            match term {
                FieldTerm::Constant(c) => out.constant += *c,
                FieldTerm::Expansion(_) | FieldTerm::Rotation(_) => out.shaped.push(*term),
                FieldTerm::Perlin(p) => out.noise.push(PerlinVector::new(p)),
                FieldTerm::Fourier(f) => out.fourier.push(fourier::FourierNoise::new(f)),
                FieldTerm::CurlNoise(c) => out.curl.push(curl::CurlNoise::new(c)),
            }
        }
        out.bake(s);
        out
    }

    /// Bakes the terms onto the field's grid, if it is sampled from one (at `t = 0`).
    fn bake(&mut self, s: &FieldSettings) {
        if let Sampling::Baked(b) = &s.sampling {
            let direct = self.clone();
            self.baked = Some(baked::BakedGrid::bake(b, |x| direct.direct_terms(x, 0.0)));
        }
    }

    /// Adds ramps around the effect's collider planes (`collider_ramp`) and re-bakes.
    pub fn ramp_colliders(&mut self, s: &FieldSettings, colliders: &[ColliderSettings]) {
        let Some(length) = s.collider_ramp else {
            return;
        };
        for c in colliders {
            match c {
                ColliderSettings::Plane(p) => self.ramps.push(curl::Ramp {
                    shape: curl::RampShape::Plane {
                        normal: p.normal,
                        offset: p.offset,
                    },
                    length,
                }),
                ColliderSettings::Sphere(s) if !s.hollow => self.ramps.push(curl::Ramp {
                    shape: curl::RampShape::Sphere {
                        center: s.center,
                        radius: s.radius,
                    },
                    length,
                }),
                // No ramp shape for the others yet: the flow is not bent around them.
                ColliderSettings::Sphere(_)
                | ColliderSettings::Box(_)
                | ColliderSettings::Capsule(_)
                | ColliderSettings::Heightfield(_) => {}
            }
        }
        self.bake(s);
    }

    /// Re-bakes a baked field whose terms change over time once `refresh` seconds have passed
    /// since its last bake; returns whether it did.
    pub fn refresh(&mut self, t: f64) -> bool {
        let Some(grid) = &self.baked else {
            return false;
        };
        let Some(every) = grid.settings().refresh else {
            return false;
        };
        if !self.terms_vary() || t - self.baked_at < every - crate::clock::TIME_SLACK {
            return false;
        }
        let mut grid = self.baked.take().expect("checked above");
        let direct = self.clone();
        grid.rebake(|x| direct.direct_terms(x, t));
        self.baked = Some(grid);
        self.baked_at = t;
        true
    }

    /// Whether the terms themselves (not the strength) change over time (evolving curl or
    /// Perlin noise).
    #[must_use]
    pub fn terms_vary(&self) -> bool {
        self.curl.iter().any(curl::CurlNoise::evolves)
            || self.noise.iter().any(PerlinVector::evolves)
    }

    /// The baked grid, if the field is baked.
    #[must_use]
    pub fn baked(&self) -> Option<&baked::BakedGrid> {
        self.baked.as_ref()
    }

    /// How the field acts.
    #[must_use]
    pub fn coupling(&self) -> FieldCoupling {
        self.coupling
    }

    /// Whether `x` is inside the field's region (everywhere without one).
    #[must_use]
    #[inline]
    pub fn covers(&self, x: Vec3) -> bool {
        self.region.is_none_or(|r| r.contains(x))
    }

    /// The sum of the field's terms at `x` and time `t` (m/s), before strength and region:
    /// from the baked grid inside its bounds, else exactly.
    #[must_use]
    #[inline]
    pub fn terms(&self, x: Vec3, t: f64) -> Vec3 {
        match &self.baked {
            Some(grid) if grid.contains(x) => grid.sample(x),
            _ => self.direct_terms(x, t),
        }
    }

    /// The sum of the field's terms at `x` (m/s), evaluated exactly.
    #[must_use]
    #[inline]
    pub fn direct_terms(&self, x: Vec3, t: f64) -> Vec3 {
        let mut u = self.constant;
        for term in &self.shaped {
            u += match term {
                FieldTerm::Expansion(e) => e.velocity(x),
                FieldTerm::Rotation(r) => r.velocity(x),
                _ => Vec3::ZERO,
            };
        }
        let u = self.noise.iter().fold(u, |u, n| u + n.sample(x, t));
        let u = self.fourier.iter().fold(u, |u, n| u + n.velocity(x));
        let t = t as f32;
        self.curl.iter().fold(u, |u, c| {
            u + if self.ramps.is_empty() {
                c.velocity(x, t)
            } else {
                c.velocity_ramped(x, t, &self.ramps)
            }
        })
    }

    /// The field's velocity `u(x, t) = s(t) sum terms(x)` inside its region, 0 outside (m/s).
    #[must_use]
    #[inline]
    pub fn velocity(&self, x: Vec3, t: f64) -> Vec3 {
        if self.covers(x) {
            self.strength.at(t) * self.terms(x, t)
        } else {
            Vec3::ZERO
        }
    }

    /// The force the field exerts on a particle at `x` moving at `v` at time `t` (N), with
    /// drag factor `s` ([`CrossSection`]): wind drags as `-s D_f (v - u(x, t))` inside its
    /// region; kinematic fields exert none.
    #[must_use]
    #[inline]
    pub fn force(&self, x: Vec3, v: Vec3, s: f32, t: f64) -> Vec3 {
        match self.coupling {
            FieldCoupling::Wind { drag } if self.covers(x) => {
                drag_force(s * drag, v, self.velocity(x, t))
            }
            FieldCoupling::Wind { .. } | FieldCoupling::Kinematic { .. } => Vec3::ZERO,
        }
    }
}

/// All velocity fields of an effect.
#[derive(Clone, Debug, Default)]
pub struct CompiledFields {
    /// Fields in preset order.
    pub fields: Vec<CompiledField>,
    /// How the kinematic fields' flow is integrated (the finest scheme any of them asks for),
    /// if there are any.
    pub kinematic: Option<AdvectionScheme>,
}

impl CompiledFields {
    /// Builds every field.
    #[must_use]
    pub fn compile(fields: &[FieldSettings]) -> Self {
        let compiled: Vec<CompiledField> = fields.iter().map(CompiledField::compile).collect();
        let kinematic = compiled
            .iter()
            .filter_map(|f| match f.coupling {
                FieldCoupling::Kinematic { scheme } => Some(scheme),
                FieldCoupling::Wind { .. } => None,
            })
            .max_by_key(|s| match s {
                AdvectionScheme::Euler => 0,
                AdvectionScheme::Midpoint => 1,
                AdvectionScheme::Rk4 => 2,
            });
        Self {
            fields: compiled,
            kinematic,
        }
    }

    /// Builds every field, with the ramps its `collider_ramp` asks for around `colliders`.
    #[must_use]
    pub fn compile_with_colliders(
        fields: &[FieldSettings],
        colliders: &[ColliderSettings],
    ) -> Self {
        let mut out = Self::compile(fields);
        for (f, s) in out.fields.iter_mut().zip(fields) {
            f.ramp_colliders(s, colliders);
        }
        out
    }

    /// Re-bakes the baked fields that are due at time `t` (s).
    pub fn refresh(&mut self, t: f64) {
        for f in &mut self.fields {
            f.refresh(t);
        }
    }

    /// Total coupling coefficient `sum D_f` of the wind fields (kg/s): their force's velocity
    /// derivative is `-s sum D_f I` (their position derivative, `D_f du/dx`, is not declared).
    #[must_use]
    #[inline]
    pub fn wind_drag(&self) -> f32 {
        self.fields
            .iter()
            .map(|f| match f.coupling {
                FieldCoupling::Wind { drag } => drag,
                FieldCoupling::Kinematic { .. } => 0.0,
            })
            .sum()
    }

    /// Whether any field acts as wind.
    #[must_use]
    pub fn has_wind(&self) -> bool {
        self.fields
            .iter()
            .any(|f| matches!(f.coupling, FieldCoupling::Wind { .. }))
    }

    /// Total force of the fields acting as wind on a particle of drag factor `s` at time `t`
    /// (N).
    #[must_use]
    #[inline]
    pub fn force(&self, x: Vec3, v: Vec3, s: f32, t: f64) -> Vec3 {
        self.fields
            .iter()
            .fold(Vec3::ZERO, |f, field| f + field.force(x, v, s, t))
    }

    /// The flow velocity of the kinematic fields at `x` and time `t` (m/s).
    #[must_use]
    #[inline]
    pub fn flow(&self, x: Vec3, t: f64) -> Vec3 {
        self.fields
            .iter()
            .filter(|f| matches!(f.coupling, FieldCoupling::Kinematic { .. }))
            .fold(Vec3::ZERO, |u, f| u + f.velocity(x, t))
    }

    /// The flow map `Phi_dt(x)` of the kinematic fields from `t` over `dt` by `scheme` (m).
    #[must_use]
    #[inline]
    pub fn flow_map(&self, scheme: AdvectionScheme, x: Vec3, t: f64, dt: f32) -> Vec3 {
        let h = f64::from(dt);
        match scheme {
            AdvectionScheme::Euler => x + dt * self.flow(x, t),
            AdvectionScheme::Midpoint => {
                let k1 = self.flow(x, t);
                x + dt * self.flow(x + 0.5 * dt * k1, t + 0.5 * h)
            }
            AdvectionScheme::Rk4 => {
                let k1 = self.flow(x, t);
                let k2 = self.flow(x + 0.5 * dt * k1, t + 0.5 * h);
                let k3 = self.flow(x + 0.5 * dt * k2, t + 0.5 * h);
                let k4 = self.flow(x + dt * k3, t + h);
                x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            }
        }
    }
}

/// What the Advect stage does to one effect's particles in this pass, worked out once per pass.
#[derive(Clone, Copy)]
struct AdvectPlan<'a> {
    fields: &'a CompiledFields,
    /// Time of the pass (s): the clock plus the substeps already taken.
    t: f64,
    /// The effect's (sub)step (s).
    dt: f32,
    /// The flow's scheme, when the kinematic velocity is set in this pass.
    kinematic: Option<AdvectionScheme>,
    /// Whether wind forces are added in this pass.
    wind: bool,
}

impl AdvectPlan<'_> {
    /// Advects one run of the effect's particles, batch by batch (see [`batch`]).
    fn run(&self, forces: &mut [Force], xs: &[Position], vs: &mut [Velocity], ss: &[CrossSection]) {
        const B: usize = batch::BATCH;
        let mut x = [Vec3::ZERO; B];
        let mut out = [Vec3::ZERO; B];
        let mut v = [Vec3::ZERO; B];
        let mut s = [0.0f32; B];
        let chunks = forces
            .chunks_mut(B)
            .zip(xs.chunks(B))
            .zip(vs.chunks_mut(B).zip(ss.chunks(B)));
        for ((fc, xc), (vc, sc)) in chunks {
            let n = xc.len();
            let (x, out) = (&mut x[..n], &mut out[..n]);
            for (x, p) in x.iter_mut().zip(xc) {
                *x = p.0;
            }
            if let Some(scheme) = self.kinematic {
                self.fields.flow_map_batch(scheme, x, self.t, self.dt, out);
                for ((v, o), x) in vc.iter_mut().zip(out.iter()).zip(x.iter()) {
                    v.0 = (*o - *x) / self.dt;
                }
            }
            if self.wind {
                let (v, s) = (&mut v[..n], &mut s[..n]);
                for ((v, s), (vp, sp)) in v.iter_mut().zip(s.iter_mut()).zip(vc.iter().zip(sc)) {
                    *v = vp.0;
                    *s = sp.0;
                }
                for (o, f) in out.iter_mut().zip(fc.iter()) {
                    *o = f.0;
                }
                self.fields.add_wind_force_batch(x, v, s, self.t, out);
                for (f, o) in fc.iter_mut().zip(out.iter()) {
                    f.0 = *o;
                }
            }
        }
    }
}

/// Advect stage, built-in part: adds each effect's wind fields' force (every force pass) and,
/// on the first pass of each (sub)step, sets the velocity of particles of effects with
/// kinematic fields to the flow's average velocity over the step. Reads position,
/// cross-section and the clock; writes force and velocity.
///
/// What to do for each effect is worked out once per pass; each table's particles are then
/// taken in runs of one effect and evaluated in batches ([`batch`]), split over the compute
/// pool.
#[allow(clippy::type_complexity)]
pub fn apply_velocity_fields(
    mut q: Query<(
        &mut Force,
        &Position,
        &mut Velocity,
        &CrossSection,
        &EffectId,
    )>,
    table: Res<PerEffect<CompiledFields>>,
    passes: Res<IntegrationPasses>,
    clock: Res<SimClock>,
    par: Res<Parallelism>,
) {
    let (time, substep) = (clock.time, f64::from(passes.substep));
    let mut plans: Vec<Option<AdvectPlan>> = vec![None; table.id_bound()];
    for (id, fields) in table.iter() {
        let (Some(ep), Some(plan)) = (passes.effect(id.index()), plans.get_mut(id.index())) else {
            continue;
        };
        if fields.fields.is_empty() || !passes.wants_forces(id.index()) {
            continue;
        }
        let kinematic = fields
            .kinematic
            .filter(|_| ep.status == PassStatus::Start && ep.dt > 0.0);
        let wind = fields.has_wind();
        if kinematic.is_some() || wind {
            *plan = Some(AdvectPlan {
                fields,
                t: time + substep * f64::from(ep.dt),
                dt: ep.dt,
                kinematic,
                wind,
            });
        }
    }
    if plans.iter().all(Option::is_none) {
        return;
    }
    let plans = &plans;
    for_each_table!(q, |(
        mut forces,
        positions,
        mut velocities,
        sections,
        effects,
    )| {
        let data = (
            forces.bypass_change_detection(),
            positions,
            velocities.bypass_change_detection(),
            sections,
            effects,
        );
        par_for_slices(
            par.parallel,
            data,
            |(mut forces, mut positions, mut velocities, mut sections, mut effects)| {
                // Runs of one effect: within a table, particles of an effect are mostly
                // contiguous (spawned together).
                while let Some(&first) = effects.first() {
                    let len = effects
                        .iter()
                        .position(|e| *e != first)
                        .unwrap_or(effects.len());
                    let (f, fr) = std::mem::take(&mut forces).split_at_mut(len);
                    let (x, xr) = positions.split_at(len);
                    let (v, vr) = std::mem::take(&mut velocities).split_at_mut(len);
                    let (s, sr) = sections.split_at(len);
                    if let Some(Some(plan)) = plans.get(first.index()) {
                        plan.run(f, x, v, s);
                    }
                    (forces, positions, velocities, sections) = (fr, xr, vr, sr);
                    effects = &effects[len..];
                }
            },
        );
    });
}

/// Emit stage: re-bakes the baked fields of each effect that are due at the step's start
/// ([`Sampling::Baked`]'s `refresh`). Reads the clock; writes the stage's compiled fields.
pub fn refresh_baked_fields(mut table: ResMut<PerEffect<CompiledFields>>, clock: Res<SimClock>) {
    let t = clock.time;
    for (_, fields) in table.iter_mut() {
        fields.refresh(t);
    }
}
