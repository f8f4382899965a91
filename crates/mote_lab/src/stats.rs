//! `mote plot`: an effect's statistics over time, recorded from an engine run and drawn as one
//! PNG of four panels.
//!
//! Per step, at its end (time `t`, s):
//! - **alive** particles ([`EffectStats::alive`](mote_engine::EffectStats::alive));
//! - **emitted and expired per second**: the step's change in
//!   [`spawned`](mote_engine::EffectStats::spawned) and in
//!   [`despawned`](mote_engine::EffectStats::despawned) over `dt` (particles/s);
//! - **kinetic energy** `sum 1/2 m |v|^2` and the **potential energy of uniform gravity**
//!   `sum -m g . x` (J; other forces' potentials, springs and wells, are not counted), and their
//!   sum;
//! - **collisions per step**: the collide stage's events (the run records them whatever the
//!   preset says; recording does not change the motion);
//! - **solver work per step**: the most Newton iterations of a particle in the step's last pass
//!   ([`SolverStats::last_iterations`](mote_engine::SolverStats::last_iterations)) and the
//!   conjugate-gradient iterations of the step.
//!
//! Text uses the embedded DejaVu Sans, as the integrators plot does.

use std::path::Path;

use mote_engine::forces::LinearForces;
use mote_engine::{
    CollisionEvents, EffectId, EffectSettings, Mass, Position, Simulation, StepConfig, Velocity,
};
use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::LabError;

/// Width of the image (px).
pub const STATS_WIDTH: u32 = 1200;
/// Height of the image (px).
pub const STATS_HEIGHT: u32 = 1400;

/// An effect's statistics, one entry per step.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StatsSeries {
    /// The effect's name.
    pub name: String,
    /// End time of each step (s).
    pub t: Vec<f64>,
    /// Particles alive.
    pub alive: Vec<f64>,
    /// Particles joining per second over the step.
    pub emitted_per_s: Vec<f64>,
    /// Particles leaving per second over the step (expired, culled, invalid, removed).
    pub expired_per_s: Vec<f64>,
    /// Kinetic energy (J).
    pub kinetic: Vec<f64>,
    /// Potential energy of uniform gravity (J).
    pub potential: Vec<f64>,
    /// Collision events in the step.
    pub collisions: Vec<f64>,
    /// Most Newton iterations of a particle in the step's last pass.
    pub newton_iterations: Vec<f64>,
    /// Conjugate-gradient iterations in the step.
    pub cg_iterations: Vec<f64>,
}

/// Runs `settings` for `seconds` (s) at its own `dt` and records its statistics.
pub fn record(mut settings: EffectSettings, seconds: f64) -> Result<StatsSeries, LabError> {
    if !(seconds.is_finite() && seconds > 0.0) {
        return Err(LabError::Plot(format!(
            "seconds must be a finite number > 0 (got {seconds})"
        )));
    }
    settings.collision.events = true;
    let dt = settings.dt;
    let g = LinearForces::compile(&settings.forces).gravity.as_dvec3();
    let mut sim = Simulation::new(StepConfig {
        dt,
        max_steps_per_frame: 1,
    })?;
    let name = settings.name.clone();
    let (_, id) = sim.spawn_effect(settings)?;
    let steps = (seconds / dt).round().max(1.0) as u64;
    let mut out = StatsSeries {
        name,
        ..StatsSeries::default()
    };
    let mut last = sim.effect_stats(id).unwrap_or_default();
    for k in 1..=steps {
        sim.step();
        let now = sim.effect_stats(id).unwrap_or_default();
        let (kinetic, potential) = energies(&mut sim, id, g);
        let collisions = sim.world().resource::<CollisionEvents>().events.len();
        out.t.push(k as f64 * dt);
        out.alive.push(f64::from(now.alive));
        out.emitted_per_s
            .push((now.spawned - last.spawned) as f64 / dt);
        out.expired_per_s
            .push((now.despawned() - last.despawned()) as f64 / dt);
        out.kinetic.push(kinetic);
        out.potential.push(potential);
        out.collisions.push(collisions as f64);
        out.newton_iterations
            .push(f64::from(now.solver.last_iterations));
        out.cg_iterations
            .push((now.solver.cg_iterations - last.solver.cg_iterations) as f64);
        last = now;
    }
    Ok(out)
}

