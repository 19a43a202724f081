//! Whitespace tokenizer with positions, and the helpers (quoting, comments, the bad-value
//! error) shared by the text parsers of this module.
//!
//! The upstream `.graph` reader uses `fscanf`, so tokens are separated by any whitespace and
//! line breaks carry no meaning; we still remember each token's line and index within its line
//! so that errors can point at it.

use super::error::{MapError, TextPos};

pub(crate) struct Tokens<'a> {
    file: &'a str,
    toks: Vec<(&'a str, TextPos)>,
    next: usize,
    last_line: usize,
}

impl<'a> Tokens<'a> {
    pub(crate) fn new(text: &'a str, file: &'a str) -> Self {
        let mut toks = Vec::new();
        for (i, line) in text.split('\n').enumerate() {
            for (j, t) in line.split_ascii_whitespace().enumerate() {
                toks.push((
                    t,
                    TextPos {
                        line: i + 1,
                        token: j + 1,
                    },
                ));
            }
        }
        // Where reading stops when tokens run out: the line of the last token.
        let last_line = toks.last().map_or(1, |t: &(&str, TextPos)| t.1.line);
        Tokens {
            file,
            toks,
            next: 0,
            last_line,
        }
    }

    pub(crate) fn file(&self) -> &'a str {
        self.file
    }

    /// The next token, or an `UnexpectedEnd` naming what was `expected`.
    pub(crate) fn next(
        &mut self,
        expected: impl FnOnce() -> String,
    ) -> Result<(&'a str, TextPos), MapError> {
        match self.toks.get(self.next) {
            Some(&t) => {
                self.next += 1;
                Ok(t)
            }
            None => Err(MapError::UnexpectedEnd {
                file: self.file.to_owned(),
                line: self.last_line,
                expected: expected(),
            }),
        }
    }

    /// A non-negative integer (ids, counts).
    pub(crate) fn usize(
        &mut self,
        what: impl Fn() -> String,
    ) -> Result<(usize, TextPos), MapError> {
        let (t, pos) = self.next(&what)?;
        match t.parse::<usize>() {
            Ok(v) => Ok((v, pos)),
            Err(_) => {
                Err(self.not_a_number(pos, t, format!("{} (a non-negative integer)", what())))
            }
        }
    }

    /// A finite floating-point number.
    pub(crate) fn f64(&mut self, what: impl Fn() -> String) -> Result<(f64, TextPos), MapError> {
        let (t, pos) = self.next(&what)?;
        match t.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok((v, pos)),
            _ => Err(self.not_a_number(pos, t, format!("{} (a finite number)", what()))),
        }
    }

    pub(crate) fn not_a_number(&self, pos: TextPos, found: &str, expected: String) -> MapError {
        MapError::NotANumber {
            file: self.file.to_owned(),
            pos,
            expected,
            found: clip(found),
        }
    }

    /// Fails with `TrailingData` if any token is left.
    pub(crate) fn finish(&self) -> Result<(), MapError> {
        match self.toks.get(self.next) {
            None => Ok(()),
            Some(&(t, pos)) => Err(MapError::TrailingData {
                file: self.file.to_owned(),
                pos,
                found: clip(t),
            }),
        }
    }
}

/// Shortens a token quoted in an error so that a garbage file does not produce a huge message.
pub(crate) fn clip(s: &str) -> String {
    const MAX: usize = 40;
    if s.chars().count() <= MAX {
        s.to_owned()
    } else {
        let mut out: String = s.chars().take(MAX).collect();
        out.push('…');
        out
    }
}

/// Removes a `#` comment (to the end of the line).
pub(crate) fn strip_comment(line: &str) -> &str {
    match line.find('#') {
        Some(i) => &line[..i],
        None => line,
    }
}

/// The error of a line `key: value` of `file` whose value is refused for `reason` (the value
/// quoted [`clip`]ped), as every line-oriented map file reports it.
pub(crate) fn bad_value(file: &str, line: usize, key: &str, value: &str, reason: &str) -> MapError {
    MapError::BadKeyValue {
        file: file.to_owned(),
        line,
        key: key.to_owned(),
        found: clip(value),
        reason: reason.to_owned(),
    }
}
