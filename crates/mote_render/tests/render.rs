//! The renderer against hand-computed answers: projection of a known point and its drawn
//! radius, culling behind the camera, additive and alpha compositing at a pixel of full
//! coverage (sRGB encoded here, independently, with the IEC 61966-2-1 formula), determinism
//! across thread counts and runs on a real preset, and a GIF's frames, size and delay.

use mote_engine::EffectId;
use mote_engine::appearance::Blend;
use mote_engine::extract::{Batch, Extraction, ParticleInstance};
use mote_render::{Camera, GifWriter, Movie, MovieOptions, RenderOptions, Renderer};

const W: u32 = 200;
const H: u32 = 100;

/// Camera at the origin looking down -z, fov 90 degrees: f = (H/2) / tan(45) = 50 px.
fn camera() -> Camera {
    Camera::new(
        glam::Vec3::ZERO,
        glam::Vec3::NEG_Z,
        glam::Vec3::Y,
        90.0,
        W,
        H,
    )
    .unwrap()
}

fn black(threads: usize) -> Renderer {
    Renderer::new(
        camera(),
        RenderOptions {
            background: [0.0; 3],
            threads,
        },
    )
}

fn one_batch(instances: Vec<ParticleInstance>, blend: Blend) -> Extraction {
    let mut ex = Extraction::default();
    ex.batches = vec![Batch {
        effect: EffectId(0),
        range: 0..instances.len(),
        blend,
        streak: 0.0,
    }];
    ex.instances = instances;
    ex
}

fn particle(position: [f32; 3], size: f32, color: [f32; 4], id: u32) -> ParticleInstance {
    ParticleInstance {
        position,
        size,
        color,
        velocity: [0.0; 3],
        id,
    }
}

/// sRGB code of a linear value, from the standard's formula (not the crate's tables).
fn srgb8(x: f64) -> u8 {
    let x = x.clamp(0.0, 1.0);
    let s = if x <= 0.003_130_8 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0).round() as u8
}

#[test]
fn a_particle_lands_on_the_predicted_pixel_with_the_projected_radius() {
    let cam = camera();
    assert!((cam.focal() - 50.0).abs() < 1e-4);
    // x_c = 1.05, y_c = -0.45, z_c = 3 (depth along -z): px = 100 + 50 * 1.05 / 3 = 117.5,
    // py = 50 - 50 * (-0.45) / 3 = 57.5: the centre of pixel (117, 57).
    let p = [1.05, -0.45, -3.0];
    let (px, py, z) = cam.project(glam::Vec3::from(p)).unwrap();
    assert!((px - 117.5).abs() < 1e-4 && (py - 57.5).abs() < 1e-4 && (z - 3.0).abs() < 1e-6);
    // Diameter 0.48 m at 3 m: radius 50 * 0.24 / 3 = 4 px.
    assert!((cam.pixel_radius(0.24, 3.0) - 4.0).abs() < 1e-5);
    let mut r = black(1);
    let img = r
        .render(
            &one_batch(vec![particle(p, 0.48, [1.0; 4], 0)], Blend::Additive),
            None,
        )
        .clone();
    // The centre pixel is at full coverage, and the coverage's centroid (pixel centres at
    // i + 0.5) is the projected point.
    assert_eq!(img.pixel(117, 57).unwrap(), [255, 255, 255]);
    let (mut sum, mut sx, mut sy) = (0.0f64, 0.0f64, 0.0f64);
    for y in 0..H {
        for x in 0..W {
            let v = f64::from(img.pixel(x, y).unwrap()[0]);
            sum += v;
            sx += v * (f64::from(x) + 0.5);
            sy += v * (f64::from(y) + 0.5);
        }
    }
    assert!((sx / sum - 117.5).abs() < 1e-3 && (sy / sum - 57.5).abs() < 1e-3);
    // Drawn radius: coverage c = 1/2 at d = r = 4 px; along the row, the pixel centres at
    // d = 3 and d = 5 have c = 1 - smoothstep(u), u = (d^2 - (r^2 - q)) / 2q, q = 0.75 r^2 = 12:
    // d = 3: u = 5/24; d = 5: u = 21/24. White at coverage c is linear c, sRGB-encoded.
    let c = |d: f64| {
        let u: f64 = ((d * d - 4.0) / 24.0).clamp(0.0, 1.0);
        1.0 - u * u * (3.0 - 2.0 * u)
    };
    for (dx, d) in [(3i32, 3.0), (-3, 3.0), (5, 5.0), (-5, 5.0)] {
        let got = img.pixel((117 + dx) as u32, 57).unwrap()[0];
        assert!(
            (i32::from(got) - i32::from(srgb8(c(d)))).abs() <= 1,
            "d = {d}: {got} vs {}",
            srgb8(c(d))
        );
    }
    // Nothing beyond the outer radius sqrt(r^2 + q) = sqrt(28) = 5.29 px.
    assert_eq!(img.pixel(117 + 6, 57).unwrap(), [0, 0, 0]);
    assert_eq!(img.pixel(117, 57 + 6).unwrap(), [0, 0, 0]);
    // The total deposited coverage is the disc's area, pi r^2 (within the pixel grid's
    // sampling error: 2%).
    let mut total = 0.0;
    for y in 0..H {
        for x in 0..W {
            let v = f64::from(img.pixel(x, y).unwrap()[0]) / 255.0;
            total += if v <= 0.040_45 {
                v / 12.92
            } else {
                ((v + 0.055) / 1.055).powf(2.4)
            };
        }
    }
    let area = std::f64::consts::PI * 16.0;
    assert!((total / area - 1.0).abs() < 0.02, "{total} vs {area}");
}

