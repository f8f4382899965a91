//! The frame overlay: time, step and particle count, in DejaVu Sans (embedded from the
//! `dejavu` crate, rasterised by `ab_glyph`, so no system font is needed).
//!
//! Text is drawn after the sRGB encoding, into the 8-bit image: each pixel moves towards the
//! text colour by the glyph's coverage `c` in `[0, 1]`, `out = out + c (text - out)`, over a
//! one-pixel dark shadow that keeps it legible on bright particles.

use ab_glyph::{Font, FontRef, PxScale, ScaleFont, point};

use crate::image::Image;

/// Text height (px).
pub const TEXT_PX: f32 = 16.0;
/// Text colour (sRGB).
const TEXT: [u8; 3] = [225, 228, 235];
/// Shadow colour (sRGB).
const SHADOW: [u8; 3] = [0, 0, 0];

/// What the overlay says.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Overlay {
    /// Simulated time (s).
    pub time: f64,
    /// Fixed steps completed.
    pub step: u64,
    /// Particles drawn (or alive).
    pub particles: usize,
    /// A label written first (the preset's name), or empty.
    pub label: String,
}

impl Overlay {
    /// The line of text: `label   t 1.250 s   step 75   1234 particles`.
    #[must_use]
    pub fn text(&self) -> String {
        let mut s = String::new();
        if !self.label.is_empty() {
            s.push_str(&self.label);
            s.push_str("   ");
        }
        s.push_str(&format!(
            "t {:.3} s   step {}   {} particles",
            self.time, self.step, self.particles
        ));
        s
    }
}

/// The embedded font (`None` only if the embedded file failed to parse).
#[must_use]
pub fn font() -> Option<FontRef<'static>> {
    FontRef::try_from_slice(dejavu::sans::regular()).ok()
}

/// Draws one line of text with its top-left corner at `(x, y)` (px), clipped to the image.
pub fn draw_text(font: &FontRef<'_>, image: &mut Image, x: f32, y: f32, text: &str) {
    for (offset, colour) in [(1.0, SHADOW), (0.0, TEXT)] {
        draw_glyphs(font, image, x + offset, y + offset, text, colour);
    }
}

fn draw_glyphs(font: &FontRef<'_>, image: &mut Image, x: f32, y: f32, text: &str, rgb: [u8; 3]) {
    let scale = PxScale::from(TEXT_PX);
    let scaled = font.as_scaled(scale);
    let baseline = y + scaled.ascent();
    let mut caret = x;
    let mut previous = None;
    for ch in text.chars() {
        let id = scaled.glyph_id(ch);
        if let Some(p) = previous {
            caret += scaled.kern(p, id);
        }
        previous = Some(id);
        let glyph = id.with_scale_and_position(scale, point(caret, baseline));
        caret += scaled.h_advance(id);
        let Some(outline) = font.outline_glyph(glyph) else {
            continue;
        };
        let bounds = outline.px_bounds();
        outline.draw(|gx, gy, c| {
            let px = bounds.min.x as i64 + i64::from(gx);
            let py = bounds.min.y as i64 + i64::from(gy);
            if px < 0 || py < 0 || px >= i64::from(image.width) || py >= i64::from(image.height) {
                return;
            }
            let c = c.clamp(0.0, 1.0);
            let i = (py as usize * image.width as usize + px as usize) * 3;
            for (o, t) in image.rgb[i..i + 3].iter_mut().zip(rgb) {
                let v = f32::from(*o) + c * (f32::from(t) - f32::from(*o));
                *o = v.round().clamp(0.0, 255.0) as u8;
            }
        });
    }
}
