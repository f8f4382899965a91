//! Criterion benches of the software renderer: one frame of the benchmark scene
//! (`mote_render::bench`: 100k particles at 800 x 600) drawn additively, by alpha (sorted back
//! to front) and as streaks, on 1 and 2 threads; and the GIF encoding of one such frame.
//!
//! `cargo bench -p mote_render --bench render`.

use criterion::{Criterion, criterion_group, criterion_main};
use mote_render::bench::{BenchBlend, camera, scene};
use mote_render::{GifWriter, RenderOptions, Renderer};

const N: usize = 100_000;
const W: u32 = 800;
const H: u32 = 600;

fn render(c: &mut Criterion) {
    let mut group = c.benchmark_group("render_100k_800x600");
    group.sample_size(30);
    for blend in BenchBlend::ALL {
        let ex = scene(N, blend);
        for threads in [1, 2] {
            let mut r = Renderer::new(
                camera(W, H).expect("valid size"),
                RenderOptions {
                    threads,
                    ..RenderOptions::default()
                },
            );
            group.bench_function(format!("{}/{threads}t", blend.name()), |b| {
                b.iter(|| r.render(&ex, None).rgb[0]);
            });
        }
    }
    let ex = scene(N, BenchBlend::Additive);
    let mut r = Renderer::new(camera(W, H).expect("valid size"), RenderOptions::default());
    let image = r.render(&ex, None).clone();
    group.bench_function("gif_encode_frame", |b| {
        let mut gif = GifWriter::new(std::io::sink(), W, H, 30.0, "sink").expect("valid gif");
        b.iter(|| gif.add_frame(&image).expect("encodes"));
    });
    group.finish();
}

criterion_group!(benches, render);
criterion_main!(benches);
