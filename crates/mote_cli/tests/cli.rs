//! Command-line contract: `mote run` with no arguments simulates the built-in fountain and
//! exits 0; `--dump` writes the CSV header `step,time,id,x,y,z,vx,vy,vz,mass,age` with rows
//! ordered by step then id; `mote validate` prints `ok` per valid file, names line:col for a
//! broken one and exits 1, and exits 2 on a usage error.

use std::path::Path;
use std::process::{Command, Output};

fn mote(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mote"))
        .args(args)
        .output()
        .expect("the mote binary runs")
}

fn fountain_path() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets/presets/fountain.ron")
        .display()
        .to_string()
}

#[test]
fn run_without_arguments_runs_the_fountain() {
    let out = mote(&["run"]);
    assert_eq!(out.status.code(), Some(0), "{out:?}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("fountain"), "{stdout}");
    // The fountain runs 8 s at 1/60 s: 480 steps.
    assert!(stdout.contains("steps      480"), "{stdout}");
    assert!(
        stdout.contains("spawned") && stdout.contains("ms per step"),
        "{stdout}"
    );
}

#[test]
fn dump_writes_header_and_rows_by_step_then_id() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("out.csv");
    let csv_s = csv.display().to_string();
    let preset = fountain_path();
    let out = mote(&[
        "run",
        &preset,
        "--seconds",
        "0.5",
        "--dump",
        &csv_s,
        "--dump-every",
        "10",
    ]);
    assert_eq!(out.status.code(), Some(0), "{out:?}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("step,time,id,x,y,z,vx,vy,vz,mass,age"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|c| c.parse().unwrap()).collect())
        .collect();
    assert!(rows.iter().all(|r| r.len() == 11));
    // 0.5 s = 30 steps: dumps at steps 10, 20, 30.
    let steps: std::collections::BTreeSet<u64> = rows.iter().map(|r| r[0] as u64).collect();
    assert_eq!(steps.into_iter().collect::<Vec<_>>(), vec![10, 20, 30]);
    // Ordered by step, then id; time = step * dt.
    for w in rows.windows(2) {
        assert!(
            (w[0][0], w[0][2]) < (w[1][0], w[1][2]),
            "{:?} then {:?}",
            w[0],
            w[1]
        );
    }
    let dt = 0.016666668f64;
    for r in &rows {
        assert!((r[1] - r[0] * dt).abs() < 1e-9);
        assert!(r[9] > 0.0);
    }
    // Step 10: the 300-particle burst plus 1500/s for 10 steps = 300 + 250 particles.
    assert_eq!(rows.iter().filter(|r| r[0] == 10.0).count(), 550);
}

#[test]
fn dump_defaults_to_the_last_step_only() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("last.csv");
    let csv_s = csv.display().to_string();
    let out = mote(&["run", "--seconds", "0.25", "--dump", &csv_s]);
    assert_eq!(out.status.code(), Some(0), "{out:?}");
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.lines().skip(1).all(|l| l.starts_with("15,")));
    assert!(text.lines().count() > 1);
}

#[test]
fn validate_reports_ok_and_errors_with_line_and_column() {
    let dir = tempfile::tempdir().unwrap();
    let good = fountain_path();
    let bad = dir.path().join("bad.ron");
    std::fs::write(
        &bad,
        "(\n    dt: 0.01,\n    emitters: [\n        (speed: (1.0, 2.0), mass: (-1.0, 1.0), lifetime: (1.0, 1.0)),\n    ],\n)\n",
    )
    .unwrap();
    let bad_s = bad.display().to_string();

    let out = mote(&["validate", &good]);
    assert_eq!(out.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&out.stdout).contains(": ok"));

    let out = mote(&["validate", &good, &bad_s]);
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    // Line 4 is 8 spaces then `(speed: (1.0, 2.0), mass: ` (26 characters): the mass value
    // starts at column 35.
    assert!(
        stdout.contains(&format!("{bad_s}:4:35: emitters[0].mass: mass must be > 0")),
        "{stdout}"
    );

    let syntax = dir.path().join("syntax.ron");
    std::fs::write(&syntax, "(\n    dt: 0.01\n    seed: 3,\n)\n").unwrap();
    let out = mote(&["validate", &syntax.display().to_string()]);
    assert_eq!(out.status.code(), Some(1));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("syntax.ron:3:"), "{stdout}");
}

#[test]
fn usage_errors_exit_2() {
    assert_eq!(mote(&["validate"]).status.code(), Some(2));
    assert_eq!(mote(&["frobnicate"]).status.code(), Some(2));
    assert_eq!(mote(&["run", "--dump-every", "0"]).status.code(), Some(2));
}

#[test]
fn run_on_a_missing_or_broken_file_fails_cleanly() {
    let out = mote(&["run", "/no/such/preset.ron"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot read"));
    let out = mote(&["run", "--seconds=-1"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--seconds"));
}
