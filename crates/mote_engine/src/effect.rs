//! Effects: the settings that act on a group of particles, and the per-step table the stage
//! systems read them from.
//!
//! An effect is an entity with an [`Effect`] (its [`EffectSettings`]) and an [`EffectId`].
//! Particles and emitters carry the same `EffectId`. Several effects live in one world, each
//! with its own settings. Settings are replaced at run time (hot reload) with
//! [`Effect::set_settings`], which validates them first; the particles stay, and the emit stage
//! recompiles the effect's entry in [`EffectTable`] on the next step.

use bevy_ecs::prelude::*;
use serde::{Deserialize, Serialize};

use crate::collide::{ColliderSettings, CompiledColliders};
use crate::components::EffectId;
use crate::emit::EmitterSettings;
use crate::fields::{CompiledFields, FieldSettings};
use crate::forces::{ForceSettings, LinearForces};
use crate::integrate::Integrator;
use crate::validate::{ValidationErrors, Validator};

/// Default fixed step of an effect (s): 1/60.
pub const DEFAULT_DT: f64 = 1.0 / 60.0;
/// Smallest fixed step accepted (s).
pub const MIN_DT: f64 = 1e-6;
/// Largest fixed step accepted (s).
pub const MAX_DT: f64 = 10.0;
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
            capacity: DEFAULT_CAPACITY,
            emitters: Vec::new(),
            forces: Vec::new(),
            fields: Vec::new(),
            colliders: Vec::new(),
        }
    }
}

impl EffectSettings {
    /// Checks every value: finite numbers, positive masses, lifetimes and dt, restitution in
    /// [0, 1], friction >= 0, ... Each problem names its field path.
    pub fn validate(&self) -> Result<(), ValidationErrors> {
        let mut v = Validator::new();
        v.positive("dt", self.dt);
        if self.dt > 0.0 && self.dt.is_finite() && !(MIN_DT..=MAX_DT).contains(&self.dt) {
            v.fail(
                "dt",
                format!("dt must lie in [{MIN_DT}, {MAX_DT}] s (got {})", self.dt),
            );
        }
        v.positive("duration", self.duration);
        v.each("emitters", &self.emitters, |v, e| e.validate(v));
        v.each("forces", &self.forces, |v, f| f.validate(v));
        v.each("fields", &self.fields, |v, f| f.validate(v));
        v.each("colliders", &self.colliders, |v, c| c.validate(v));
        if let Some(rate) = self.drag_rate()
            && self.dt.is_finite()
            && rate * self.dt >= 2.0
        {
            v.fail(
                "dt",
                format!(
                    "dt = {} s is unstable: the stiffest drag rate D/m is {rate:.4} 1/s and \
                     explicit Euler needs dt D/m < 2 (largest stable dt {:.6} s)",
                    self.dt,
                    2.0 / rate
                ),
            );
        }
        v.finish()
    }

    /// The largest drag rate `D/m` (1/s) any emitted particle can have: all drag coefficients
    /// (forces and wind fields) over the smallest emitted mass. `None` without drag or
    /// emitters, or when a value is not finite.
    #[must_use]
    pub fn drag_rate(&self) -> Option<f64> {
        let d = f64::from(crate::forces::LinearForces::compile(&self.forces).drag)
            + self
                .fields
                .iter()
                .map(|f| match f.acts {
                    crate::fields::FieldCoupling::Wind { drag } => f64::from(drag),
                })
                .sum::<f64>();
        let m = self
            .emitters
            .iter()
            .map(|e| f64::from(e.mass.min()))
            .fold(f64::INFINITY, f64::min);
        let rate = d / m;
        (d > 0.0 && m > 0.0 && rate.is_finite()).then_some(rate)
    }

    /// Advice that does not make the settings invalid: a step where explicit drag decay is
    /// not monotone (`1 <= dt D/m < 2`: the velocity overshoots and oscillates in sign).
    #[must_use]
    pub fn advisories(&self) -> Vec<crate::validate::Issue> {
        let mut out = Vec::new();
        if let Some(rate) = self.drag_rate() {
            let d = rate * self.dt;
            if (1.0..2.0).contains(&d) {
                out.push(crate::validate::Issue {
                    path: "dt".into(),
                    message: format!(
                        "dt D/m = {d:.3}: drag decay is not monotone (velocity flips sign each \
                         step) for dt D/m > 1; largest monotone dt {:.6} s",
                        1.0 / rate
                    ),
                });
            }
        }
        out
    }
}

/// The effect component: its settings, only replaceable through validation.
#[derive(Component, Clone, Debug)]
pub struct Effect {
    settings: EffectSettings,
}

