//! Inputs: arbitrary bytes, and structure-aware mutations of valid inputs (byte flips, inserts,
//! deletes, truncation, splices; for JSON also hostile numbers, strings and tokens, and deep
//! nesting; for binary formats huge varints and special floats).

use rand_core::Rng;
use rand_xoshiro::Xoshiro256PlusPlus;

/// The random source of one input.
pub type FuzzRng = Xoshiro256PlusPlus;

/// What a reader reads, so that the mutations speak its language.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// JSON text.
    Json,
    /// A binary encoding (postcard, frames).
    Binary,
}

/// Numbers a JSON reader must refuse or read exactly: NaN and infinity spellings, beyond `f32`
/// and `f64`, beyond `u64`/`i64`/`u32`, subnormals, leading zeros, hex.
const NUMBERS: &[&str] = &[
    "NaN",
    "nan",
    "-NaN",
    "Infinity",
    "-Infinity",
    "inf",
    "1e309",
    "-1e309",
    "1e-400",
    "3.4028236e38",
    "-3.4028236e38",
    "3.4028235e38",
    "340282356779733661637539395458142568448",
    "18446744073709551616",
    "18446744073709551615",
    "-9223372036854775809",
    "9223372036854775807",
    "4294967296",
    "4294967295",
    "1000001",
    "512",
    "513",
    "-1",
    "-0",
    "0.0",
    "0",
    "1",
    "2",
    "1.5",
    "1e5",
    "0e0",
    "00",
    "01",
    "1.",
    ".5",
    "+1",
    "0x10",
    "1e999999999",
    "1.401298464324817e-45",
    "2.5e-45",
    "-2147483649",
    "99999999999999999999999999999999999999999999999999999999999999999999999999999999",
];

/// Strings a JSON reader must carry or refuse cleanly: escapes, lone surrogates, controls,
/// code-like text, path-like ids, long ones, and the names the formats use.
const STRINGS: &[&str] = &[
    "",
    "\\u0000",
    "\\ud800",
    "\\udfff\\ud800",
    "\\\\",
    "\\\"",
    "\\n",
    "\\t\\r",
    "}",
    "\\\"}; fn main() { panic!() } //",
    "*/ #include <stdio.h> /*",
    "é☃\u{1F600}",
    "gym:../../etc/passwd",
    "gym:",
    "Pendulum-v1",
    "CartPole-v1",
    "Acrobot-v1",
    "MountainCar-v0",
    "dtpo-tree",
    "dtpo-c",
    "dtpo",
    "fixed",
    "f32",
    "continuous",
    "discrete",
    "split",
    "leaf",
];

/// Tokens spliced anywhere into JSON text.
const TOKENS: &[&str] = &[
    "null",
    "true",
    "false",
    "[]",
    "{}",
    "[",
    "]",
    "{",
    "}",
    ",",
    ":",
    "\"",
    "\"\"",
    "\\",
    "0",
    "-1",
    "1e309",
    "NaN",
    "{\"a\":1}",
    "[[[[[[[[[[[[[[[[",
    "]]]]]]]]]]]]]]]]",
    "\"feature\":",
    "\"threshold\":",
    "\"left\":",
    "\"right\":",
    "\"leaf\":",
    "\"mean\":",
    "\"std\":",
    "\"probs\":",
    "\"action\":",
    "\"values\":",
    "\"low\":",
    "\"high\":",
    "\"nodes\":",
    "\"features\":",
    "\"obs_encoding\":",
    "\"training\":",
    "\"samples\":",
    "\"id\":",
    "\"seed\":",
    "\"actions\":",
    "\"discrete\":",
    "\"max_episode_steps\":",
    "\"obs_low\":",
    "\"obs_high\":",
    "\"kind\":",
    "\"frac_bits\":",
    "\"env_id\":",
    "\"env_name\":",
    "\"num_envs\":",
    "\u{feff}",
    "\t\r\n ",
];