/// `(sum 1/2 m v^2, sum -m g . x)` over the effect's particles (J).
fn energies(sim: &mut Simulation, id: EffectId, g: glam::DVec3) -> (f64, f64) {
    let mut q = sim
        .world_mut()
        .query::<(&Position, &Velocity, &Mass, &EffectId)>();
    let (mut ke, mut pe) = (0.0, 0.0);
    for (x, v, m, e) in q.iter(sim.world()) {
        if *e != id {
            continue;
        }
        let m = f64::from(m.0);
        ke += 0.5 * m * v.0.as_dvec3().length_squared();
        pe -= m * g.dot(x.0.as_dvec3());
    }
    (ke, pe)
}

fn plot_err(e: impl std::fmt::Display) -> LabError {
    LabError::Plot(e.to_string())
}

/// One panel: named series over time.
fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    y_label: &str,
    t: &[f64],
    series: &[(&str, &[f64], RGBColor)],
) -> Result<(), LabError> {
    let t_end = t.last().copied().unwrap_or(1.0).max(1e-9);
    let (mut lo, mut hi) = series
        .iter()
        .flat_map(|s| s.1.iter().copied())
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        (lo, hi) = (0.0, 1.0);
    }
    if hi - lo < 1e-12 {
        (lo, hi) = (lo - 0.5, hi + 0.5);
    }
    let pad = 0.05 * (hi - lo);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 24).into_font().style(FontStyle::Bold))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..t_end, (lo - pad)..(hi + pad))
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc(y_label)
        .label_style(("sans-serif", 16))
        .draw()
        .map_err(plot_err)?;
    for &(name, values, color) in series {
        chart
            .draw_series(LineSeries::new(
                t.iter().copied().zip(values.iter().copied()),
                color.stroke_width(2),
            ))
            .map_err(plot_err)?
            .label(name)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(3))
            });
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 16))
        .draw()
        .map_err(plot_err)?;
    Ok(())
}

/// Draws the four panels ([`STATS_WIDTH`] x [`STATS_HEIGHT`]) and returns the PNG's bytes.
pub fn render_stats_png(s: &StatsSeries) -> Result<Vec<u8>, LabError> {
    crate::plot::register_fonts()?;
    let (w, h) = (STATS_WIDTH, STATS_HEIGHT);
    let mut rgb = vec![255u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let title = if s.name.is_empty() {
            "Mote effect statistics".to_owned()
        } else {
            format!("Mote effect statistics: {}", s.name)
        };
        let body = root
            .titled(
                &title,
                ("sans-serif", 30).into_font().style(FontStyle::Bold),
            )
            .map_err(plot_err)?;
        let rows = body.split_evenly((4, 1));
        let total: Vec<f64> = s
            .kinetic
            .iter()
            .zip(&s.potential)
            .map(|(k, p)| k + p)
            .collect();
        let blue = RGBColor(31, 119, 180);
        let orange = RGBColor(255, 127, 14);
        let green = RGBColor(44, 160, 44);
        panel(
            &rows[0],
            "Particles alive",
            "particles",
            &s.t,
            &[("alive", &s.alive, blue)],
        )?;
        panel(
            &rows[1],
            "Emitted and expired per second",
            "particles / s",
            &s.t,
            &[
                ("emitted / s", &s.emitted_per_s, blue),
                ("expired / s", &s.expired_per_s, orange),
            ],
        )?;
        panel(
            &rows[2],
            "Energy (potential: uniform gravity only)",
            "J",
            &s.t,
            &[
                ("kinetic", &s.kinetic, blue),
                ("potential", &s.potential, orange),
                ("total", &total, green),
            ],
        )?;
        panel(
            &rows[3],
            "Collisions and solver iterations per step",
            "count",
            &s.t,
            &[
                ("collisions", &s.collisions, blue),
                ("Newton iterations (max)", &s.newton_iterations, orange),
                ("CG iterations", &s.cg_iterations, green),
            ],
        )?;
        root.present().map_err(plot_err)?;
    }
    crate::plot::encode_png(&rgb, w, h)
}

