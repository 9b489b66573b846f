//! The mutations the property tests of every file reader apply to valid files: a number
//! replaced by NaN, an infinity, a huge, tiny or negative value; a line deleted; the file
//! truncated; a table duplicated; a byte flipped. Shared by `pipeline/tests/fuzz_parsers.rs`
//! and `scenarios/tests/fuzz_parsers.rs` (which includes this file by path).

use proptest::prelude::*;
use proptest::sample::Index;

/// Values a number of a valid file is replaced with: the non-finite ones, the extremes of
/// f64 and of the integer types, zero, negative and tiny values.
pub const REPLACEMENTS: [&str; 14] = [
    "nan",
    "inf",
    "-inf",
    "+inf",
    "1e300",
    "-1e300",
    "1e-300",
    "0",
    "-0.0",
    "-1",
    "9223372036854775807",
    "-9223372036854775808",
    "18446744073709551616",
    "99999999999999999999999999",
];

/// One edit of a file.
#[derive(Debug, Clone)]
pub enum Mutation {
    /// Replace the n-th number with one of [`REPLACEMENTS`].
    Number(Index, usize),
    /// Delete the n-th line.
    DeleteLine(Index),
    /// Cut the file at a byte.
    Truncate(Index),
    /// Append a copy of the n-th `[table]` (header to the next header).
    DuplicateTable(Index),
    /// XOR a byte with a mask.
    FlipByte(Index, u8),
}

pub fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        4 => (any::<Index>(), 0..REPLACEMENTS.len()).prop_map(|(i, r)| Mutation::Number(i, r)),
        1 => any::<Index>().prop_map(Mutation::DeleteLine),
        1 => any::<Index>().prop_map(Mutation::Truncate),
        1 => any::<Index>().prop_map(Mutation::DuplicateTable),
        1 => (any::<Index>(), 1..=255u8).prop_map(|(i, m)| Mutation::FlipByte(i, m)),
    ]
}

/// Byte ranges of the numbers of a TOML or CSV text: runs of `[0-9+-.eE_]` that start
/// with a digit or a sign followed by a digit, outside quoted strings and comments, not
/// part of a bare key.
pub fn number_spans(text: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut i = 0;
    let mut in_string = false;
    let mut in_comment = false;
    while i < text.len() {
        let c = text[i];
        match c {
            b'\n' => {
                in_comment = false;
                in_string = false;
            }
            b'"' if !in_comment => in_string = !in_string,
            b'#' if !in_string => in_comment = true,
            _ => {}
        }
        let prev_word = i > 0 && (text[i - 1].is_ascii_alphanumeric() || text[i - 1] == b'_');
        let starts = c.is_ascii_digit() || ((c == b'-' || c == b'+') && text.get(i + 1).is_some_and(u8::is_ascii_digit));
        if !in_string && !in_comment && starts && !prev_word {
            let mut j = i + 1;
            while j < text.len() && (text[j].is_ascii_digit() || b"+-.eE_".contains(&text[j])) {
                j += 1;
            }
            // A bare key such as `1st = ...` is followed by `=` on its line: not a value.
            let rest = &text[j..];
            let line_end = rest.iter().position(|&b| b == b'\n').unwrap_or(rest.len());
            let is_key = rest[..line_end].iter().find(|b| !b.is_ascii_whitespace()) == Some(&b'=');
            if !is_key {
                out.push((i, j));
            }
            i = j;
            continue;
        }
        i += 1;
    }
    out
}

/// Applies `m` to `text`.
pub fn apply(text: &[u8], m: &Mutation) -> Vec<u8> {
    match m {
        Mutation::Number(i, r) => {
            let spans = number_spans(text);
            if spans.is_empty() {
                return text.to_vec();
            }
            let (a, b) = spans[i.index(spans.len())];
            [&text[..a], REPLACEMENTS[*r].as_bytes(), &text[b..]].concat()
        }
        Mutation::DeleteLine(i) => {
            let lines: Vec<&[u8]> = text.split(|&b| b == b'\n').collect();
            let k = i.index(lines.len());
            lines.iter().enumerate().filter(|(n, _)| *n != k).map(|(_, l)| *l).collect::<Vec<_>>().join(&b'\n')
        }
        Mutation::Truncate(i) => text[..i.index(text.len() + 1)].to_vec(),
        Mutation::DuplicateTable(i) => {
            let lines: Vec<&[u8]> = text.split(|&b| b == b'\n').collect();
            let headers: Vec<usize> = (0..lines.len()).filter(|&n| lines[n].starts_with(b"[")).collect();
            if headers.is_empty() {
                return text.to_vec();
            }
            let start = headers[i.index(headers.len())];
            let end = (start + 1..lines.len()).find(|&n| lines[n].starts_with(b"[")).unwrap_or(lines.len());
            let mut out = text.to_vec();
            out.push(b'\n');
            out.extend(lines[start..end].join(&b'\n'));
            out.push(b'\n');
            out
        }
        Mutation::FlipByte(i, mask) => {
            let mut out = text.to_vec();
            if !out.is_empty() {
                let k = i.index(out.len());
                out[k] ^= mask;
            }
            out
        }
    }
}

pub fn mutated(text: &[u8], ms: &[Mutation]) -> Vec<u8> {
    ms.iter().fold(text.to_vec(), |t, m| apply(&t, m))
}
