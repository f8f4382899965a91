//! Pictures from the command line: `mote run --png` writes the last frame (a PNG of --size),
//! `mote run --gif` an animation of round(seconds fps) frames with delay round(100 / fps) cs,
//! `mote render --frames DIR` a numbered PNG sequence; a bad --size is a usage error naming
//! it, an unwritable path or a GIF frame rate above 50 an error naming the flag, and --fps
//! without a picture output is a usage error.

use std::path::Path;
use std::process::{Command, Output};

fn mote(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mote"))
        .args(args)
        .output()
        .expect("the mote binary runs")
}

fn preset(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets/presets")
        .join(name)
        .display()
        .to_string()
}

fn png_size(path: &Path) -> (u32, u32) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let reader = decoder.read_info().unwrap();
    let info = reader.info();
    (info.width, info.height)
}

#[test]
fn run_png_writes_the_last_frame_and_keeps_the_summary() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("f.png");
    let o = mote(&[
        "run",
        &preset("fountain.ron"),
        "--seconds",
        "0.5",
        "--png",
        out.to_str().unwrap(),
        "--size",
        "160x120",
    ]);
    assert_eq!(o.status.code(), Some(0), "{o:?}");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("spawned") && stdout.contains("png "),
        "{stdout}"
    );
    assert_eq!(png_size(&out), (160, 120));
}

#[test]
fn run_gif_has_the_frames_and_delay_of_its_fps() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s.gif");
    let o = mote(&[
        "run",
        &preset("sparks.ron"),
        "--seconds",
        "1",
        "--fps",
        "10",
        "--gif",
        out.to_str().unwrap(),
        "--size",
        "64x48",
    ]);
    assert_eq!(o.status.code(), Some(0), "{o:?}");
    let mut dec = gif::DecodeOptions::new()
        .read_info(std::fs::File::open(&out).unwrap())
        .unwrap();
    assert_eq!((dec.width(), dec.height()), (64, 48));
    let mut frames = 0;
    while let Some(f) = dec.read_next_frame().unwrap() {
        assert_eq!(f.delay, 10, "100 / 10 fps = 10 cs");
        frames += 1;
    }
    // round(1 s * 10 fps) frames.
    assert_eq!(frames, 10);
}

#[test]
fn render_frames_writes_a_numbered_sequence() {
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("new/frames");
    let o = mote(&[
        "render",
        &preset("fountain.ron"),
        "--frames",
        frames.to_str().unwrap(),
        "--seconds",
        "0.3",
        "--fps",
        "10",
        "--size",
        "32x24",
    ]);
    assert_eq!(o.status.code(), Some(0), "{o:?}");
    let mut names: Vec<String> = std::fs::read_dir(&frames)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        ["frame_00000.png", "frame_00001.png", "frame_00002.png"]
    );
    assert_eq!(png_size(&frames.join("frame_00002.png")), (32, 24));
}

#[test]
fn bad_arguments_are_clear_errors_naming_the_flag() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("x.png");
    let png = png.to_str().unwrap();
    for size in ["80x", "0x10", "axb", "9000x10"] {
        let o = mote(&["run", "--png", png, "--size", size]);
        assert_eq!(o.status.code(), Some(2), "{size}: {o:?}");
        assert!(
            String::from_utf8_lossy(&o.stderr).contains("--size"),
            "{o:?}"
        );
    }
    let o = mote(&["run", "--png", "/nonexistent/dir/x.png"]);
    assert_eq!(o.status.code(), Some(1), "{o:?}");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--png") && !err.contains("panicked"), "{err}");
    let gif = dir.path().join("x.gif");
    let o = mote(&["run", "--gif", gif.to_str().unwrap(), "--fps", "60"]);
    assert_eq!(o.status.code(), Some(1), "{o:?}");
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("--fps"),
        "{o:?}"
    );
    let o = mote(&["run", "--png", png, "--fps", "-3"]);
    assert_eq!(o.status.code(), Some(1), "{o:?}");
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("--fps"),
        "{o:?}"
    );
    // --fps alone would silently change nothing: a usage error.
    let o = mote(&["run", "--fps", "10"]);
    assert_eq!(o.status.code(), Some(2), "{o:?}");
    // --png and --dump do not combine.
    let o = mote(&["run", "--png", png, "--dump", "x.csv"]);
    assert_eq!(o.status.code(), Some(2), "{o:?}");
}
