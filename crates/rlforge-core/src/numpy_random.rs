//! NumPy's random streams, bit for bit: [`SeedSequence`] (NumPy's entropy pool and hash
//! mixing), [`Pcg64`] seeded from it the way `numpy.random.PCG64(seed)` is, and the
//! [`Generator`] draws Gymnasium's envs and spaces make (`random`, `uniform`, `integers`,
//! `standard_normal`, `standard_exponential`). This is the
//! generator behind `gymnasium.utils.seeding.np_random(seed)`, so a stream drawn here equals
//! the one a Gymnasium env draws from the same seed (tested against values recorded from
//! NumPy by `scripts/record_numpy_random.py`).
//!
//! Every env's randomness (reset states, transitions) and [`Space::sample`](crate::Space::sample)
//! draw from this generator, seeded as Gymnasium seeds (`Generator::new(seed)` is
//! `np_random(seed)`). rlforge's agents keep their own streams on [`crate::Rng`] (PCG64 from
//! `rand_pcg`, with rlforge's derived draws): only the env side must match Gymnasium.
//!
//! The algorithms are NumPy's (`numpy/random/bit_generator.pyx`, `_pcg64.pyx`,
//! `src/pcg64/pcg64.h`, `src/distributions/distributions.c`), written from their
//! descriptions: SeedSequence's pool of four 32-bit words with its `hashmix`/`mix`
//! functions; PCG64 as a 128-bit LCG (NumPy's multiplier) with the XSL-RR output; the
//! ziggurats of Marsaglia & Tsang (2000) with NumPy's tables (`ziggurat.rs`, read from NumPy
//! by `scripts/record_numpy_ziggurat.py`).

// NumPy's SeedSequence constants (bit_generator.pyx).
const INIT_A: u32 = 0x43b0_d7e5;
const MULT_A: u32 = 0x931e_8875;
const INIT_B: u32 = 0x8b51_f9dd;
const MULT_B: u32 = 0x58f3_8ded;
const MIX_MULT_L: u32 = 0xca01_f9dd;
const MIX_MULT_R: u32 = 0x4973_f715;
const XSHIFT: u32 = 16;
/// The words in SeedSequence's entropy pool (NumPy's default `pool_size`).
pub const POOL_SIZE: usize = 4;

fn hashmix(value: u32, hash_const: &mut u32) -> u32 {
    let mut v = value ^ *hash_const;
    *hash_const = hash_const.wrapping_mul(MULT_A);
    v = v.wrapping_mul(*hash_const);
    v ^ (v >> XSHIFT)
}

fn mix(x: u32, y: u32) -> u32 {
    let r = MIX_MULT_L
        .wrapping_mul(x)
        .wrapping_sub(MIX_MULT_R.wrapping_mul(y));
    r ^ (r >> XSHIFT)
}

/// NumPy's `SeedSequence` for a non-negative integer seed (no spawn key): its entropy pool,
/// from which [`SeedSequence::generate_state`] draws seeding words.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SeedSequence {
    pool: [u32; POOL_SIZE],
}

impl SeedSequence {
    /// The sequence of the integer whose 32-bit words, least significant first, are
    /// `words` (NumPy's `_coerce_to_uint32_array`: `0` is `[0]`).
    pub fn from_words(words: &[u32]) -> Self {
        let entropy: &[u32] = if words.is_empty() { &[0] } else { words };
        let mut pool = [0u32; POOL_SIZE];
        let mut hash_const = INIT_A;
        for (i, slot) in pool.iter_mut().enumerate() {
            *slot = hashmix(entropy.get(i).copied().unwrap_or(0), &mut hash_const);
        }
        for src in 0..POOL_SIZE {
            for dst in 0..POOL_SIZE {
                if src != dst {
                    let h = hashmix(pool[src], &mut hash_const);
                    pool[dst] = mix(pool[dst], h);
                }
            }
        }
        for &word in entropy.iter().skip(POOL_SIZE) {
            for slot in pool.iter_mut() {
                let h = hashmix(word, &mut hash_const);
                *slot = mix(*slot, h);
            }
        }
        SeedSequence { pool }
    }

    /// `SeedSequence(seed)` for an integer below 2^128.
    pub fn new(seed: u128) -> Self {
        let mut words = Vec::with_capacity(4);
        let mut s = seed;
        loop {
            words.push(s as u32);
            s >>= 32;
            if s == 0 {
                break;
            }
        }
        Self::from_words(&words)
    }

