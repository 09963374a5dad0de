//! Literals and comment text: every number is written so that the compiler reads back the very
//! bits the tree holds, and every piece of file data that lands in a comment is made harmless.

/// A Rust `f32` literal that reads back bit-exactly: `{:?}` is the shortest round-trip decimal
/// (`-0.0` keeps its sign), and the suffix pins the type.
pub(crate) fn rust_f32(x: f32) -> String {
    format!("{x:?}_f32")
}

/// The shortest round-trip decimal of an `f32`, for comments.
pub(crate) fn decimal(x: f32) -> String {
    format!("{x:?}")
}

/// A C99 hexadecimal `float` literal: exact by construction, so no decimal-to-binary rounding
/// in the C compiler can move a threshold.
pub(crate) fn c_f32(x: f32) -> String {
    let bits = x.to_bits();
    let sign = if bits >> 31 == 1 { "-" } else { "" };
    let exp = ((bits >> 23) & 0xff) as i32;
    let frac = bits & 0x7f_ffff;
    if exp == 0 && frac == 0 {
        return format!("{sign}0x0p+0f");
    }
    // 23 fraction bits, shifted to 24 so that they fill six hex digits.
    let digits = format!("{:06x}", frac << 1);
    let digits = digits.trim_end_matches('0');
    let dot = if digits.is_empty() {
        String::new()
    } else {
        format!(".{digits}")
    };
    if exp == 0 {
        // Subnormal: 0.f × 2^-126.
        format!("{sign}0x0{dot}p-126f")
    } else {
        let e = exp - 127;
        let e_sign = if e < 0 { "-" } else { "+" };
        format!("{sign}0x1{dot}p{e_sign}{}f", e.abs())
    }
}

/// An `i32` literal; `i32::MIN` by name, since its magnitude is not an `i32` (and C has the same
/// problem).
pub(crate) fn rust_i32(x: i32) -> String {
    if x == i32::MIN {
        "i32::MIN".to_owned()
    } else {
        x.to_string()
    }
}

/// The C spelling of an `int32_t` constant.
pub(crate) fn c_i32(x: i32) -> String {
    if x == i32::MIN {
        "INT32_MIN".to_owned()
    } else {
        x.to_string()
    }
}

/// File data (feature names, paths, training metadata) made safe for a `//` comment in Rust and
/// C: one line, no bidirectional-override or other control characters (rustc rejects those in
/// comments), and no backslash (a trailing one would splice the next C line into the comment).
pub(crate) fn comment_text(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        if (c.is_ascii_graphic() || c == ' ' || c.is_alphanumeric()) && c != '\\' {
            out.push(c);
        } else {
            out.push_str(&format!("<U+{:04X}>", c as u32));
        }
    }
    out
}

/// A Rust string literal for `s` (`{:?}` of a `str` escapes exactly what Rust needs).
pub(crate) fn rust_str(s: &str) -> String {
    format!("{s:?}")
}

/// A C string literal for `s`: printable ASCII as is, everything else as 3-digit octal escapes of
/// its UTF-8 bytes (octal, because a hex escape would swallow following hex digits).
pub(crate) fn c_str(s: &str) -> String {
    let mut out = String::from("\"");
    for b in s.bytes() {
        match b {
            b'"' => out.push_str("\\\""),
            b'\\' => out.push_str("\\\\"),
            // '?' too: "??" could start a trigraph in older C modes.
            b'?' => out.push_str("\\?"),
            0x20..=0x7e => out.push(b as char),
            _ => out.push_str(&format!("\\{b:03o}")),
        }
    }
    out.push('"');
    out
}

