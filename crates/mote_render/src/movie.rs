//! A preset as a sequence of frames at a display rate: the simulation advanced by `1 / fps`
//! per frame ([`Simulation::advance`]), each frame extracted at the frame's interpolation
//! factor `alpha` and drawn.
//!
//! The camera is the preset's `view:` if it has one; otherwise [`Camera::fit`] to the
//! effect's **bounds**, measured by a pilot run: the same simulation run once beforehand over
//! the same frames (the engine is deterministic, so it sees exactly the particles the
//! pictures will), sampling the interpolated positions of up to [`PILOT_PARTICLES`] particles
//! (every k-th by id) at up to [`PILOT_SAMPLES`] frames spread evenly over the run, and
//! taking per axis the 1st and 99th percentiles (a few stray particles do not shrink the
//! effect to a dot), widened by the largest particle radius. The pilot costs one extra
//! simulation of the run (no drawing). An effect that shows no particle is framed on its
//! bounded colliders, or the box (-1, 0, -1) to (1, 2, 1).
//!
//! The simulation steps at the preset's `dt`, with `max_steps_per_frame` raised to
//! `ceil(1 / (fps dt)) + 1` so that no simulated time is dropped at a low frame rate. A run of
//! `T` seconds has `max(1, round(T fps))` frames, frame `k` (from 1) after `k / fps` s.

use glam::Vec3;
use mote_engine::extract::Extraction;
use mote_engine::{EffectId, EffectSettings, FrameReport, Simulation, StepConfig};

use crate::RenderError;
use crate::camera::Camera;
use crate::image::Image;
use crate::raster::{RenderOptions, Renderer};
use crate::text::Overlay;

/// Highest frame rate accepted.
pub const MAX_FPS: f64 = 1000.0;
/// Frames the pilot run samples for the bounds.
pub const PILOT_SAMPLES: u64 = 24;
/// Particles the pilot samples per frame.
pub const PILOT_PARTICLES: usize = 4096;

/// How a [`Movie`] is made.
#[derive(Clone, Debug, PartialEq)]
pub struct MovieOptions {
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Frames per second, in `(0, 1000]`.
    pub fps: f64,
    /// Simulated seconds; `None`: the preset's `duration`.
    pub seconds: Option<f64>,
    /// Drawing threads ([`RenderOptions::threads`]).
    pub threads: usize,
    /// Whether to write the overlay (name, time, step, particles).
    pub overlay: bool,
}

impl Default for MovieOptions {
    /// 800 x 600 at 30 fps, the preset's duration, every core, with the overlay.
    fn default() -> Self {
        Self {
            width: 800,
            height: 600,
            fps: 30.0,
            seconds: None,
            threads: RenderOptions::default().threads,
            overlay: true,
        }
    }
}

/// A preset's simulation with a renderer, frame by frame.
pub struct Movie {
    sim: Simulation,
    effect: EffectId,
    renderer: Renderer,
    extraction: Extraction,
    fps: f64,
    frames: u64,
    frame: u64,
    alpha: f32,
    label: String,
    overlay: bool,
}

/// The number of frames of `seconds` at `fps`, `max(1, round(seconds fps))`.
pub fn frame_count(seconds: f64, fps: f64) -> Result<u64, RenderError> {
    if !(fps.is_finite() && fps > 0.0 && fps <= MAX_FPS) {
        return Err(RenderError::Fps(fps));
    }
    if !(seconds.is_finite() && seconds > 0.0) {
        return Err(RenderError::Seconds(seconds));
    }
    let n = (seconds * fps).round();
    if n > 1e9 {
        return Err(RenderError::Seconds(seconds));
    }
    Ok((n as u64).max(1))
}

/// A simulation of `settings` stepping at its `dt`, with `max_steps_per_frame` raised to
/// `ceil(1 / (fps dt)) + 1` so that frames at `fps` (or a little slower) drop no time; the
/// effect spawned in it.
pub fn new_simulation(
    settings: &EffectSettings,
    fps: f64,
) -> Result<(Simulation, EffectId), RenderError> {
    let per_frame = (1.0 / (fps * settings.dt)).ceil() + 1.0;
    let mut sim = Simulation::new(StepConfig {
        dt: settings.dt,
        max_steps_per_frame: per_frame.clamp(1.0, f64::from(u32::MAX)) as u32,
    })?;
    let (_, effect) = sim.spawn_effect(settings.clone())?;
    Ok((sim, effect))
}

