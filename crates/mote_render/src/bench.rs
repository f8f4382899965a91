//! The renderer's benchmark scene, shared by `cargo bench -p mote_render` and
//! `mote bench --render`: `n` particles spread uniformly in the ball of radius 1 m about the
//! origin (a hash of the index, the same on every run), 2 cm across, orange at alpha 0.6, with
//! random velocities up to 2 m/s, seen by [`Camera::fit`] of the cube `[-1, 1]^3`; at
//! 800 x 600 a particle is about 1.6 px in radius (about 16 pixels touched).

use std::time::Instant;

use glam::Vec3;
use mote_engine::EffectId;
use mote_engine::appearance::Blend;
use mote_engine::extract::{Batch, Extraction, ParticleInstance};

use crate::camera::Camera;
use crate::raster::{RenderOptions, Renderer};
use crate::{GifWriter, RenderError};

/// How the benchmark's particles are drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BenchBlend {
    /// One additive batch (drawn in extraction order).
    Additive,
    /// One alpha batch (sorted back to front every frame).
    Alpha,
    /// One additive batch with streaks of 0.02 s.
    Streaks,
}

impl BenchBlend {
    /// Every variant.
    pub const ALL: [Self; 3] = [Self::Additive, Self::Alpha, Self::Streaks];

    /// Its name in tables and JSON.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Additive => "additive",
            Self::Alpha => "alpha",
            Self::Streaks => "streaks",
        }
    }
}

/// SplitMix64 of `i`, as a fraction in `[0, 1)`.
fn hash01(i: u64) -> f32 {
    let mut z = i.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 40) as f32 / (1u64 << 24) as f32
}

/// A point of the unit ball from three fractions.
fn ball(i: u64) -> Vec3 {
    let (u, v, w) = (hash01(3 * i), hash01(3 * i + 1), hash01(3 * i + 2));
    let z = 2.0 * v - 1.0;
    let t = std::f32::consts::TAU * w;
    let s = (1.0 - z * z).max(0.0).sqrt();
    u.cbrt() * Vec3::new(s * t.cos(), z, s * t.sin())
}

/// The scene's extraction: `n` particles in one batch.
#[must_use]
pub fn scene(n: usize, blend: BenchBlend) -> Extraction {
    let mut ex = Extraction::default();
    ex.instances = (0..n as u64)
        .map(|i| ParticleInstance {
            position: ball(i).to_array(),
            size: 0.02,
            color: [1.0, 0.45, 0.15, 0.6],
            velocity: (2.0 * ball(i + (1 << 32))).to_array(),
            id: i as u32,
        })
        .collect();
    ex.batches = vec![Batch {
        effect: EffectId(0),
        range: 0..n,
        blend: if blend == BenchBlend::Alpha {
            Blend::Alpha
        } else {
            Blend::Additive
        },
        streak: if blend == BenchBlend::Streaks {
            0.02
        } else {
            0.0
        },
    }];
    ex
}

/// The scene's camera at `width x height`.
pub fn camera(width: u32, height: u32) -> Result<Camera, RenderError> {
    Camera::fit(Vec3::splat(-1.0), Vec3::splat(1.0), width, height)
}

/// The median of `samples` (sorted in place); 0 when empty.
fn median(samples: &mut [f64]) -> f64 {
    samples.sort_by(f64::total_cmp);
    samples.get(samples.len() / 2).copied().unwrap_or(0.0)
}

/// Median milliseconds per frame of drawing the scene (after 2 untimed frames).
pub fn ms_per_frame(
    n: usize,
    blend: BenchBlend,
    width: u32,
    height: u32,
    threads: usize,
    frames: usize,
) -> Result<f64, RenderError> {
    let ex = scene(n, blend);
    let mut r = Renderer::new(
        camera(width, height)?,
        RenderOptions {
            threads,
            ..RenderOptions::default()
        },
    );
    for _ in 0..2 {
        r.render(&ex, None);
    }
    let mut t: Vec<f64> = (0..frames.max(1))
        .map(|_| {
            let start = Instant::now();
            r.render(&ex, None);
            start.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    Ok(median(&mut t))
}

/// Median milliseconds per frame of GIF encoding one drawn frame of the scene (palette,
/// indices, LZW; into memory).
pub fn gif_ms_per_frame(
    n: usize,
    width: u32,
    height: u32,
    frames: usize,
) -> Result<f64, RenderError> {
    let ex = scene(n, BenchBlend::Additive);
    let mut r = Renderer::new(camera(width, height)?, RenderOptions::default());
    let image = r.render(&ex, None).clone();
    let mut gif = GifWriter::new(Vec::new(), width, height, 30.0, "memory")?;
    gif.add_frame(&image)?;
    let mut t = Vec::new();
    for _ in 0..frames.max(1) {
        let start = Instant::now();
        gif.add_frame(&image)?;
        t.push(start.elapsed().as_secs_f64() * 1e3);
    }
    Ok(median(&mut t))
}