    /// `generate_state(n, np.uint32)`: `n` seeding words.
    pub fn generate_state(&self, n: usize) -> Vec<u32> {
        let mut hash_const = INIT_B;
        (0..n)
            .map(|i| {
                let mut v = self.pool[i % POOL_SIZE] ^ hash_const;
                hash_const = hash_const.wrapping_mul(MULT_B);
                v = v.wrapping_mul(hash_const);
                v ^ (v >> XSHIFT)
            })
            .collect()
    }

    /// `generate_state(n, np.uint64)`: pairs of 32-bit words, the first the low half.
    pub fn generate_state_u64(&self, n: usize) -> Vec<u64> {
        self.generate_state(2 * n)
            .chunks(2)
            .map(|w| u64::from(w[0]) | (u64::from(w[1]) << 32))
            .collect()
    }
}

mod ziggurat;

/// The start of the normal ziggurat's tail (NumPy's `ziggurat_nor_r`,
/// 3.6541528853610087963519472518, Marsaglia & Tsang's `r` for 256 layers), as the nearest
/// f64 (the shortest literal that rounds to it).
const ZIGGURAT_NOR_R: f64 = 3.654_152_885_361_009;
/// `1 / ZIGGURAT_NOR_R` (NumPy's `ziggurat_nor_inv_r`, 0.27366123732975827203338247596).
const ZIGGURAT_NOR_INV_R: f64 = 0.273_661_237_329_758_3;
/// The start of the exponential ziggurat's tail (NumPy's `ziggurat_exp_r`,
/// 7.6971174701310497140446280481).
const ZIGGURAT_EXP_R: f64 = 7.697_117_470_131_05;

/// The seed of [`Generator::unseeded`].
pub const UNSEEDED: u128 = 0;

/// NumPy's PCG64 multiplier (`PCG_DEFAULT_MULTIPLIER_128`).
const PCG_MULT: u128 = 0x2360_ed05_1fc6_5da4_4385_df64_9fcc_f645;

/// NumPy's `PCG64` bit generator: a 128-bit LCG with the XSL-RR 64-bit output, and the
/// buffered upper half that its 32-bit draws keep (`has_uint32`/`uinteger`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Pcg64 {
    state: u128,
    inc: u128,
    /// The upper 32 bits of the last output a 32-bit draw split, if not used yet.
    half: Option<u32>,
}

impl Pcg64 {
    /// `numpy.random.PCG64(SeedSequence(seed))`.
    pub fn new(seed: u128) -> Self {
        Self::from_seed_sequence(&SeedSequence::new(seed))
    }

    /// Seeded from `seq` as `PCG64(seq)` is: four 64-bit words give the initial state and
    /// the stream (each from a high and a low word).
    pub fn from_seed_sequence(seq: &SeedSequence) -> Self {
        let v = seq.generate_state_u64(4);
        let initstate = (u128::from(v[0]) << 64) | u128::from(v[1]);
        let initseq = (u128::from(v[2]) << 64) | u128::from(v[3]);
        let mut rng = Pcg64 {
            state: 0,
            inc: (initseq << 1) | 1,
            half: None,
        };
        rng.step();
        rng.state = rng.state.wrapping_add(initstate);
        rng.step();
        rng
    }

    fn step(&mut self) {
        self.state = self.state.wrapping_mul(PCG_MULT).wrapping_add(self.inc);
    }

    /// The next raw 64-bit output (`random_raw()`).
    pub fn next_u64(&mut self) -> u64 {
        self.step();
        let hi = (self.state >> 64) as u64;
        let lo = self.state as u64;
        (hi ^ lo).rotate_right((hi >> 58) as u32)
    }

    /// The next 32-bit output (`next_uint32`): the low half of a fresh 64-bit output, the
    /// buffered high half on the following call.
    pub fn next_u32(&mut self) -> u32 {
        if let Some(h) = self.half.take() {
            return h;
        }
        let next = self.next_u64();
        self.half = Some((next >> 32) as u32);
        next as u32
    }
}

/// `numpy.random.Generator` over [`Pcg64`]: the draws Gymnasium's envs make.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Generator {
    bits: Pcg64,
}

impl Generator {
    /// `gymnasium.utils.seeding.np_random(seed)`'s generator.
    pub fn new(seed: u128) -> Self {
        Generator {
            bits: Pcg64::new(seed),
        }
    }

