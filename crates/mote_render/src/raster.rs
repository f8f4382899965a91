//! The rasteriser: extracted particles to a framebuffer of linear RGB, composited, encoded to
//! 8-bit sRGB.
//!
//! # Particles
//!
//! Each instance ([`ParticleInstance`]: position, diameter `size` (m), linear RGBA colour) is
//! projected by the [`Camera`] to a centre `(px, py)` and a radius `r = f (size / 2) / z` px
//! ([`Camera::pixel_radius`]). Its **coverage** of the pixel whose centre is at distance `d`
//! (px) from the particle's centre is a smooth radial falloff, a smoothstep in `d^2`:
//!
//! ```text
//! c(d) = 1 - smoothstep(u),   u = clamp((d^2 - (r^2 - q)) / 2q, 0, 1),   smoothstep(u) = 3u^2 - 2u^3
//! q = max(SOFTNESS r^2, r * 1 px)
//! ```
//!
//! so `c = 1` on the inner disc `d^2 <= r^2 - q` (radius `r/2` for [`SOFTNESS`] = 3/4, always
//! at least the centre), `c = 1/2` exactly at `d = r`, `c = 0` from `d^2 >= r^2 + q` out
//! (`1.32 r`); the edge is at least about 1 px wide. Because `1 - smoothstep` is antisymmetric
//! about `u = 1/2`, the coverage integrates over the image plane to exactly the disc's area,
//! `pi r^2` (`dA = pi d(d^2)`). No square root is taken per pixel.
//!
//! A particle smaller than [`MIN_RADIUS`] (1 px) would fall between pixel centres; it is drawn
//! with the footprint of radius `MIN_RADIUS` and its coverage scaled by `(r / MIN_RADIUS)^2`, so
//! it still deposits the coverage of its true area, `pi r^2`, instead of vanishing. Coverage
//! is sampled at pixel centres, so the deposit of a small footprint depends a little on where
//! the centre falls: for the 1 px footprint the samples sum to `3.0` (centre on a pixel
//! centre) to `3.375` (on a pixel corner) against `pi`, within 8%; the error falls as `r`
//! grows.
//!
//! **Streaks** (a batch with `streak > 0`): the particle is the capsule around the segment from
//! the tail `x - streak v` to the head `x` (its current position), both projected (the segment
//! is clipped to the near plane first), with the head's radius; `d` is then the distance from
//! the pixel centre to the projected segment. Coverage is the same `c(d)`, so a streak is as
//! bright along its length as the dot at its head.
//!
//! # Compositing
//!
//! In linear light, `f32`, per pixel, with `a` the particle's alpha times its coverage `c`:
//!
//! ```text
//! additive:  dst = dst + rgb a
//! alpha:     dst = rgb a + dst (1 - a)
//! ```
//!
//! Additive batches are order-independent in exact arithmetic; alpha is not, so when any
//! batch of the frame blends by alpha, every particle of the frame (each with its own blend)
//! is drawn back to front: by camera depth `z_c` of its head, descending, ties by its place in
//! the extraction (effect, then particle id). When every batch is additive, the extraction's
//! order is the drawing order. The background (with the colliders drawn in) is the first
//! `dst`. The result is encoded to 8-bit sRGB ([`crate::srgb`]).
//!
//! # Threads
//!
//! The image is cut into horizontal bands of [`BAND_ROWS`] rows, and each particle is listed,
//! in the one frame-wide order above, in the bands its rows touch. Each band clears its rows to
//! the background, draws its particles, clipped to its rows, and encodes its rows (so its
//! framebuffer rows stay in cache). A pixel is written by one band only, with the same
//! operations in the same order whatever the cut or the thread that runs the band, so the
//! image is byte-identical on any number of threads ([`RenderOptions::threads`]: 1 runs the
//! bands in turn on the calling thread; `n > 1` runs them as tasks on bevy's
//! `ComputeTaskPool`).

use ab_glyph::FontRef;
use bevy_tasks::ComputeTaskPool;
use glam::Vec3;
use mote_engine::appearance::Blend;
use mote_engine::collide::ColliderSettings;
use mote_engine::extract::{Extraction, ParticleInstance};

use crate::camera::{Camera, NEAR};
use crate::image::Image;
use crate::text::{self, Overlay};

/// Relative half-width of a particle's soft edge in `d^2` (`q = SOFTNESS r^2`, see the module
/// doc).
pub const SOFTNESS: f32 = 0.75;
/// Smallest drawn radius (px); smaller particles are drawn this size with scaled coverage.
pub const MIN_RADIUS: f32 = 1.0;