/// The effect's bounds over `frames` frames at `fps` (see the module doc).
pub fn pilot_bounds(
    settings: &EffectSettings,
    fps: f64,
    frames: u64,
) -> Result<(Vec3, Vec3), RenderError> {
    let (mut sim, _) = new_simulation(settings, fps)?;
    let mut ex = Extraction::default();
    let mut axes: [Vec<f32>; 3] = Default::default();
    let mut radius = 0.0f32;
    for k in 1..=frames {
        let report = sim.advance(1.0 / fps)?;
        // The frames where floor(k S / frames) steps up: S of them (all, if fewer), evenly
        // spread, the last one included.
        let (s, f) = (u128::from(PILOT_SAMPLES), u128::from(frames));
        if (u128::from(k) * s) / f == (u128::from(k - 1) * s) / f {
            continue;
        }
        ex.extract(sim.world_mut(), report.alpha as f32);
        let stride = ex.instances.len().div_ceil(PILOT_PARTICLES).max(1);
        for p in ex.instances.iter().step_by(stride) {
            if p.position.iter().all(|c| c.is_finite()) && p.color[3] > 0.0 {
                for (axis, c) in axes.iter_mut().zip(p.position) {
                    axis.push(c);
                }
                if p.size.is_finite() {
                    radius = radius.max(0.5 * p.size);
                }
            }
        }
    }
    if axes[0].is_empty() {
        return Ok(collider_bounds(settings));
    }
    let mut lo = Vec3::ZERO;
    let mut hi = Vec3::ZERO;
    for (i, axis) in axes.iter_mut().enumerate() {
        let n = axis.len();
        let (a, b) = (n / 100, (n - 1) - n / 100);
        axis.sort_unstable_by(f32::total_cmp);
        lo[i] = axis[a] - radius;
        hi[i] = axis[b] + radius;
    }
    Ok((lo, hi))
}

/// The union of the bounded colliders' boxes, or (-1, 0, -1) to (1, 2, 1).
fn collider_bounds(settings: &EffectSettings) -> (Vec3, Vec3) {
    let mut bounds: Option<(Vec3, Vec3)> = None;
    for c in &settings.colliders {
        let (lo, hi) = c.compile().0.aabb();
        if lo.is_finite() && hi.is_finite() && hi.abs().max_element() < 1e5 {
            bounds = Some(bounds.map_or((lo, hi), |(a, b)| (a.min(lo), b.max(hi))));
        }
    }
    bounds.unwrap_or((Vec3::new(-1.0, 0.0, -1.0), Vec3::new(1.0, 2.0, 1.0)))
}

impl Movie {
    /// The movie of `settings` (validated on spawn): its camera (the view, or fitted by a
    /// pilot run), a renderer with the colliders drawn, and the simulation at time 0.
    pub fn new(settings: EffectSettings, options: &MovieOptions) -> Result<Self, RenderError> {
        crate::camera::check_size(options.width, options.height)?;
        let fps = options.fps;
        let seconds = options.seconds.unwrap_or(settings.duration);
        let frames = frame_count(seconds, fps)?;
        let (sim, effect) = new_simulation(&settings, fps)?;
        let camera = match &settings.view {
            Some(view) => Camera::from_view(view, options.width, options.height)?,
            None => {
                let (lo, hi) = pilot_bounds(&settings, fps, frames)?;
                Camera::fit(lo, hi, options.width, options.height)?
            }
        };
        let mut renderer = Renderer::new(
            camera,
            RenderOptions {
                threads: options.threads.max(1),
                ..RenderOptions::default()
            },
        );
        renderer.set_colliders(&settings.colliders);
        Ok(Self {
            sim,
            effect,
            renderer,
            extraction: Extraction::default(),
            fps,
            frames,
            frame: 0,
            alpha: 0.0,
            label: settings.name.clone(),
            overlay: options.overlay,
        })
    }

    /// Frames in the whole run.
    #[must_use]
    pub fn frame_count(&self) -> u64 {
        self.frames
    }

    /// Frames advanced so far.
    #[must_use]
    pub fn frame(&self) -> u64 {
        self.frame
    }

    /// Frames per second.
    #[must_use]
    pub fn fps(&self) -> f64 {
        self.fps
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

    /// The renderer (its camera, its thread count).
    pub fn renderer_mut(&mut self) -> &mut Renderer {
        &mut self.renderer
    }

    /// Advances the simulation by one frame, `1 / fps` s.
    pub fn advance(&mut self) -> Result<FrameReport, RenderError> {
        let report = self.sim.advance(1.0 / self.fps)?;
        self.alpha = report.alpha as f32;
        self.frame += 1;
        Ok(report)
    }

    /// Draws the current state at the last frame's interpolation factor. The overlay's time is
    /// that of the drawn state, `time - (1 - alpha) dt` (interpolation shows the state between
    /// the last two steps).
    pub fn render(&mut self) -> &Image {
        self.extraction.extract(self.sim.world_mut(), self.alpha);
        let clock = self.sim.clock();
        let overlay = self.overlay.then(|| Overlay {
            time: (clock.time - (1.0 - f64::from(self.alpha)) * clock.dt).max(0.0),
            step: clock.step,
            particles: self.extraction.instances.len(),
            label: self.label.clone(),
        });
        self.renderer.render(&self.extraction, overlay.as_ref())
    }
}