/// Little-endian and varint spellings of the integers and floats that break binary readers.
fn interesting_bytes(rng: &mut FuzzRng) -> Vec<u8> {
    match rng.next_u32() % 12 {
        0 => vec![0xff, 0xff, 0xff, 0xff, 0x0f], // u32::MAX as a varint
        1 => {
            let mut v = vec![0xff; 9];
            v.push(0x01); // u64::MAX as a varint
            v
        }
        2 => vec![0x80; 12],         // a varint that never ends
        3 => vec![0xc0, 0x84, 0x3d], // 1_000_000 as a varint
        4 => vec![0x81, 0x84, 0x3d], // 1_000_001
        5 => f32::NAN.to_le_bytes().to_vec(),
        6 => f32::INFINITY.to_le_bytes().to_vec(),
        7 => f64::NAN.to_le_bytes().to_vec(),
        8 => f64::NEG_INFINITY.to_le_bytes().to_vec(),
        9 => u32::MAX.to_le_bytes().to_vec(),
        10 => vec![0x80, 0x04], // 512
        _ => vec![0x7f],
    }
}

const BYTES: &[u8] = b"\x00\x01\x02\x7f\x80\xfe\xff\"\\{}[],:0-e.";

fn below(rng: &mut FuzzRng, n: usize) -> usize {
    if n == 0 {
        0
    } else {
        (rng.next_u64() % n as u64) as usize
    }
}

fn pick<'a, T>(rng: &mut FuzzRng, xs: &'a [T]) -> &'a T {
    &xs[below(rng, xs.len())]
}

/// A position in `len` bytes: uniform, or (half the time) within the first 512 bytes, where the
/// headers and sizes are.
fn position(rng: &mut FuzzRng, len: usize) -> usize {
    if rng.next_u32() & 1 == 0 {
        below(rng, len + 1)
    } else {
        below(rng, len.min(512) + 1)
    }
}

/// The spans of number tokens and string contents in JSON text (a rough scan, which is all a
/// mutation needs).
fn json_spans(text: &[u8], numbers: bool) -> Vec<(usize, usize)> {
    let mut spans = Vec::new();
    let mut i = 0;
    while i < text.len() {
        let c = text[i];
        if c == b'"' {
            let start = i + 1;
            i += 1;
            while i < text.len() && text[i] != b'"' {
                i += if text[i] == b'\\' { 2 } else { 1 };
            }
            if !numbers {
                spans.push((start, i.min(text.len())));
            }
            i += 1;
        } else if c == b'-' || c.is_ascii_digit() {
            let start = i;
            while i < text.len() && matches!(text[i], b'0'..=b'9' | b'-' | b'+' | b'.' | b'e' | b'E') {
                i += 1;
            }
            if numbers {
                spans.push((start, i));
            }
        } else {
            i += 1;
        }
    }
    spans
}

fn replace_span(rng: &mut FuzzRng, out: &mut Vec<u8>, numbers: bool, with: &[u8]) {
    let spans = json_spans(out, numbers);
    if spans.is_empty() {
        return;
    }
    let (a, b) = *pick(rng, &spans);
    out.splice(a..b, with.iter().copied());
}

