//! Parse errors in the preset writer's words: a range written as one number, a variant's
//! field written without its name, and a preset of another schema version.

use mote_preset::{PresetError, parse_preset};

fn message(src: &str) -> String {
    match parse_preset(src, "m.ron") {
        Err(PresetError::Parse(d)) => d.message,
        Err(PresetError::Invalid(d)) => d[0].message.clone(),
        other => panic!("expected an error, got {other:?}"),
    }
}

#[test]
fn a_range_written_as_one_number_asks_for_min_and_max() {
    let m = message("(emitters: [(lifetime: 3.0, speed: (1.0, 1.0), mass: (1.0, 1.0))])");
    assert!(m.starts_with("expected a range `(min, max)`"), "{m}");
}

#[test]
fn a_variant_field_without_its_name_shows_the_named_form() {
    let m = message(
        "(emitters: [(lifetime: (1.0, 1.0), speed: (1.0, 1.0), mass: (1.0, 1.0), shape: Sphere(0.2))])",
    );
    assert!(
        m.contains("`Sphere(field: value, ...)`") && m.contains("0.2"),
        "{m}"
    );
}

#[test]
fn another_schema_version_is_refused() {
    let m = message("(version: 2)");
    assert!(m.contains("version 1") && m.contains("got 2"), "{m}");
    assert!(parse_preset("(version: 1)", "m.ron").is_ok());
}