/// The default background: a dark blue-grey, linear RGB (sRGB about (22, 24, 31)).
pub const BACKGROUND: [f32; 3] = [0.008, 0.009, 0.014];

/// Rows per band: a band's linear rows (`16 x 800 x 12` bytes at 800 px) stay in cache while
/// its particles are drawn.
pub const BAND_ROWS: usize = 16;

/// How a [`Renderer`] draws.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderOptions {
    /// Background colour, linear RGB. Default [`BACKGROUND`].
    pub background: [f32; 3],
    /// Threads: 1 draws on the calling thread; `n > 1` runs the bands of rows as tasks on
    /// bevy's compute pool (initialised to every core if it is not yet; its size bounds the
    /// threads really used). The image is the same either way. Default: the compute pool's
    /// thread count.
    pub threads: usize,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            background: BACKGROUND,
            threads: mote_engine::parallel::init_compute_pool(),
        }
    }
}

/// A particle ready to draw: projected, sized, with its bounding rows and columns.
#[derive(Clone, Copy, Debug)]
struct Splat {
    /// Head centre (px).
    hx: f32,
    hy: f32,
    /// Tail minus head (px); zero for a dot.
    dx: f32,
    dy: f32,
    /// `1 / |(dx, dy)|^2`, or 0 for a dot.
    inv_len2: f32,
    /// `r^2 - q`, `r^2 + q` and `1 / 2q` (px^2).
    inner2: f32,
    outer2: f32,
    inv_span: f32,
    /// Colour, linear RGB; for additive splats premultiplied by `a`.
    rgb: [f32; 3],
    /// Alpha times the small-particle coverage scale.
    a: f32,
    /// Pixel columns `x0..x1`, rows `y0..y1` that may be covered (clipped to the image).
    x0: i16,
    x1: i16,
    y0: i16,
    y1: i16,
    additive: bool,
}

/// Draws [`Extraction`]s through a [`Camera`] into an [`Image`]. Keeps its buffers between
/// frames.
pub struct Renderer {
    camera: Camera,
    options: RenderOptions,
    background: Vec<f32>,
    /// The background encoded to sRGB.
    background_srgb: Vec<u8>,
    /// Between frames equal to `background` (each band restores what it drew on).
    linear: Vec<f32>,
    image: Image,
    splats: Vec<Splat>,
    keys: Vec<u64>,
    bins: Vec<Vec<Splat>>,
    font: Option<FontRef<'static>>,
}

impl Renderer {
    /// A renderer for `camera`'s image size, with a plain background.
    #[must_use]
    pub fn new(camera: Camera, options: RenderOptions) -> Self {
        if options.threads > 1 {
            mote_engine::parallel::init_compute_pool();
        }
        let (w, h) = (camera.width() as usize, camera.height() as usize);
        let bg = options
            .background
            .map(|c| if c.is_finite() { c.max(0.0) } else { 0.0 });
        let background: Vec<f32> = bg.iter().copied().cycle().take(w * h * 3).collect();
        let mut background_srgb = vec![0; background.len()];
        crate::srgb::encode_into(&background, &mut background_srgb);
        Self {
            camera,
            options: RenderOptions {
                background: bg,
                ..options
            },
            linear: background.clone(),
            background,
            background_srgb,
            image: Image::new(camera.width(), camera.height()),
            splats: Vec::new(),
            keys: Vec::new(),
            bins: Vec::new(),
            font: text::font(),
        }
    }

    /// The camera.
    #[must_use]
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// The options.
    #[must_use]
    pub fn options(&self) -> RenderOptions {
        self.options
    }

    /// Changes the thread count (1 or more); the image does not change.
    pub fn set_threads(&mut self, threads: usize) {
        self.options.threads = threads.max(1);
        if threads > 1 {
            mote_engine::parallel::init_compute_pool();
        }
    }

    /// Draws colliders into the background, for context: planes as a ground grid, boxes as
    /// their edges, spheres and capsules as their outlines, heightfields as a wireframe
    /// ([`crate::scene`]). Replaces colliders drawn before.
    pub fn set_colliders(&mut self, colliders: &[ColliderSettings]) {
        let bg = self.options.background;
        for px in self.background.chunks_exact_mut(3) {
            px.copy_from_slice(&bg);
        }
        crate::scene::draw_colliders(&self.camera, colliders, &mut self.background);
        crate::srgb::encode_into(&self.background, &mut self.background_srgb);
        self.linear.copy_from_slice(&self.background);
    }

