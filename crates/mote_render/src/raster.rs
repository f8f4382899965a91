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
//! # Cost
//!
//! Per particle: one projection (two for a streak), one division for the depth's pixel
//! radius, one square root for the outer radius; per pixel of its box, no division or square
//! root. A dot visits its whole box (`c = 0` outside the outer circle adds exactly nothing);
//! its columns' `px^2` are computed once for all its rows, and coverage four pixels at a time.
//! A streak visits, per row, only the box's columns within the slab
//! `|px dy - py dx| <= R |(dx, dy)|` (`R = sqrt(r^2 + q)`) that holds its capsule, so its cost
//! grows with the capsule's area, not its box's; the exact `d^2 < R^2` test picks the covered
//! pixels, so the image is the one the whole box would give. The framebuffer is linear RGB in
//! four-lane `f32` pixels (one vector operation per deposit; the fourth lane is not read).
//! Back-to-front order is a stable radix sort of each band's splats by the bits of their depth
//! (four byte passes at most, a pass skipped when every key shares its byte), started from
//! extraction order, which gives the order above exactly.
//!
//! # Threads
//!
//! The image is cut into horizontal bands of [`BAND_ROWS`] rows, and each particle is listed,
//! in extraction order, in the bands its rows touch. Projection cuts the frame's instances
//! into contiguous pieces, each projected into its own lists per band; a band's list is its
//! pieces' lists one after the other, so it is the same whatever the cut. Each band (with any
//! alpha batch, first sorting its list back to front) draws its particles, clipped to its
//! rows, into its rows of the framebuffer (which hold the background) and encodes them (so its
//! framebuffer rows stay in cache). A pixel is written by one band only, with the same
//! operations in the same order whatever the cut or the thread that runs the band, so the
//! image is byte-identical on any number of threads ([`RenderOptions::threads`]: 1 projects in
//! one piece and runs the bands in turn on the calling thread; `n > 1` runs the pieces, then
//! the bands, as tasks on bevy's `ComputeTaskPool`).

use std::ops::Range;

use ab_glyph::FontRef;
use bevy_tasks::ComputeTaskPool;
use glam::{Vec3, Vec4};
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

/// Rows per band: a band's linear rows (`16 x 800 x 16` bytes at 800 px) stay in cache while
/// its particles are drawn.
pub const BAND_ROWS: usize = 16;

/// Most pieces the instances are cut into for projecting on several threads.
const MAX_PIECES: usize = 16;
/// Fewest instances in a piece.
const MIN_PIECE: usize = 4096;
/// Extra width (px) of the slab a streak's rows are clipped to (see `draw_streak`).
const SLAB_MARGIN: f32 = 1.0 / 64.0;
/// Columns of a particle's box drawn at once (their `px` in a small array on the stack).
const COLS: usize = 16;

/// How a [`Renderer`] draws.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderOptions {
    /// Background colour, linear RGB. Default [`BACKGROUND`].
    pub background: [f32; 3],
    /// Threads: 1 draws on the calling thread; `n > 1` runs the pieces of the projection and
    /// the bands of rows as tasks on bevy's compute pool (initialised to every core if it is
    /// not yet; its size bounds the threads really used). The image is the same either way.
    /// Default: the compute pool's thread count.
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
    /// Colour, linear RGB, then alpha times the small-particle coverage scale; for additive
    /// splats the RGB is premultiplied by that alpha.
    rgba: Vec4,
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
    /// `!depth.to_bits()` of the head's depth: ascending is back to front (positive floats
    /// order as their bits).
    depth_key: u32,
    /// Pixel columns `x0..x1`, rows `y0..y1` that may be covered (clipped to the image).
    x0: i16,
    x1: i16,
    y0: i16,
    y1: i16,
    additive: bool,
}

/// A batch ready to project: its instances, streak (s, 0 for dots) and whether it is additive.
type Part<'a> = (&'a [ParticleInstance], f32, bool);

