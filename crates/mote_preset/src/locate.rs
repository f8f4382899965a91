//! Finds where a field path (`emitters[0].lifetime`) stands in RON source text.
//!
//! `ron` reports positions for parse errors, but not for values once parsed, so the checks that
//! run after parsing (NaN, negative mass, ...) could not otherwise point at the line. This is a
//! small tokenizer for RON's structure (brackets, identifiers, `:`, `,`, strings and comments)
//! and a walk along the path; when a field is absent (its default applies), the innermost value
//! found is reported.

/// A 1-based line and column.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct LineCol {
    /// Line, from 1.
    pub line: usize,
    /// Column (in characters), from 1.
    pub col: usize,
}

#[derive(Clone, Debug, PartialEq)]
enum Kind {
    Ident(String),
    Open(char),
    Close,
    Colon,
    Comma,
    Hash,
    Other,
}

#[derive(Clone, Debug)]
struct Tok {
    kind: Kind,
    at: LineCol,
}

fn tokenize(src: &str) -> Vec<Tok> {
    let chars: Vec<char> = src.chars().collect();
    let mut toks = Vec::new();
    let (mut i, mut line, mut col) = (0usize, 1usize, 1usize);
    let advance = |i: &mut usize, line: &mut usize, col: &mut usize| {
        if chars[*i] == '\n' {
            *line += 1;
            *col = 1;
        } else {
            *col += 1;
        }
        *i += 1;
    };
    while i < chars.len() {
        let c = chars[i];
        let at = LineCol { line, col };
        if c.is_whitespace() {
            advance(&mut i, &mut line, &mut col);
        } else if c == '/' && chars.get(i + 1) == Some(&'/') {
            while i < chars.len() && chars[i] != '\n' {
                advance(&mut i, &mut line, &mut col);
            }
        } else if c == '/' && chars.get(i + 1) == Some(&'*') {
            let mut depth = 0usize;
            while i < chars.len() {
                if chars[i] == '/' && chars.get(i + 1) == Some(&'*') {
                    depth += 1;
                    advance(&mut i, &mut line, &mut col);
                } else if chars[i] == '*' && chars.get(i + 1) == Some(&'/') {
                    depth -= 1;
                    advance(&mut i, &mut line, &mut col);
                    if depth == 0 {
                        advance(&mut i, &mut line, &mut col);
                        break;
                    }
                }
                advance(&mut i, &mut line, &mut col);
            }
        } else if c == '"' || c == '\'' {
            advance(&mut i, &mut line, &mut col);
            while i < chars.len() && chars[i] != c {
                if chars[i] == '\\' {
                    advance(&mut i, &mut line, &mut col);
                }
                if i < chars.len() {
                    advance(&mut i, &mut line, &mut col);
                }
            }
            if i < chars.len() {
                advance(&mut i, &mut line, &mut col);
            }
            toks.push(Tok {
                kind: Kind::Other,
                at,
            });
        } else if c == 'r' && matches!(chars.get(i + 1), Some('#') | Some('"')) {
            // Raw string r#"..."#.
            advance(&mut i, &mut line, &mut col);
            let mut hashes = 0;
            while i < chars.len() && chars[i] == '#' {
                hashes += 1;
                advance(&mut i, &mut line, &mut col);
            }
            advance(&mut i, &mut line, &mut col);
            while i < chars.len() {
                if chars[i] == '"' && (0..hashes).all(|k| chars.get(i + 1 + k) == Some(&'#')) {
                    for _ in 0..=hashes {
                        advance(&mut i, &mut line, &mut col);
                    }
                    break;
                }
                advance(&mut i, &mut line, &mut col);
            }
            toks.push(Tok {
                kind: Kind::Other,
                at,
            });
        } else if c.is_alphabetic() || c == '_' {
            let mut s = String::new();
            while i < chars.len() && (chars[i].is_alphanumeric() || chars[i] == '_') {
                s.push(chars[i]);
                advance(&mut i, &mut line, &mut col);
            }
            toks.push(Tok {
                kind: Kind::Ident(s),
                at,
            });
        } else {
            let kind = match c {
                '(' | '[' | '{' => Kind::Open(c),
                ')' | ']' | '}' => Kind::Close,
                ':' => Kind::Colon,
                ',' => Kind::Comma,
                '#' => Kind::Hash,
                _ => Kind::Other,
            };
            // Numbers and other scalars: one token for the run of non-structural characters.
            let scalar = kind == Kind::Other;
            advance(&mut i, &mut line, &mut col);
            if scalar {
                while i < chars.len()
                    && !chars[i].is_whitespace()
                    && !"()[]{}:,#".contains(chars[i])
                {
                    advance(&mut i, &mut line, &mut col);
                }
            }
            toks.push(Tok { kind, at });
        }
    }
    toks
}

/// Index just past the value starting at `i`.
fn skip_value(toks: &[Tok], mut i: usize) -> usize {
    if let Some(Tok {
        kind: Kind::Ident(_),
        ..
    }) = toks.get(i)
    {
        i += 1;
        if !matches!(toks.get(i).map(|t| &t.kind), Some(Kind::Open(_))) {
            return i;
        }
    }
    match toks.get(i).map(|t| &t.kind) {
        Some(Kind::Open(_)) => {
            let mut depth = 0usize;
            while i < toks.len() {
                match toks[i].kind {
                    Kind::Open(_) => depth += 1,
                    Kind::Close => {
                        depth -= 1;
                        if depth == 0 {
                            return i + 1;
                        }
                    }
                    _ => {}
                }
                i += 1;
            }
            i
        }
        _ => i + 1,
    }
}