    /// The last image drawn.
    #[must_use]
    pub fn image(&self) -> &Image {
        &self.image
    }

    /// Draws one frame: the extraction's particles over the background, then the overlay's
    /// text (top left) if given. Instances outside their batch's range, particles behind the
    /// near plane and non-finite values are skipped, never a panic.
    pub fn render(&mut self, extraction: &Extraction, overlay: Option<&Overlay>) -> &Image {
        self.project(extraction);
        self.compose();
        if let (Some(o), Some(font)) = (overlay, &self.font) {
            text::draw_text(font, &mut self.image, 10.0, 8.0, &o.text());
        }
        &self.image
    }

    /// Projects the instances and lists them, in drawing order, in the bands of rows they
    /// touch. Each band gets its own copies of its splats, so that it reads them in sequence
    /// (indices into one big array would miss the cache on every particle).
    fn project(&mut self, ex: &Extraction) {
        let h = self.camera.height() as usize;
        let rows = BAND_ROWS.min(h);
        self.bins.resize_with(h.div_ceil(rows), Vec::new);
        for b in &mut self.bins {
            b.clear();
        }
        let bin = |bins: &mut [Vec<Splat>], s: &Splat| {
            let (first, last) = (s.y0 as usize / rows, (s.y1 as usize - 1) / rows);
            for b in &mut bins[first..=last] {
                b.push(*s);
            }
        };
        let batches = || {
            ex.batches.iter().filter_map(|b| {
                let instances = ex.instances.get(b.range.clone())?;
                let streak = if b.streak.is_finite() {
                    b.streak.max(0.0)
                } else {
                    0.0
                };
                Some((instances, streak, b.blend == Blend::Additive))
            })
        };
        if batches().all(|(_, _, additive)| additive) {
            // Every batch additive: the extraction's order is the drawing order.
            for (instances, streak, additive) in batches() {
                for inst in instances {
                    if let Some((s, _)) = splat(&self.camera, inst, streak, additive) {
                        bin(&mut self.bins, &s);
                    }
                }
            }
            return;
        }
        // Back to front: depth descending (positive floats order as their bits), ties by
        // extraction order.
        self.splats.clear();
        self.keys.clear();
        for (instances, streak, additive) in batches() {
            for inst in instances {
                if let Some((s, depth)) = splat(&self.camera, inst, streak, additive) {
                    let i = self.splats.len() as u64;
                    self.keys.push((u64::from(!depth.to_bits()) << 32) | i);
                    self.splats.push(s);
                }
            }
        }
        self.keys.sort_unstable();
        for k in &self.keys {
            bin(&mut self.bins, &self.splats[*k as u32 as usize]);
        }
    }

    /// Draws the bands.
    fn compose(&mut self) {
        let w = self.camera.width() as usize;
        let h = self.camera.height() as usize;
        let rows = BAND_ROWS.min(h);
        let chunk = rows * w * 3;
        let jobs = self
            .bins
            .iter()
            .zip(
                self.background
                    .chunks(chunk)
                    .zip(self.background_srgb.chunks(chunk)),
            )
            .zip(self.linear.chunks_mut(chunk))
            .zip(self.image.rgb.chunks_mut(chunk))
            .enumerate();
        let _ = h;
        if self.options.threads <= 1 {
            for (band, (((bin, bg), lin), out)) in jobs {
                compose_band(bin, (band * rows) as i32, w, bg, lin, out);
            }
            return;
        }
        ComputeTaskPool::get().scope(|scope| {
            for (band, (((bin, bg), lin), out)) in jobs {
                scope.spawn(async move {
                    compose_band(bin, (band * rows) as i32, w, bg, lin, out);
                });
            }
        });
    }
}

