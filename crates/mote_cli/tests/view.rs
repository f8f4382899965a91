//! `mote view` in a real window, under a virtual X server (Xvfb): after 60 frames the
//! screenshot is byte-identical to the offline render of the same frame (`mote_render::Movie`
//! at 60 fps: the viewer's headless frames advance exactly 1/60 s each). `.ci/run` installs
//! Xvfb when it is missing; without it this test fails, saying so.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A private X server on a free display number, killed on drop.
struct Xvfb {
    child: Child,
    display: String,
}

impl Xvfb {
    fn start() -> Self {
        for n in 90..140 {
            if Path::new(&format!("/tmp/.X11-unix/X{n}")).exists()
                || Path::new(&format!("/tmp/.X{n}-lock")).exists()
            {
                continue;
            }
            let child = Command::new("Xvfb")
                .args([
                    format!(":{n}"),
                    "-screen".into(),
                    "0".into(),
                    "1024x768x24".into(),
                ])
                .args(["-nolisten", "tcp"])
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .expect(
                    "Xvfb must be installed for the viewer's window test (apt-get install xvfb)",
                );
            let start = Instant::now();
            while !Path::new(&format!("/tmp/.X11-unix/X{n}")).exists() {
                assert!(
                    start.elapsed() < Duration::from_secs(10),
                    "Xvfb :{n} did not start"
                );
                std::thread::sleep(Duration::from_millis(20));
            }
            return Self {
                child,
                display: format!(":{n}"),
            };
        }
        panic!("no free X display number in :90..:140");
    }
}

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn preset(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets/presets")
        .join(name)
}

fn decode(path: &Path) -> (u32, u32, Vec<u8>) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

#[test]
fn the_viewers_screenshot_after_60_frames_is_the_offline_render() {
    let x = Xvfb::start();
    let dir = std::env::temp_dir().join(format!("mote_view_cli_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let shot = dir.join("view.png");
    let sparks = preset("sparks.ron");
    let out = Command::new(env!("CARGO_BIN_EXE_mote"))
        .arg("view")
        .arg(&sparks)
        .args([
            "--frames",
            "60",
            "--size",
            "320x240",
            "--exit",
            "--screenshot",
        ])
        .arg(&shot)
        .env("DISPLAY", &x.display)
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "mote view failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (w, h, live) = decode(&shot);
    assert_eq!((w, h), (320, 240));

    let settings = mote_preset::load_preset(&sparks).unwrap();
    let mut movie = mote_render::Movie::new(
        settings,
        &mote_render::MovieOptions {
            width: 320,
            height: 240,
            fps: 60.0,
            seconds: Some(1.0),
            ..mote_render::MovieOptions::default()
        },
    )
    .unwrap();
    for _ in 0..60 {
        movie.advance().unwrap();
    }
    let offline = movie.render().rgb.clone();
    assert!(
        live == offline,
        "the window's frame 60 differs from the offline render"
    );
    std::fs::remove_dir_all(&dir).ok();
}
