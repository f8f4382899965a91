//! # Mote presets
//!
//! One RON file describes one effect: an [`EffectSettings`] (emitters, forces, fields,
//! colliders, time step, integrator, seed, duration, capacity). Loading is two passes:
//!
//! 1. **parse**: RON into the typed settings. Unknown fields are errors
//!    (`deny_unknown_fields`); a syntax or type error reports `file:line:col`, the field path
//!    and ron's reason;
//! 2. **validate**: [`EffectSettings::validate`] rejects NaN and infinities (RON accepts `NaN`
//!    and `inf` literals), masses and lifetimes <= 0, dt <= 0, restitution outside [0, 1],
//!    negative friction, ...; each problem is reported at the `file:line:col` of its field.
//!
//! Presets are read with ron's `unwrap_variant_newtypes` and `implicit_some` extensions, so a
//! collider is written `Plane(normal: (0.0, 1.0, 0.0), offset: 0.0)`, not
//! `Plane((normal: ...))`.

mod locate;
pub mod watch;

pub use locate::{LineCol, locate};
pub use watch::PresetWatcher;

use std::fmt;
use std::path::Path;

use mote_engine::EffectSettings;
use ron::extensions::Extensions;

/// The shipped fountain preset (`assets/presets/fountain.ron`): a fountain stirred by noise that
/// falls, bounces and slides on the ground. The `mote` binary runs it when given no file.
pub const FOUNTAIN: &str = include_str!("../../../assets/presets/fountain.ron");

/// Name under which [`FOUNTAIN`] reports its errors.
pub const FOUNTAIN_NAME: &str = "assets/presets/fountain.ron";

/// One problem in a preset, with its place.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Diagnostic {
    /// The file (or source name).
    pub file: String,
    /// Line and column of the offending value.
    pub at: LineCol,
    /// Field path, e.g. `emitters[0].lifetime` (empty at the root).
    pub path: String,
    /// Why.
    pub message: String,
}

impl fmt::Display for Diagnostic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}:{}: ", self.file, self.at.line, self.at.col)?;
        if !self.path.is_empty() {
            write!(f, "{}: ", self.path)?;
        }
        write!(f, "{}", self.message)
    }
}

/// Why a preset could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum PresetError {
    /// The file could not be read.
    #[error("{file}: cannot read: {source}")]
    Io {
        /// The file.
        file: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The text is not a valid preset (syntax, unknown field, wrong type).
    #[error("{0}")]
    Parse(Diagnostic),
    /// The preset parsed but has invalid values.
    #[error("{}", display_all(.0))]
    Invalid(Vec<Diagnostic>),
}

fn display_all(d: &[Diagnostic]) -> String {
    d.iter()
        .map(ToString::to_string)
        .collect::<Vec<_>>()
        .join("\n")
}

impl PresetError {
    /// Every diagnostic (empty for I/O errors).
    #[must_use]
    pub fn diagnostics(&self) -> Vec<&Diagnostic> {
        match self {
            PresetError::Io { .. } => Vec::new(),
            PresetError::Parse(d) => vec![d],
            PresetError::Invalid(ds) => ds.iter().collect(),
        }
    }
}

/// The RON options presets are read and written with.
#[must_use]
pub fn ron_options() -> ron::Options {
    ron::Options::default()
        .with_default_extension(Extensions::UNWRAP_VARIANT_NEWTYPES | Extensions::IMPLICIT_SOME)
}

/// Parses and validates a preset. `file` names the source in diagnostics.
pub fn parse_preset(src: &str, file: &str) -> Result<EffectSettings, PresetError> {
    let settings = parse_unvalidated(src, file)?;
    if let Err(errors) = settings.validate() {
        let diagnostics = errors
            .0
            .into_iter()
            .map(|issue| Diagnostic {
                file: file.to_owned(),
                at: locate(src, &issue.path).unwrap_or(LineCol { line: 1, col: 1 }),
                path: issue.path,
                message: issue.message,
            })
            .collect();
        return Err(PresetError::Invalid(diagnostics));
    }
    Ok(settings)
}

/// Parses a preset without the validation pass (syntax, unknown fields and types only).
pub fn parse_unvalidated(src: &str, file: &str) -> Result<EffectSettings, PresetError> {
    let options = ron_options();
    let parse_error = |path: String, e: ron::error::SpannedError| {
        PresetError::Parse(Diagnostic {
            file: file.to_owned(),
            at: skip_blanks(
                src,
                LineCol {
                    line: e.span.start.line,
                    col: e.span.start.col,
                },
            ),
            message: plain_message(&e.code, &path),
            path,
        })
    };
    let mut de = ron::Deserializer::from_str_with_options(src, &options)
        .map_err(|e| parse_error(String::new(), e))?;
    let settings: EffectSettings = match serde_path_to_error::deserialize(&mut de) {
        Ok(s) => s,
        Err(e) => {
            let path = e.path().to_string();
            // serde_path_to_error writes "." for the root and "?" where it lost track.
            let path = path
                .split('.')
                .filter(|seg| !seg.is_empty() && *seg != "?")
                .collect::<Vec<_>>()
                .join(".");
            let spanned = de.span_error(e.into_inner());
            return Err(parse_error(path, spanned));
        }
    };
    de.end()
        .map_err(|e| parse_error(String::new(), de.span_error(e)))?;
    Ok(settings)
}