impl Effect {
    /// An effect from valid settings.
    pub fn new(settings: EffectSettings) -> Result<Self, ValidationErrors> {
        settings.validate()?;
        Ok(Self { settings })
    }

    /// The current settings.
    #[must_use]
    pub fn settings(&self) -> &EffectSettings {
        &self.settings
    }

    /// Replaces the settings (hot reload) after validating them; on error nothing changes.
    /// Particles are kept; emitters keep their state by index.
    pub fn set_settings(&mut self, settings: EffectSettings) -> Result<(), ValidationErrors> {
        settings.validate()?;
        self.settings = settings;
        Ok(())
    }
}

/// Counters of one effect, kept by the emit and lifecycle stages.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct EffectStats {
    /// Particles alive after the last stage that changed the count.
    pub alive: u32,
    /// Particles spawned.
    pub spawned: u64,
    /// Particles despawned at the end of their lifetime.
    pub expired: u64,
    /// Particles despawned because the effect was over capacity (oldest first).
    pub culled: u64,
    /// Particles removed because their state was not finite, or their mass not positive.
    pub invalid: u64,
    /// Particles not emitted because the effect was at capacity.
    pub refused: u64,
}

impl EffectStats {
    /// All particles despawned for any reason.
    #[must_use]
    pub fn despawned(&self) -> u64 {
        self.expired + self.culled + self.invalid
    }
}

/// An effect's settings compiled for the per-particle systems.
#[derive(Clone, Debug)]
pub struct EffectParams {
    /// Time integrator.
    pub integrator: Integrator,
    /// Capacity (particles).
    pub capacity: u32,
    /// The force stage's forces in linear form `F = m g - D v + D w`.
    pub forces: LinearForces,
    /// Velocity fields with their noise generators built.
    pub fields: CompiledFields,
    /// Colliders.
    pub colliders: CompiledColliders,
}

impl EffectParams {
    /// Compiles validated settings.
    #[must_use]
    pub fn compile(settings: &EffectSettings) -> Self {
        Self {
            integrator: settings.integrator,
            capacity: settings.capacity,
            forces: LinearForces::compile(&settings.forces),
            fields: CompiledFields::compile(&settings.fields),
            colliders: CompiledColliders::compile(&settings.colliders),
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

    /// Final counters of effects whose entity was despawned.
    #[must_use]
    pub fn retired(&self) -> &[(EffectId, EffectStats)] {
        &self.retired
    }

    /// A cursor for per-particle loops that caches the last effect looked up (particles of one
    /// effect tend to sit together in a table).
    #[must_use]
    #[inline]
    pub fn lookup(&self) -> EffectLookup<'_> {
        EffectLookup {
            table: self,
            last: None,
        }
    }

    /// Number of id slots (live or not): a bound for dense per-effect arrays.
    #[must_use]
    pub fn id_bound(&self) -> usize {
        self.slots.len()
    }
}

/// See [`EffectTable::lookup`].
pub struct EffectLookup<'a> {
    table: &'a EffectTable,
    last: Option<(EffectId, Option<&'a EffectParams>)>,
}

impl<'a> EffectLookup<'a> {
    /// The compiled settings of a live effect.
    #[inline]
    pub fn params(&mut self, id: EffectId) -> Option<&'a EffectParams> {
        match self.last {
            Some((last, params)) if last == id => params,
            _ => {
                let params = self.table.params(id);
                self.last = Some((id, params));
                params
            }
        }
    }
}

/// First system of the emit stage: compiles the settings of new and changed effects into the
/// table and retires the entries of effects whose entity is gone.
pub fn sync_effect_table(
    mut table: ResMut<EffectTable>,
    effects: Query<(Entity, &EffectId, Ref<Effect>)>,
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
            Some(slot) => slot.entity != entity || effect.is_changed(),
            None => true,
        };
        if stale {
            let stats = table.slots[i].take().map(|s| s.stats).unwrap_or_default();
            table.slots[i] = Some(EffectSlot {
                entity,
                params: EffectParams::compile(effect.settings()),
                stats,
            });
        }
    }
    for (i, seen) in seen.into_iter().enumerate() {
        if !seen && let Some(slot) = table.slots[i].take() {
            table.retired.push((EffectId(i as u32), slot.stats));
        }
    }
}

/// Spawns an effect entity from settings (validated first) and returns its entity and id.
/// Its emitters appear at the next emit stage.
pub fn spawn_effect(
    world: &mut World,
    settings: EffectSettings,
) -> Result<(Entity, EffectId), ValidationErrors> {
    let effect = Effect::new(settings)?;
    let id = world.get_resource_or_init::<EffectTable>().allocate_id();
    let entity = world.spawn((effect, id)).id();
    Ok((entity, id))
}
