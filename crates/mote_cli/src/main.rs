//! The `mote` command line: run, validate and benchmark presets.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use mote_bench::{BenchRecord, Scenario};
use mote_engine::snapshot::particles_by_id;
use mote_engine::{EffectSettings, Simulation, StepConfig};
use mote_preset::{FOUNTAIN, FOUNTAIN_NAME, advisories, load_preset, parse_preset};

/// Mote: a particle engine on bevy_ecs.
#[derive(Parser, Debug)]
#[command(name = "mote", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Simulate a preset headless and print a summary (the built-in fountain if no file).
    Run {
        /// Preset file (RON). Default: the built-in fountain.
        preset: Option<PathBuf>,
        /// Simulated seconds. Default: the preset's `duration`.
        #[arg(long)]
        seconds: Option<f64>,
        /// Write particle states as CSV (`step,time,id,x,y,z,vx,vy,vz,mass,age`).
        #[arg(long, value_name = "FILE.csv")]
        dump: Option<PathBuf>,
        /// With --dump: write every K-th step (default: only the last step).
        #[arg(long, value_name = "K", value_parser = clap::value_parser!(u64).range(1..))]
        dump_every: Option<u64>,
    },
    /// Check presets: prints `ok` per valid file, or its errors with file:line:col.
    Validate {
        /// Preset files (RON).
        #[arg(required = true)]
        presets: Vec<PathBuf>,
    },
    /// Benchmark the fountain's per-particle pipeline against a fused struct-of-arrays loop.
    Bench {
        /// Print one JSON object per line.
        #[arg(long)]
        json: bool,
        /// Particle counts to run. Default: 100000 and 1000000.
        #[arg(long = "particles", value_name = "N")]
        particles: Vec<usize>,
        /// Timed steps per measurement (after 2 warm-up steps).
        #[arg(long, default_value_t = 10)]
        steps: usize,
        /// Only this scene (`fountain`, `fountain_noiseless`). Default: every scene.
        #[arg(long)]
        scenario: Option<String>,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Run {
            preset,
            seconds,
            dump,
            dump_every,
        } => run(preset, seconds, dump, dump_every),
        Command::Validate { presets } => validate(&presets),
        Command::Bench {
            json,
            particles,
            steps,
            scenario,
        } => bench(json, particles, steps, scenario.as_deref()),
    }
}

