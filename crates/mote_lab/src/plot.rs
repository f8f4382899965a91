//! The integrators plot: one PNG with three panels (constant acceleration, spring, damper),
//! position against time for every method from engine runs at the lab's `dt`, with the exact
//! solution dashed in black and one shared legend.
//!
//! The problems have fixed physical parameters, so `--dt` changes only the step:
//!
//! | panel | problem | start | shown |
//! |---|---|---|---|
//! | constant acceleration | `y'' = -9.81` | `y0 = 0`, `v0 = 10` m/s (thrown up) | 2 s |
//! | spring | `x'' = -25 x` (`w = 5 dt`: 0.5 at the default `dt = 0.1`) | `x0 = 1`, `v0 = 0` | 5 s |
//! | damper | `v' = -5 v` (`d = 5 dt`) | `x0 = 0`, `v0 = 1` m/s | 1.5 s |
//!
//! Each panel's y-range is the exact solution's, widened to take in the methods' curves but
//! by at most half its span on either side: a method that leaves it (forward Euler growing on
//! the spring) is cut at the edge and named in the panel, instead of squashing the others.
//! Text uses DejaVu Sans embedded from the `dejavu` crate, so no system font is needed.

use std::path::Path;
use std::sync::OnceLock;

use mote_engine::Integrator;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::LabError;
use crate::metrics::clip_to_band;
use crate::runs::{Problem, run};

/// Width of the image (px).
pub const WIDTH: u32 = 1400;
/// Height of the image (px).
pub const HEIGHT: u32 = 1720;
/// Height (px) of the strip of notes under each panel: four lines.
const NOTE_STRIP: u32 = 84;

/// One method's curve in a panel.
#[derive(Clone, Debug, PartialEq)]
pub struct Curve {
    /// Method name.
    pub method: String,
    /// `(t, x)` per step, from `t = 0`.
    pub points: Vec<(f64, f64)>,
    /// The engine removed the particle before the end (non-finite state).
    pub removed: bool,
}

/// One panel of the plot: a test problem, its exact solution and every method's run.
#[derive(Clone, Debug, PartialEq)]
pub struct Panel {
    /// Title, with the problem's parameters.
    pub title: String,
    /// Label of the y axis.
    pub y_label: String,
    /// End time (s) of the x axis.
    pub t_end: f64,
    /// The test problem.
    pub problem: Problem,
    /// Its start `(x0, v0)`.
    pub start: (f64, f64),
    /// The exact solution, finely sampled.
    pub exact: Vec<(f64, f64)>,
    /// One curve per method, in [`Integrator::ALL`] order.
    pub curves: Vec<Curve>,
}

impl Panel {
    /// The panel's y-range: the exact solution's `[lo, hi]` widened to the curves' extremes,
    /// but by at most half the exact span on either side, plus a 5% margin.
    #[must_use]
    pub fn y_range(&self) -> (f64, f64) {
        let (lo, hi) = extent(self.exact.iter().map(|p| p.1)).unwrap_or((-1.0, 1.0));
        let span = if hi > lo { hi - lo } else { 1.0 };
        let (cap_lo, cap_hi) = (lo - 0.5 * span, hi + 0.5 * span);
        let (dlo, dhi) = extent(
            self.curves
                .iter()
                .flat_map(|c| c.points.iter().map(|p| p.1)),
        )
        .unwrap_or((lo, hi));
        let (lo, hi) = (lo.min(dlo.max(cap_lo)), hi.max(dhi.min(cap_hi)));
        let margin = 0.05 * (hi - lo);
        (lo - margin, hi + margin)
    }
}