/// One mutation of `out` in place; `seeds` are the other valid inputs, for splicing.
pub fn mutate(rng: &mut FuzzRng, kind: Kind, seeds: &[Vec<u8>], out: &mut Vec<u8>) {
    let json = kind == Kind::Json;
    let ops = if json { 16 } else { 10 };
    let len = out.len();
    match rng.next_u32() % ops {
        0 if len > 0 => {
            let i = position(rng, len - 1);
            out[i] ^= 1 << (rng.next_u32() % 8);
        }
        1 if len > 0 => {
            let i = position(rng, len - 1);
            out[i] = rng.next_u32() as u8;
        }
        2 if len > 0 => {
            let i = position(rng, len - 1);
            out[i] = *pick(rng, BYTES);
        }
        3 => {
            let i = position(rng, len);
            let n = 1 + below(rng, 16);
            let junk: Vec<u8> = (0..n).map(|_| rng.next_u32() as u8).collect();
            out.splice(i..i, junk);
        }
        4 if len > 0 => {
            let i = position(rng, len - 1);
            let n = (1 + below(rng, 32)).min(len - i);
            out.drain(i..i + n);
        }
        5 => {
            let i = below(rng, len + 1);
            out.truncate(i);
        }
        6 if len > 0 => {
            // a chunk copied elsewhere, now and then many times (long lists, many small objects)
            let a = below(rng, len);
            let n = (1 + below(rng, 64)).min(len - a);
            let times = if rng.next_u32().is_multiple_of(8) {
                1 + below(rng, 2000)
            } else {
                1
            };
            let chunk = out[a..a + n].repeat(times);
            let i = position(rng, len);
            out.splice(i..i, chunk);
        }
        7 => {
            let other = pick(rng, seeds);
            if !other.is_empty() {
                let a = below(rng, other.len());
                let n = (1 + below(rng, 128)).min(other.len() - a);
                let i = position(rng, len);
                let cut = below(rng, (len - i).min(n) + 1);
                out.splice(i..i + cut, other[a..a + n].iter().copied());
            }
        }
        8 => {
            let bytes = interesting_bytes(rng);
            let i = position(rng, len);
            if rng.next_u32() & 1 == 0 {
                out.splice(i..i, bytes);
            } else {
                let end = (i + bytes.len()).min(len);
                out.splice(i..end, bytes);
            }
        }
        9 => {
            // the delimiter of frames and the terminator of strings
            let i = position(rng, len);
            out.insert(i, 0);
        }
        10 => {
            let n = *pick(rng, NUMBERS);
            replace_span(rng, out, true, n.as_bytes());
        }
        11 => {
            let s = if rng.next_u32().is_multiple_of(8) {
                "x".repeat(1 + below(rng, 5000))
            } else {
                (*pick(rng, STRINGS)).to_owned()
            };
            replace_span(rng, out, false, s.as_bytes());
        }
        12 | 13 => {
            let t = *pick(rng, TOKENS);
            let i = position(rng, len);
            out.splice(i..i, t.bytes());
        }
        14 => {
            // deep nesting around a random span
            let deep = if rng.next_u32().is_multiple_of(4) { 5000 } else { 200 };
            let depth = 1 + below(rng, deep);
            let (open, close) = if rng.next_u32() & 1 == 0 {
                (b'[', b']')
            } else {
                (b'{', b'}')
            };
            let a = below(rng, len + 1);
            let b = a + below(rng, len - a + 1);
            let closing = vec![close; depth];
            out.splice(b..b, closing);
            let opening: Vec<u8> = if open == b'{' {
                b"{\"k\":".repeat(depth)
            } else {
                vec![open; depth]
            };
            out.splice(a..a, opening);
        }
        15 => {
            // a token span moved elsewhere
            if len > 1 {
                let a = below(rng, len);
                let n = (1 + below(rng, 24)).min(len - a);
                let chunk: Vec<u8> = out.drain(a..a + n).collect();
                let i = below(rng, out.len() + 1);
                out.splice(i..i, chunk);
            }
        }
        _ => {
            out.push(rng.next_u32() as u8);
        }
    }
}

/// An input: arbitrary bytes now and then, else a seed under 1 to 8 stacked mutations.
pub fn input(rng: &mut FuzzRng, kind: Kind, seeds: &[Vec<u8>], out: &mut Vec<u8>) -> usize {
    out.clear();
    let roll = rng.next_u32() % 100;
    if roll < 5 || seeds.is_empty() {
        let n = below(rng, 512);
        if kind == Kind::Json && rng.next_u32() & 1 == 0 {
            const ALPHABET: &[u8] = b"{}[]\":,0123456789eE.-+ truefalsnul\\\n";
            out.extend((0..n).map(|_| *pick(rng, ALPHABET)));
        } else {
            out.extend((0..n).map(|_| rng.next_u32() as u8));
        }
        return usize::MAX;
    }
    let which = below(rng, seeds.len());
    out.extend_from_slice(&seeds[which]);
    if roll < 8 {
        return which; // a valid input, unchanged: the accepting path is fuzzed too
    }
    let n = 1 + (rng.next_u32().trailing_zeros() as usize).min(7);
    for _ in 0..n {
        mutate(rng, kind, seeds, out);
    }
    which
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_core::SeedableRng;

    #[test]
    fn finds_numbers_and_strings() {
        let spans = json_spans(br#"{"a": -1.5e3, "b": ["x\"y", 7]}"#, true);
        assert_eq!(spans, vec![(6, 12), (28, 29)]);
        let strings = json_spans(br#"{"a": "x\"y"}"#, false);
        assert_eq!(strings, vec![(2, 3), (7, 11)]);
    }

    #[test]
    fn every_mutation_keeps_the_bounds() {
        let mut rng = FuzzRng::seed_from_u64(1);
        let seeds = vec![br#"{"a": [1, 2.5, "x"]}"#.to_vec(), vec![], vec![0u8; 3]];
        let mut out = Vec::new();
        for _ in 0..20_000 {
            input(&mut rng, Kind::Json, &seeds, &mut out);
            input(&mut rng, Kind::Binary, &seeds, &mut out);
        }
    }
}