#[test]
fn a_particle_behind_the_camera_or_at_the_near_plane_is_not_drawn() {
    let mut r = black(1);
    for z in [3.0, 0.005] {
        let img = r.render(
            &one_batch(
                vec![particle([0.0, 0.0, z], 0.5, [1.0; 4], 0)],
                Blend::Additive,
            ),
            None,
        );
        assert!(img.rgb.iter().all(|&b| b == 0), "z = {z}");
        assert!(Camera::project(&camera(), glam::Vec3::new(0.0, 0.0, z)).is_none());
    }
}

#[test]
fn a_sub_pixel_particle_still_deposits_its_area() {
    // Radius 0.25 px (diameter 0.03 m at 3 m): coverage pi r^2 = 0.196 of a pixel, spread
    // over the 1 px footprint. Additive at intensity 4 keeps every pixel below 1 (no clamp).
    // Centred on a pixel corner (px = 100) and on a pixel centre (x_c = 0.03: px = 100.5).
    for x in [0.0, 0.03] {
        sub_pixel_at(x);
    }
}

fn sub_pixel_at(x: f32) {
    let mut r = black(1);
    let img = r.render(
        &one_batch(
            vec![particle([x, 0.0, -3.0], 0.03, [4.0, 4.0, 4.0, 1.0], 0)],
            Blend::Additive,
        ),
        None,
    );
    let total: f64 = img
        .rgb
        .chunks_exact(3)
        .map(|p| {
            let v = f64::from(p[0]) / 255.0;
            if v <= 0.040_45 {
                v / 12.92
            } else {
                ((v + 0.055) / 1.055).powf(2.4)
            }
        })
        .sum();
    let want = 4.0 * std::f64::consts::PI * 0.25 * 0.25;
    // The 1 px footprint sampled at pixel centres sums to pi r^2 within 8% (3.0 on a pixel
    // centre, 3.375 on a corner, against pi; see mote_render::raster), plus 8-bit rounding.
    assert!((total / want - 1.0).abs() < 0.10, "{x}: {total} vs {want}");
}

#[test]
fn additive_and_alpha_compositing_give_the_analytic_colours() {
    // Two particles on the optical axis, both covering the centre pixel fully (radius 10 px:
    // plateau radius 5 px), at depths 2 m (near) and 4 m (far).
    let near = |c| particle([0.0, 0.0, -2.0], 0.8, c, 1);
    let far = |c| particle([0.0, 0.0, -4.0], 1.6, c, 2);
    let (a, b) = ([0.2, 0.1, 0.05, 0.5], [0.1, 0.3, 0.6, 0.8]);
    let bg = [0.01f64, 0.02, 0.03];
    let mut r = Renderer::new(
        camera(),
        RenderOptions {
            background: bg.map(|c| c as f32),
            threads: 1,
        },
    );
    let centre = |r: &mut Renderer, ex: &Extraction| r.render(ex, None).pixel(100, 50).unwrap();
    // Additive: dst = bg + rgb_a a_a + rgb_b a_b, in either order.
    let want: Vec<u8> = (0..3)
        .map(|i| srgb8(bg[i] + f64::from(a[i]) * 0.5 + f64::from(b[i]) * 0.8))
        .collect();
    for pair in [vec![near(a), far(b)], vec![far(b), near(a)]] {
        assert_eq!(
            centre(&mut r, &one_batch(pair, Blend::Additive)).to_vec(),
            want
        );
    }
    // Alpha, back to front whatever the submission order: the far one over the background,
    // then the near one over that.
    let want: Vec<u8> = (0..3)
        .map(|i| {
            let under = f64::from(b[i]) * 0.8 + bg[i] * 0.2;
            srgb8(f64::from(a[i]) * 0.5 + under * 0.5)
        })
        .collect();
    for pair in [vec![near(a), far(b)], vec![far(b), near(a)]] {
        assert_eq!(
            centre(&mut r, &one_batch(pair, Blend::Alpha)).to_vec(),
            want
        );
    }
    // Additive light above 1 saturates per channel.
    let hot = one_batch(vec![near([3.0, 0.5, 0.0, 1.0])], Blend::Additive);
    assert_eq!(
        centre(&mut r, &hot),
        [255, srgb8(bg[1] + 0.5), srgb8(bg[2])]
    );
}

