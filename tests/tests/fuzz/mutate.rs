//! Structure-aware mutators shared by the fuzz targets: edits of bytes, of whitespace tokens
//! and of lines/words, applied to valid inputs so that most cases get deep into a parser
//! before something is wrong.
//!
//! Positions are drawn as `usize` and reduced modulo the current length when an edit is
//! applied, so one edit list works on inputs of any length (and shrinks towards position 0).

use proptest::prelude::*;
use proptest::sample::select;

/// Tokens that sit on the boundaries parsers get wrong: signs, overflow, non-finite floats,
/// separators, BOM, control characters, non-ASCII.
pub const INTERESTING: &[&str] = &[
    "0",
    "-0",
    "1",
    "-1",
    "+1",
    "65535",
    "65536",
    "4294967295",
    "4294967296",
    "18446744073709551615",
    "18446744073709551616",
    "-9223372036854775809",
    "99999999999999999999999999999",
    "1e308",
    "1e309",
    "-1e308",
    "5e-324",
    "1e-320",
    "nan",
    "NaN",
    "inf",
    "-inf",
    "infinity",
    "0x10",
    "1.5",
    "0.5",
    "",
    " ",
    "#",
    "[",
    "]",
    "[]",
    ",",
    ":",
    "=",
    ";",
    "\"",
    "'",
    "{",
    "}",
    "\u{feff}",
    "é",
    "\u{0}",
    "\r",
    "\t",
    "\n",
    "N",
    "E",
    "SW",
    "true",
    "P5",
];

/// A replacement word: an interesting token, digits, a float-looking token or junk.
pub fn word() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => select(INTERESTING).prop_map(str::to_owned),
        2 => "[0-9]{1,22}",
        2 => "-?[0-9]{1,3}\\.[0-9]{1,3}(e-?[0-9]{1,3})?",
        1 => ".{0,6}",
    ]
}

#[derive(Debug, Clone)]
pub enum ByteEdit {
    Flip { at: usize, bit: u8 },
    Set { at: usize, byte: u8 },
    Insert { at: usize, bytes: Vec<u8> },
    Delete { at: usize, len: usize },
    Truncate { at: usize },
    Duplicate { at: usize, len: usize, to: usize },
    Extend { bytes: Vec<u8> },
}

pub fn byte_edit() -> impl Strategy<Value = ByteEdit> {
    let special = prop_oneof![
        Just(0u8),
        Just(0xff),
        Just(0x7f),
        Just(0x80),
        Just(b' '),
        Just(b'\n'),
        Just(b'#'),
        any::<u8>()
    ];
    prop_oneof![
        3 => (any::<usize>(), 0..8u8).prop_map(|(at, bit)| ByteEdit::Flip { at, bit }),
        3 => (any::<usize>(), special).prop_map(|(at, byte)| ByteEdit::Set { at, byte }),
        2 => (any::<usize>(), prop::collection::vec(any::<u8>(), 1..8))
            .prop_map(|(at, bytes)| ByteEdit::Insert { at, bytes }),
        2 => (any::<usize>(), 1..16usize).prop_map(|(at, len)| ByteEdit::Delete { at, len }),
        1 => any::<usize>().prop_map(|at| ByteEdit::Truncate { at }),
        1 => (any::<usize>(), 1..64usize, any::<usize>())
            .prop_map(|(at, len, to)| ByteEdit::Duplicate { at, len, to }),
        1 => prop::collection::vec(any::<u8>(), 1..32).prop_map(|bytes| ByteEdit::Extend { bytes }),
    ]
}

pub fn apply_byte_edits(base: &[u8], edits: &[ByteEdit]) -> Vec<u8> {
    let mut v = base.to_vec();
    for e in edits {
        let len = v.len();
        match e {
            ByteEdit::Flip { at, bit } if len > 0 => v[at % len] ^= 1 << bit,
            ByteEdit::Set { at, byte } if len > 0 => v[at % len] = *byte,
            ByteEdit::Insert { at, bytes } => {
                let at = at % (len + 1);
                v.splice(at..at, bytes.iter().copied());
            }
            ByteEdit::Delete { at, len: n } if len > 0 => {
                let at = at % len;
                v.drain(at..(at + n).min(len));
            }
            ByteEdit::Truncate { at } => v.truncate(at % (len + 1)),
            ByteEdit::Duplicate { at, len: n, to } if len > 0 => {
                let at = at % len;
                let chunk: Vec<u8> = v[at..(at + n).min(len)].to_vec();
                let to = to % (len + 1);
                v.splice(to..to, chunk);
            }
            ByteEdit::Extend { bytes } => v.extend_from_slice(bytes),
            _ => {}
        }
    }
    v
}

