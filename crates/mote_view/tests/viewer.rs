//! The viewer's game loop without a window: a headless run draws exactly what the offline
//! renderer draws at the same frame; pause, one step, one stage at a time and restart do what
//! their keys say; the orbit camera passes through the fitted camera; a saved edit of the
//! preset reloads within a frame and keeps the particles.

use std::time::{Duration, Instant};

use mote_engine::snapshot::particles_by_id;
use mote_engine::{MoteSystems, Simulation, StepConfig};
use mote_preset::load_preset;
use mote_render::{Movie, MovieOptions};
use mote_view::{Command, FPS, STAGES, Viewer};

fn preset(name: &str) -> String {
    format!("{}/../../assets/presets/{name}", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn a_headless_run_draws_what_the_offline_renderer_draws() {
    let settings = load_preset(preset("sparks.ron")).unwrap();
    let frames = 30;
    let mut viewer = Viewer::new(settings.clone(), 320, 240, frames, None).unwrap();
    for _ in 0..frames {
        viewer.frame(1.0 / FPS).unwrap();
    }
    let mut movie = Movie::new(
        settings,
        &MovieOptions {
            width: 320,
            height: 240,
            fps: FPS,
            seconds: Some(frames as f64 / FPS),
            ..MovieOptions::default()
        },
    )
    .unwrap();
    for _ in 0..frames {
        movie.advance().unwrap();
    }
    let offline = movie.render().clone();
    let live = viewer.render().clone();
    assert_eq!((live.width, live.height), (320, 240));
    assert!(
        live.rgb == offline.rgb,
        "the viewer's frame differs from the offline render"
    );
    // Something is drawn: not every pixel is the background's.
    let first = &live.rgb[..3];
    assert!(live.rgb.chunks(3).any(|p| p != first));
}

#[test]
fn pause_step_stage_and_restart_do_what_their_keys_say() {
    let settings = load_preset(preset("fountain.ron")).unwrap();
    let mut viewer = Viewer::new(settings.clone(), 160, 120, 10, None).unwrap();
    for _ in 0..5 {
        viewer.frame(1.0 / FPS).unwrap();
    }
    let step = viewer.simulation().clock().step;
    assert!(
        step >= 4,
        "60 Hz frames at dt 1/60 step about once each: {step}"
    );

    // Paused: frames go by, the simulation does not.
    viewer.command(Command::Pause).unwrap();
    for _ in 0..3 {
        viewer.frame(1.0 / FPS).unwrap();
    }
    assert!(viewer.is_paused());
    assert_eq!(viewer.simulation().clock().step, step);

    // `.`: exactly one step, the same as `Simulation::step` on a twin.
    let mut twin = Simulation::new(StepConfig {
        dt: settings.dt,
        max_steps_per_frame: 8,
    })
    .unwrap();
    twin.spawn_effect(settings.clone()).unwrap();
    for _ in 0..=step {
        twin.step();
    }
    viewer.command(Command::Step).unwrap();
    assert_eq!(viewer.simulation().clock().step, step + 1);
    assert_eq!(
        particles_by_id(viewer.simulation_mut().world_mut()),
        particles_by_id(twin.world_mut())
    );

    // `,` seven times: each stage in order, the clock moving only after the last; together
    // one step, identical to the twin's next step.
    for (i, stage) in STAGES.iter().enumerate() {
        viewer.command(Command::Stage).unwrap();
        assert_eq!(viewer.last_stage(), Some(*stage));
        let want = if i + 1 == STAGES.len() {
            step + 2
        } else {
            step + 1
        };
        assert_eq!(viewer.simulation().clock().step, want, "after {stage:?}");
    }
    assert_eq!(STAGES[0], MoteSystems::Emit);
    twin.step();
    assert_eq!(
        particles_by_id(viewer.simulation_mut().world_mut()),
        particles_by_id(twin.world_mut())
    );

    // `.` in the middle of a stage walk finishes that step.
    viewer.command(Command::Stage).unwrap();
    viewer.command(Command::Stage).unwrap();
    viewer.command(Command::Step).unwrap();
    twin.step();
    assert_eq!(viewer.simulation().clock().step, step + 3);
    assert_eq!(
        particles_by_id(viewer.simulation_mut().world_mut()),
        particles_by_id(twin.world_mut())
    );

    // `r`: back to time 0, no particles.
    viewer.command(Command::Restart).unwrap();
    assert_eq!(viewer.simulation().clock().step, 0);
    assert!(particles_by_id(viewer.simulation_mut().world_mut()).is_empty());
}

#[test]
fn the_orbit_passes_through_the_fitted_camera_and_turns_about_its_target() {
    let settings = load_preset(preset("sparks.ron")).unwrap();
    let mut viewer = Viewer::new(settings, 160, 120, 10, None).unwrap();
    let orbit = viewer.orbit();
    let before = viewer.render().clone();
    // The orbit's distance is kept by turning; zooming in by one notch divides it by 1.1.
    viewer.drag(40.0, 10.0);
    let turned = viewer.orbit();
    assert!((turned.distance - orbit.distance).abs() < 1e-6);
    assert!((turned.yaw - (orbit.yaw - 0.4)).abs() < 1e-6);
    assert!((turned.pitch - (orbit.pitch + 0.1)).abs() < 1e-6);
    assert!((turned.position() - turned.target).length() - orbit.distance < 1e-4);
    viewer.zoom(1.0);
    assert!((viewer.orbit().distance - orbit.distance / 1.1).abs() < 1e-5);
    // The picture changes with the camera.
    assert!(viewer.render().rgb != before.rgb);
}

#[test]
fn a_saved_edit_reloads_within_a_frame_and_a_broken_one_is_shown() {
    let dir = std::env::temp_dir().join(format!("mote_view_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("fountain.ron");
    let text = std::fs::read_to_string(preset("fountain.ron")).unwrap();
    std::fs::write(&path, &text).unwrap();
    let settings = load_preset(&path).unwrap();
    let mut viewer = Viewer::new(settings, 160, 120, 10, Some(&path)).unwrap();
    for _ in 0..10 {
        viewer.frame(1.0 / FPS).unwrap();
    }
    let alive = particles_by_id(viewer.simulation_mut().world_mut()).len();
    assert!(alive > 0);
    std::fs::write(&path, text.replace("rate: 1500.0", "rate: 3000.0")).unwrap();
    let start = Instant::now();
    while viewer.message().is_none() {
        assert!(start.elapsed() < Duration::from_secs(5), "no reload in 5 s");
        std::thread::sleep(Duration::from_millis(10));
        viewer.command(Command::Pause).unwrap();
        viewer.frame(0.0).unwrap();
        viewer.command(Command::Pause).unwrap();
    }
    assert!(
        viewer.message().unwrap().starts_with("reloaded"),
        "{:?}",
        viewer.message()
    );
    // Every particle is still there.
    assert_eq!(
        particles_by_id(viewer.simulation_mut().world_mut()).len(),
        alive
    );
    // A broken edit: the message names the place, the effect runs on.
    std::fs::write(&path, text.replace("capacity: 20000", "capacity: -3")).unwrap();
    let start = Instant::now();
    while !viewer.message().unwrap().contains("refused") {
        assert!(start.elapsed() < Duration::from_secs(5), "no report in 5 s");
        std::thread::sleep(Duration::from_millis(10));
        viewer.frame(1.0 / FPS).unwrap();
    }
    let m = viewer.message().unwrap().to_owned();
    assert!(m.contains("fountain.ron:") && m.contains("capacity"), "{m}");
    let step = viewer.simulation().clock().step;
    viewer.frame(1.0 / FPS).unwrap();
    assert!(
        viewer.simulation().clock().step > step,
        "the old effect keeps running"
    );
    std::fs::remove_dir_all(&dir).ok();
}
