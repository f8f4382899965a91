//! A RON syntax or type error is reported at the `line:col` of the offending token (1-based,
//! columns in characters), not at the end of the whitespace or comment in front of it, which is
//! where ron's parser cursor stood. Every expected place below is counted by hand from the text.

use mote_preset::{LineCol, PresetError, parse_preset, parse_unvalidated};

/// The place and message of the parse error of `src`.
fn parse_error_at(src: &str) -> (LineCol, String) {
    match parse_unvalidated(src, "t.ron") {
        Err(PresetError::Parse(d)) => (d.at, d.message),
        Err(e) => panic!("{src:?}: expected a parse error, got {e}"),
        Ok(_) => panic!("{src:?}: parsed"),
    }
}

fn assert_at(src: &str, line: usize, col: usize) {
    let (at, message) = parse_error_at(src);
    assert_eq!(
        (at.line, at.col),
        (line, col),
        "{src:?}: reported at {}:{} ({message})",
        at.line,
        at.col
    );
}

#[test]
fn error_after_a_comment_line_is_at_the_token_not_the_comment_end() {
    // Line 2 is a comment alone (ron's cursor stops at its end, 2:29); line 3 is two spaces
    // then `@@@`.
    assert_at("(\n    // a comment on line two\n  @@@\n)\n", 3, 3);
    // The same after a value and a comment on its line, and after a comment-only line that
    // follows a field.
    assert_at("(\n    seed: 3, // a comment\n  @@@\n)\n", 3, 3);
    assert_at("(\n    seed: 3,\n    // a comment\n  @@@\n)\n", 4, 3);
    // Several comment lines and blank lines in between.
    assert_at(
        "(\n    seed: 3,\n    // one\n\n    // two\n\n      @@@\n)\n",
        7,
        7,
    );
}

#[test]
fn error_after_blank_lines_is_on_the_token_line() {
    assert_at("(\n    seed: 3,\n\n\n  @@@\n)\n", 5, 3);
    assert_at("(\n\n\n   @@@\n)\n", 4, 4);
    // Blank lines holding only spaces and tabs.
    assert_at("(\n    seed: 3,\n   \n\t\n\t@@@\n)\n", 5, 2);
}

#[test]
fn error_at_line_1_column_1() {
    assert_at("@@@", 1, 1);
    assert_at("[1, 2", 1, 1);
    // Leading blank lines and a comment: the token's own line.
    assert_at("\n\n// header\n@@@\n", 4, 1);
}

#[test]
fn error_in_the_middle_of_a_line() {
    // `(seed: 3, dt: ` is 14 characters: `@@@` at column 15.
    assert_at("(seed: 3, dt: @@@)", 1, 15);
    // Extra spaces before the bad value: `(seed: 3, dt:` is 13, then 4 spaces.
    assert_at("(seed: 3, dt:    @@@, capacity: 1)", 1, 18);
    // A string where an integer belongs, line 3: 4 spaces, `capacity: ` (10): column 15.
    assert_at("(\n    seed: 3, // c\n    capacity: \"many\",\n)\n", 3, 15);
    // An unknown field after a comment line, at its name.
    assert_at("(\n    seed: 3,\n    // c\n    colour: 3,\n)\n", 4, 5);
}

#[test]
fn error_after_block_comments() {
    // Line 3 is ` comment */  @@@`: the comment closes at columns 10-11, `@@@` at 14.
    assert_at("(\n    seed: 3, /* block\n comment */  @@@\n)\n", 3, 14);
    // A block comment alone on line 2, then `    /* d */ @@@` on line 3: column 13.
    assert_at("(\n    seed: 3, /* c */\n    /* d */ @@@\n)\n", 3, 13);
    // Nested block comments (ron nests them): `(seed: 3, ` is 10 characters, the comment
    // `/* a /* b */ c */` 17 (columns 11-27), a space, `@@@` at 29.
    assert_at("(seed: 3, /* a /* b */ c */ @@@)", 1, 29);
    // A block comment spanning lines with a `//` inside, then the value on the next line.
    assert_at("(\n    name: /* x // y\n    */\n  3,\n)\n", 4, 3);
}

#[test]
fn type_errors_after_comments_are_at_the_value() {
    // `name: // c`, then `3` at column 4 of line 3.
    assert_at("(\n    name: // c\n   3,\n)\n", 3, 4);
    // An emitter that is not a struct, after `[ // c`: `3` at 4:4.
    assert_at(
        "(\n    dt: 0.1, // c\n    emitters: [ // c\n   3 ],\n)\n",
        4,
        4,
    );
    // A variant name after a comment line.
    assert_at("(\n    integrator: // x\n   Frob,\n)\n", 3, 4);
}

#[test]
fn trailing_characters_and_end_of_file() {
    // Trailing characters after the value and a comment: ` x` on line 2.
    assert_at("(seed: 3,) // trailing\n x", 2, 2);
    // The text ends inside the struct, after a comment and a newline: the end of the text.
    assert_at("(seed: 3, // c\n", 2, 1);
}

#[test]
fn columns_count_characters_and_crlf_lines() {
    // Non-ASCII characters in the comment do not shift the place.
    assert_at("(\n    // héllo wörld ✓\n  @@@\n)\n", 3, 3);
    // CRLF line ends.
    assert_at("(\r\n    // c\r\n  @@@\r\n)\r\n", 3, 3);
}

#[test]
fn the_diagnostic_shows_the_token_place() {
    let err = parse_preset(
        "(\n    dt: 0.01,\n    // the seed:\n  seed: @@@,\n)\n",
        "bad.ron",
    )
    .unwrap_err();
    // Line 4: `  seed: ` is 8 characters, `@@@` at column 9.
    assert!(err.to_string().starts_with("bad.ron:4:9: seed: "), "{err}");
}
