//! # mote_view
//!
//! `mote view PRESET`: Mote embedded in a real game loop, with a window.
//!
//! Each displayed frame feeds the wall-clock time since the last one to
//! [`Simulation::advance`] (fixed steps inside; time beyond `max_steps_per_frame` is dropped
//! and counted), extracts the particles at the returned interpolation factor `alpha`
//! ([`Extraction`]), draws them with [`mote_render`] and copies the pixels into the window.
//! This is the complete example the README's game-loop section points to: [`Viewer`] is the
//! loop's state (simulation, camera, input), independent of any window, and [`run`] the
//! winit application around it.
//!
//! **Window.** winit 0.30 with softbuffer 0.4, on X11 (both load libX11 at run time, so the
//! build links against nothing; Wayland sessions run it through XWayland). Chosen over minifb
//! because winit is the windowing crate of the Rust game ecosystem (Bevy's), so the event loop
//! here is the one a game has; softbuffer gives the CPU framebuffer to blit
//! [`mote_render`]'s image into without a GPU.
//!
//! **Keys.** Space pauses; `.` runs one step; `,` runs one stage at a time and shows which
//! ([`Simulation::run_stage`]; after the lifecycle stage the clock moves on); `r` restarts;
//! `h` shows the keys; Escape or `q` quits. Left-drag orbits the camera about its target,
//! the wheel zooms.
//!
//! **Hot reload.** The preset file is watched ([`PresetWatcher`]); a saved edit is applied to
//! the running effect at once, keeping its particles, and an edit that does not parse or
//! validate leaves the effect running and shows its `file:line:col` on screen.
//!
//! **Headless runs.** With `frames: Some(n)` every frame advances exactly `1/60` s, so the run
//! is deterministic: the screenshot after `n` frames is byte-identical to
//! [`mote_render::Movie`]'s frame `n` at 60 fps (same camera, same overlay). CI runs it under
//! Xvfb.

use std::num::NonZeroU32;
use std::path::{Path, PathBuf};
use std::rc::Rc;
use std::time::Instant;

