//! [`MotePlugin`]: Mote in a Bevy app (feature `bevy_app`).

use bevy_app::{App, FixedUpdate, Plugin};
use bevy_ecs::intern::Interned;
use bevy_ecs::prelude::*;
use bevy_ecs::schedule::{ScheduleLabel, SingleThreadedExecutor};

use crate::schedule::{MoteSchedule, add_mote_systems};
use crate::simulation::{SimClock, advance_clock, install_resources};
use crate::step::run_step;

/// Adds Mote to a Bevy app: the resources, the [`MoteSchedule`] holding Mote's stages and
/// systems, and one system in the app's fixed schedule (default `FixedUpdate`) that runs a
/// whole Mote step per run, with the force passes and substeps the integrators need
/// ([`crate::step`]). Set `dt` to the app's fixed time step (`Time<Fixed>` in bevy_time).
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
            dt: crate::effect::DEFAULT_DT,
        }
    }
}

impl Plugin for MotePlugin {
    fn build(&self, app: &mut App) {
        install_resources(app.world_mut());
        app.world_mut().resource_mut::<SimClock>().dt = self.dt;
        let mut schedule = Schedule::new(MoteSchedule);
        schedule.set_executor(SingleThreadedExecutor::new());
        add_mote_systems(&mut schedule);
        app.add_schedule(schedule);
        app.add_systems(self.schedule, mote_step);
    }
}

/// Runs one Mote step on the app's world and advances [`SimClock`].
pub fn mote_step(world: &mut World) {
    run_step(world, &mut |w| w.run_schedule(MoteSchedule));
    advance_clock(world);
}
