//! [`MotePlugin`]: Mote in a Bevy app (feature `bevy_app`).

use bevy_app::{App, FixedUpdate, Plugin};
use bevy_ecs::intern::Interned;
use bevy_ecs::prelude::*;
use bevy_ecs::schedule::ScheduleLabel;

use crate::schedule::{MoteSystems, add_mote_systems};
use crate::simulation::{SimClock, install_resources};

/// Adds Mote's stages and systems to a schedule of the app (default `FixedUpdate`), and the
/// resources they read. Each run of that schedule is one Mote step of `dt` seconds: set
/// `dt` to the app's fixed time step (`Time<Fixed>` in bevy_time). Effects are spawned with
/// [`spawn_effect`](crate::spawn_effect) on the app's world.
pub struct MotePlugin {
    /// Schedule that runs Mote's step. Default `FixedUpdate`.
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
        app.edit_schedule(self.schedule, |schedule| {
            add_mote_systems(schedule);
            schedule.add_systems(
                advance_clock
                    .in_set(MoteSystems::Lifecycle)
                    .after(crate::lifecycle::lifecycle),
            );
        });
    }
}

/// Last system of a plugin-driven step: advances [`SimClock`] by one step.
fn advance_clock(mut clock: ResMut<SimClock>) {
    clock.step += 1;
    clock.time += clock.dt;
}