#[test]
fn bad_instances_and_ranges_are_skipped_not_a_panic() {
    let mut ex = one_batch(
        vec![
            particle([f32::NAN, 0.0, -3.0], 0.1, [1.0; 4], 0),
            particle([0.0, 0.0, -3.0], f32::INFINITY, [1.0; 4], 1),
            particle([0.0, 0.0, -3.0], 0.1, [f32::NAN, 1.0, 1.0, 1.0], 2),
            particle([0.0, 0.0, -3.0], -1.0, [1.0; 4], 3),
        ],
        Blend::Alpha,
    );
    ex.batches.push(Batch {
        effect: EffectId(1),
        range: 3..99,
        blend: Blend::Additive,
        streak: f32::NAN,
    });
    let mut r = black(2);
    let img = r.render(&ex, None);
    assert_eq!(img.rgb.len(), (W * H * 3) as usize);
}

fn sparks_frame(threads: usize) -> Vec<u8> {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../assets/presets/sparks.ron"
    );
    let settings = mote_preset::load_preset(path).unwrap();
    let mut movie = Movie::new(
        settings,
        &MovieOptions {
            width: 320,
            height: 240,
            fps: 30.0,
            seconds: Some(1.5),
            threads,
            overlay: true,
        },
    )
    .unwrap();
    while movie.frame() < movie.frame_count() {
        movie.advance().unwrap();
    }
    assert_eq!(movie.frame_count(), 45);
    movie.render().rgb.clone()
}

#[test]
fn a_frame_is_byte_identical_on_one_and_two_threads_and_across_runs() {
    let one = sparks_frame(1);
    let two = sparks_frame(2);
    let again = sparks_frame(2);
    assert!(one == two, "1 and 2 threads differ");
    assert!(two == again, "two runs differ");
    // And it shows something: sparks are bright on a dark background.
    assert!(one.iter().filter(|&&b| b > 200).count() > 50);
}

#[test]
fn a_written_gif_decodes_to_its_frames_size_and_delay() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.gif");
    let fps = 25.0;
    let mut r = black(1);
    let mut gif = GifWriter::create(&path, W, H, fps).unwrap();
    for k in 0..7 {
        let x = -1.0 + 0.3 * k as f32;
        let ex = one_batch(
            vec![particle([x, 0.0, -3.0], 0.5, [1.0, 0.5, 0.2, 1.0], 0)],
            Blend::Additive,
        );
        gif.add_frame(r.render(&ex, None)).unwrap();
    }
    assert_eq!(gif.frames(), 7);
    gif.finish().unwrap();
    let mut opts = gif::DecodeOptions::new();
    opts.set_color_output(gif::ColorOutput::RGBA);
    let mut dec = opts.read_info(std::fs::File::open(&path).unwrap()).unwrap();
    assert_eq!((u32::from(dec.width()), u32::from(dec.height())), (W, H));
    let mut frames = 0;
    while let Some(f) = dec.read_next_frame().unwrap() {
        // 100 / 25 fps = 4 centiseconds.
        assert_eq!(f.delay, 4);
        assert_eq!((u32::from(f.width), u32::from(f.height)), (W, H));
        frames += 1;
    }
    assert_eq!(frames, 7);
    // A bad frame rate is an error, not a panic.
    assert!(GifWriter::create(&dir.path().join("u.gif"), W, H, 60.0).is_err());
    assert!(GifWriter::create(&dir.path().join("v.gif"), W, H, f64::NAN).is_err());
}