/// Draws [`Extraction`]s through a [`Camera`] into an [`Image`]. Keeps its buffers between
/// frames.
pub struct Renderer {
    camera: Camera,
    options: RenderOptions,
    /// The background with the colliders drawn in, linear RGB (the fourth lane unused).
    background: Vec<Vec4>,
    /// The background encoded to sRGB.
    background_srgb: Vec<u8>,
    /// Between frames equal to `background` (each band restores what it drew on).
    linear: Vec<Vec4>,
    image: Image,
    /// Per piece of the frame's instances, per band: the piece's splats touching the band,
    /// in extraction order.
    pieces: Vec<Vec<Vec<Splat>>>,
    /// Pieces used by the last projection.
    used: usize,
    /// Whether the last frame is drawn back to front.
    sorted: bool,
    /// Per band: the sort keys and the radix sort's scratch.
    keys: Vec<(Vec<u64>, Vec<u64>)>,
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
        let background = vec![Vec4::new(bg[0], bg[1], bg[2], 0.0); w * h];
        let mut background_srgb = vec![0; w * h * 3];
        crate::srgb::encode_rgba_into(&background, &mut background_srgb);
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
            pieces: Vec::new(),
            used: 0,
            sorted: false,
            keys: Vec::new(),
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
        let mut rgb: Vec<f32> = bg
            .iter()
            .copied()
            .cycle()
            .take(self.background.len() * 3)
            .collect();
        crate::scene::draw_colliders(&self.camera, colliders, &mut rgb);
        for (p, c) in self.background.iter_mut().zip(rgb.chunks_exact(3)) {
            *p = Vec4::new(c[0], c[1], c[2], 0.0);
        }
        crate::srgb::encode_rgba_into(&self.background, &mut self.background_srgb);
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

    /// Projects the instances and lists them, in extraction order, in the bands of rows they
    /// touch: the instances are cut into pieces (one on one thread), each projected into its
    /// own lists per band, so a band's list is its pieces' lists one after the other. Each
    /// list holds copies of its splats, so that a band reads them in sequence (indices into
    /// one big array would miss the cache on every particle).
    fn project(&mut self, ex: &Extraction) {
        let bands = (self.camera.height() as usize).div_ceil(BAND_ROWS);
        let parts: Vec<Part> = ex
            .batches
            .iter()
            .filter_map(|b| {
                let instances = ex.instances.get(b.range.clone())?;
                let streak = if b.streak.is_finite() {
                    b.streak.max(0.0)
                } else {
                    0.0
                };
                Some((instances, streak, b.blend == Blend::Additive))
            })
            .collect();
        // With any alpha batch, every particle is drawn back to front.
        self.sorted = parts.iter().any(|&(_, _, additive)| !additive);
        let total: usize = parts.iter().map(|p| p.0.len()).sum();
        let pieces = if self.options.threads <= 1 {
            1
        } else {
            let pool = ComputeTaskPool::get().thread_num().max(1);
            (2 * self.options.threads.min(pool))
                .min(MAX_PIECES)
                .min(total.div_ceil(MIN_PIECE))
                .max(1)
        };
        if self.pieces.len() < pieces {
            self.pieces.resize_with(pieces, Vec::new);
        }
        for piece in &mut self.pieces[..pieces] {
            piece.resize_with(bands, Vec::new);
            for bin in piece.iter_mut() {
                bin.clear();
            }
        }
        self.used = pieces;
        let cam = &self.camera;
        let range = |i: usize| total * i / pieces..total * (i + 1) / pieces;
        if pieces == 1 {
            project_piece(cam, &parts, range(0), &mut self.pieces[0]);
            return;
        }
        let parts = &parts;
        ComputeTaskPool::get().scope(|scope| {
            for (i, bins) in self.pieces[..pieces].iter_mut().enumerate() {
                scope.spawn(async move { project_piece(cam, parts, range(i), bins) });
            }
        });
    }