    /// The stream of an env or space that has never been seeded: `np_random(0)`.
    ///
    /// Gymnasium seeds such a generator from OS entropy (`np_random(None)`); rlforge has no
    /// entropy source, so `reset()` before any seeded reset equals `reset(seed=0)`, and a
    /// space sampled without `seed` draws as `space.seed(0)` would.
    pub fn unseeded() -> Self {
        Self::new(UNSEEDED)
    }

    /// The bit generator.
    pub fn bit_generator(&mut self) -> &mut Pcg64 {
        &mut self.bits
    }

    /// `random()`: a double in [0, 1) from the top 53 bits of one output.
    pub fn random(&mut self) -> f64 {
        (self.bits.next_u64() >> 11) as f64 * (1.0 / 9_007_199_254_740_992.0)
    }

    /// `random(dtype=np.float32)`: a float in [0, 1) from the top 24 bits of one 32-bit
    /// output (`next_float`).
    pub fn random_f32(&mut self) -> f32 {
        (self.bits.next_u32() >> 8) as f32 * (1.0 / 16_777_216.0)
    }

    /// `uniform(low, high)`: `low + (high - low) * random()`.
    pub fn uniform(&mut self, low: f64, high: f64) -> f64 {
        low + (high - low) * self.random()
    }

    /// `integers(low, high)` (int64, `high` exclusive): NumPy's bounded draw — Lemire's
    /// multiply-and-reject on 32-bit outputs when the range fits in 32 bits, on 64-bit
    /// outputs otherwise. `None` when `low >= high` (NumPy raises).
    pub fn integers(&mut self, low: i64, high: i64) -> Option<i64> {
        if low >= high {
            return None;
        }
        // The inclusive range `high - 1 - low`, as NumPy's `rng`.
        let rng = (high as i128 - 1 - low as i128) as u64;
        Some((low as i128 + i128::from(self.bounded(rng))) as i64)
    }

    /// `integers(n)` for `n >= 1` on the unsigned range (Gymnasium's `Discrete.sample`; `n`
    /// may exceed `i64::MAX`); `0` when `n == 0`.
    pub fn integers_below(&mut self, n: u64) -> u64 {
        self.bounded(n.saturating_sub(1))
    }

    /// A uniform integer in `[0, rng]` as NumPy's `random_bounded_uint64_fill` draws it.
    fn bounded(&mut self, rng: u64) -> u64 {
        if rng == 0 {
            0
        } else if rng <= u64::from(u32::MAX) {
            let rng = rng as u32;
            if rng == u32::MAX {
                u64::from(self.bits.next_u32())
            } else {
                let excl = u64::from(rng) + 1;
                let mut m = u64::from(self.bits.next_u32()) * excl;
                if (m as u32 as u64) < excl {
                    let threshold = (u32::MAX - rng) % (rng + 1);
                    while (m as u32) < threshold {
                        m = u64::from(self.bits.next_u32()) * excl;
                    }
                }
                m >> 32
            }
        } else if rng == u64::MAX {
            self.bits.next_u64()
        } else {
            let excl = u128::from(rng) + 1;
            let mut m = u128::from(self.bits.next_u64()) * excl;
            if (m as u64 as u128) < excl {
                let threshold = (u64::MAX - rng) % (rng + 1);
                while (m as u64) < threshold {
                    m = u128::from(self.bits.next_u64()) * excl;
                }
            }
            (m >> 64) as u64
        }
    }

    /// `integers(low, high, size=n, dtype=np.int8)` (MultiBinary's draw): NumPy's 8-bit
    /// Lemire on bytes of 32-bit outputs, four bytes to an output, least significant first,
    /// the byte buffer local to the call (`random_bounded_uint8_fill`). `None` when
    /// `low >= high`.
    pub fn integers_i8(&mut self, low: i8, high: i8, n: usize) -> Option<Vec<i8>> {
        if low >= high {
            return None;
        }
        let rng = (i16::from(high) - 1 - i16::from(low)) as u8;
        let mut buf = 0u32;
        let mut left = 0u32;
        let mut byte = |bits: &mut Pcg64| {
            if left == 0 {
                buf = bits.next_u32();
                left = 3;
            } else {
                buf >>= 8;
                left -= 1;
            }
            buf as u8
        };
        let out = (0..n)
            .map(|_| {
                let draw = if rng == 0 {
                    0
                } else if rng == u8::MAX {
                    byte(&mut self.bits)
                } else {
                    let excl = u16::from(rng) + 1;
                    let mut m = u16::from(byte(&mut self.bits)) * excl;
                    if (m & 0xff) < excl {
                        let threshold = (u8::MAX - rng) % (rng + 1);
                        while ((m & 0xff) as u8) < threshold {
                            m = u16::from(byte(&mut self.bits)) * excl;
                        }
                    }
                    (m >> 8) as u8
                };
                (i16::from(low) + i16::from(draw)) as i8
            })
            .collect();
        Some(out)
    }

