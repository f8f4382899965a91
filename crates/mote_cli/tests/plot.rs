//! `mote plot`: writes the statistics PNG of a preset's run and says what it measured; a bad
//! `--seconds` is a usage error naming the flag.

use std::process::Command;

#[test]
fn plot_writes_the_statistics_png() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("stats.png");
    let preset = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../assets/presets/sparks.ron"
    );
    let run = Command::new(env!("CARGO_BIN_EXE_mote"))
        .args(["plot", preset, "--seconds", "1", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let stdout = String::from_utf8_lossy(&run.stdout);
    // sparks: dt = 1/60 s, so 1 s is 60 steps.
    assert!(stdout.contains("60 steps over 1 s"), "{stdout}");
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&out).unwrap()));
    let reader = decoder.read_info().unwrap();
    assert_eq!(
        (reader.info().width, reader.info().height),
        (mote_lab::stats::STATS_WIDTH, mote_lab::stats::STATS_HEIGHT)
    );

    let bad = Command::new(env!("CARGO_BIN_EXE_mote"))
        .args(["plot", preset, "--seconds", "-1", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--seconds"));
}