/// ron's message in the preset writer's words where ron's own says how the parser failed
/// rather than what the preset should hold: a range written as one number, a variant's field
/// written without its name, a struct written as a bare value. ron's text follows in brackets.
fn plain_message(code: &ron::Error, path: &str) -> String {
    let ron = code.to_string();
    let plain = match code {
        ron::Error::ExpectedNamedStructLike("Span") => Some(
            "expected a range `(min, max)`, such as `(1.0, 2.0)` (one value v is `(v, v)`)"
                .to_owned(),
        ),
        ron::Error::ExpectedNamedStructLike(name) => Some(format!(
            "expected `({{field}}: value, ...)` holding the fields of {name}"
        )),
        ron::Error::SuggestRawIdentifier(found) => {
            let variant = path.rsplit('.').next().unwrap_or_default();
            Some(format!(
                "expected named fields here, `{variant}(field: value, ...)` (such as \
                 `Sphere(radius: 0.2)`), found the bare value {found}"
            ))
        }
        _ => None,
    };
    match plain {
        Some(p) => format!("{p} [ron: {ron}]"),
        None => ron,
    }
}

/// ron's whitespace (`ron::parse::is_whitespace_char`, which is not public).
fn is_ron_whitespace(c: char) -> bool {
    matches!(
        c,
        ' ' | '\t'
            | '\n'
            | '\r'
            | '\x0B'
            | '\x0C'
            | '\u{85}'
            | '\u{200E}'
            | '\u{200F}'
            | '\u{2028}'
            | '\u{2029}'
    )
}

/// The place of the offending token of a ron error reported at `at`.
///
/// ron's `SpannedError::span.start` is the parser's cursor before its last advance, and
/// `span.end` the cursor after it (both 1-based, columns in characters). When the last advance
/// was over the whitespace and comments in front of a value, `start` is the end of the previous
/// token (for a value after a comment line: the end of the comment), and `end` may already lie
/// past the offending token. So this walks forward from `start` over whitespace, `//` comments
/// and (nested) `/* */` comments, as ron's own `skip_ws` does, to the first character of the
/// token. A position already on a token is kept; one followed only by blanks becomes the end
/// of the text (an error about a missing value at the end of the file).
fn skip_blanks(src: &str, at: LineCol) -> LineCol {
    let chars: Vec<char> = src.chars().collect();
    // The character index of `at`, counted as ron counts: lines split at '\n'.
    let (mut i, mut pos) = (0usize, LineCol { line: 1, col: 1 });
    while i < chars.len() && pos < at {
        pos = step(pos, chars[i]);
        i += 1;
    }
    if pos != at {
        // Not a place in the text (past its end): leave it as ron gave it.
        return at;
    }
    let starts = |i: usize, s: &str| {
        s.chars()
            .enumerate()
            .all(|(k, c)| chars.get(i + k) == Some(&c))
    };
    while i < chars.len() {
        if is_ron_whitespace(chars[i]) {
            pos = step(pos, chars[i]);
            i += 1;
        } else if starts(i, "//") {
            while i < chars.len() && chars[i] != '\n' {
                pos = step(pos, chars[i]);
                i += 1;
            }
        } else if starts(i, "/*") {
            let mut depth = 0usize;
            while i < chars.len() {
                let two = if starts(i, "/*") {
                    depth += 1;
                    true
                } else if starts(i, "*/") {
                    depth -= 1;
                    true
                } else {
                    false
                };
                let n = if two { 2 } else { 1 };
                for _ in 0..n {
                    pos = step(pos, chars[i]);
                    i += 1;
                }
                if depth == 0 {
                    break;
                }
            }
        } else {
            break;
        }
    }
    pos
}

/// The position after the character `c` at `pos`.
fn step(pos: LineCol, c: char) -> LineCol {
    if c == '\n' {
        LineCol {
            line: pos.line + 1,
            col: 1,
        }
    } else {
        LineCol {
            line: pos.line,
            col: pos.col + 1,
        }
    }
}

/// Advice on valid settings (see [`EffectSettings::advisories`]), placed in the source.
#[must_use]
pub fn advisories(settings: &EffectSettings, src: &str, file: &str) -> Vec<Diagnostic> {
    settings
        .advisories()
        .into_iter()
        .map(|issue| Diagnostic {
            file: file.to_owned(),
            at: locate(src, &issue.path).unwrap_or(LineCol { line: 1, col: 1 }),
            path: issue.path,
            message: format!("warning: {}", issue.message),
        })
        .collect()
}

/// Reads, parses and validates a preset file.
pub fn load_preset(path: impl AsRef<Path>) -> Result<EffectSettings, PresetError> {
    let path = path.as_ref();
    let file = path.display().to_string();
    let src = std::fs::read_to_string(path).map_err(|source| PresetError::Io {
        file: file.clone(),
        source,
    })?;
    parse_preset(&src, &file)
}

/// The built-in fountain, parsed.
pub fn fountain() -> EffectSettings {
    parse_preset(FOUNTAIN, FOUNTAIN_NAME).expect("the shipped fountain preset is valid")
}

/// Writes settings as a pretty RON preset that [`parse_preset`] reads back to equal settings.
pub fn to_ron_string(settings: &EffectSettings) -> Result<String, ron::Error> {
    let pretty = ron::ser::PrettyConfig::new()
        .struct_names(false)
        .extensions(Extensions::UNWRAP_VARIANT_NEWTYPES | Extensions::IMPLICIT_SOME);
    ron_options().to_string_pretty(settings, pretty)
}
