//! The `render:` and `view:` sections of a preset: read with their defaults when absent, and
//! each bad value reported at its `file:line:col` with its field path. Places are counted by
//! hand from the text.

use mote_engine::appearance::{Blend, ColorMode, DEFAULT_SIZE, Rgba};
use mote_preset::{PresetError, parse_preset};

#[test]
fn absent_sections_take_their_defaults() {
    let s = parse_preset("(name: \"a\")", "a.ron").unwrap();
    assert_eq!(s.render.blend, Blend::Alpha);
    assert_eq!(s.render.size.sample(0.5), DEFAULT_SIZE);
    assert_eq!(s.render.streak, 0.0);
    assert!(s.view.is_none());
}

#[test]
fn a_render_section_is_read() {
    let src = "(\n    render: (\n        color: BySpeed(gradient: [(0.0, (1.0, 0.0, 0.0, 1.0)), (1.0, (0.0, 0.0, 2.0, 1.0))], min: 0.5, max: 4.0),\n        size: [(0.0, 0.02), (1.0, 0.01)],\n        variation: (size: 0.25),\n        blend: Additive,\n        streak: 0.03,\n    ),\n    view: (position: (0.0, 2.0, 6.0), target: (0.0, 1.0, 0.0)),\n)\n";
    let s = parse_preset(src, "a.ron").unwrap();
    assert_eq!(s.render.blend, Blend::Additive);
    assert_eq!(s.render.streak, 0.03);
    assert_eq!(s.render.variation.size, 0.25);
    match &s.render.color {
        ColorMode::BySpeed { gradient, min, max } => {
            assert_eq!((*min, *max), (0.5, 4.0));
            assert_eq!(gradient.sample(1.0), Rgba(0.0, 0.0, 2.0, 1.0));
        }
        other => panic!("{other:?}"),
    }
    let view = s.view.unwrap();
    assert_eq!(view.fov_y, 45.0);
    assert_eq!(view.target.y, 1.0);
}

fn invalid(src: &str) -> Vec<(String, usize, usize)> {
    match parse_preset(src, "bad.ron") {
        Err(PresetError::Invalid(d)) => d
            .into_iter()
            .map(|d| (d.path, d.at.line, d.at.col))
            .collect(),
        other => panic!("expected validation errors, got {other:?}"),
    }
}

#[test]
fn bad_render_values_are_reported_at_their_place() {
    let src = "(\n    render: (\n        color: OverLife([(0.0, (1.0, 1.0, 1.0, 1.0)), (0.0, (1.0, 1.0, 1.0, 1.5))]),\n        size: [(0.0, -0.1)],\n        streak: -1.0,\n    ),\n    view: (position: (0.0, 1.0, 0.0), target: (0.0, 1.0, 0.0), fov_y: 200.0),\n)\n";
    let got = invalid(src);
    // Line 3: `        color: OverLife([(0.0, (1.0, 1.0, 1.0, 1.0)), (0.0, (1.0, 1.0, 1.0, 1.5))]),`
    // the second key starts at column 55, its t at 56, its alpha at 77.
    for want in [
        ("render.color.OverLife[1][0]".to_owned(), 3, 56),
        ("render.color.OverLife[1][1][3]".to_owned(), 3, 77),
        // Line 4: `        size: [(0.0, -0.1)],`: the size at column 22.
        ("render.size[0][1]".to_owned(), 4, 22),
        // Line 5: `        streak: -1.0,`.
        ("render.streak".to_owned(), 5, 17),
        // Line 7: `    view: (position: (0.0, 1.0, 0.0), target: (0.0, 1.0, 0.0), fov_y: 200.0),`:
        // the target (equal to the position) at column 47, the field of view at 71.
        ("view.target".to_owned(), 7, 47),
        ("view.fov_y".to_owned(), 7, 71),
    ] {
        assert!(got.contains(&want), "{want:?} not in {got:?}");
    }
}
