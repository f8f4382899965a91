//! Animated GIF writing.
//!
//! **Palette: per frame (a local colour table), by median cut.** Particle frames change a lot
//! (a fountain starts empty and fills; sparks fade from white to red), so each frame gets its
//! own 256 colours, fitted to what it shows, instead of one fixed or first-frame palette. The
//! frame's pixels are counted in a histogram of 15-bit colours (5 bits per channel, with the
//! exact 8-bit sums per cell, so a cell's colour is its pixels' mean); the occupied cells are
//! split by median cut (repeatedly, the box with the largest `pixels x longest side` is cut at
//! its pixel median along that side) into at most 256 boxes; each palette entry is the
//! pixel-weighted mean of its box; each cell maps to its nearest entry (squared RGB distance),
//! and each pixel to its cell's entry. No dithering: flat dark backgrounds stay flat and
//! compress well. Everything is integer or exactly ordered arithmetic: the same frames give
//! the same file.
//!
//! **Timing**: a GIF frame delay is a whole number of centiseconds, `delay = round(100 / fps)`
//! (at 30 fps: 3 cs, so it plays at 33.3 fps); viewers slow delays below 2 cs, so `fps` must lie
//! in `(0, 50]`. The animation loops forever.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use crate::RenderError;
use crate::image::Image;

/// Highest frame rate a GIF can show (1 / 2 cs).
pub const MAX_GIF_FPS: f64 = 50.0;

/// The frame delay (cs) at `fps`: `round(100 / fps)`, at least 2.
#[must_use]
pub fn delay_cs(fps: f64) -> u16 {
    (100.0 / fps).round().clamp(2.0, f64::from(u16::MAX)) as u16
}

/// Writes frames to an animated GIF.
pub struct GifWriter<W: Write> {
    encoder: Option<gif::Encoder<W>>,
    width: u16,
    height: u16,
    delay: u16,
    name: String,
    frames: u64,
}

impl GifWriter<BufWriter<File>> {
    /// Creates `path` for a `width x height` animation at `fps` frames per second.
    pub fn create(path: &Path, width: u32, height: u32, fps: f64) -> Result<Self, RenderError> {
        let name = path.display().to_string();
        check(width, height, fps)?;
        let file = File::create(path).map_err(|source| RenderError::Io {
            path: name.clone(),
            source,
        })?;
        Self::new(BufWriter::new(file), width, height, fps, name)
    }
}

fn check(width: u32, height: u32, fps: f64) -> Result<(), RenderError> {
    crate::camera::check_size(width, height)?;
    if !(fps.is_finite() && fps > 0.0 && fps <= MAX_GIF_FPS) {
        return Err(RenderError::GifFps(fps));
    }
    Ok(())
}

impl<W: Write> GifWriter<W> {
    /// A writer into `out`; `name` names it in errors.
    pub fn new(
        out: W,
        width: u32,
        height: u32,
        fps: f64,
        name: impl Into<String>,
    ) -> Result<Self, RenderError> {
        let name = name.into();
        check(width, height, fps)?;
        let (w, h) = (width as u16, height as u16);
        let err = |e| RenderError::Gif {
            path: name.clone(),
            source: e,
        };
        let mut encoder = gif::Encoder::new(out, w, h, &[]).map_err(err)?;
        encoder.set_repeat(gif::Repeat::Infinite).map_err(err)?;
        Ok(Self {
            encoder: Some(encoder),
            width: w,
            height: h,
            delay: delay_cs(fps),
            name,
            frames: 0,
        })
    }