/// Constants clippy's `approx_constant` lint (deny by default) compares float literals with,
/// over all versions seen, plus a few newer ones, so that the check below stays a superset.
const KNOWN_CONSTANTS: &[f64] = &[
    core::f64::consts::E,
    core::f64::consts::FRAC_1_PI,
    core::f64::consts::FRAC_1_SQRT_2,
    core::f64::consts::FRAC_2_PI,
    core::f64::consts::FRAC_2_SQRT_PI,
    core::f64::consts::FRAC_PI_2,
    core::f64::consts::FRAC_PI_3,
    core::f64::consts::FRAC_PI_4,
    core::f64::consts::FRAC_PI_6,
    core::f64::consts::FRAC_PI_8,
    core::f64::consts::LN_10,
    core::f64::consts::LN_2,
    core::f64::consts::LOG10_E,
    core::f64::consts::LOG2_E,
    core::f64::consts::LOG2_10,
    core::f64::consts::LOG10_2,
    core::f64::consts::PI,
    core::f64::consts::SQRT_2,
    core::f64::consts::TAU,
    0.564_189_583_547_756_3, // 1/sqrt(pi)
    0.577_350_269_189_625_8, // 1/sqrt(3)
    1.732_050_807_568_877_2, // sqrt(3)
    1.618_033_988_749_895,   // golden ratio
    0.577_215_664_901_532_9, // Euler-Mascheroni
];

/// Whether clippy's `approx_constant` could flag the literal [`rust_f32`] writes for `x`. The
/// lint fires only for a literal with more than 3 characters that is a truncation or rounding of
/// a known constant to the literal's own number of decimals; this over-approximates that, so the
/// generated code gets an `allow` when (and almost only when) it needs one.
pub(crate) fn may_look_like_a_constant(x: f32) -> bool {
    let text = decimal(x.abs());
    if text.len() <= 3 || text.contains('e') {
        return false;
    }
    let decimals = text.split_once('.').map_or(0, |(_, frac)| frac.len());
    let Ok(value) = text.parse::<f64>() else { return false };
    let tolerance = 10f64.powi(-(decimals as i32));
    KNOWN_CONSTANTS.iter().any(|c| (value - c).abs() <= tolerance)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rust_literals_round_trip_bit_exactly() {
        let mut state = 0x9e37_79b9_7f4a_7c15_u64;
        for _ in 0..100_000 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let x = f32::from_bits(state as u32);
            if !x.is_finite() {
                continue;
            }
            let text = rust_f32(x);
            let back: f32 = text.trim_end_matches("_f32").parse().unwrap();
            assert_eq!(back.to_bits(), x.to_bits(), "{text}");
        }
        assert_eq!(rust_f32(-0.0), "-0.0_f32");
        assert_eq!(rust_f32(0.0), "0.0_f32");
        assert_eq!(rust_f32(1e-7), "1e-7_f32");
        assert_eq!(rust_i32(i32::MIN), "i32::MIN");
        assert_eq!(c_i32(i32::MIN), "INT32_MIN");
    }

    #[test]
    fn c_hex_floats_are_exact() {
        assert_eq!(c_f32(1.0), "0x1p+0f");
        assert_eq!(c_f32(-0.0), "-0x0p+0f");
        assert_eq!(c_f32(0.5), "0x1p-1f");
        assert_eq!(c_f32(-2.0), "-0x1p+1f");
        assert_eq!(c_f32(0.1), "0x1.99999ap-4f");
        assert_eq!(c_f32(f32::from_bits(1)), "0x0.000002p-126f");
        assert_eq!(c_f32(f32::MAX), "0x1.fffffep+127f");
    }

    #[test]
    fn comments_and_strings_are_escaped() {
        assert_eq!(comment_text("theta_dot"), "theta_dot");
        assert_eq!(comment_text("a\nb\\"), "a<U+000A>b<U+005C>");
        assert_eq!(comment_text("x\u{202e}"), "x<U+202E>");
        assert_eq!(comment_text("θ"), "θ");
        assert_eq!(rust_str("a\"b\n"), "\"a\\\"b\\n\"");
        assert_eq!(c_str("a\"?\u{e9}"), "\"a\\\"\\?\\303\\251\"");
    }

    #[test]
    fn pi_like_literals_are_detected() {
        // Parsed, not written: the literals themselves would trip the lint.
        let lit = |s: &str| s.parse::<f32>().unwrap();
        assert!(may_look_like_a_constant(lit("3.1415927")));
        assert!(may_look_like_a_constant(lit("-3.14")));
        assert!(may_look_like_a_constant(lit("0.7071")));
        assert!(!may_look_like_a_constant(0.7011813));
        assert!(!may_look_like_a_constant(3.0));
        assert!(!may_look_like_a_constant(-0.4312));
    }
}
