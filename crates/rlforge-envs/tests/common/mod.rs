//! Reading the Gymnasium reference traces in tests/data/gymnasium (written by
//! scripts/gen_gymnasium_traces.py): exact `float.hex()` numbers in compact JSON.
#![allow(dead_code)]

use std::path::PathBuf;

use serde_json::Value;

/// Directory of the committed trace files.
pub fn trace_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/gymnasium")
}

/// Loads and parses one trace file, e.g. `"cartpole"`.
pub fn load(stem: &str) -> Value {
    let path = trace_dir().join(format!("{stem}.json"));
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("cannot read trace {}: {e}", path.display()));
    let v: Value = serde_json::from_str(&text).expect("trace is valid JSON");
    let version = v["gymnasium_version"].as_str().expect("gymnasium_version");
    assert!(version.starts_with("1."), "trace from Gymnasium {version}");
    v
}

/// Parses Python's `float.hex()` output (`-0x1.8p+1`, `0x0p+0`, `inf`, `nan`) exactly.
pub fn parse_hex(s: &str) -> f64 {
    match s {
        "inf" => return f64::INFINITY,
        "-inf" => return f64::NEG_INFINITY,
        "nan" => return f64::NAN,
        _ => {}
    }
    let (neg, rest) = match s.strip_prefix('-') {
        Some(r) => (true, r),
        None => (false, s),
    };
    let rest = rest
        .strip_prefix("0x")
        .unwrap_or_else(|| panic!("bad hex float {s}"));
    let (mant, exp) = rest
        .split_once('p')
        .unwrap_or_else(|| panic!("bad hex float {s}"));
    let exp: i32 = exp
        .parse()
        .unwrap_or_else(|_| panic!("bad exponent in {s}"));
    let (int_part, frac) = mant.split_once('.').unwrap_or((mant, ""));
    assert!(frac.len() <= 13, "too many hex digits in {s}");
    let int_digit = u64::from_str_radix(int_part, 16).expect("integer hex digit");
    assert!(int_digit <= 1, "non-normalised hex float {s}");
    let frac_bits = if frac.is_empty() {
        0
    } else {
        u64::from_str_radix(frac, 16).expect("fraction hex digits") << (4 * (13 - frac.len()))
    };
    let m = (int_digit << 52) | frac_bits; // < 2^53: exact as f64
    // m * 2^-52 is exact (a value in [0, 2)); scaling by 2^exp is exact for Python's
    // normal and subnormal outputs (exp >= -1022).
    let scaled = (m as f64) * f64::from_bits(((1023 - 52) as u64) << 52);
    let v = scaled * pow2i(exp);
    if neg { -v } else { v }
}

fn pow2i(e: i32) -> f64 {
    assert!((-1022..=1023).contains(&e), "exponent {e} out of range");
    f64::from_bits(((e + 1023) as u64) << 52)
}

/// A JSON array of hex floats.
pub fn hex_vec(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array of hex floats")
        .iter()
        .map(|x| parse_hex(x.as_str().expect("hex string")))
        .collect()
}

/// A JSON array of arrays of hex floats.
pub fn hex_rows(v: &Value) -> Vec<Vec<f64>> {
    v.as_array()
        .expect("array of rows")
        .iter()
        .map(hex_vec)
        .collect()
}

/// A JSON array of 0/1 flags.
pub fn flags(v: &Value) -> Vec<bool> {
    v.as_array()
        .expect("array of flags")
        .iter()
        .map(|x| x.as_u64().expect("0/1 flag") == 1)
        .collect()
}

/// Discrete actions.
pub fn int_actions(v: &Value) -> Vec<i64> {
    v.as_array()
        .expect("array of actions")
        .iter()
        .map(|x| x.as_i64().expect("integer action"))
        .collect()
}

/// Continuous (float32) actions.
pub fn f32_actions(v: &Value) -> Vec<f32> {
    hex_vec(v)
        .into_iter()
        .map(|x| {
            let f = x as f32;
            assert_eq!(f as f64, x, "action is not a float32 value");
            f
        })
        .collect()
}

/// Tolerance check `|a - b| <= tol * max(1, |b|)`, NaN-aware.
pub fn close(a: f64, b: f64, tol: f64) -> bool {
    (a.is_nan() && b.is_nan()) || a == b || (a - b).abs() <= tol * b.abs().max(1.0)
}

/// Bit-level equality (distinguishes -0.0 and 0.0).
pub fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

#[test]
fn hex_parser_round_trips_python_forms() {
    assert_eq!(parse_hex("0x1p+0"), 1.0);
    assert_eq!(parse_hex("-0x1.8p+1"), -3.0);
    assert_eq!(parse_hex("0x0p+0"), 0.0);
    assert!(parse_hex("-0x0p+0").is_sign_negative());
    assert_eq!(parse_hex("0x1.999999999999ap-4"), 0.1);
    assert_eq!(parse_hex("0x1.fffffffffffffp+1023"), f64::MAX);
    assert_eq!(parse_hex("0x0.0000000000001p-1022"), f64::from_bits(1));
    assert_eq!(parse_hex("0x1p-1022"), f64::MIN_POSITIVE);
}