impl Panel {
    /// What the picture cannot show by itself, one sentence each: the methods whose curve
    /// lies on the exact solution at every step, the methods whose curves coincide (drawn
    /// over each other), and those that leave the y-range. "On" and "coincide" mean within
    /// 0.1% of the exact solution's span at every step.
    #[must_use]
    pub fn notes(&self) -> Vec<String> {
        let (lo, hi) = extent(self.exact.iter().map(|p| p.1)).unwrap_or((-1.0, 1.0));
        let tol = 1e-3 * if hi > lo { hi - lo } else { 1.0 };
        let same = |a: &Curve, b: &Curve| {
            a.points.len() == b.points.len()
                && a.points
                    .iter()
                    .zip(&b.points)
                    .all(|(p, q)| (p.1 - q.1).abs() <= tol)
        };
        let mut notes = Vec::new();
        let on_exact: Vec<&str> = self
            .curves
            .iter()
            .filter(|c| {
                !c.removed
                    && c.points
                        .iter()
                        .all(|&(t, x)| (x - self.exact_at(t)).abs() <= tol)
            })
            .map(|c| c.method.as_str())
            .collect();
        if !on_exact.is_empty() {
            notes.push(format!(
                "on the exact curve at every step: {}",
                on_exact.join(", ")
            ));
        }
        let mut groups: Vec<Vec<&Curve>> = Vec::new();
        for c in &self.curves {
            match groups.iter_mut().find(|g| same(g[0], c)) {
                Some(g) => g.push(c),
                None => groups.push(vec![c]),
            }
        }
        let shared: Vec<String> = groups
            .iter()
            .filter(|g| g.len() > 1 && !on_exact.contains(&g[0].method.as_str()))
            .map(|g| {
                g.iter()
                    .map(|c| c.method.as_str())
                    .collect::<Vec<_>>()
                    .join(" = ")
            })
            .collect();
        if !shared.is_empty() {
            notes.push(format!("same curve: {}", shared.join("; ")));
        }
        let (ylo, yhi) = self.y_range();
        let off: Vec<&str> = self
            .curves
            .iter()
            .filter(|c| c.removed || c.points.iter().any(|p| !(ylo..=yhi).contains(&p.1)))
            .map(|c| c.method.as_str())
            .collect();
        if !off.is_empty() {
            notes.push(format!("off scale (cut at the edge): {}", off.join(", ")));
        }
        notes
    }

    /// The exact solution at `t`.
    fn exact_at(&self, t: f64) -> f64 {
        self.problem.exact(self.start.0, self.start.1, t)
    }
}

/// A y tick label with as many decimals as a tenth of the axis span needs, and no "-0".
fn tick_label(y: f64, span: f64) -> String {
    let decimals = if span.is_finite() && span > 0.0 {
        (-(span / 10.0).log10().floor()).clamp(0.0, 12.0) as usize
    } else {
        2
    };
    let s = format!("{y:.decimals$}");
    if s.trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        s.trim_start_matches('-').to_owned()
    } else {
        s
    }
}

/// Splits `text` into lines of at most `width` characters at spaces.
fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines = Vec::new();
    let mut line = String::new();
    for word in text.split(' ') {
        if !line.is_empty() && line.chars().count() + 1 + word.chars().count() > width {
            lines.push(std::mem::take(&mut line));
        }
        if !line.is_empty() {
            line.push(' ');
        }
        line.push_str(word);
    }
    if !line.is_empty() {
        lines.push(line);
    }
    lines
}