/// Records `settings` for `seconds` and writes the statistics plot to `path` (PNG).
pub fn write_stats_plot(
    path: &Path,
    settings: EffectSettings,
    seconds: f64,
) -> Result<StatsSeries, LabError> {
    let series = record(settings, seconds)?;
    let bytes = render_stats_png(&series)?;
    std::fs::write(path, bytes).map_err(|source| LabError::Write {
        path: path.display().to_string(),
        source,
    })?;
    Ok(series)
}

#[cfg(test)]
mod tests {
    use super::*;
    use mote_engine::{Burst, EmitterSettings, ForceSettings, Span};

    /// A burst of 10 particles of 2 kg at rest at 5 m, falling under g = 9.81 m/s^2 for 1 s of
    /// lifetime, dt = 1/64 s (exact in binary).
    fn drop() -> EffectSettings {
        EffectSettings {
            dt: 1.0 / 64.0,
            emitters: vec![EmitterSettings {
                position: glam::Vec3::new(0.0, 5.0, 0.0),
                bursts: vec![Burst::once(0.0, 10)],
                speed: Span::constant(0.0),
                mass: Span::constant(2.0),
                lifetime: Span::constant(1.0),
                ..EmitterSettings::default()
            }],
            forces: vec![ForceSettings::Gravity(glam::Vec3::new(0.0, -9.81, 0.0))],
            ..EffectSettings::default()
        }
    }

    #[test]
    fn counts_rates_and_energies_follow_the_analytic_drop() {
        let dt = 1.0 / 64.0;
        let s = record(drop(), 1.5).unwrap();
        assert_eq!(s.t.len(), 96);
        // All 10 join in the first step: 10 / dt per second, then none.
        assert_eq!(s.emitted_per_s[0], 10.0 / dt);
        assert!(s.emitted_per_s[1..].iter().all(|&r| r == 0.0));
        // Alive until age reaches 1 s: the 64th step (t = 1) removes them.
        assert_eq!(s.alive[62], 10.0);
        assert_eq!(s.alive[63], 0.0);
        assert_eq!(s.expired_per_s[63], 10.0 / dt);
        // Symplectic Euler from rest: after step k, v = -g k dt exactly up to round-off, so
        // KE = N m (g k dt)^2 / 2; y = 5 - g dt^2 k (k + 1) / 2, PE = N m g y.
        let (g, m, n) = (9.81f64, 2.0, 10.0);
        for k in [1usize, 10, 40, 63] {
            let v = g * k as f64 * dt;
            let ke = 0.5 * n * m * v * v;
            let y = 5.0 - g * dt * dt * (k * (k + 1)) as f64 / 2.0;
            let pe = n * m * g * y;
            // f32 state: relative error a few ulps per step, 1e-5 over 63 steps.
            assert!((s.kinetic[k - 1] - ke).abs() <= 1e-5 * ke, "KE {k}");
            assert!((s.potential[k - 1] - pe).abs() <= 1e-5 * pe, "PE {k}");
        }
        assert_eq!(s.kinetic[70], 0.0);
        assert!(s.collisions.iter().all(|&c| c == 0.0));
    }

    #[test]
    fn the_plot_is_a_png_of_the_stated_size() {
        let s = record(drop(), 0.5).unwrap();
        let png = render_stats_png(&s).unwrap();
        let decoder = png::Decoder::new(std::io::Cursor::new(png));
        let reader = decoder.read_info().unwrap();
        let info = reader.info();
        assert_eq!((info.width, info.height), (STATS_WIDTH, STATS_HEIGHT));
    }
}
