//! rlforge-core's NumPy-compatible generator against values recorded from NumPy itself
//! (`scripts/record_numpy_random.py` writes tests/data/numpy_random.json).

use rlforge_core::numpy_random::{Generator, Pcg64, SeedSequence};
use serde_json::Value;

fn cases() -> Vec<Value> {
    let text = include_str!("data/numpy_random.json");
    let v: Value = serde_json::from_str(text).unwrap();
    v["cases"].as_array().unwrap().clone()
}

fn seed(c: &Value) -> u128 {
    c["seed"].as_str().unwrap().parse().unwrap()
}

fn u64s(c: &Value, key: &str) -> Vec<u64> {
    c[key]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_str().unwrap().parse().unwrap())
        .collect()
}

#[test]
fn seed_sequence_generate_state_equals_numpys() {
    let all = cases();
    assert!(all.len() >= 10);
    for c in &all {
        let want: Vec<u32> = c["generate_state_u32"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_u64().unwrap() as u32)
            .collect();
        assert_eq!(
            SeedSequence::new(seed(c)).generate_state(8),
            want,
            "seed {}",
            c["seed"]
        );
    }
}

#[test]
fn pcg64_raw_outputs_equal_numpys() {
    for c in &cases() {
        let mut g = Pcg64::new(seed(c));
        let got: Vec<u64> = (0..8).map(|_| g.next_u64()).collect();
        assert_eq!(got, u64s(c, "pcg64_raw"), "seed {}", c["seed"]);
    }
}

#[test]
fn generator_random_and_cartpoles_uniform_draw_equal_numpys_bits() {
    for c in &cases() {
        let mut g = Generator::new(seed(c));
        let got: Vec<u64> = (0..8).map(|_| g.random().to_bits()).collect();
        assert_eq!(got, u64s(c, "random_bits"), "seed {}", c["seed"]);
        let mut g = Generator::new(seed(c));
        let mut u = [0.0f64; 4];
        g.uniform_into(-0.05, 0.05, &mut u);
        let got: Vec<u64> = u.iter().map(|x| x.to_bits()).collect();
        assert_eq!(got, u64s(c, "uniform_cartpole_bits"), "seed {}", c["seed"]);
    }
}

#[test]
fn integers_on_both_paths_and_interleaved_with_random_equal_numpys() {
    for c in &cases() {
        let mut g = Generator::new(seed(c));
        let small: Vec<i64> = (0..9).map(|_| g.integers(0, 2).unwrap()).collect();
        let want: Vec<i64> = c["integers_0_2"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_i64().unwrap())
            .collect();
        assert_eq!(small, want, "seed {}", c["seed"]);
        let wide: Vec<i64> = (0..4)
            .map(|_| g.integers(-1_000_000_000_000, 1_000_000_000_000).unwrap())
            .collect();
        let want: Vec<i64> = c["integers_wide"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_str().unwrap().parse().unwrap())
            .collect();
        assert_eq!(wide, want, "seed {}", c["seed"]);
        let mut g = Generator::new(seed(c));
        for step in c["mixed"].as_array().unwrap() {
            let (kind, value) = (step[0].as_str().unwrap(), step[1].as_str().unwrap());
            match kind {
                "random" => assert_eq!(g.random().to_bits().to_string(), value),
                _ => assert_eq!(g.integers(3, 17).unwrap().to_string(), value),
            }
        }
    }
    assert_eq!(Generator::new(0).integers(5, 5), None);
    assert_eq!(Generator::new(0).integers(5, 6), Some(5));
}

fn fnv1a(values: &[f64]) -> u64 {
    let mut h: u64 = 0xCBF2_9CE4_8422_2325;
    for v in values {
        for b in v.to_bits().to_le_bytes() {
            h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01B3);
        }
    }
    h
}

#[test]
fn int8_integers_and_float32_randoms_equal_numpys() {
    for c in &cases() {
        let mut g = Generator::new(seed(c));
        let mut got: Vec<i64> = g
            .integers_i8(0, 2, 11)
            .unwrap()
            .into_iter()
            .map(i64::from)
            .collect();
        got.extend(g.integers_i8(0, 2, 3).unwrap().into_iter().map(i64::from));
        let want: Vec<i64> = c["integers_int8_0_2"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_i64().unwrap())
            .collect();
        assert_eq!(got, want, "seed {}", c["seed"]);
        assert_eq!(
            g.random().to_bits().to_string(),
            c["random_after_int8_bits"].as_str().unwrap(),
            "seed {}",
            c["seed"]
        );
        let mut g = Generator::new(seed(c));
        let got: Vec<u64> = (0..5)
            .map(|_| u64::from(g.random_f32().to_bits()))
            .collect();
        let want: Vec<u64> = c["random_f32_bits"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_u64().unwrap())
            .collect();
        assert_eq!(got, want, "seed {}", c["seed"]);
    }
    assert_eq!(Generator::new(0).integers_i8(1, 1, 3), None);
}

#[test]
fn normal_and_exponential_ziggurats_equal_numpys_bits() {
    for c in &cases() {
        let mut g = Generator::new(seed(c));
        let got: Vec<u64> = (0..8).map(|_| g.standard_normal().to_bits()).collect();
        assert_eq!(got, u64s(c, "standard_normal_bits"), "seed {}", c["seed"]);
        let mut g = Generator::new(seed(c));
        let got: Vec<u64> = (0..8).map(|_| g.standard_exponential().to_bits()).collect();
        assert_eq!(
            got,
            u64s(c, "standard_exponential_bits"),
            "seed {}",
            c["seed"]
        );
    }
    let text = include_str!("data/numpy_random.json");
    let v: Value = serde_json::from_str(text).unwrap();
    for z in v["ziggurat"].as_array().unwrap() {
        let mut g = Generator::new(seed(z));
        let n = z["draws"].as_u64().unwrap() as usize;
        let normal: Vec<f64> = (0..n).map(|_| g.standard_normal()).collect();
        let mut all = normal.clone();
        all.extend((0..n).map(|_| g.standard_exponential()));
        let max = normal.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        // Beyond the tail start r = 3.654: the base layer's tail branch was taken.
        assert!(max > 3.7, "{max}");
        assert_eq!(
            max.to_bits().to_string(),
            z["normal_max_bits"].as_str().unwrap()
        );
        assert_eq!(
            fnv1a(&all).to_string(),
            z["normal_then_exponential_fnv1a"].as_str().unwrap(),
            "seed {}",
            z["seed"]
        );
    }
}