/// Projects one instance; `None` when it deposits nothing (behind the near plane, off the
/// image, zero size or alpha, non-finite values). Returns the splat and its head's depth.
fn splat(
    cam: &Camera,
    inst: &ParticleInstance,
    streak: f32,
    additive: bool,
) -> Option<(Splat, f32)> {
    let [r, g, b, a] = inst.color;
    let ok = |c: f32| c.is_finite() && c >= 0.0;
    if !(ok(r) && ok(g) && ok(b) && a.is_finite() && a > 0.0) {
        return None;
    }
    let a = a.min(1.0);
    let x = Vec3::from(inst.position);
    let mut head = cam.to_camera(x);
    let mut tail = head;
    let v = Vec3::from(inst.velocity);
    if streak > 0.0 && v.is_finite() && v != Vec3::ZERO {
        tail = cam.to_camera(x - streak * v);
        // Clip the segment to z >= NEAR.
        match (head.z >= NEAR, tail.z >= NEAR) {
            (true, true) => {}
            (false, false) => return None,
            (true, false) => tail = head + (tail - head) * ((NEAR - head.z) / (tail.z - head.z)),
            (false, true) => head = tail + (head - tail) * ((NEAR - tail.z) / (head.z - tail.z)),
        }
    }
    let (hx, hy, depth) = cam.project_camera(head)?;
    let (tx, ty, _) = cam.project_camera(tail)?;
    let radius = cam.pixel_radius(0.5 * inst.size, depth);
    if !(radius.is_finite() && radius > 0.0) {
        return None;
    }
    let (radius, gain) = if radius < MIN_RADIUS {
        (MIN_RADIUS, (radius / MIN_RADIUS) * (radius / MIN_RADIUS))
    } else {
        (radius, 1.0)
    };
    let r2 = radius * radius;
    let q = (SOFTNESS * r2).max(radius);
    let outer = (r2 + q).sqrt();
    let (width, height) = (cam.width() as f32, cam.height() as f32);
    let (x0, x1) = span(hx.min(tx) - outer, hx.max(tx) + outer, width);
    let (y0, y1) = span(hy.min(ty) - outer, hy.max(ty) + outer, height);
    if x0 >= x1 || y0 >= y1 {
        return None;
    }
    let (dx, dy) = (tx - hx, ty - hy);
    let len2 = dx * dx + dy * dy;
    let inv_len2 = if len2 > 1e-6 { 1.0 / len2 } else { 0.0 };
    let a = a * gain;
    let rgb = if additive {
        [r * a, g * a, b * a]
    } else {
        [r, g, b]
    };
    Some((
        Splat {
            hx,
            hy,
            dx,
            dy,
            inv_len2,
            inner2: r2 - q,
            outer2: r2 + q,
            inv_span: 0.5 / q,
            rgb,
            a,
            additive,
            x0: x0 as i16,
            x1: x1 as i16,
            y0: y0 as i16,
            y1: y1 as i16,
        },
        depth,
    ))
}

/// The pixels `first..end` of `0..n` whose centres `i + 0.5` lie in `[lo, hi]`.
#[inline(always)]
fn span(lo: f32, hi: f32, n: f32) -> (i32, i32) {
    let first = ceil_i((lo - 0.5).clamp(-1.0, n));
    let last = floor_i((hi - 0.5).clamp(-1.0, n));
    (first.max(0), last.min(n as i32 - 1) + 1)
}

/// `c(d)` from the squared distance (see the module doc), without branches: `u` clamped to
/// `[0, 1]` gives exactly 1 on the inner disc and 0 outside.
#[inline(always)]
fn coverage(s: &Splat, d2: f32) -> f32 {
    let t = ((d2 - s.inner2) * s.inv_span).clamp(0.0, 1.0);
    1.0 - t * t * (3.0 - 2.0 * t)
}

/// `floor(x)` as an integer, for `|x|` well inside `i32` (no libm call).
#[inline(always)]
fn floor_i(x: f32) -> i32 {
    let i = x as i32;
    if (i as f32) > x { i - 1 } else { i }
}

/// `ceil(x)` as an integer, for `|x|` well inside `i32`.
#[inline(always)]
fn ceil_i(x: f32) -> i32 {
    -floor_i(-x)
}

/// Adds (`ADDITIVE`) or blends one pixel.
#[inline(always)]
fn deposit<const ADDITIVE: bool>(s: &Splat, p: &mut [f32], c: f32) {
    if ADDITIVE {
        p[0] += s.rgb[0] * c;
        p[1] += s.rgb[1] * c;
        p[2] += s.rgb[2] * c;
    } else {
        let a = s.a * c;
        let keep = 1.0 - a;
        p[0] = s.rgb[0] * a + p[0] * keep;
        p[1] = s.rgb[1] * a + p[1] * keep;
        p[2] = s.rgb[2] * a + p[2] * keep;
    }
}