    /// Draws the bands.
    fn compose(&mut self) {
        let w = self.camera.width() as usize;
        let h = self.camera.height() as usize;
        let rows = BAND_ROWS.min(h);
        let chunk = rows * w;
        self.keys.resize_with(h.div_ceil(rows), Default::default);
        let (pieces, sorted) = (&self.pieces[..self.used], self.sorted);
        let jobs = self
            .keys
            .iter_mut()
            .zip(
                self.background
                    .chunks(chunk)
                    .zip(self.background_srgb.chunks(chunk * 3)),
            )
            .zip(self.linear.chunks_mut(chunk))
            .zip(self.image.rgb.chunks_mut(chunk * 3))
            .enumerate();
        let band = move |b: usize, keys, bg, lin, out| {
            let list = Bands { pieces, band: b };
            compose_band(list, sorted, (b * rows) as i32, w, keys, bg, lin, out);
        };
        if self.options.threads <= 1 {
            for (b, (((keys, bg), lin), out)) in jobs {
                band(b, keys, bg, lin, out);
            }
            return;
        }
        ComputeTaskPool::get().scope(|scope| {
            for (b, (((keys, bg), lin), out)) in jobs {
                scope.spawn(async move { band(b, keys, bg, lin, out) });
            }
        });
    }
}

/// One band's splats: its list in each piece, the pieces in order.
#[derive(Clone, Copy)]
struct Bands<'a> {
    pieces: &'a [Vec<Vec<Splat>>],
    band: usize,
}

impl<'a> Bands<'a> {
    fn lists(self) -> impl Iterator<Item = &'a [Splat]> {
        self.pieces.iter().map(move |p| p[self.band].as_slice())
    }
}

/// Projects the instances `range` of the frame (counted across `parts`) into `bins`, one list
/// per band of [`BAND_ROWS`] rows, in extraction order.
fn project_piece(cam: &Camera, parts: &[Part], range: Range<usize>, bins: &mut [Vec<Splat>]) {
    let mut offset = 0;
    for &(instances, streak, additive) in parts {
        let (lo, hi) = (
            range.start.max(offset),
            range.end.min(offset + instances.len()),
        );
        if lo < hi {
            for inst in &instances[lo - offset..hi - offset] {
                if let Some((s, _)) = splat(cam, inst, streak, additive) {
                    let (first, last) =
                        (s.y0 as usize / BAND_ROWS, (s.y1 as usize - 1) / BAND_ROWS);
                    for b in &mut bins[first..=last] {
                        b.push(s);
                    }
                }
            }
        }
        offset += instances.len();
    }
}

