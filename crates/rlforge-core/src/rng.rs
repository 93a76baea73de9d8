//! rlforge's own random-number generator: PCG64 (XSL-RR 128/64), seeded explicitly.
//!
//! Every random draw of the agents, solvers and tools goes through [`Rng`], so a run is a
//! function of its seed. The env side (env resets and transitions, `Space::sample`) draws
//! from [`crate::numpy_random::Generator`] instead, because it must reproduce Gymnasium's
//! NumPy streams; agents need no such match and keep this stream. The generator is named after its algorithm (`rand_pcg::Pcg64`), and every derived
//! draw (uniform floats, bounded integers, normals) is computed here from raw `u64`s, so the
//! streams cannot change when an upstream crate changes a sampling algorithm.

use rand_core::{Rng as _, SeedableRng};
use serde::{Deserialize, Serialize};

/// A seeded PCG64 generator with the derived draws rlforge needs.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Rng {
    inner: rand_pcg::Pcg64,
}

/// 2^-53, the spacing of the f64 grid used by [`Rng::uniform`].
const F64_UNIT: f64 = 1.0 / (1u64 << 53) as f64;
/// 2^-24, the spacing of the f32 grid used by [`Rng::uniform_f32`].
const F32_UNIT: f32 = 1.0 / (1u32 << 24) as f32;

impl Rng {
    /// A generator whose whole stream is fixed by `seed`.
    pub fn seed_from_u64(seed: u64) -> Self {
        Self {
            inner: rand_pcg::Pcg64::seed_from_u64(seed),
        }
    }

    /// A child generator for stream `index`, independent of the parent's future draws.
    ///
    /// Used to give each of N vector-env copies or A3C workers its own stream from one seed:
    /// the child seed mixes the parent seed material with `index` through SplitMix64.
    pub fn child(seed: u64, index: u64) -> Self {
        Self::seed_from_u64(splitmix64(
            seed ^ splitmix64(index.wrapping_add(0x9E37_79B9_7F4A_7C15)),
        ))
    }

    /// Next raw 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.inner.next_u64()
    }

    /// Next raw 32 random bits.
    #[inline]
    pub fn next_u32(&mut self) -> u32 {
        (self.inner.next_u64() >> 32) as u32
    }

    /// Uniform f64 in [0, 1), on the 2^-53 grid.
    #[inline]
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * F64_UNIT
    }

    /// Uniform f32 in [0, 1), on the 2^-24 grid.
    #[inline]
    pub fn uniform_f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 * F32_UNIT
    }

    /// Uniform f64 in [low, high).
    #[inline]
    pub fn uniform_range(&mut self, low: f64, high: f64) -> f64 {
        low + (high - low) * self.uniform()
    }

    /// Uniform integer in [0, n) without modulo bias (Lemire's multiply-and-reject).
    ///
    /// # Panics
    /// Panics if `n == 0`; callers validate sizes when they build spaces and MDPs.
    #[inline]
    pub fn below(&mut self, n: u64) -> u64 {
        assert!(n > 0, "Rng::below(0)");
        let mut m = (self.next_u64() as u128) * (n as u128);
        let mut low = m as u64;
        if low < n {
            let threshold = n.wrapping_neg() % n;
            while low < threshold {
                m = (self.next_u64() as u128) * (n as u128);
                low = m as u64;
            }
        }
        (m >> 64) as u64
    }

    /// Uniform index in [0, n).
    #[inline]
    pub fn index(&mut self, n: usize) -> usize {
        self.below(n as u64) as usize
    }

    /// `true` with probability `p`.
    #[inline]
    pub fn bernoulli(&mut self, p: f64) -> bool {
        self.uniform() < p
    }

    /// Standard normal N(0, 1) by the Box–Muller transform (both uniforms consumed each call,
    /// no cached second value, so the stream position depends only on the number of calls).
    #[inline]
    pub fn normal(&mut self) -> f64 {
        // 1 - u is in (0, 1], so the log is finite.
        let u1 = 1.0 - self.uniform();
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// Index drawn from the probability vector `probs` (which should sum to 1) by inversion.
    ///
    /// Round-off is absorbed by the last index with positive mass.
    pub fn categorical(&mut self, probs: &[f64]) -> usize {
        let u = self.uniform();
        let mut acc = 0.0;
        let mut last = 0;
        for (i, &p) in probs.iter().enumerate() {
            if p > 0.0 {
                acc += p;
                last = i;
                if u < acc {
                    return i;
                }
            }
        }
        last
    }

    /// Fisher–Yates shuffle in place.
    pub fn shuffle<T>(&mut self, xs: &mut [T]) {
        for i in (1..xs.len()).rev() {
            let j = self.index(i + 1);
            xs.swap(i, j);
        }
    }
}