fn extent(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// Runs every method on the three panels' problems at step `dt` (s).
pub fn panels(dt: f64) -> Result<Vec<Panel>, LabError> {
    crate::integrators::check_dt(dt)?;
    type Spec = (String, &'static str, Problem, (f32, f32), f64);
    let specs: [Spec; 3] = [
        (
            "Constant acceleration: y'' = -9.81 m/s², thrown up at 10 m/s".into(),
            "height y (m)",
            Problem::ConstantAcceleration { g: -9.81 },
            (0.0, 10.0),
            2.0,
        ),
        (
            format!(
                "Spring: x'' = -K x, K = 25 /s², x0 = 1 m (w = dt√K = {:.3})",
                5.0 * dt
            ),
            "position x (m)",
            Problem::Spring { k: 25.0, d: 0.0 },
            (1.0, 0.0),
            5.0,
        ),
        (
            format!(
                "Damper: v' = -D v, D = 5 /s, v0 = 1 m/s (d = dt D = {:.3})",
                5.0 * dt
            ),
            "position x (m)",
            Problem::Damper { d: 5.0 },
            (0.0, 1.0),
            1.5,
        ),
    ];
    specs
        .into_iter()
        .map(|(title, y_label, problem, start, span)| {
            let steps = ((span / dt) - 1e-9).ceil().max(1.0) as usize;
            let t_end = steps as f64 * dt;
            let (x0, v0) = (f64::from(start.0), f64::from(start.1));
            let samples = 600;
            let exact = (0..=samples)
                .map(|i| {
                    let t = t_end * f64::from(i) / f64::from(samples);
                    (t, problem.exact(x0, v0, t))
                })
                .collect();
            let curves = Integrator::ALL
                .into_iter()
                .map(|m| {
                    let t = run(m, problem, dt, start, steps, |_, _| false)?;
                    Ok(Curve {
                        method: m.name(),
                        points: t.points(),
                        removed: t.removed,
                    })
                })
                .collect::<Result<Vec<_>, LabError>>()?;
            Ok(Panel {
                title,
                y_label: y_label.into(),
                t_end,
                problem,
                start: (x0, v0),
                exact,
                curves,
            })
        })
        .collect()
}

/// Line colours per method, in [`Integrator::ALL`] order (then repeating).
const COLORS: [RGBColor; 11] = [
    RGBColor(0x1f, 0x77, 0xb4),
    RGBColor(0xff, 0x7f, 0x0e),
    RGBColor(0x2c, 0xa0, 0x2c),
    RGBColor(0xd6, 0x27, 0x28),
    RGBColor(0x94, 0x67, 0xbd),
    RGBColor(0x8c, 0x56, 0x4b),
    RGBColor(0xe3, 0x77, 0xc2),
    RGBColor(0x7f, 0x7f, 0x7f),
    RGBColor(0xbc, 0xbd, 0x22),
    RGBColor(0x17, 0xbe, 0xcf),
    RGBColor(0x00, 0x00, 0x80),
];

fn color(i: usize) -> RGBColor {
    COLORS[i % COLORS.len()]
}

/// Registers the embedded DejaVu Sans as plotters' `sans-serif` (once per process).
pub(crate) fn register_fonts() -> Result<(), LabError> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE.get_or_init(|| {
        let regular = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
        let bold =
            plotters::style::register_font("sans-serif", FontStyle::Bold, dejavu::sans::bold());
        regular.is_ok() && bold.is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(LabError::Plot(
            "the embedded font could not be loaded".into(),
        ))
    }
}

fn plot_err(e: impl std::fmt::Display) -> LabError {
    LabError::Plot(e.to_string())
}

/// Draws the panels into a PNG image ([`WIDTH`] x [`HEIGHT`]) and returns its bytes.
pub fn render_png(panels: &[Panel], dt: f64) -> Result<Vec<u8>, LabError> {
    register_fonts()?;
    let mut rgb = vec![255u8; WIDTH as usize * HEIGHT as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (WIDTH, HEIGHT)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let body = root
            .titled(
                &format!("Mote integrators, dt = {dt} s: position against time (engine runs)"),
                ("sans-serif", 30).into_font().style(FontStyle::Bold),
            )
            .map_err(plot_err)?;
        let (charts, legend) = body.split_horizontally(WIDTH - 330);
        let rows = charts.split_evenly((panels.len().max(1), 1));
        for (panel, area) in panels.iter().zip(&rows) {
            draw_panel(panel, area)?;
        }
        let names: Vec<&str> = panels
            .first()
            .map(|p| p.curves.iter().map(|c| c.method.as_str()).collect())
            .unwrap_or_default();
        draw_legend(&legend, &names)?;
        root.present().map_err(plot_err)?;
    }
    encode_png(&rgb, WIDTH, HEIGHT)
}

/// An 8-bit RGB image of `width x height` as PNG bytes.
pub(crate) fn encode_png(rgb: &[u8], width: u32, height: u32) -> Result<Vec<u8>, LabError> {
    let mut png_bytes = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut png_bytes, width, height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header()?;
        writer.write_image_data(rgb)?;
        writer.finish()?;
    }
    Ok(png_bytes)
}

fn draw_panel<DB: DrawingBackend>(
    panel: &Panel,
    area: &DrawingArea<DB, Shift>,
) -> Result<(), LabError>
where
    DB::ErrorType: 'static,
{
    let (lo, hi) = panel.y_range();
    let (_, height) = area.dim_in_pixel();
    let (area, strip) = area.split_vertically(height.saturating_sub(NOTE_STRIP));
    let mut chart = ChartBuilder::on(&area)
        .caption(&panel.title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..panel.t_end, lo..hi)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc("time t (s)")
        .y_desc(panel.y_label.as_str())
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 18))
        .light_line_style(RGBColor(0xee, 0xee, 0xee))
        .y_label_formatter(&|y| tick_label(*y, hi - lo))
        .draw()
        .map_err(plot_err)?;

    for (i, curve) in panel.curves.iter().enumerate() {
        let c = color(i);
        for piece in clip_to_band(&curve.points, lo, hi) {
            chart
                .draw_series(LineSeries::new(piece, c.stroke_width(2)))
                .map_err(plot_err)?;
        }
        let marks = curve
            .points
            .iter()
            .filter(|p| (lo..=hi).contains(&p.1))
            .map(|&p| Circle::new(p, 3, c.filled()));
        chart.draw_series(marks).map_err(plot_err)?;
    }
    chart
        .draw_series(DashedLineSeries::new(
            panel.exact.iter().copied(),
            12,
            6,
            BLACK.stroke_width(3),
        ))
        .map_err(plot_err)?;
    let mut lines: Vec<String> = panel.notes().iter().flat_map(|n| wrap(n, 125)).collect();
    if lines.len() > 4 {
        lines.truncate(4);
        lines[3].push_str(" ...");
    }
    for (k, line) in lines.iter().enumerate() {
        strip
            .draw(&Text::new(
                line.clone(),
                (90, 4 + 19 * k as i32),
                ("sans-serif", 15)
                    .into_font()
                    .color(&RGBColor(0x60, 0x20, 0x20)),
            ))
            .map_err(plot_err)?;
    }
    Ok(())
}

fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    names: &[&str],
) -> Result<(), LabError>
where
    DB::ErrorType: 'static,
{
    let font = ("sans-serif", 18).into_font();
    let top = 60;
    let row = 34;
    area.draw(&Text::new(
        "method",
        (20, top - 40),
        ("sans-serif", 20).into_font().style(FontStyle::Bold),
    ))
    .map_err(plot_err)?;
    for (i, name) in names.iter().enumerate() {
        let y = top + row * i as i32;
        let c = color(i);
        area.draw(&PathElement::new(vec![(15, y), (60, y)], c.stroke_width(3)))
            .map_err(plot_err)?;
        area.draw(&Circle::new((37, y), 4, c.filled()))
            .map_err(plot_err)?;
        area.draw(&Text::new(name.to_string(), (70, y - 9), font.clone()))
            .map_err(plot_err)?;
    }
    let y = top + row * names.len() as i32 + 6;
    area.draw(&DashedPathElement::new(
        vec![(15, y), (60, y)],
        12,
        6,
        BLACK.stroke_width(3),
    ))
    .map_err(plot_err)?;
    area.draw(&Text::new("exact", (70, y - 9), font.clone()))
        .map_err(plot_err)?;
    let notes = [
        "Lines: engine positions per step",
        "(one particle, mass 1).",
        "Curves that leave a panel's range",
        "are cut at its edge. Under each",
        "panel: which methods lie on the",
        "exact curve, which coincide, and",
        "which go off scale.",
    ];
    for (k, line) in notes.iter().enumerate() {
        area.draw(&Text::new(
            *line,
            (15, y + 40 + 24 * k as i32),
            ("sans-serif", 15).into_font(),
        ))
        .map_err(plot_err)?;
    }
    Ok(())
}

