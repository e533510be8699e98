//! The reset random streams of the reference packages, ported for seed parity.
//!
//! * [`NumpyPcg64`]: `numpy.random.Generator(PCG64(SeedSequence(seed)))`, what mpe2 /
//!   PettingZoo build in `reset(seed)` (mpe.md §7). The generator core is `rand_pcg::Pcg64`
//!   (the same PCG-XSL-RR 128/64); numpy's `SeedSequence` seeding is ported here.
//! * [`Mt19937`]: the legacy global `np.random` (MT19937 with `init_genrand`), what the
//!   original core and the paper's guided-tag code drew resets from (mpe-legacy.md §7).

use rand::Rng;

/// numpy `SeedSequence` constants (numpy/random/bit_generator.pyx).
const INIT_A: u32 = 0x43b0_d7e5;
const MULT_A: u32 = 0x931e_8875;
const INIT_B: u32 = 0x8b51_f9dd;
const MULT_B: u32 = 0x58f3_8ded;
const MIX_MULT_L: u32 = 0xca01_f9dd;
const MIX_MULT_R: u32 = 0x4973_f715;
const XSHIFT: u32 = 16;
const POOL_SIZE: usize = 4;

/// The entropy pool of `SeedSequence(entropy)` for a non-negative integer entropy.
fn seed_sequence_pool(entropy: u64) -> [u32; POOL_SIZE] {
    // The integer is split into little-endian 32-bit words (0 gives one word, [0]).
    let mut words = vec![entropy as u32];
    if entropy >> 32 != 0 {
        words.push((entropy >> 32) as u32);
    }
    let mut hash_const = INIT_A;
    let mut hashmix = |value: u32| -> u32 {
        let mut v = value ^ hash_const;
        hash_const = hash_const.wrapping_mul(MULT_A);
        v = v.wrapping_mul(hash_const);
        v ^ (v >> XSHIFT)
    };
    let mix = |x: u32, y: u32| -> u32 {
        let r = MIX_MULT_L.wrapping_mul(x).wrapping_sub(MIX_MULT_R.wrapping_mul(y));
        r ^ (r >> XSHIFT)
    };
    let mut pool = [0u32; POOL_SIZE];
    for (i, slot) in pool.iter_mut().enumerate() {
        *slot = hashmix(words.get(i).copied().unwrap_or(0));
    }
    for src in 0..POOL_SIZE {
        for dst in 0..POOL_SIZE {
            if src != dst {
                let h = hashmix(pool[src]);
                pool[dst] = mix(pool[dst], h);
            }
        }
    }
    for &w in words.iter().skip(POOL_SIZE) {
        for slot in pool.iter_mut() {
            let h = hashmix(w);
            *slot = mix(*slot, h);
        }
    }
    pool
}

/// `SeedSequence(entropy).generate_state(n, np.uint64)`.
pub fn seed_sequence_u64(entropy: u64, n: usize) -> Vec<u64> {
    let pool = seed_sequence_pool(entropy);
    let mut hash_const = INIT_B;
    let words: Vec<u32> = (0..2 * n)
        .map(|i| {
            let mut v = pool[i % POOL_SIZE] ^ hash_const;
            hash_const = hash_const.wrapping_mul(MULT_B);
            v = v.wrapping_mul(hash_const);
            v ^ (v >> XSHIFT)
        })
        .collect();
    words.chunks(2).map(|c| u64::from(c[0]) | (u64::from(c[1]) << 32)).collect()
}

/// numpy's `Generator(PCG64(seed))` restricted to the draws MPE resets use.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct NumpyPcg64 {
    core: rand_pcg::Pcg64,
    /// The upper half of the last 64-bit output, kept for the next 32-bit draw (numpy's
    /// `has_uint32` / `uinteger` in the bit generator's state).
    spare_u32: Option<u32>,
}

impl NumpyPcg64 {
    /// Seed like `np.random.default_rng(seed)` / gymnasium's `seeding.np_random(seed)`.
    pub fn new(seed: u64) -> Self {
        let s = seed_sequence_u64(seed, 4);
        let state = (u128::from(s[0]) << 64) | u128::from(s[1]);
        let stream = (u128::from(s[2]) << 64) | u128::from(s[3]);
        Self { core: rand_pcg::Pcg64::new(state, stream), spare_u32: None }
    }

    /// The next raw 64-bit output.
    pub fn next_u64(&mut self) -> u64 {
        self.core.next_u64()
    }

    /// numpy's `next_uint32`: the spare upper half if there is one, else the lower half of a
    /// fresh 64-bit output (whose upper half is kept).
    pub fn next_u32(&mut self) -> u32 {
        match self.spare_u32.take() {
            Some(hi) => hi,
            None => {
                let v = self.next_u64();
                self.spare_u32 = Some((v >> 32) as u32);
                v as u32
            }
        }
    }

    /// A double in [0, 1): `(next_u64 >> 11) · 2⁻⁵³`.
    pub fn next_double(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / 9_007_199_254_740_992.0)
    }

    /// `uniform(lo, hi)` = lo + (hi − lo) · d.
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_double()
    }

    /// `integers(n)` for 1 ≤ n < 2³²: numpy's 32-bit Lemire draw on [`NumpyPcg64::next_u32`]
    /// (so two draws share one 64-bit output, and the spare half outlives the call).
    pub fn integers(&mut self, n: u32) -> u32 {
        if n <= 1 {
            return 0;
        }
        let threshold = n.wrapping_neg() % n; // (2³² − n) mod n
        loop {
            let m = u64::from(self.next_u32()) * u64::from(n);
            if (m as u32) >= threshold {
                return (m >> 32) as u32;
            }
        }
    }
}