/// Items of the bracket group opening at `open`: `(field name, index of the value)`.
fn items(toks: &[Tok], open: usize) -> Vec<(Option<&str>, usize)> {
    let mut out = Vec::new();
    let mut i = open + 1;
    while i < toks.len() {
        match &toks[i].kind {
            Kind::Close => break,
            Kind::Comma => i += 1,
            Kind::Ident(name) if matches!(toks.get(i + 1).map(|t| &t.kind), Some(Kind::Colon)) => {
                out.push((Some(name.as_str()), i + 2));
                i = skip_value(toks, i + 2);
            }
            _ => {
                out.push((None, i));
                i = skip_value(toks, i);
            }
        }
    }
    out
}

/// The bracket group of the value at `i` (skipping a leading struct or variant name), and the
/// name, if any.
fn group(toks: &[Tok], i: usize) -> Option<(usize, Option<&str>)> {
    match toks.get(i).map(|t| &t.kind) {
        Some(Kind::Ident(name)) => match toks.get(i + 1).map(|t| &t.kind) {
            Some(Kind::Open(_)) => Some((i + 1, Some(name.as_str()))),
            _ => None,
        },
        Some(Kind::Open(_)) => Some((i, None)),
        _ => None,
    }
}

#[derive(Clone, Copy)]
enum Segment<'a> {
    Field(&'a str),
    Index(usize),
}

fn segments(path: &str) -> Vec<Segment<'_>> {
    let mut out = Vec::new();
    for part in path.split('.').filter(|p| !p.is_empty()) {
        let (name, rest) = part.split_at(part.find('[').unwrap_or(part.len()));
        if !name.is_empty() {
            out.push(Segment::Field(name));
        }
        for idx in rest.split('[').filter(|s| !s.is_empty()) {
            if let Ok(i) = idx.trim_end_matches(']').parse() {
                out.push(Segment::Index(i));
            }
        }
    }
    out
}

/// Where the value at `path` starts in `src` (or the innermost enclosing value when part of
/// the path is absent from the text). `None` only for an empty document.
#[must_use]
pub fn locate(src: &str, path: &str) -> Option<LineCol> {
    let toks = tokenize(src);
    // Skip inner attributes `#![enable(...)]`.
    let mut i = 0;
    while matches!(toks.get(i).map(|t| &t.kind), Some(Kind::Hash)) {
        i += 1;
        while matches!(toks.get(i).map(|t| &t.kind), Some(Kind::Other)) {
            i += 1;
        }
        i = skip_value(&toks, i);
    }
    toks.get(i)?;
    for seg in segments(path) {
        // A wrapper around one value (`Some(..)`, an enum variant holding a struct) that does
        // not name the segment is looked through.
        let found = loop {
            let Some((open, name)) = group(&toks, i) else {
                break None;
            };
            let list = items(&toks, open);
            let found = match seg {
                Segment::Field(field) => match list.iter().find(|(n, _)| *n == Some(field)) {
                    Some(&(_, v)) => Some(v),
                    // The path names a variant's content: `Gravity((0, -9.81, 0))` holds it
                    // as its first item; `Rotation(omega: ..)` (an unwrapped newtype) is it.
                    None if name == Some(field) => match list.first() {
                        Some(&(Some(_), _)) => Some(i),
                        Some(&(None, v)) => Some(v),
                        None => None,
                    },
                    None => None,
                },
                Segment::Index(k) => list.get(k).map(|&(_, v)| v),
            };
            match (found, list.as_slice()) {
                (Some(v), _) => break Some(v),
                (None, [(None, v)])
                    if matches!(seg, Segment::Field(_)) && group(&toks, *v).is_some() =>
                {
                    i = *v;
                }
                _ => break None,
            }
        };
        match found {
            Some(v) => i = v,
            None => break,
        }
    }
    toks.get(i).map(|t| t.at)
}

#[cfg(test)]
mod tests {
    use super::*;

    const SRC: &str = "// header\n#![enable(implicit_some)]\n(\n    name: \"a (b)\",\n    emitters: [\n        (rate: 1.0, lifetime: (1.0, 2.0)),\n        (\n            lifetime: (-1.0, 2.0), /* c */\n        ),\n    ],\n    forces: [Gravity((0.0, -9.81, 0.0)), Drag(coefficient: 0.1)],\n)\n";

    #[test]
    fn finds_nested_fields_and_indices() {
        assert_eq!(
            locate(SRC, "emitters[1].lifetime"),
            Some(LineCol { line: 8, col: 23 })
        );
        assert_eq!(
            locate(SRC, "emitters[0].rate"),
            Some(LineCol { line: 6, col: 16 })
        );
        assert_eq!(
            locate(SRC, "forces[1].coefficient"),
            Some(LineCol { line: 11, col: 60 })
        );
        assert_eq!(
            locate(SRC, "forces[0].Gravity"),
            Some(LineCol { line: 11, col: 22 })
        );
        // An unwrapped newtype variant's fields are the variant's own.
        assert_eq!(
            locate(SRC, "forces[1].Drag.coefficient"),
            Some(LineCol { line: 11, col: 60 })
        );
    }

    #[test]
    fn absent_field_reports_enclosing_value() {
        // emitters[1] has no `rate`: the emitter itself is reported.
        assert_eq!(
            locate(SRC, "emitters[1].rate"),
            Some(LineCol { line: 7, col: 9 })
        );
        assert_eq!(locate(SRC, "dt"), Some(LineCol { line: 3, col: 1 }));
    }
}