/// Runs the panels at step `dt` (s), draws them and writes the PNG to `path` (always PNG,
/// whatever the file's extension).
pub fn write_plot(path: &Path, dt: f64) -> Result<(), LabError> {
    let panels = panels(dt)?;
    let bytes = render_png(&panels, dt)?;
    std::fs::write(path, bytes).map_err(|source| LabError::Write {
        path: path.display().to_string(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn y_range_caps_a_diverging_curve() {
        let panel = Panel {
            title: String::new(),
            y_label: String::new(),
            t_end: 1.0,
            problem: Problem::Spring { k: 1.0, d: 0.0 },
            start: (1.0, 0.0),
            exact: vec![(0.0, -1.0), (1.0, 1.0)],
            curves: vec![Curve {
                method: "grows".into(),
                points: vec![(0.0, 1.0), (1.0, 1e6)],
                removed: false,
            }],
        };
        let (lo, hi) = panel.y_range();
        // Exact [-1, 1], span 2: the curve is let in up to 2 (half the span above), then a
        // 5% margin of the range [-1, 2].
        assert!(
            (lo + 1.15).abs() < 1e-12 && (hi - 2.15).abs() < 1e-12,
            "{lo} {hi}"
        );
    }

    #[test]
    fn tick_labels_and_wrapping() {
        assert_eq!(tick_label(-0.0001, 0.4), "0.00");
        assert_eq!(tick_label(0.15, 0.4), "0.15");
        assert_eq!(tick_label(-2.0, 12.0), "-2");
        assert_eq!(wrap("aa bb cc", 5), vec!["aa bb", "cc"]);
        assert_eq!(wrap("", 5), Vec::<String>::new());
    }

    #[test]
    fn notes_name_coinciding_and_off_scale_curves() {
        let curve = |method: &str, points: Vec<(f64, f64)>| Curve {
            method: method.into(),
            points,
            removed: false,
        };
        let problem = Problem::ConstantAcceleration { g: 0.0 };
        // Exact: x = 1 + t.
        let panel = Panel {
            title: String::new(),
            y_label: String::new(),
            t_end: 1.0,
            problem,
            start: (1.0, 1.0),
            exact: vec![(0.0, 1.0), (1.0, 2.0)],
            curves: vec![
                curve("A", vec![(0.0, 1.0), (1.0, 2.0)]),
                curve("B", vec![(0.0, 1.0), (1.0, 1.5)]),
                curve("C", vec![(0.0, 1.0), (1.0, 1.5)]),
                curve("D", vec![(0.0, 1.0), (1.0, 50.0)]),
            ],
        };
        assert_eq!(
            panel.notes(),
            vec![
                "on the exact curve at every step: A".to_owned(),
                "same curve: B = C".to_owned(),
                "off scale (cut at the edge): D".to_owned(),
            ]
        );
    }

    #[test]
    fn renders_a_png() {
        let panels = panels(0.1).unwrap();
        assert_eq!(panels.len(), 3);
        assert!(
            panels
                .iter()
                .all(|p| p.curves.len() == Integrator::ALL.len())
        );
        let bytes = render_png(&panels, 0.1).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        let decoder = png::Decoder::new(std::io::Cursor::new(&bytes));
        let reader = decoder.read_info().unwrap();
        assert_eq!((reader.info().width, reader.info().height), (WIDTH, HEIGHT));
    }
}
