//! Text that reaches a terminal: user strings echoed in errors are escaped so that every message
//! stays one line and no control character reaches the terminal, and byte offsets become
//! line and column numbers counted in characters.

use std::fmt;

/// True for the characters that must not reach a terminal unescaped: control characters (C0,
/// DEL, C1) and the invisible format characters that reorder or hide text (bidi overrides and
/// isolates, zero-width characters, the BOM).
fn needs_escape(c: char) -> bool {
    c.is_control()
        || matches!(c, '\u{200B}'..='\u{200F}' | '\u{202A}'..='\u{202E}' | '\u{2066}'..='\u{2069}' | '\u{FEFF}' | '\u{2028}' | '\u{2029}')
}

/// `s` with every control or format character written as an escape (`\n`, `\t`, `\u{1b}`, ...),
/// so that it prints as one line of visible text.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            c if needs_escape(c) => out.push_str(&format!("\\u{{{:x}}}", c as u32)),
            c => out.push(c),
        }
    }
    out
}

/// Displays a string escaped (see [`escape`]); for use in `#[error(...)]` formats.
pub struct Escaped<'a>(pub &'a str);

impl fmt::Display for Escaped<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&escape(self.0))
    }
}

/// A path shown to the user, escaped.
pub fn path(p: &std::path::Path) -> String {
    escape(&p.to_string_lossy())
}

/// A position in a text file: line and column, both from 1, the column counted in characters.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Default)]
pub struct Position {
    /// Line, from 1.
    pub line: usize,
    /// Column, from 1, in characters.
    pub column: usize,
}

impl Position {
    /// The start of a file.
    pub const START: Position = Position { line: 1, column: 1 };

    /// The position of byte `offset` in `src` (clamped to the text; a position inside a
    /// multi-byte character is moved to its start).
    pub fn of_offset(src: &str, offset: usize) -> Position {
        let mut offset = offset.min(src.len());
        while !src.is_char_boundary(offset) {
            offset -= 1;
        }
        let before = &src[..offset];
        let line = 1 + before.bytes().filter(|&b| b == b'\n').count();
        let line_start = before.rfind('\n').map_or(0, |i| i + 1);
        let column = 1 + src[line_start..offset].chars().count();
        Position { line, column }
    }
}

/// Positions of increasing byte offsets in one text, in linear total time.
pub struct PositionCursor<'a> {
    src: &'a str,
    offset: usize,
    pos: Position,
}

impl<'a> PositionCursor<'a> {
    pub fn new(src: &'a str) -> Self {
        Self {
            src,
            offset: 0,
            pos: Position::START,
        }
    }

    /// The position of `offset` (from the last one when it is not before it).
    pub fn at(&mut self, offset: usize) -> Position {
        let mut offset = offset.min(self.src.len());
        while !self.src.is_char_boundary(offset) {
            offset -= 1;
        }
        if offset < self.offset {
            return Position::of_offset(self.src, offset);
        }
        for c in self.src[self.offset..offset].chars() {
            if c == '\n' {
                self.pos.line += 1;
                self.pos.column = 1;
            } else {
                self.pos.column += 1;
            }
        }
        self.offset = offset;
        self.pos
    }
}

impl fmt::Display for Position {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}", self.line, self.column)
    }
}

/// A number as a user wrote it, compactly: plain for ordinary magnitudes, in scientific
/// notation for huge or tiny ones (so that 1e300 is not echoed as 301 digits).
pub fn num(x: f64) -> String {
    if x == 0.0 || !x.is_finite() || (1e-4..1e7).contains(&x.abs()) {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn escapes_control_and_format_characters() {
        assert_eq!(escape("a\nb\tc\u{1b}[31m"), "a\\nb\\tc\\u{1b}[31m");
        assert_eq!(escape("x\u{202e}y\u{7f}"), "x\\u{202e}y\\u{7f}");
        assert_eq!(escape("plain ünïcode"), "plain ünïcode");
    }
    #[test]
    fn columns_count_characters() {
        let s = "ab\nüü x";
        assert_eq!(Position::of_offset(s, 0), Position { line: 1, column: 1 });
        let x = s.find('x').unwrap();
        assert_eq!(Position::of_offset(s, x), Position { line: 2, column: 4 });
        assert_eq!(Position::of_offset(s, 4), Position { line: 2, column: 1 }); // inside 'ü'
        let mut c = PositionCursor::new(s);
        assert_eq!(c.at(0), Position::START);
        assert_eq!(c.at(x), Position::of_offset(s, x));
        assert_eq!(c.at(s.len()), Position::of_offset(s, s.len()));
    }
}
