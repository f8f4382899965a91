//! Linear light to 8-bit sRGB.
//!
//! The framebuffer holds linear RGB (`f32`, the units of the particles' colours). Each channel
//! `x` is clamped to `[0, 1]` (additive glow above 1 saturates to white per channel; NaN counts
//! as 0) and encoded with the sRGB transfer function (IEC 61966-2-1)
//!
//! ```text
//! s = 12.92 x                     for x <= 0.0031308
//! s = 1.055 x^(1 / 2.4) - 0.055   otherwise
//! ```
//!
//! then rounded to the nearest of 256 codes, `round(255 s)`. The encoder does not call `powf`
//! per pixel: code `k` is the number of the 255 thresholds `decode((k + 0.5) / 255)` that `x`
//! reaches, read from a table of 65536 entries of `x` and one comparison with the next
//! threshold (a table cell is narrower than a code everywhere: the steepest slope,
//! `255 * 12.92` codes per unit near 0, spans 0.05 code per cell), which gives the same codes
//! as the formula up to the rounding of a threshold to `f32`.

use std::sync::OnceLock;

/// Entries of the coarse table over `[0, 1]`.
const LUT: usize = 65536;

struct Tables {
    /// `thresholds[k]`: the linear value where code `k + 1` begins (`thresholds[255]` is
    /// infinite).
    thresholds: [f32; 256],
    /// `lut[i]`: the code of `x = i / LUT`.
    lut: Vec<u8>,
}

fn tables() -> &'static Tables {
    static T: OnceLock<Tables> = OnceLock::new();
    T.get_or_init(|| {
        let mut thresholds = [f32::INFINITY; 256];
        for (k, t) in thresholds.iter_mut().take(255).enumerate() {
            *t = decode((k as f64 + 0.5) / 255.0) as f32;
        }
        let lut = (0..=LUT)
            .map(|i| {
                let x = i as f32 / LUT as f32;
                thresholds.iter().take_while(|&&t| x >= t).count() as u8
            })
            .collect();
        Tables { thresholds, lut }
    })
}

/// The sRGB transfer function: linear `x` in `[0, 1]` to encoded `s` in `[0, 1]`.
#[must_use]
pub fn encode(x: f64) -> f64 {
    if x <= 0.003_130_8 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    }
}

/// Its inverse: encoded `s` in `[0, 1]` to linear.
#[must_use]
pub fn decode(s: f64) -> f64 {
    if s <= 0.040_45 {
        s / 12.92
    } else {
        ((s + 0.055) / 1.055).powf(2.4)
    }
}

/// Encodes rows of linear RGB to 8-bit sRGB (clamped, see the module doc).
pub fn encode_into(linear: &[f32], out: &mut [u8]) {
    let t = tables();
    for (o, &x) in out.iter_mut().zip(linear) {
        *o = code(t, x);
    }
}

/// Encodes pixels of linear RGB (the fourth lane ignored) to 8-bit sRGB, three bytes each:
/// the same codes as [`encode_into`], without branches (the channels are clamped to `[0, 1]`
/// together, a NaN to 0, and `x = 1` reads the table's last entry, 255).
pub fn encode_rgba_into(linear: &[glam::Vec4], out: &mut [u8]) {
    let t = tables();
    let lut = &t.lut[..=LUT];
    for (o, p) in out.chunks_exact_mut(3).zip(linear) {
        // `max` first: a NaN lane gives its second operand, 0.
        let x = p.max(glam::Vec4::ZERO).min(glam::Vec4::ONE);
        let i = (x * LUT as f32).as_uvec4();
        for (o, (x, i)) in o.iter_mut().zip([(x.x, i.x), (x.y, i.y), (x.z, i.z)]) {
            let c = lut[i as usize];
            *o = c + u8::from(x >= t.thresholds[usize::from(c)]);
        }
    }
}

/// The 8-bit sRGB code of one linear channel value.
#[must_use]
pub fn to_srgb8(x: f32) -> u8 {
    code(tables(), x)
}

#[inline]
fn code(t: &Tables, x: f32) -> u8 {
    if x.is_nan() || x <= 0.0 {
        return 0;
    }
    if x >= 1.0 {
        return 255;
    }
    let c = t.lut[(x * LUT as f32) as usize];
    c + u8::from(x >= t.thresholds[usize::from(c)])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_encoder_matches_the_formula() {
        for i in 0..=100_000 {
            let x = i as f32 / 100_000.0;
            let want = (encode(f64::from(x)) * 255.0).round() as i32;
            let got = i32::from(to_srgb8(x));
            assert!((want - got).abs() <= 1, "{x}: {want} vs {got}");
            // Away from a code boundary they agree exactly.
            let frac = encode(f64::from(x)) * 255.0 - (encode(f64::from(x)) * 255.0).floor();
            if (frac - 0.5).abs() > 1e-3 {
                assert_eq!(want, got, "{x}");
            }
        }
        assert_eq!(to_srgb8(f32::NAN), 0);
        assert_eq!(to_srgb8(-1.0), 0);
        assert_eq!(to_srgb8(7.0), 255);
        assert!((decode(encode(0.2)) - 0.2).abs() < 1e-12);
    }
}