/// Draws a dot's rows `ya..yb` into the band starting at row `y0`. Every pixel of the box is
/// visited: outside the outer circle `c = 0` adds exactly nothing (`x + 0 = x`,
/// `0 + x (1 - 0) = x`), which is cheaper than finding each row's chord.
#[inline(always)]
fn draw_dot<const ADDITIVE: bool>(
    s: &Splat,
    lin: &mut [f32],
    width: usize,
    y0: i32,
    ya: i32,
    yb: i32,
) {
    let (xa, xb) = (s.x0 as usize, s.x1 as usize);
    let px0 = xa as f32 + 0.5 - s.hx;
    for y in ya..yb {
        let py = y as f32 + 0.5 - s.hy;
        let py2 = py * py;
        let base = (y - y0) as usize * width;
        let row = &mut lin[(base + xa) * 3..(base + xb) * 3];
        let mut px = px0;
        for p in row.chunks_exact_mut(3) {
            let c = coverage(s, px * px + py2);
            px += 1.0;
            deposit::<ADDITIVE>(s, p, c);
        }
    }
}

/// Draws a streak's rows `ya..yb` into the band starting at row `y0`.
#[inline(always)]
fn draw_streak<const ADDITIVE: bool>(
    s: &Splat,
    lin: &mut [f32],
    width: usize,
    y0: i32,
    ya: i32,
    yb: i32,
) {
    for y in ya..yb {
        let py = y as f32 + 0.5 - s.hy;
        let base = (y - y0) as usize * width;
        let row = &mut lin[(base + s.x0 as usize) * 3..(base + s.x1 as usize) * 3];
        let mut px = s.x0 as f32 + 0.5 - s.hx;
        for p in row.chunks_exact_mut(3) {
            let t = ((px * s.dx + py * s.dy) * s.inv_len2).clamp(0.0, 1.0);
            let (ex, ey) = (px - t * s.dx, py - t * s.dy);
            px += 1.0;
            let d2 = ex * ex + ey * ey;
            if d2 < s.outer2 {
                deposit::<ADDITIVE>(s, p, coverage(s, d2));
            }
        }
    }
}

/// Draws `splats` into one band (rows `y0..`, as many as `lin` holds), in their order, and
/// encodes it to `out`. `lin` holds the background on entry and again on return: only the
/// span of each row that a particle's box touched is encoded (elsewhere the band is the
/// pre-encoded background) and then restored.
fn compose_band(
    splats: &[Splat],
    y0: i32,
    width: usize,
    (bg, bg_srgb): (&[f32], &[u8]),
    lin: &mut [f32],
    out: &mut [u8],
) {
    let rows = lin.len() / (3 * width);
    let y_end = y0 + rows as i32;
    let mut dirty = [(i32::MAX, 0i32); BAND_ROWS];
    for s in splats {
        let (ya, yb) = (i32::from(s.y0).max(y0), i32::from(s.y1).min(y_end));
        for d in &mut dirty[(ya - y0) as usize..(yb - y0) as usize] {
            *d = (d.0.min(i32::from(s.x0)), d.1.max(i32::from(s.x1)));
        }
        match (s.inv_len2 == 0.0, s.additive) {
            (true, true) => draw_dot::<true>(s, lin, width, y0, ya, yb),
            (true, false) => draw_dot::<false>(s, lin, width, y0, ya, yb),
            (false, true) => draw_streak::<true>(s, lin, width, y0, ya, yb),
            (false, false) => draw_streak::<false>(s, lin, width, y0, ya, yb),
        }
    }
    out.copy_from_slice(bg_srgb);
    for (row, &(xa, xb)) in dirty.iter().take(rows).enumerate() {
        if xa < xb {
            let span = (row * width + xa as usize) * 3..(row * width + xb as usize) * 3;
            crate::srgb::encode_into(&lin[span.clone()], &mut out[span.clone()]);
            lin[span.clone()].copy_from_slice(&bg[span]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coverage_is_one_inside_half_at_the_radius_and_zero_outside() {
        let cam = Camera::new(Vec3::ZERO, Vec3::NEG_Z, Vec3::Y, 90.0, 200, 200).unwrap();
        // f = 100 px; a particle of diameter 0.2 m at 1 m: r = 10 px.
        let inst = ParticleInstance {
            position: [0.0, 0.0, -1.0],
            size: 0.2,
            color: [1.0; 4],
            ..Default::default()
        };
        let (s, depth) = splat(&cam, &inst, 0.0, true).unwrap();
        assert!((depth - 1.0).abs() < 1e-6);
        // q = 0.75 r^2 = 75: c = 1 within d^2 <= 25, 1/2 at d = r, 0 from d^2 >= 175.
        assert_eq!(coverage(&s, 0.0), 1.0);
        assert_eq!(coverage(&s, 24.9), 1.0);
        assert!((coverage(&s, 100.0) - 0.5).abs() < 1e-6);
        assert_eq!(coverage(&s, 175.0), 0.0);
        assert!((s.outer2 - 175.0).abs() < 1e-3);
    }
}
