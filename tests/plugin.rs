//! Bevy contract: `MotePlugin` puts Mote's stages into a Bevy app's fixed schedule; running that
//! schedule steps the effects exactly as `Simulation::step` does.

use bevy_app::{App, FixedUpdate};
use mote::MotePlugin;
use mote::prelude::*;
use mote::snapshot::state_hash;

#[test]
fn plugin_steps_match_simulation_steps() {
    let settings = mote::preset::fountain();
    let mut app = App::new();
    app.add_plugins(MotePlugin {
        dt: settings.dt,
        ..MotePlugin::default()
    });
    mote::spawn_effect(app.world_mut(), settings.clone()).unwrap();
    for _ in 0..60 {
        app.world_mut().run_schedule(FixedUpdate);
    }

    let mut sim = Simulation::new(StepConfig {
        dt: settings.dt,
        max_steps_per_frame: 8,
    })
    .unwrap();
    sim.spawn_effect(settings).unwrap();
    for _ in 0..60 {
        sim.step();
    }
    assert_eq!(app.world().resource::<SimClock>().step, 60);
    assert!(mote::snapshot::particles_by_id(app.world_mut()).len() > 1000);
    assert_eq!(state_hash(app.world_mut()), state_hash(sim.world_mut()));
}