/// Projects one instance; `None` when it deposits nothing (behind the near plane, off the
/// image, zero size or alpha, non-finite values). Returns the splat and its head's depth.
#[inline]
fn splat(
    cam: &Camera,
    inst: &ParticleInstance,
    streak: f32,
    additive: bool,
) -> Option<(Splat, f32)> {
    // RGB finite and >= 0, alpha finite and > 0 (at least the least subnormal); a NaN fails
    // every comparison.
    let color = Vec4::from(inst.color);
    let least = Vec4::new(0.0, 0.0, 0.0, f32::from_bits(1));
    if !(color.cmpge(least) & color.cmplt(Vec4::INFINITY)).all() {
        return None;
    }
    let [r, g, b, a] = inst.color;
    let a = a.min(1.0);
    let x = Vec3::from(inst.position);
    let mut head = cam.to_camera(x);
    let v = Vec3::from(inst.velocity);
    let streaked = streak > 0.0 && v.is_finite() && v != Vec3::ZERO;
    let mut tail = head;
    if streaked {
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
    let (tx, ty) = if streaked {
        let (tx, ty, _) = cam.project_camera(tail)?;
        (tx, ty)
    } else {
        (hx, hy)
    };
    let radius = cam.pixel_radius(0.5 * inst.size, depth);
    if !(radius > 0.0 && radius < f32::INFINITY) {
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
    let rgba = if additive {
        Vec4::new(r * a, g * a, b * a, a)
    } else {
        Vec4::new(r, g, b, a)
    };
    Some((
        Splat {
            rgba,
            hx,
            hy,
            dx,
            dy,
            inv_len2,
            inner2: r2 - q,
            outer2: r2 + q,
            inv_span: 0.5 / q,
            depth_key: !depth.to_bits(),
            additive,
            x0: x0 as i16,
            x1: x1 as i16,
            y0: y0 as i16,
            y1: y1 as i16,
        },
        depth,
    ))
}

/// `x` clamped to `[lo, hi]` (a NaN stays NaN, as with `f32::clamp`).
#[inline(always)]
fn clamp(x: f32, lo: f32, hi: f32) -> f32 {
    if x < lo {
        lo
    } else if x > hi {
        hi
    } else {
        x
    }
}

/// The pixels `first..end` of `0..n` whose centres `i + 0.5` lie in `[lo, hi]`.
#[inline(always)]
fn span(lo: f32, hi: f32, n: f32) -> (i32, i32) {
    let first = ceil_i(clamp(lo - 0.5, -1.0, n));
    let last = floor_i(clamp(hi - 0.5, -1.0, n));
    (first.max(0), last.min(n as i32 - 1) + 1)
}

/// `c(d)` from the squared distance (see the module doc), without branches: `u` clamped to
/// `[0, 1]` gives exactly 1 on the inner disc and 0 outside.
#[cfg_attr(not(test), allow(dead_code))]
#[inline(always)]
fn coverage(s: &Splat, d2: f32) -> f32 {
    let t = ((d2 - s.inner2) * s.inv_span).clamp(0.0, 1.0);
    1.0 - t * t * (3.0 - 2.0 * t)
}

/// [`coverage`] of four squared distances at once (the same operations lane by lane).
#[inline(always)]
fn coverage4(s: &Splat, d2: Vec4) -> Vec4 {
    let t = ((d2 - Vec4::splat(s.inner2)) * s.inv_span).clamp(Vec4::ZERO, Vec4::ONE);
    Vec4::ONE - t * t * (Vec4::splat(3.0) - 2.0 * t)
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

/// Adds (`ADDITIVE`) or blends one pixel (the fourth lane is not read).
#[inline(always)]
fn deposit<const ADDITIVE: bool>(s: &Splat, p: &mut Vec4, c: f32) {
    if ADDITIVE {
        *p += s.rgba * c;
    } else {
        let a = s.rgba.w * c;
        *p = s.rgba * a + *p * (1.0 - a);
    }
}

/// Draws a dot's rows `ya..yb` into the band starting at row `y0`. Every pixel of the box is
/// visited: outside the outer circle `c = 0` adds exactly nothing (`x + 0 = x`,
/// `0 + x (1 - 0) = x`), which is cheaper than finding each row's chord. The columns' `px^2`
/// are computed once for all rows; coverage is computed four pixels at a time.
#[inline(always)]
fn draw_dot<const ADDITIVE: bool>(
    s: &Splat,
    lin: &mut [Vec4],
    width: usize,
    y0: i32,
    ya: i32,
    yb: i32,
) {
    let (x0, x1) = (s.x0 as usize, s.x1 as usize);
    let mut px = x0 as f32 + 0.5 - s.hx;
    let mut px2 = [0.0f32; COLS];
    let mut xa = x0;
    while xa < x1 {
        let n = (x1 - xa).min(COLS);
        for p in &mut px2[..n] {
            *p = px * px;
            px += 1.0;
        }
        for y in ya..yb {
            let py = y as f32 + 0.5 - s.hy;
            let py2 = Vec4::splat(py * py);
            let base = (y - y0) as usize * width + xa;
            for (pixels, p2) in lin[base..base + n].chunks_mut(4).zip(px2.chunks_exact(4)) {
                let c = coverage4(s, Vec4::from_slice(p2) + py2).to_array();
                for (p, &c) in pixels.iter_mut().zip(&c) {
                    deposit::<ADDITIVE>(s, p, c);
                }
            }
        }
        xa += n;
    }
}

/// Draws a streak's rows `ya..yb` into the band starting at row `y0`. Each row visits only
/// the columns of the box whose centres lie in the slab `|px dy - py dx| <= R |(dx, dy)|`
/// (`R = sqrt(r^2 + q)`, the outer radius; widened by [`SLAB_MARGIN`]) that holds the
/// capsule: four pixels at a time, the columns' `px` computed once for all rows. The exact
/// distance test `d^2 < R^2` then picks the covered pixels, as if the whole box were visited.
#[inline(always)]
fn draw_streak<const ADDITIVE: bool>(
    s: &Splat,
    lin: &mut [Vec4],
    width: usize,
    y0: i32,
    ya: i32,
    yb: i32,
) {
    let (x0, x1) = (i32::from(s.x0), i32::from(s.x1));
    // The slab's centre line crosses the row at pixel centre `py` at `hx + py dx / dy`, and
    // the slab is `R |(dx, dy)| / |dy|` wide on either side of it (plus a margin far above the
    // rounding error); nearly horizontal slabs take every column of the box.
    let slab = s.dy.abs() >= 1e-3;
    let slope = s.dx / s.dy;
    let reach = (s.outer2 * (s.dx * s.dx + s.dy * s.dy)).sqrt() / s.dy.abs() + SLAB_MARGIN;
    let mut px = x0 as f32 + 0.5 - s.hx;
    let mut pxs = [0.0f32; COLS + 4];
    let (outer2, dx, dy) = (Vec4::splat(s.outer2), s.dx, s.dy);
    let mut xa = x0;
    while xa < x1 {
        let n = (x1 - xa).min(COLS as i32);
        for p in &mut pxs[..n as usize] {
            *p = px;
            px += 1.0;
        }
        let xb = xa + n;
        let (fa, fb) = (xa as f32, xb as f32);
        for y in ya..yb {
            let py = y as f32 + 0.5 - s.hy;
            let (a, b) = if slab {
                // Columns `x` whose centre `x + 0.5` is within `reach` of the line. Nothing
                // here is NaN: a streak's `hx`, `dx`, `dy` are finite, and `|dy| >= 1e-3`.
                let cx = s.hx + py * slope;
                let (lo, hi) = (cx - reach - 0.5, cx + reach + 0.5);
                let lo = if lo > fa { lo.min(fb) } else { fa };
                let hi = if hi < fb { hi } else { fb };
                // `0 <= xa <= lo <= xb`, `hi <= xb`: truncation is `floor` where it matters.
                let (ia, ib) = (lo as i32, hi as i32);
                (ia + i32::from((ia as f32) < lo), ib)
            } else {
                (xa, xb)
            };
            if a >= b {
                continue;
            }
            let k = (a - xa) as usize;
            let (pydy, py4) = (Vec4::splat(py * dy), Vec4::splat(py));
            let base = (y - y0) as usize * width;
            let row = &mut lin[base + a as usize..base + b as usize];
            for (pixels, px4) in row.chunks_mut(4).zip(pxs[k..].chunks_exact(4)) {
                let px4 = Vec4::from_slice(px4);
                let t = ((px4 * dx + pydy) * s.inv_len2).clamp(Vec4::ZERO, Vec4::ONE);
                let (ex, ey) = (px4 - t * dx, py4 - t * dy);
                let d2 = ex * ex + ey * ey;
                let c = Vec4::select(d2.cmplt(outer2), coverage4(s, d2), Vec4::ZERO);
                for (p, &c) in pixels.iter_mut().zip(&c.to_array()) {
                    deposit::<ADDITIVE>(s, p, c);
                }
            }
        }
        xa += n;
    }
}

/// Draws one splat into the band of rows `y0..y_end` (clipped to it), widening each row's
/// `dirty` span of columns to its box.
#[inline(always)]
fn draw_splat(
    s: &Splat,
    lin: &mut [Vec4],
    width: usize,
    y0: i32,
    y_end: i32,
    dirty: &mut [(i32, i32); BAND_ROWS],
) {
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

/// Sorts keys `(depth_key << 32) | i`, whose low halves `i` increase along the slice, by
/// their high halves, keeping the order of equal ones: so by `(depth_key, i)`. A
/// least-significant-digit radix sort, one pass per byte of the high half (a byte that every
/// key shares is skipped), with `tmp` as scratch; short lists by `sort_unstable`.
fn sort_back_to_front(keys: &mut Vec<u64>, tmp: &mut Vec<u64>) {
    let n = keys.len();
    if n <= 64 {
        keys.sort_unstable();
        return;
    }
    let mut counts = [[0u32; 256]; 4];
    for &k in keys.iter() {
        let h = (k >> 32) as u32;
        counts[0][(h & 255) as usize] += 1;
        counts[1][(h >> 8 & 255) as usize] += 1;
        counts[2][(h >> 16 & 255) as usize] += 1;
        counts[3][(h >> 24) as usize] += 1;
    }
    tmp.clear();
    tmp.resize(n, 0);
    for (pass, count) in counts.iter().enumerate() {
        let shift = 32 + 8 * pass;
        if count[(keys[0] >> shift & 255) as usize] as usize == n {
            continue;
        }
        let mut next = [0usize; 256];
        let mut sum = 0;
        for (o, &c) in next.iter_mut().zip(count) {
            *o = sum;
            sum += c as usize;
        }
        for &k in keys.iter() {
            let d = (k >> shift & 255) as usize;
            tmp[next[d]] = k;
            next[d] += 1;
        }
        std::mem::swap(keys, tmp);
    }
}

/// Draws a band's splats (rows `y0..`, as many as `lin` holds) in extraction order, or back
/// to front when `sorted`, and encodes the band to `out`. `lin` holds the background on entry
/// and again on return: only the span of each row that a particle's box touched is encoded
/// (elsewhere the band is the pre-encoded background) and then restored.
#[allow(clippy::too_many_arguments)]
fn compose_band(
    splats: Bands,
    sorted: bool,
    y0: i32,
    width: usize,
    (keys, tmp): &mut (Vec<u64>, Vec<u64>),
    (bg, bg_srgb): (&[Vec4], &[u8]),
    lin: &mut [Vec4],
    out: &mut [u8],
) {
    let rows = lin.len() / width;
    let y_end = y0 + rows as i32;
    let mut dirty = [(i32::MAX, 0i32); BAND_ROWS];
    let mut draw = |s: &Splat| draw_splat(s, lin, width, y0, y_end, &mut dirty);
    if sorted {
        // Keys `(depth_key << 32) | i` with `i` the splat's place in the band's lists one
        // after the other (extraction order); `starts[p]`: where piece `p`'s list begins.
        keys.clear();
        let mut starts = [0usize; MAX_PIECES];
        for (p, list) in splats.lists().enumerate() {
            let start = keys.len();
            starts[p] = start;
            keys.extend(
                list.iter()
                    .enumerate()
                    .map(|(i, s)| (u64::from(s.depth_key) << 32) | (start + i) as u64),
            );
        }
        sort_back_to_front(keys, tmp);
        let n = splats.pieces.len();
        for &k in keys.iter() {
            let i = k as u32 as usize;
            let p = starts[1..n].iter().filter(|&&s| i >= s).count();
            draw(&splats.pieces[p][splats.band][i - starts[p]]);
        }
    } else {
        for list in splats.lists() {
            for s in list {
                draw(s);
            }
        }
    }
    out.copy_from_slice(bg_srgb);
    for (row, &(xa, xb)) in dirty.iter().take(rows).enumerate() {
        if xa < xb {
            let span = row * width + xa as usize..row * width + xb as usize;
            let bytes = span.start * 3..span.end * 3;
            crate::srgb::encode_rgba_into(&lin[span.clone()], &mut out[bytes]);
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