    /// `standard_normal()` (and `normal(0, 1)`): NumPy's 256-layer ziggurat
    /// (`random_standard_normal`): one 64-bit output gives the layer (low 8 bits), the sign
    /// (next bit) and a 52-bit magnitude; outside a layer's core it rejects against the
    /// density, and in the base layer samples the tail beyond `r` (Marsaglia 1964).
    pub fn standard_normal(&mut self) -> f64 {
        use ziggurat::{FI_DOUBLE, KI_DOUBLE, WI_DOUBLE};
        loop {
            let r = self.bits.next_u64();
            let idx = (r & 0xff) as usize;
            let r = r >> 8;
            let rabs = (r >> 1) & 0x000f_ffff_ffff_ffff;
            // NumPy multiplies by +-1.0, which keeps the sign of a zero.
            let sign = if r & 1 == 1 { -1.0 } else { 1.0 };
            let x = rabs as f64 * WI_DOUBLE[idx] * sign;
            if rabs < KI_DOUBLE[idx] {
                return x;
            }
            if idx == 0 {
                loop {
                    // 1 - U avoids log(0) (NumPy GH 13361).
                    let xx = -ZIGGURAT_NOR_INV_R * (-self.random()).ln_1p();
                    let yy = -(-self.random()).ln_1p();
                    if yy + yy > xx * xx {
                        return if (rabs >> 8) & 1 == 1 {
                            -(ZIGGURAT_NOR_R + xx)
                        } else {
                            ZIGGURAT_NOR_R + xx
                        };
                    }
                }
            }
            if (FI_DOUBLE[idx - 1] - FI_DOUBLE[idx]) * self.random() + FI_DOUBLE[idx]
                < (-0.5 * x * x).exp()
            {
                return x;
            }
        }
    }

    /// `normal(loc, scale)`: `loc + scale * standard_normal()`.
    pub fn normal(&mut self, loc: f64, scale: f64) -> f64 {
        loc + scale * self.standard_normal()
    }

    /// `standard_exponential()` (and `exponential(1)`): NumPy's 256-layer ziggurat
    /// (`random_standard_exponential`): bits 3..11 of one output give the layer, the top 53
    /// bits the magnitude; the base layer's tail is `r + Exp(1)` by memorylessness.
    pub fn standard_exponential(&mut self) -> f64 {
        use ziggurat::{FE_DOUBLE, KE_DOUBLE, WE_DOUBLE};
        loop {
            let ri = self.bits.next_u64() >> 3;
            let idx = (ri & 0xff) as usize;
            let ri = ri >> 8;
            let x = ri as f64 * WE_DOUBLE[idx];
            if ri < KE_DOUBLE[idx] {
                return x;
            }
            if idx == 0 {
                return ZIGGURAT_EXP_R - (-self.random()).ln_1p();
            }
            if (FE_DOUBLE[idx - 1] - FE_DOUBLE[idx]) * self.random() + FE_DOUBLE[idx] < (-x).exp() {
                return x;
            }
            // NumPy recurses; the loop draws the same values.
        }
    }

    /// `uniform(low, high, size=out.len())`, in order.
    pub fn uniform_into(&mut self, low: f64, high: f64, out: &mut [f64]) {
        for x in out {
            *x = self.uniform(low, high);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_seed_is_split_into_32_bit_words_least_significant_first() {
        assert_eq!(SeedSequence::new(0), SeedSequence::from_words(&[0]));
        assert_eq!(SeedSequence::new(0), SeedSequence::from_words(&[]));
        assert_eq!(
            SeedSequence::new((5u128 << 64) | (3 << 32) | 7),
            SeedSequence::from_words(&[7, 3, 5])
        );
        assert_ne!(SeedSequence::new(1), SeedSequence::new(0));
    }

    #[test]
    fn random_is_in_the_unit_interval_and_uniform_in_its_range() {
        let mut g = Generator::new(9);
        for _ in 0..1000 {
            let r = g.random();
            assert!((0.0..1.0).contains(&r));
            let u = g.uniform(-0.05, 0.05);
            assert!((-0.05..0.05).contains(&u));
        }
    }
}