/// The legacy `np.random` Mersenne Twister (MT19937).
#[derive(Clone, serde::Serialize, serde::Deserialize)]
#[serde(try_from = "Mt19937State", into = "Mt19937State")]
pub struct Mt19937 {
    mt: Box<[u32; 624]>,
    index: usize,
}

/// The serialised form of [`Mt19937`]: its 624 words and position, checked on the way in.
#[derive(serde::Serialize, serde::Deserialize)]
struct Mt19937State {
    mt: Vec<u32>,
    index: usize,
}

impl From<Mt19937> for Mt19937State {
    fn from(m: Mt19937) -> Self {
        Self { mt: m.mt.to_vec(), index: m.index }
    }
}

impl TryFrom<Mt19937State> for Mt19937 {
    type Error = String;
    fn try_from(s: Mt19937State) -> Result<Self, String> {
        let mt: Box<[u32; 624]> =
            s.mt.into_boxed_slice()
                .try_into()
                .map_err(|v: Box<[u32]>| format!("MT19937 state of {} words, expected 624", v.len()))?;
        if s.index > 624 {
            return Err(format!("MT19937 index {}, at most 624", s.index));
        }
        Ok(Self { mt, index: s.index })
    }
}

impl std::fmt::Debug for Mt19937 {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Mt19937 {{ index: {} }}", self.index)
    }
}

impl Mt19937 {
    /// `np.random.seed(seed)` (init_genrand; numpy accepts seeds below 2³²).
    pub fn new(seed: u32) -> Self {
        let mut mt = Box::new([0u32; 624]);
        mt[0] = seed;
        for i in 1..624 {
            mt[i] = 1_812_433_253u32.wrapping_mul(mt[i - 1] ^ (mt[i - 1] >> 30)).wrapping_add(i as u32);
        }
        Self { mt, index: 624 }
    }

    fn twist(&mut self) {
        for k in 0..624 {
            let y = (self.mt[k] & 0x8000_0000) | (self.mt[(k + 1) % 624] & 0x7fff_ffff);
            let mut v = self.mt[(k + 397) % 624] ^ (y >> 1);
            if y & 1 != 0 {
                v ^= 0x9908_b0df;
            }
            self.mt[k] = v;
        }
        self.index = 0;
    }

    /// The next tempered 32-bit output.
    pub fn next_u32(&mut self) -> u32 {
        if self.index >= 624 {
            self.twist();
        }
        let mut y = self.mt[self.index];
        self.index += 1;
        y ^= y >> 11;
        y ^= (y << 7) & 0x9d2c_5680;
        y ^= (y << 15) & 0xefc6_0000;
        y ^ (y >> 18)
    }

    /// `random_sample()`: 53-bit double from two outputs.
    pub fn next_double(&mut self) -> f64 {
        let a = u64::from(self.next_u32() >> 5);
        let b = u64::from(self.next_u32() >> 6);
        (a * 67_108_864 + b) as f64 / 9_007_199_254_740_992.0
    }

    /// `uniform(lo, hi)` = lo + (hi − lo) · d.
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_double()
    }

    /// `np.random.choice(n items)`: legacy masked rejection draw of an index in 0..n.
    pub fn choice_index(&mut self, n: u32) -> u32 {
        if n <= 1 {
            return 0;
        }
        let max = n - 1;
        let mut mask = max;
        for s in [1, 2, 4, 8, 16] {
            mask |= mask >> s;
        }
        loop {
            let v = self.next_u32() & mask;
            if v <= max {
                return v;
            }
        }
    }
}

/// The reset stream of an environment, by core.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub enum ResetRng {
    /// mpe2 / PettingZoo: numpy PCG64 from SeedSequence.
    Numpy(NumpyPcg64),
    /// The original core: global MT19937.
    Legacy(Mt19937),
}

impl ResetRng {
    pub(crate) fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        match self {
            ResetRng::Numpy(r) => r.uniform(lo, hi),
            ResetRng::Legacy(r) => r.uniform(lo, hi),
        }
    }

    pub(crate) fn choose(&mut self, n: usize) -> usize {
        let n = u32::try_from(n).unwrap_or(u32::MAX);
        match self {
            ResetRng::Numpy(r) => r.integers(n) as usize,
            ResetRng::Legacy(r) => r.choice_index(n) as usize,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mt19937_matches_reference_outputs() {
        // The reference implementation's well-known first outputs for init_genrand(5489).
        let mut mt = Mt19937::new(5489);
        assert_eq!(mt.next_u32(), 3_499_211_612);
        assert_eq!(mt.next_u32(), 581_869_302);
        // 10000th output for the default seed (C++11 std::mt19937 requirement).
        let mut mt = Mt19937::new(5489);
        let mut last = 0;
        for _ in 0..10_000 {
            last = mt.next_u32();
        }
        assert_eq!(last, 4_123_659_995);
    }

    #[test]
    fn integers_keep_the_spare_half_across_calls() {
        let mut a = NumpyPcg64::new(3);
        let mut b = a.clone();
        let v = b.next_u64();
        // n = 2^31 rejects nothing and gives x >> 1 for the 32-bit draw x
        assert_eq!(a.integers(1 << 31), (v as u32) >> 1);
        // the second call takes the upper half of the same output (numpy's has_uint32)
        assert_eq!(a.integers(1 << 31), ((v >> 32) as u32) >> 1);
        // and a double after that starts a fresh output
        assert_eq!(a.next_u64(), b.next_u64());
    }

    #[test]
    fn integers_stays_in_range_and_uses_both_halves() {
        let mut r = NumpyPcg64::new(3);
        for n in [2u32, 3, 5, 7, 1000] {
            for _ in 0..1000 {
                assert!(r.integers(n) < n);
            }
        }
        assert_eq!(r.integers(1), 0);
    }
}