#[derive(Debug, thiserror::Error)]
enum RunError {
    #[error("{0}")]
    Preset(#[from] mote_preset::PresetError),
    #[error("--seconds must be finite and > 0 (got {0})")]
    Seconds(f64),
    #[error("{0}")]
    Step(#[from] mote_engine::StepError),
    #[error("{0}")]
    Invalid(#[from] mote_engine::ValidationErrors),
    #[error("{file}: {source}")]
    Dump { file: String, source: csv::Error },
}

fn run(
    preset: Option<PathBuf>,
    seconds: Option<f64>,
    dump: Option<PathBuf>,
    dump_every: Option<u64>,
) -> ExitCode {
    match try_run(preset, seconds, dump, dump_every) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn try_run(
    preset: Option<PathBuf>,
    seconds: Option<f64>,
    dump: Option<PathBuf>,
    dump_every: Option<u64>,
) -> Result<(), RunError> {
    let (name, settings): (String, EffectSettings) = match &preset {
        Some(path) => (path.display().to_string(), load_preset(path)?),
        None => (
            FOUNTAIN_NAME.to_owned(),
            parse_preset(FOUNTAIN, FOUNTAIN_NAME)?,
        ),
    };
    let seconds = seconds.unwrap_or(settings.duration);
    if !seconds.is_finite() || seconds <= 0.0 {
        return Err(RunError::Seconds(seconds));
    }
    let dt = settings.dt;
    // Whole steps covering `seconds`; 1e-9 keeps T = k dt at k steps despite round-off.
    let steps = ((seconds / dt) - 1e-9).ceil().max(1.0) as u64;

    let mut sim = Simulation::new(StepConfig {
        dt,
        ..StepConfig::default()
    })?;
    let (_, effect) = sim.spawn_effect(settings)?;

    let dump_err = |file: &PathBuf, source: csv::Error| RunError::Dump {
        file: file.display().to_string(),
        source,
    };
    let mut writer = match &dump {
        Some(file) => {
            let mut w = csv::Writer::from_path(file).map_err(|e| dump_err(file, e))?;
            w.write_record([
                "step", "time", "id", "x", "y", "z", "vx", "vy", "vz", "mass", "age",
            ])
            .map_err(|e| dump_err(file, e))?;
            Some(w)
        }
        None => None,
    };

    let start = Instant::now();
    let mut bar: Option<ProgressBar> = None;
    for step in 1..=steps {
        sim.step();
        if bar.is_none() && start.elapsed() > Duration::from_secs(1) && step < steps {
            let b = ProgressBar::new(steps)
                .with_elapsed(start.elapsed())
                .with_style(
                    ProgressStyle::with_template(
                        "{bar:40} {pos}/{len} steps  {elapsed} (eta {eta})",
                    )
                    .unwrap_or_else(|_| ProgressStyle::default_bar()),
                );
            bar = Some(b);
        }
        if let Some(b) = &bar {
            b.set_position(step);
        }
        let due = match dump_every {
            Some(k) => step % k == 0,
            None => step == steps,
        };
        if let (Some(w), true) = (writer.as_mut(), due) {
            let time = sim.clock().time;
            for r in particles_by_id(sim.world_mut()) {
                let fields = [
                    step.to_string(),
                    time.to_string(),
                    r.id.to_string(),
                    r.position.x.to_string(),
                    r.position.y.to_string(),
                    r.position.z.to_string(),
                    r.velocity.x.to_string(),
                    r.velocity.y.to_string(),
                    r.velocity.z.to_string(),
                    r.mass.to_string(),
                    r.age.to_string(),
                ];
                w.write_record(&fields)
                    .map_err(|e| dump_err(dump.as_ref().expect("writer implies dump"), e))?;
            }
        }
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    if let (Some(mut w), Some(file)) = (writer, &dump) {
        w.flush().map_err(|e| dump_err(file, csv::Error::from(e)))?;
    }
    let wall = start.elapsed().as_secs_f64();
    let stats = sim.effect_stats(effect).unwrap_or_default();
    println!("preset     {name}");
    println!(
        "particles  spawned {}  alive {}  despawned {} (expired {}, culled {}, invalid {}; refused at capacity {})",
        stats.spawned,
        stats.alive,
        stats.despawned(),
        stats.expired,
        stats.culled,
        stats.invalid,
        stats.refused
    );
    println!(
        "steps      {steps} of {dt} s ({:.3} s simulated)",
        sim.clock().time
    );
    println!(
        "wall time  {wall:.3} s  ({:.3} ms per step)",
        wall * 1e3 / steps as f64
    );
    Ok(())
}

fn validate(presets: &[PathBuf]) -> ExitCode {
    let mut all_ok = true;
    for path in presets {
        match load_preset(path) {
            Ok(settings) => {
                println!("{}: ok", path.display());
                let src = std::fs::read_to_string(path).unwrap_or_default();
                for advice in advisories(&settings, &src, &path.display().to_string()) {
                    println!("{advice}");
                }
            }
            Err(e) => {
                all_ok = false;
                println!("{e}");
            }
        }
    }
    if all_ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}

fn bench(json: bool, particles: Vec<usize>, steps: usize, only: Option<&str>) -> ExitCode {
    let scenarios: Vec<Scenario> = Scenario::ALL
        .into_iter()
        .filter(|s| only.is_none_or(|name| s.name() == name))
        .collect();
    if scenarios.is_empty() {
        eprintln!(
            "error: unknown scenario {:?} (known: {})",
            only.unwrap_or_default(),
            Scenario::ALL.map(Scenario::name).join(", ")
        );
        return ExitCode::from(2);
    }
    let counts = if particles.is_empty() {
        vec![100_000, 1_000_000]
    } else {
        particles
    };
    let steps = steps.max(1);
    if !json {
        println!(
            "{:<20} {:>10} {:>7} {:>12} {:>12} {:>7}",
            "scenario", "particles", "threads", "mote ns/p/s", "fused ns/p/s", "ratio"
        );
    }
    for scenario in scenarios {
        for &n in &counts {
            for parallel in [false, true] {
                let r: BenchRecord = mote_bench::measure(scenario, n.max(1), parallel, steps);
                if json {
                    match serde_json::to_string(&r) {
                        Ok(line) => println!("{line}"),
                        Err(e) => {
                            eprintln!("error: {e}");
                            return ExitCode::FAILURE;
                        }
                    }
                } else {
                    println!(
                        "{:<20} {:>10} {:>7} {:>12.2} {:>12.2} {:>7.2}",
                        r.scenario,
                        r.particles,
                        r.threads,
                        r.mote_ns_per_particle_step,
                        r.baseline_ns_per_particle_step,
                        r.ratio
                    );
                }
            }
        }
    }
    ExitCode::SUCCESS
}