/// `base` with 1..=`max` byte edits.
pub fn mutated_bytes(base: Vec<u8>, max: usize) -> impl Strategy<Value = Vec<u8>> {
    prop::collection::vec(byte_edit(), 1..=max).prop_map(move |e| apply_byte_edits(&base, &e))
}

/// Edits of whitespace-separated token streams (the `.graph` format).
#[derive(Debug, Clone)]
pub enum TokenEdit {
    Replace(usize, String),
    Insert(usize, String),
    Delete(usize),
    Duplicate(usize, usize),
    Swap(usize, usize),
}

pub fn token_edit() -> impl Strategy<Value = TokenEdit> {
    prop_oneof![
        4 => (any::<usize>(), word()).prop_map(|(i, w)| TokenEdit::Replace(i, w)),
        2 => (any::<usize>(), word()).prop_map(|(i, w)| TokenEdit::Insert(i, w)),
        2 => any::<usize>().prop_map(TokenEdit::Delete),
        1 => (any::<usize>(), any::<usize>()).prop_map(|(i, j)| TokenEdit::Duplicate(i, j)),
        1 => (any::<usize>(), any::<usize>()).prop_map(|(i, j)| TokenEdit::Swap(i, j)),
    ]
}

/// Applies token edits and joins the tokens with separators drawn from `seps` (cycled).
pub fn apply_token_edits(base: &str, edits: &[TokenEdit], seps: &[&str]) -> String {
    let mut toks: Vec<String> = base.split_ascii_whitespace().map(str::to_owned).collect();
    for e in edits {
        let len = toks.len();
        match e {
            TokenEdit::Replace(i, w) if len > 0 => toks[i % len] = w.clone(),
            TokenEdit::Insert(i, w) => toks.insert(i % (len + 1), w.clone()),
            TokenEdit::Delete(i) if len > 0 => {
                toks.remove(i % len);
            }
            TokenEdit::Duplicate(i, j) if len > 0 => {
                let t = toks[i % len].clone();
                toks.insert(j % (len + 1), t);
            }
            TokenEdit::Swap(i, j) if len > 0 => toks.swap(i % len, j % len),
            _ => {}
        }
    }
    let mut out = String::new();
    for (i, t) in toks.iter().enumerate() {
        if i > 0 {
            out.push_str(seps[i % seps.len().max(1)]);
        }
        out.push_str(t);
    }
    out
}

/// `base` with 1..=`max` token edits, re-joined with random whitespace.
pub fn mutated_tokens(base: String, max: usize) -> impl Strategy<Value = String> {
    let sep = prop_oneof![
        Just(" "),
        Just("\n"),
        Just("\t"),
        Just("\r\n"),
        Just("  \n ")
    ];
    (
        prop::collection::vec(token_edit(), 1..=max),
        prop::collection::vec(sep, 1..4),
    )
        .prop_map(move |(e, seps)| apply_token_edits(&base, &e, &seps))
}

/// Edits of line-oriented text (yaml, ini, CSV, TOML): whole lines and words within lines.
#[derive(Debug, Clone)]
pub enum TextEdit {
    DeleteLine(usize),
    DuplicateLine(usize, usize),
    SwapLines(usize, usize),
    ReplaceLine(usize, String),
    InsertLine(usize, String),
    ReplaceWord(usize, usize, String),
    InsertWord(usize, usize, String),
    DeleteWord(usize, usize),
    DuplicateWord(usize, usize),
    Bytes(ByteEdit),
}

pub fn text_edit(pool: &'static [&'static str]) -> impl Strategy<Value = TextEdit> {
    let line = select(pool).prop_map(str::to_owned);
    let lines = prop_oneof![
        2 => any::<usize>().prop_map(TextEdit::DeleteLine),
        2 => (any::<usize>(), any::<usize>()).prop_map(|(i, j)| TextEdit::DuplicateLine(i, j)),
        1 => (any::<usize>(), any::<usize>()).prop_map(|(i, j)| TextEdit::SwapLines(i, j)),
        2 => (any::<usize>(), line.clone()).prop_map(|(i, l)| TextEdit::ReplaceLine(i, l)),
        3 => (any::<usize>(), line).prop_map(|(i, l)| TextEdit::InsertLine(i, l)),
    ];
    let words = prop_oneof![
        4 => (any::<usize>(), any::<usize>(), word())
            .prop_map(|(i, j, w)| TextEdit::ReplaceWord(i, j, w)),
        2 => (any::<usize>(), any::<usize>(), word())
            .prop_map(|(i, j, w)| TextEdit::InsertWord(i, j, w)),
        2 => (any::<usize>(), any::<usize>()).prop_map(|(i, j)| TextEdit::DeleteWord(i, j)),
        1 => (any::<usize>(), any::<usize>()).prop_map(|(i, j)| TextEdit::DuplicateWord(i, j)),
    ];
    prop_oneof![
        4 => lines,
        5 => words,
        1 => byte_edit().prop_map(TextEdit::Bytes),
    ]
}

