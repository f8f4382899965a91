//! Draws the benchmark scene (`mote_render::bench`) a few times, for profiling:
//! `cargo build --profile profiling -p mote_render --example render_frames`, then
//! `valgrind --tool=callgrind target/profiling/examples/render_frames additive 1 3`
//! (blend `additive | alpha | streaks`, threads, frames).

use mote_render::bench::{BenchBlend, camera, scene};
use mote_render::{RenderOptions, Renderer};

fn main() {
    let mut args = std::env::args().skip(1);
    let blend = match args.next().as_deref() {
        Some("alpha") => BenchBlend::Alpha,
        Some("streaks") => BenchBlend::Streaks,
        _ => BenchBlend::Additive,
    };
    let threads = args.next().and_then(|s| s.parse().ok()).unwrap_or(1);
    let frames = args.next().and_then(|s| s.parse().ok()).unwrap_or(3);
    let ex = scene(100_000, blend);
    let mut r = Renderer::new(
        camera(800, 600).expect("valid size"),
        RenderOptions {
            threads,
            ..RenderOptions::default()
        },
    );
    let mut sum = 0u64;
    for _ in 0..frames {
        sum += r
            .render(&ex, None)
            .rgb
            .iter()
            .map(|&b| u64::from(b))
            .sum::<u64>();
    }
    println!(
        "{} {threads} thread(s) {frames} frame(s): byte sum {sum}",
        blend.name()
    );
}