use glam::Vec3;
use mote_engine::extract::Extraction;
use mote_engine::{EffectId, EffectSettings, MoteSystems, Simulation};
use mote_preset::{PresetError, PresetWatcher};
use mote_render::camera::Camera;
use mote_render::movie::pilot_bounds;
use mote_render::text::{draw_text, font};
use mote_render::{Image, Overlay, RenderError, RenderOptions, Renderer};
use winit::application::ApplicationHandler;
use winit::event::{ElementState, MouseButton, MouseScrollDelta, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::keyboard::{Key, NamedKey};
use winit::window::{Window, WindowId};

/// The display rate of headless runs and of the camera's fitting run (frames per second).
pub const FPS: f64 = 60.0;

/// Longest wall-clock frame time fed to the simulation (s): a stall (a breakpoint, a dragged
/// window) is not caught up with.
pub const MAX_FRAME_DT: f64 = 0.25;

/// The stages in their order, as `,` walks them.
pub const STAGES: [MoteSystems; 7] = MoteSystems::ALL;

/// What can go wrong in the viewer.
#[derive(Debug, thiserror::Error)]
pub enum ViewError {
    /// The preset could not be loaded or watched.
    #[error("{0}")]
    Preset(#[from] PresetError),
    /// Drawing or writing a picture failed.
    #[error("{0}")]
    Render(#[from] RenderError),
    /// The engine refused the effect or the step.
    #[error("{0}")]
    Engine(String),
    /// The window could not be opened or drawn into.
    #[error("window: {0}")]
    Window(String),
}

/// How the viewer runs.
#[derive(Clone, Debug, PartialEq)]
pub struct ViewOptions {
    /// The preset file (watched for edits).
    pub preset: PathBuf,
    /// Window width (px).
    pub width: u32,
    /// Window height (px).
    pub height: u32,
    /// Headless run: exactly `1/60` s per frame, for this many frames (then the screenshot).
    pub frames: Option<u64>,
    /// Where to write the frame after `frames` frames (without the viewer's own text).
    pub screenshot: Option<PathBuf>,
    /// Close the window after `frames` frames.
    pub exit: bool,
}

/// The orbit camera: a target, a distance and two angles.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Orbit {
    /// The point looked at (m).
    pub target: Vec3,
    /// Distance from it (m), > 0.
    pub distance: f32,
    /// Angle about +y (rad), from +z towards +x.
    pub yaw: f32,
    /// Elevation (rad), in (-1.5, 1.5).
    pub pitch: f32,
    /// Vertical field of view (degrees).
    pub fov_y: f32,
}

impl Orbit {
    /// The orbit through a camera's position and target.
    #[must_use]
    pub fn of(camera: &Camera) -> Self {
        let d = camera.position() - camera.target();
        let distance = d.length().max(1e-3);
        Self {
            target: camera.target(),
            distance,
            yaw: d.x.atan2(d.z),
            pitch: (d.y / distance).clamp(-1.0, 1.0).asin(),
            fov_y: camera.fov_y(),
        }
    }

    /// The camera position: `target + distance (cos p sin y, sin p, cos p cos y)`.
    #[must_use]
    pub fn position(&self) -> Vec3 {
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        self.target + self.distance * Vec3::new(cp * sy, sp, cp * cy)
    }

    /// Turns by a mouse drag of `(dx, dy)` pixels (0.01 rad a pixel).
    pub fn drag(&mut self, dx: f32, dy: f32) {
        self.yaw -= 0.01 * dx;
        self.pitch = (self.pitch + 0.01 * dy).clamp(-1.5, 1.5);
    }

    /// Zooms by `lines` wheel notches: each divides the distance by 1.1 (towards the target).
    pub fn zoom(&mut self, lines: f32) {
        self.distance = (self.distance * 1.1f32.powf(-lines)).clamp(1e-2, 1e5);
    }
}

/// A key the viewer acts on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Command {
    /// Pause or resume.
    Pause,
    /// One whole step.
    Step,
    /// The next stage.
    Stage,
    /// Back to time 0 with the current settings.
    Restart,
    /// Show or hide the keys.
    Help,
}

/// The game loop's state: simulation, camera, input, reload; no window.
pub struct Viewer {
    settings: EffectSettings,
    sim: Simulation,
    effect: EffectId,
    renderer: Renderer,
    orbit: Orbit,
    camera_dirty: bool,
    extraction: Extraction,
    alpha: f32,
    paused: bool,
    /// The next stage `,` runs, while walking a step stage by stage.
    next_stage: Option<usize>,
    last_stage: Option<MoteSystems>,
    help: bool,
    /// The last reload's outcome, shown on screen.
    message: Option<String>,
    watcher: Option<PresetWatcher>,
    frames: u64,
    dropped: f64,
}

fn engine(e: impl std::fmt::Display) -> ViewError {
    ViewError::Engine(e.to_string())
}

/// A simulation of `settings` fed frames at [`FPS`] (as [`mote_render::Movie`] builds it).
fn simulation(settings: &EffectSettings) -> Result<(Simulation, EffectId), ViewError> {
    Ok(mote_render::movie::new_simulation(settings, FPS)?)
}

impl Viewer {
    /// A viewer of `settings` in a `width x height` image; the camera is the preset's
    /// `view:`, or fitted to the effect's bounds over `fit_frames` frames at [`FPS`] (as
    /// [`mote_render::Movie`] fits it). `watch`: the preset file to reload from.
    pub fn new(
        settings: EffectSettings,
        width: u32,
        height: u32,
        fit_frames: u64,
        watch: Option<&Path>,
    ) -> Result<Self, ViewError> {
        let camera = match &settings.view {
            Some(view) => Camera::from_view(view, width, height)?,
            None => {
                let (lo, hi) = pilot_bounds(&settings, FPS, fit_frames.max(1))?;
                Camera::fit(lo, hi, width, height)?
            }
        };
        let mut renderer = Renderer::new(camera, RenderOptions::default());
        renderer.set_colliders(&settings.colliders);
        let (sim, effect) = simulation(&settings)?;
        let watcher = match watch {
            Some(p) => Some(PresetWatcher::new(p)?),
            None => None,
        };
        Ok(Self {
            settings,
            sim,
            effect,
            renderer,
            orbit: Orbit::of(&camera),
            camera_dirty: false,
            extraction: Extraction::default(),
            alpha: 0.0,
            paused: false,
            next_stage: None,
            last_stage: None,
            help: false,
            message: None,
            watcher,
            frames: 0,
            dropped: 0.0,
        })
    }

    /// The simulation.
    #[must_use]
    pub fn simulation(&self) -> &Simulation {
        &self.sim
    }

    /// The simulation, mutably.
    pub fn simulation_mut(&mut self) -> &mut Simulation {
        &mut self.sim
    }

    /// The effect's id.
    #[must_use]
    pub fn effect(&self) -> EffectId {
        self.effect
    }

    /// Whether the simulation is paused.
    #[must_use]
    pub fn is_paused(&self) -> bool {
        self.paused
    }

    /// The stage `,` ran last, if the last action was a stage.
    #[must_use]
    pub fn last_stage(&self) -> Option<MoteSystems> {
        self.last_stage
    }

    /// The last reload's message (`None` before any).
    #[must_use]
    pub fn message(&self) -> Option<&str> {
        self.message.as_deref()
    }

    /// Frames shown so far.
    #[must_use]
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// The orbit camera.
    #[must_use]
    pub fn orbit(&self) -> Orbit {
        self.orbit
    }

    /// Turns the camera by a mouse drag (px).
    pub fn drag(&mut self, dx: f32, dy: f32) {
        self.orbit.drag(dx, dy);
        self.camera_dirty = true;
    }

    /// Zooms by wheel notches.
    pub fn zoom(&mut self, lines: f32) {
        self.orbit.zoom(lines);
        self.camera_dirty = true;
    }

    /// One displayed frame `frame_dt` seconds after the last: applies a saved edit of the
    /// preset, then (unless paused) feeds the time to [`Simulation::advance`].
    pub fn frame(&mut self, frame_dt: f64) -> Result<(), ViewError> {
        self.frames += 1;
        self.reload();
        if self.paused {
            return Ok(());
        }
        let report = self
            .sim
            .advance(frame_dt.clamp(0.0, MAX_FRAME_DT))
            .map_err(engine)?;
        self.alpha = report.alpha as f32;
        self.dropped += report.dropped;
        self.last_stage = None;
        Ok(())
    }

    fn reload(&mut self) {
        let Some(w) = self.watcher.as_mut() else {
            return;
        };
        match w.apply_settings(self.sim.world_mut(), self.effect) {
            None => {}
            Some(Ok(settings)) => {
                self.settings = settings;
                self.renderer.set_colliders(&self.settings.colliders);
                self.message = Some(format!("reloaded {}", w.path().display()));
            }
            Some(Err(e)) => {
                self.message = Some(format!("reload refused, the old effect runs on:\n{e}"));
            }
        }
    }

    /// Acts on a key.
    pub fn command(&mut self, c: Command) -> Result<(), ViewError> {
        match c {
            Command::Pause => self.paused = !self.paused,
            Command::Help => self.help = !self.help,
            Command::Step => {
                self.paused = true;
                // Finish a step walked stage by stage first.
                if let Some(i) = self.next_stage.take() {
                    for &s in &STAGES[i..] {
                        self.sim.run_stage(s);
                    }
                    mote_engine::simulation::advance_clock(self.sim.world_mut());
                } else {
                    self.sim.step();
                }
                self.alpha = 1.0;
                self.last_stage = None;
            }
            Command::Stage => {
                self.paused = true;
                let i = self.next_stage.unwrap_or(0);
                self.sim.run_stage(STAGES[i]);
                self.last_stage = Some(STAGES[i]);
                if i + 1 == STAGES.len() {
                    mote_engine::simulation::advance_clock(self.sim.world_mut());
                    self.next_stage = None;
                } else {
                    self.next_stage = Some(i + 1);
                }
                self.alpha = 1.0;
            }
            Command::Restart => {
                let (sim, effect) = simulation(&self.settings)?;
                self.sim = sim;
                self.effect = effect;
                self.alpha = 0.0;
                self.next_stage = None;
                self.last_stage = None;
                self.dropped = 0.0;
            }
        }
        Ok(())
    }

    /// Draws the current state at the last frame's interpolation factor, with the overlay
    /// (name, time, step, particles) and nothing of the viewer's own: what
    /// [`mote_render::Movie::render`] draws.
    pub fn render(&mut self) -> &Image {
        if self.camera_dirty {
            let (w, h) = (
                self.renderer.camera().width(),
                self.renderer.camera().height(),
            );
            if let Ok(c) = Camera::new(
                self.orbit.position(),
                self.orbit.target,
                Vec3::Y,
                self.orbit.fov_y,
                w,
                h,
            ) {
                let options = self.renderer.options();
                self.renderer = Renderer::new(c, options);
                self.renderer.set_colliders(&self.settings.colliders);
            }
            self.camera_dirty = false;
        }
        self.extraction.extract(self.sim.world_mut(), self.alpha);
        let clock = self.sim.clock();
        let overlay = Overlay {
            time: (clock.time - (1.0 - f64::from(self.alpha)) * clock.dt).max(0.0),
            step: clock.step,
            particles: self.extraction.instances.len(),
            label: self.settings.name.clone(),
        };
        self.renderer.render(&self.extraction, Some(&overlay))
    }

    /// [`render`](Self::render), then the viewer's own text: paused, the stage just run, the
    /// keys, the last reload's outcome.
    #[must_use]
    pub fn render_with_ui(&mut self) -> Image {
        let mut image = self.render().clone();
        let Some(f) = font() else {
            return image;
        };
        let mut lines: Vec<String> = Vec::new();
        if self.paused {
            lines.push(match self.last_stage {
                Some(s) => format!("paused: ran stage {s:?} (`,` next stage)"),
                None => "paused (space resumes, `.` one step, `,` one stage)".into(),
            });
        }
        if self.dropped > 0.0 {
            lines.push(format!("dropped {:.3} s of frame time", self.dropped));
        }
        if self.help {
            lines.extend(
                [
                    "space: pause / resume",
                    ".: one step    ,: one stage",
                    "r: restart     h: keys",
                    "left drag: orbit    wheel: zoom",
                    "esc / q: quit",
                    "edits to the preset file reload at once",
                ]
                .map(String::from),
            );
        } else {
            lines.push("h: keys".into());
        }
        if let Some(m) = &self.message {
            lines.extend(m.lines().map(String::from));
        }
        // `draw_text` takes the top of the line: the last line ends 8 px above the bottom.
        let bottom = image.height as f32 - 28.0;
        for (i, line) in lines.iter().rev().enumerate() {
            draw_text(&f, &mut image, 10.0, bottom - 20.0 * i as f32, line);
        }
        image
    }
}

/// The winit application around a [`Viewer`].
struct App {
    viewer: Viewer,
    options: ViewOptions,
    window: Option<Rc<Window>>,
    surface: Option<softbuffer::Surface<Rc<Window>, Rc<Window>>>,
    last: Option<Instant>,
    mouse: Option<(f64, f64)>,
    dragging: bool,
    error: Option<ViewError>,
}

impl App {
    fn fail(&mut self, event_loop: &ActiveEventLoop, e: ViewError) {
        self.error = Some(e);
        event_loop.exit();
    }

    fn redraw(&mut self, event_loop: &ActiveEventLoop) {
        let dt = match self.options.frames {
            Some(_) => 1.0 / FPS,
            None => {
                let now = Instant::now();
                let dt = self.last.map_or(1.0 / FPS, |l| (now - l).as_secs_f64());
                self.last = Some(now);
                dt
            }
        };
        if let Err(e) = self.viewer.frame(dt) {
            return self.fail(event_loop, e);
        }
        let done = self
            .options
            .frames
            .is_some_and(|n| self.viewer.frames() >= n);
        if done
            && let Some(path) = self.options.screenshot.clone()
            && let Err(e) = self.viewer.render().write_png(&path)
        {
            return self.fail(event_loop, e.into());
        }
        let image = self.viewer.render_with_ui();
        if let Err(e) = self.blit(&image) {
            return self.fail(event_loop, e);
        }
        if done && self.options.exit {
            event_loop.exit();
        }
    }

    fn blit(&mut self, image: &Image) -> Result<(), ViewError> {
        let (Some(window), Some(surface)) = (&self.window, self.surface.as_mut()) else {
            return Ok(());
        };
        let size = window.inner_size();
        let (Some(w), Some(h)) = (NonZeroU32::new(size.width), NonZeroU32::new(size.height)) else {
            return Ok(());
        };
        let win = |e: softbuffer::SoftBufferError| ViewError::Window(e.to_string());
        surface.resize(w, h).map_err(win)?;
        let mut buffer = surface.buffer_mut().map_err(win)?;
        // The image at the top left; anything outside it black.
        let (bw, bh) = (size.width as usize, size.height as usize);
        let (iw, ih) = (image.width as usize, image.height as usize);
        for y in 0..bh {
            for x in 0..bw {
                buffer[y * bw + x] = if x < iw && y < ih {
                    let i = (y * iw + x) * 3;
                    (u32::from(image.rgb[i]) << 16)
                        | (u32::from(image.rgb[i + 1]) << 8)
                        | u32::from(image.rgb[i + 2])
                } else {
                    0
                };
            }
        }
        buffer.present().map_err(win)
    }
}

impl ApplicationHandler for App {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.window.is_some() {
            return;
        }
        let attributes = Window::default_attributes()
            .with_title(format!("mote view {}", self.options.preset.display()))
            .with_inner_size(winit::dpi::PhysicalSize::new(
                self.options.width,
                self.options.height,
            ))
            .with_resizable(false);
        let window = match event_loop.create_window(attributes) {
            Ok(w) => Rc::new(w),
            Err(e) => return self.fail(event_loop, ViewError::Window(e.to_string())),
        };
        let surface = softbuffer::Context::new(window.clone())
            .and_then(|c| softbuffer::Surface::new(&c, window.clone()));
        match surface {
            Ok(s) => self.surface = Some(s),
            Err(e) => return self.fail(event_loop, ViewError::Window(e.to_string())),
        }
        window.request_redraw();
        self.window = Some(window);
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _: WindowId, event: WindowEvent) {
        match event {
            WindowEvent::CloseRequested => event_loop.exit(),
            WindowEvent::RedrawRequested => self.redraw(event_loop),
            WindowEvent::KeyboardInput { event, .. } if event.state == ElementState::Pressed => {
                let command = match event.logical_key.as_ref() {
                    Key::Named(NamedKey::Space) => Some(Command::Pause),
                    Key::Named(NamedKey::Escape) => return event_loop.exit(),
                    Key::Character(".") => Some(Command::Step),
                    Key::Character(",") => Some(Command::Stage),
                    Key::Character("r") => Some(Command::Restart),
                    Key::Character("h") => Some(Command::Help),
                    Key::Character("q") => return event_loop.exit(),
                    _ => None,
                };
                if let Some(c) = command
                    && let Err(e) = self.viewer.command(c)
                {
                    self.fail(event_loop, e);
                }
            }
            WindowEvent::MouseInput {
                state,
                button: MouseButton::Left,
                ..
            } => self.dragging = state == ElementState::Pressed,
            WindowEvent::CursorMoved { position, .. } => {
                if let Some((x, y)) = self.mouse
                    && self.dragging
                {
                    self.viewer
                        .drag((position.x - x) as f32, (position.y - y) as f32);
                }
                self.mouse = Some((position.x, position.y));
            }
            WindowEvent::MouseWheel { delta, .. } => {
                let lines = match delta {
                    MouseScrollDelta::LineDelta(_, y) => y,
                    MouseScrollDelta::PixelDelta(p) => (p.y / 40.0) as f32,
                };
                self.viewer.zoom(lines);
            }
            _ => {}
        }
    }

    fn about_to_wait(&mut self, _: &ActiveEventLoop) {
        if let Some(w) = &self.window {
            w.request_redraw();
        }
    }
}

/// Opens the window and runs the viewer until it is closed (or, with `exit`, after `frames`
/// frames). Returns the frames shown.
pub fn run(options: ViewOptions) -> Result<u64, ViewError> {
    let settings = mote_preset::load_preset(&options.preset)?;
    // The camera is fitted over the headless run's frames, or over the preset's duration.
    let fit_frames = options
        .frames
        .unwrap_or_else(|| (settings.duration * FPS).round().clamp(1.0, 1e6) as u64);
    let viewer = Viewer::new(
        settings,
        options.width,
        options.height,
        fit_frames,
        Some(&options.preset),
    )?;
    let event_loop = EventLoop::new().map_err(|e| ViewError::Window(e.to_string()))?;
    event_loop.set_control_flow(ControlFlow::Poll);
    let mut app = App {
        viewer,
        options,
        window: None,
        surface: None,
        last: None,
        mouse: None,
        dragging: false,
        error: None,
    };
    event_loop
        .run_app(&mut app)
        .map_err(|e| ViewError::Window(e.to_string()))?;
    match app.error {
        Some(e) => Err(e),
        None => Ok(app.viewer.frames()),
    }
}