/// A line cut into words (runs of alphanumerics and `._+-`) and single other characters, so
/// that concatenating the segments gives the line back.
fn segments(line: &str) -> Vec<String> {
    let is_word = |c: char| c.is_alphanumeric() || "._+-".contains(c);
    let mut out: Vec<String> = Vec::new();
    let mut prev_word = false;
    for c in line.chars() {
        let w = is_word(c);
        match out.last_mut() {
            Some(last) if w && prev_word => last.push(c),
            _ => out.push(c.to_string()),
        }
        prev_word = w;
    }
    out
}

pub fn apply_text_edits(base: &str, edits: &[TextEdit]) -> String {
    let mut lines: Vec<String> = base.split('\n').map(str::to_owned).collect();
    let mut bytes = Vec::new();
    for e in edits {
        let len = lines.len();
        let mut edit_line = |i: usize, f: &dyn Fn(&mut Vec<String>)| {
            if len > 0 {
                let mut segs = segments(&lines[i % len]);
                f(&mut segs);
                lines[i % len] = segs.concat();
            }
        };
        match e {
            TextEdit::DeleteLine(i) if len > 0 => {
                lines.remove(i % len);
            }
            TextEdit::DuplicateLine(i, j) if len > 0 => {
                let l = lines[i % len].clone();
                lines.insert(j % (len + 1), l);
            }
            TextEdit::SwapLines(i, j) if len > 0 => lines.swap(i % len, j % len),
            TextEdit::ReplaceLine(i, l) if len > 0 => lines[i % len] = l.clone(),
            TextEdit::InsertLine(i, l) => lines.insert(i % (len + 1), l.clone()),
            TextEdit::ReplaceWord(i, j, w) => edit_line(*i, &|s| {
                if !s.is_empty() {
                    let k = j % s.len();
                    s[k] = w.clone();
                }
            }),
            TextEdit::InsertWord(i, j, w) => {
                edit_line(*i, &|s| s.insert(j % (s.len() + 1), w.clone()))
            }
            TextEdit::DeleteWord(i, j) => edit_line(*i, &|s| {
                if !s.is_empty() {
                    let k = j % s.len();
                    s.remove(k);
                }
            }),
            TextEdit::DuplicateWord(i, j) => edit_line(*i, &|s| {
                if !s.is_empty() {
                    let k = j % s.len();
                    let w = s[k].clone();
                    s.insert(k, w);
                }
            }),
            TextEdit::Bytes(b) => bytes.push(b.clone()),
            _ => {}
        }
    }
    let text = lines.join("\n");
    if bytes.is_empty() {
        text
    } else {
        String::from_utf8_lossy(&apply_byte_edits(text.as_bytes(), &bytes)).into_owned()
    }
}

/// `base` with 1..=`max` line/word edits drawing new lines from `pool`.
pub fn mutated_text(
    base: String,
    pool: &'static [&'static str],
    max: usize,
) -> impl Strategy<Value = String> {
    prop::collection::vec(text_edit(pool), 1..=max).prop_map(move |e| apply_text_edits(&base, &e))
}

/// Printable-ish random text (ASCII with separators and some non-ASCII).
pub fn random_text(max: usize) -> impl Strategy<Value = String> {
    prop_oneof![
        prop::collection::vec(any::<char>(), 0..max).prop_map(|c| c.into_iter().collect()),
        prop::collection::vec(
            select(&b"0123456789 .-+eE\n\t,:=[]#\"abcdefxyzN"[..]),
            0..max
        )
        .prop_map(|b| String::from_utf8(b).unwrap()),
    ]
}

#[test]
fn segments_concatenate_back() {
    for l in ["origin: [0.0, -1.5e3, 2]", "", "a=b", "é ü x1"] {
        assert_eq!(segments(l).concat(), l);
    }
}
