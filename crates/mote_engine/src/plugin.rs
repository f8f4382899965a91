//! [`MotePlugin`]: Mote in a Bevy app (feature `bevy_app`).

use bevy_app::{App, FixedUpdate, Plugin, PreUpdate};
use bevy_ecs::intern::Interned;
use bevy_ecs::prelude::*;
use bevy_ecs::schedule::{ScheduleLabel, SingleThreadedExecutor};

use crate::schedule::{MoteSchedule, add_mote_systems};
use crate::simulation::{SimClock, StepConfig, StepError, advance_clock, install_resources};
use crate::step::run_step;

/// Adds Mote to a Bevy app (it needs bevy_time's `TimePlugin`, or the full engine's
/// `MinimalPlugins`/`DefaultPlugins`, for `FixedUpdate` to run at all): the resources, the [`MoteSchedule`] holding Mote's stages and
/// systems, and one system in the app's fixed schedule (default `FixedUpdate`) that runs a
/// whole Mote step per run, with the force passes and substeps the integrators need
/// ([`crate::step`]). Set `dt` to the app's fixed time step (`Time<Fixed>` in bevy_time).
///
/// Gameplay spawning: write [`EmitMessage`](crate::emit::EmitMessage)s with a
/// `MessageWriter`; they are applied at the next Mote step, in order.
///
/// Add your own systems to a stage with
/// `app.add_systems(MoteSchedule, my_force.in_set(MoteSystems::AccumulateForces))`. Effects
/// are spawned with [`spawn_effect`](crate::spawn_effect) on the app's world.
pub struct MotePlugin {
    /// Schedule whose every run is one Mote step. Default `FixedUpdate`.
    pub schedule: Interned<dyn ScheduleLabel>,
    /// Step length (s) of that schedule. Default 1/60.
    pub dt: f64,
}

impl Default for MotePlugin {
    fn default() -> Self {
        Self {
            schedule: FixedUpdate.intern(),
            dt: crate::clock::DEFAULT_DT,
        }
    }
}

impl MotePlugin {
    /// The plugin stepping `dt` (s) in `FixedUpdate`, checked: `dt` must lie in [1e-6, 10] s.
    pub fn new(dt: f64) -> Result<Self, StepError> {
        check_dt(dt)?;
        Ok(Self {
            dt,
            ..Self::default()
        })
    }
}

fn check_dt(dt: f64) -> Result<(), StepError> {
    crate::simulation::validate_config(&StepConfig {
        dt,
        ..StepConfig::default()
    })
}

/// Present when Mote does not step because its step was refused: a [`MotePlugin`] built with a
/// `dt` outside [1e-6, 10] s (NaN, 0 and negative included), or a [`SimClock::dt`] set to one
/// later. Nothing is emitted or moved while it is present; the plugin also prints the reason
/// to stderr once.
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub struct MotePluginError(pub StepError);

impl Plugin for MotePlugin {
    fn build(&self, app: &mut App) {
        if let Err(e) = check_dt(self.dt) {
            eprintln!("mote: MotePlugin does not step: {e}");
            app.insert_resource(MotePluginError(e));
            return;
        }
        install_resources(app.world_mut());
        app.world_mut().resource_mut::<SimClock>().dt = self.dt;
        let mut schedule = Schedule::new(MoteSchedule);
        schedule.set_executor(SingleThreadedExecutor::new());
        add_mote_systems(&mut schedule);
        app.add_schedule(schedule);
        app.add_systems(self.schedule, mote_step);
        // Gameplay requests as messages, moved into the queue every frame.
        app.add_message::<crate::emit::EmitMessage>();
        app.add_systems(PreUpdate, crate::emit::take_emit_messages);
    }
}

/// Runs one Mote step on the app's world and advances [`SimClock`]; steps nothing (and
/// records [`MotePluginError`]) while the clock's `dt` is outside [1e-6, 10] s.
pub fn mote_step(world: &mut World) {
    if let Err(e) = check_dt(world.resource::<SimClock>().dt) {
        if !world.contains_resource::<MotePluginError>() {
            eprintln!("mote: not stepping: {e}");
            world.insert_resource(MotePluginError(e));
        }
        return;
    }
    world.remove_resource::<MotePluginError>();
    run_step(world, &mut |w| w.run_schedule(MoteSchedule));
    advance_clock(world);
}