/// SplitMix64 finaliser: a bijective mixer used to derive seeds.
#[inline]
pub fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_stream() {
        let mut a = Rng::seed_from_u64(7);
        let mut b = Rng::seed_from_u64(7);
        for _ in 0..100 {
            assert_eq!(a.next_u64(), b.next_u64());
        }
        assert_ne!(
            Rng::seed_from_u64(7).next_u64(),
            Rng::seed_from_u64(8).next_u64()
        );
    }

    #[test]
    fn uniform_in_unit_interval_with_right_mean() {
        let mut r = Rng::seed_from_u64(1);
        let n = 200_000;
        let mut sum = 0.0;
        for _ in 0..n {
            let u = r.uniform();
            assert!((0.0..1.0).contains(&u));
            sum += u;
        }
        // mean 1/2, standard error sqrt(1/12/n) ~ 6.5e-4
        assert!((sum / n as f64 - 0.5).abs() < 4.0 * (1.0 / 12.0 / n as f64).sqrt());
    }

    #[test]
    fn below_is_unbiased_and_bounded() {
        let mut r = Rng::seed_from_u64(3);
        let mut counts = [0usize; 3];
        let n = 300_000;
        for _ in 0..n {
            counts[r.below(3) as usize] += 1;
        }
        for c in counts {
            // binomial sd = sqrt(n p (1-p)) ~ 258
            assert!(
                (c as f64 - n as f64 / 3.0).abs() < 4.0 * 258.0,
                "{counts:?}"
            );
        }
    }

    #[test]
    fn normal_moments() {
        let mut r = Rng::seed_from_u64(5);
        let n = 200_000;
        let (mut s1, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let x = r.normal();
            s1 += x;
            s2 += x * x;
        }
        let mean = s1 / n as f64;
        let var = s2 / n as f64 - mean * mean;
        assert!(mean.abs() < 0.01, "{mean}");
        assert!((var - 1.0).abs() < 0.015, "{var}");
    }

    #[test]
    fn categorical_respects_zero_mass_and_frequencies() {
        let mut r = Rng::seed_from_u64(9);
        let p = [0.0, 0.25, 0.0, 0.75];
        let mut counts = [0usize; 4];
        for _ in 0..100_000 {
            counts[r.categorical(&p)] += 1;
        }
        assert_eq!(counts[0], 0);
        assert_eq!(counts[2], 0);
        assert!((counts[1] as f64 / 1e5 - 0.25).abs() < 0.006);
    }

    #[test]
    fn state_round_trips_through_serde() {
        let mut r = Rng::seed_from_u64(11);
        r.next_u64();
        let json = serde_json::to_string(&r).unwrap();
        let mut back: Rng = serde_json::from_str(&json).unwrap();
        assert_eq!(r.next_u64(), back.next_u64());
    }

    #[test]
    fn children_differ() {
        let a = Rng::child(1, 0).next_u64();
        let b = Rng::child(1, 1).next_u64();
        let c = Rng::child(2, 0).next_u64();
        assert!(a != b && a != c && b != c);
    }
}
