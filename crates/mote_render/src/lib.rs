//! # mote_render
//!
//! A software renderer for Mote: the particles of an [`Extraction`] drawn through a
//! perspective [`Camera`] into a framebuffer, on the CPU, with no GPU or window.
//!
//! - [`camera`]: the pinhole projection (`px = w/2 + f x_c / z_c`, `f = (h/2) / tan(fov_y/2)`),
//!   from a preset's `view:` or fitted to an effect's bounds;
//! - [`raster`]: soft round particles and velocity streaks, composited in linear light
//!   (additive `dst += rgb a c`, alpha `dst = rgb a c + dst (1 - a c)` back to front), split
//!   over bevy's compute pool by bands of rows, byte-identical on any thread count;
//! - [`srgb`]: linear to 8-bit sRGB;
//! - [`scene`]: the effect's colliders drawn for context (ground grid, box edges, outlines,
//!   heightfield wireframe); [`text`]: the overlay (time, step, particles);
//! - [`image`]: [`Image`] and PNG files; [`gif`]: animated GIFs (per-frame median-cut
//!   palettes);
//! - [`movie`]: a preset as frames at a display rate (`Simulation::advance(1 / fps)` and its
//!   interpolation factor), which `mote run --png/--gif` and `mote render --frames` use.
//!
//! ```no_run
//! use mote_render::{Movie, MovieOptions};
//!
//! let settings = mote_preset::load_preset("assets/presets/sparks.ron")?;
//! let mut movie = Movie::new(settings, &MovieOptions::default())?;
//! while movie.frame() < movie.frame_count() {
//!     movie.advance()?;
//! }
//! movie.render().write_png("sparks.png".as_ref())?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! # For Bevy (or any GPU) users
//!
//! This crate is a reference and an offline tool; a game draws the same data on the GPU.
//! Run [`Extraction::extract`] after Mote's step (in a system, or on
//! [`Simulation::world_mut`](mote_engine::Simulation::world_mut)) with the frame's `alpha`, and
//! copy [`Extraction::bytes`] into an instance (vertex) buffer each frame, e.g. with wgpu's
//! `queue.write_buffer(&buffer, 0, extraction.bytes())` (grow the buffer when the count grows).
//! Each instance is 48 bytes (`array_stride: 48`, `step_mode: VertexStepMode::Instance`):
//!
//! | offset | attribute | format | meaning |
//! |---|---|---|---|
//! | 0 | position | `Float32x3` | interpolated position (m) |
//! | 12 | size | `Float32` | diameter (m) |
//! | 16 | color | `Float32x4` | linear RGBA (write to an sRGB target, or encode yourself) |
//! | 32 | velocity | `Float32x3` | m/s, for streaks |
//! | 44 | id | `Uint32` | low 32 bits of the particle id |
//!
//! Draw each [`Batch`](mote_engine::extract::Batch)'s `range` as instanced camera-facing
//! quads, with its `blend` (additive: `src = One, dst = One` on premultiplied `rgb * a`;
//! alpha: `SrcAlpha, OneMinusSrcAlpha`, instances sorted back to front as [`raster`] does),
//! and for `streak > 0` stretch the quad from `position - streak * velocity` to `position`.

#![warn(missing_docs)]

pub mod bench;
pub mod camera;
pub mod gif;
pub mod image;
pub mod movie;
pub mod raster;
pub mod scene;
pub mod srgb;
pub mod text;

pub use camera::Camera;
pub use gif::GifWriter;
pub use image::Image;
pub use mote_engine::extract::Extraction;
pub use movie::{Movie, MovieOptions};
pub use raster::{RenderOptions, Renderer};
pub use text::Overlay;

/// What can go wrong while rendering or writing pictures.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// An image side outside `1..=8192` px.
    #[error("image size must be 1 to {max} px per side (got {width}x{height})", max = camera::MAX_SIDE)]
    Size {
        /// Requested width.
        width: u32,
        /// Requested height.
        height: u32,
    },
    /// A camera that cannot be built.
    #[error("camera: {0}")]
    Camera(String),
    /// A frame rate outside `(0, 1000]`.
    #[error("fps must be finite and in (0, {max}] (got {0})", max = movie::MAX_FPS)]
    Fps(f64),
    /// A GIF frame rate outside `(0, 50]`.
    #[error(
        "a GIF frame lasts a whole number of centiseconds, at least 2: fps must lie in (0, 50] (got {0})"
    )]
    GifFps(f64),
    /// A duration that is not finite and positive.
    #[error("seconds must be finite and > 0 (got {0})")]
    Seconds(f64),
    /// A frame of another size than the GIF's.
    #[error("frame is {}x{}, the GIF is {}x{}", got.0, got.1, expected.0, expected.1)]
    FrameSize {
        /// The GIF's size.
        expected: (u32, u32),
        /// The frame's size.
        got: (u32, u32),
    },
    /// A file that could not be created or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// PNG encoding failed.
    #[error("{path}: PNG encoding failed: {source}")]
    Png {
        /// The file.
        path: String,
        /// The cause.
        source: png::EncodingError,
    },
    /// GIF encoding failed.
    #[error("{path}: GIF encoding failed: {source}")]
    Gif {
        /// The file.
        path: String,
        /// The cause.
        source: ::gif::EncodingError,
    },
    /// A rejected time value.
    #[error("{0}")]
    Step(#[from] mote_engine::StepError),
    /// Invalid effect settings.
    #[error("{0}")]
    Invalid(#[from] mote_engine::ValidationErrors),
}