    /// Frames written so far.
    #[must_use]
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Quantises and appends one frame (it must have the writer's size).
    pub fn add_frame(&mut self, image: &Image) -> Result<(), RenderError> {
        if image.width != u32::from(self.width) || image.height != u32::from(self.height) {
            return Err(RenderError::FrameSize {
                expected: (u32::from(self.width), u32::from(self.height)),
                got: (image.width, image.height),
            });
        }
        let (palette, indices) = quantize(&image.rgb);
        let frame = gif::Frame {
            width: self.width,
            height: self.height,
            delay: self.delay,
            palette: Some(palette),
            buffer: std::borrow::Cow::Owned(indices),
            ..gif::Frame::default()
        };
        let encoder = self.encoder.as_mut().ok_or_else(|| RenderError::Io {
            path: self.name.clone(),
            source: std::io::Error::other("the GIF was already finished"),
        })?;
        encoder.write_frame(&frame).map_err(|e| RenderError::Gif {
            path: self.name.clone(),
            source: e,
        })?;
        self.frames += 1;
        Ok(())
    }

    /// Writes the trailer and flushes; returns the output.
    pub fn finish(mut self) -> Result<W, RenderError> {
        let name = self.name.clone();
        let encoder = self.encoder.take().ok_or_else(|| RenderError::Io {
            path: name.clone(),
            source: std::io::Error::other("the GIF was already finished"),
        })?;
        let mut out = encoder.into_inner().map_err(|source| RenderError::Gif {
            path: name.clone(),
            source,
        })?;
        out.flush()
            .map_err(|source| RenderError::Io { path: name, source })?;
        Ok(out)
    }
}

/// One occupied 15-bit histogram cell.
#[derive(Clone, Copy)]
struct Cell {
    /// 5-bit channels.
    key: [u8; 3],
    count: u32,
    /// Sums of the 8-bit channels of its pixels.
    sum: [u64; 3],
}

fn cell_index(p: &[u8]) -> usize {
    (usize::from(p[0] >> 3) << 10) | (usize::from(p[1] >> 3) << 5) | usize::from(p[2] >> 3)
}

/// The median-cut palette (`3 n` bytes, `n <= 256`) and one index per pixel of `rgb`.
#[must_use]
pub fn quantize(rgb: &[u8]) -> (Vec<u8>, Vec<u8>) {
    let mut hist = vec![(0u32, [0u64; 3]); 1 << 15];
    for p in rgb.chunks_exact(3) {
        let h = &mut hist[cell_index(p)];
        h.0 += 1;
        for (sum, &c) in h.1.iter_mut().zip(p) {
            *sum += u64::from(c);
        }
    }
    let mut cells: Vec<Cell> = hist
        .iter()
        .enumerate()
        .filter(|(_, h)| h.0 > 0)
        .map(|(i, h)| Cell {
            key: [(i >> 10) as u8, ((i >> 5) & 31) as u8, (i & 31) as u8],
            count: h.0,
            sum: h.1,
        })
        .collect();
    // Boxes as ranges of `cells`, each with its longest axis and score.
    let scored = |cells: &[Cell], r: std::ops::Range<usize>| {
        let (axis, side) = longest_side(&cells[r.clone()]);
        let pixels: u64 = cells[r.clone()].iter().map(|c| u64::from(c.count)).sum();
        let score = if r.len() < 2 {
            0
        } else {
            pixels * u64::from(side)
        };
        (r, axis, score)
    };
    let mut boxes = vec![scored(&cells, 0..cells.len())];
    while boxes.len() < 256 {
        // The box with the largest pixels x longest side (the first such, for determinism).
        let mut best: Option<(usize, u64)> = None;
        for (b, bx) in boxes.iter().enumerate() {
            if bx.2 > 0 && best.is_none_or(|(_, s)| bx.2 > s) {
                best = Some((b, bx.2));
            }
        }
        let Some((b, _)) = best else {
            break;
        };
        let (r, axis, _) = boxes[b].clone();
        let part = &mut cells[r.clone()];
        part.sort_unstable_by_key(|c| (c.key[axis], c.key));
        let total: u64 = part.iter().map(|c| u64::from(c.count)).sum();
        let mut acc = 0u64;
        let mut cut = 1;
        for (i, c) in part.iter().enumerate() {
            acc += u64::from(c.count);
            if 2 * acc >= total {
                cut = (i + 1).clamp(1, part.len() - 1);
                break;
            }
        }
        boxes[b] = scored(&cells, r.start..r.start + cut);
        boxes.push(scored(&cells, r.start + cut..r.end));
    }
    let mut palette = Vec::with_capacity(boxes.len() * 3);
    for (r, _, _) in &boxes {
        let part = &cells[r.clone()];
        let n: u64 = part.iter().map(|c| u64::from(c.count)).sum::<u64>().max(1);
        for ch in 0..3 {
            let s: u64 = part.iter().map(|c| c.sum[ch]).sum();
            palette.push(((s + n / 2) / n) as u8);
        }
    }
    if palette.is_empty() {
        palette.extend([0, 0, 0]);
    }
    // Each cell's nearest palette entry, by its mean colour.
    let mut map = vec![0u8; 1 << 15];
    for c in &cells {
        let n = u64::from(c.count.max(1));
        let mean = c.sum.map(|s| ((s + n / 2) / n) as i32);
        let mut best = (i32::MAX, 0usize);
        for (k, e) in palette.chunks_exact(3).enumerate() {
            let d: i32 = (0..3).map(|i| (mean[i] - i32::from(e[i])).pow(2)).sum();
            if d < best.0 {
                best = (d, k);
            }
        }
        let k =
            (usize::from(c.key[0]) << 10) | (usize::from(c.key[1]) << 5) | usize::from(c.key[2]);
        map[k] = best.1 as u8;
    }
    let indices = rgb.chunks_exact(3).map(|p| map[cell_index(p)]).collect();
    (palette, indices)
}

/// The axis (0, 1, 2) of the largest 5-bit extent, and that extent.
fn longest_side(cells: &[Cell]) -> (usize, u8) {
    let mut lo = [u8::MAX; 3];
    let mut hi = [0u8; 3];
    for c in cells {
        for i in 0..3 {
            lo[i] = lo[i].min(c.key[i]);
            hi[i] = hi[i].max(c.key[i]);
        }
    }
    (0..3)
        .map(|i| (i, hi[i].saturating_sub(lo[i])))
        .fold((0, 0), |best, x| if x.1 > best.1 { x } else { best })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn few_colours_are_kept_exactly() {
        let rgb: Vec<u8> = [[10u8, 20, 30], [200, 100, 0], [255, 255, 255]]
            .iter()
            .cycle()
            .take(300)
            .flatten()
            .copied()
            .collect();
        let (palette, idx) = quantize(&rgb);
        assert_eq!(palette.len(), 9);
        for (p, &i) in rgb.chunks_exact(3).zip(&idx) {
            assert_eq!(p, &palette[usize::from(i) * 3..][..3]);
        }
    }

    #[test]
    fn a_gradient_gets_256_colours_within_a_few_levels() {
        let rgb: Vec<u8> = (0..256 * 64)
            .flat_map(|i| {
                let (x, y) = ((i % 256) as u8, (i / 256) as u8);
                [x, y.wrapping_mul(4), 255 - x]
            })
            .collect();
        let (palette, idx) = quantize(&rgb);
        assert_eq!(palette.len(), 256 * 3);
        let worst = rgb
            .chunks_exact(3)
            .zip(&idx)
            .map(|(p, &i)| {
                (0..3)
                    .map(|c| (i32::from(p[c]) - i32::from(palette[usize::from(i) * 3 + c])).abs())
                    .max()
                    .unwrap_or(0)
            })
            .max()
            .unwrap_or(0);
        assert!(worst <= 24, "{worst}");
    }
}
