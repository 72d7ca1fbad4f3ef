//! numpy's legacy `numpy.random.RandomState`, bit for bit.
//!
//! dm_control draws its initial states and noise from `np.random.RandomState(seed)`. This is
//! that generator: the 32-bit Mersenne Twister MT19937 seeded as `RandomState(int)` seeds it
//! (numpy's `_legacy_seeding` calls `mt19937_seed`, the reference `init_genrand`, not
//! `init_by_array` and not `SeedSequence`), and the legacy distributions on top of it:
//!
//! - [`RandomState::random_sample`]: 53 bits from two outputs, `((a >> 5) * 2^26 + (b >> 6)) / 2^53`;
//! - [`RandomState::uniform`]: `low + (high - low) * random_sample()`;
//! - [`RandomState::standard_normal`] (= `randn`), [`RandomState::normal`]: the legacy polar
//!   Box-Muller `legacy_gauss`, which draws a pair and keeps the second value for the next call
//!   (the `has_gauss`/`gauss` part of numpy's state);
//! - [`RandomState::randint`]: the `int64` path of `RandomState.randint` (masked rejection
//!   sampling: 32-bit draws when `high - 1 - low` fits in 32 bits, else 64-bit draws).
//!
//! The `*_vec` forms draw `n` values in the order numpy fills an array of `size=n` (element by
//! element), so `uniform_vec(a, b, n)` equals `RandomState.uniform(a, b, size=n)`.
//! `tests/dmc_rng.rs` checks every value against the installed numpy (`cargo xtask setup-mujoco`).
//! `standard_normal` calls `f64::ln`, which on Linux is glibc's `log`, the one numpy calls.
//!
//! ```
//! use sa_envs::dmc::rng::RandomState;
//!
//! // numpy: np.random.RandomState(0).random_sample() == 0.5488135039273248
//! let mut rs = RandomState::new(0);
//! assert_eq!(rs.random_sample().to_bits(), 0.5488135039273248_f64.to_bits());
//! // A clone continues the same stream.
//! let mut copy = rs.clone();
//! assert_eq!(rs.standard_normal().to_bits(), copy.standard_normal().to_bits());
//! assert_eq!(rs.randint(0, 7).unwrap(), copy.randint(0, 7).unwrap());
//! assert!(rs.randint(3, 3).is_err());
//! ```

use serde::{Deserialize, Serialize};

/// MT19937's state length in 32-bit words.
pub const STATE_LEN: usize = 624;
const SHIFT: usize = 397;
const MATRIX_A: u32 = 0x9908_b0df;
const UPPER_MASK: u32 = 0x8000_0000;
const LOWER_MASK: u32 = 0x7fff_ffff;

/// What [`RandomState`] refuses.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RngError {
    /// `randint(low, high)` with `low >= high` (numpy: `ValueError: low >= high`).
    #[error("randint: low >= high ({low} >= {high})")]
    EmptyRange { low: i64, high: i64 },
    /// A [`LegacyState`] that is not an MT19937 state.
    #[error("not a legacy MT19937 state: {0}")]
    BadState(String),
}

/// The state as numpy's `RandomState.get_state()` returns it:
/// `('MT19937', key, pos, has_gauss, cached_gaussian)`. It is also the serialised form of
/// [`RandomState`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LegacyState {
    /// The 624 words of the Mersenne Twister.
    pub key: Vec<u32>,
    /// How many words of `key` are used (0..=624; 624 regenerates on the next draw).
    pub pos: usize,
    /// Whether a second Gaussian value is cached for the next `standard_normal`.
    pub has_gauss: bool,
    /// The cached value (0.0 when none, as numpy keeps it).
    pub gauss: f64,
}

/// numpy's legacy `RandomState` (MT19937 plus the cached Gaussian).
#[derive(Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "LegacyState", into = "LegacyState")]
pub struct RandomState {
    key: [u32; STATE_LEN],
    pos: usize,
    has_gauss: bool,
    gauss: f64,
}

impl std::fmt::Debug for RandomState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RandomState")
            .field("key[..4]", &&self.key[..4])
            .field("pos", &self.pos)
            .field("has_gauss", &self.has_gauss)
            .field("gauss", &self.gauss)
            .finish()
    }
}

impl RandomState {
    /// `np.random.RandomState(seed)` for an integer seed (numpy accepts 0..=2^32-1, which is
    /// what `u32` holds): Knuth's multiplier 1812433253 fills the key from the seed, no Gaussian
    /// is cached, and the first draw regenerates the key.
    pub fn new(seed: u32) -> Self {
        let mut key = [0u32; STATE_LEN];
        let mut s = seed;
        for (i, k) in key.iter_mut().enumerate() {
            *k = s;
            s = 1_812_433_253u32
                .wrapping_mul(s ^ (s >> 30))
                .wrapping_add(i as u32 + 1);
        }
        RandomState {
            key,
            pos: STATE_LEN,
            has_gauss: false,
            gauss: 0.0,
        }
    }

    /// numpy's `get_state()` (legacy tuple form, without the `'MT19937'` tag).
    pub fn state(&self) -> LegacyState {
        LegacyState {
            key: self.key.to_vec(),
            pos: self.pos,
            has_gauss: self.has_gauss,
            gauss: self.gauss,
        }
    }

    /// numpy's `set_state(('MT19937', key, pos, has_gauss, gauss))`: resume from a state numpy
    /// (or [`RandomState::state`]) gave.
    pub fn from_state(state: LegacyState) -> Result<Self, RngError> {
        let key: [u32; STATE_LEN] = state.key.as_slice().try_into().map_err(|_| {
            RngError::BadState(format!(
                "the key has {} words, MT19937 has {STATE_LEN}",
                state.key.len()
            ))
        })?;
        if state.pos > STATE_LEN {
            return Err(RngError::BadState(format!(
                "pos {} is past the key's {STATE_LEN} words",
                state.pos
            )));
        }
        Ok(RandomState {
            key,
            pos: state.pos,
            has_gauss: state.has_gauss,
            gauss: if state.has_gauss { state.gauss } else { 0.0 },
        })
    }

    /// Regenerate all 624 words (the twist).
    fn twist(&mut self) {
        let k = &mut self.key;
        for i in 0..STATE_LEN {
            let y = (k[i] & UPPER_MASK) | (k[(i + 1) % STATE_LEN] & LOWER_MASK);
            let mag = if y & 1 == 1 { MATRIX_A } else { 0 };
            k[i] = k[(i + SHIFT) % STATE_LEN] ^ (y >> 1) ^ mag;
        }
        self.pos = 0;
    }

    /// The next raw 32-bit output (tempered), numpy's `next_uint32`.
    pub fn next_u32(&mut self) -> u32 {
        if self.pos >= STATE_LEN {
            self.twist();
        }
        let mut y = self.key[self.pos];
        self.pos += 1;
        y ^= y >> 11;
        y ^= (y << 7) & 0x9d2c_5680;
        y ^= (y << 15) & 0xefc6_0000;
        y ^ (y >> 18)
    }

    /// numpy's `next_uint64` for MT19937: the first 32-bit output is the high half.
    pub fn next_u64(&mut self) -> u64 {
        let hi = u64::from(self.next_u32());
        (hi << 32) | u64::from(self.next_u32())
    }

    /// `random_sample()` (also `random()`, `rand()`): a double in [0, 1) with 53 random bits.
    pub fn random_sample(&mut self) -> f64 {
        let a = f64::from(self.next_u32() >> 5);
        let b = f64::from(self.next_u32() >> 6);
        (a * 67_108_864.0 + b) / 9_007_199_254_740_992.0
    }

    /// `uniform(low, high)`: `low + (high - low) * random_sample()`, numpy's expression (no
    /// check that `high > low`; numpy only refuses a non-finite `high - low`).
    pub fn uniform(&mut self, low: f64, high: f64) -> f64 {
        let range = high - low;
        low + range * self.random_sample()
    }

    /// `standard_normal()`: the legacy polar Box-Muller (`legacy_gauss`). A call with no cached
    /// value draws pairs in [-1, 1)^2 until one falls strictly inside the unit circle (and not
    /// at its centre), returns `f * x2` and caches `f * x1` for the next call.
    pub fn standard_normal(&mut self) -> f64 {
        if self.has_gauss {
            self.has_gauss = false;
            return std::mem::replace(&mut self.gauss, 0.0);
        }
        loop {
            let x1 = 2.0 * self.random_sample() - 1.0;
            let x2 = 2.0 * self.random_sample() - 1.0;
            let r2 = x1 * x1 + x2 * x2;
            if r2 < 1.0 && r2 != 0.0 {
                let f = (-2.0 * r2.ln() / r2).sqrt();
                self.gauss = f * x1;
                self.has_gauss = true;
                return f * x2;
            }
        }
    }

    /// `randn()`: the same draw as [`RandomState::standard_normal`].
    pub fn randn(&mut self) -> f64 {
        self.standard_normal()
    }

    /// `normal(loc, scale)`: `loc + scale * standard_normal()` (numpy's `legacy_normal`).
    pub fn normal(&mut self, loc: f64, scale: f64) -> f64 {
        loc + scale * self.standard_normal()
    }

    /// `randint(low, high)` with numpy's default `dtype=int` (`int64` on Linux): an integer in
    /// `[low, high)` by masked rejection sampling, as `RandomState` always does (never
    /// Lemire's method). A one-value range returns `low` and draws nothing.
    pub fn randint(&mut self, low: i64, high: i64) -> Result<i64, RngError> {
        if low >= high {
            return Err(RngError::EmptyRange { low, high });
        }
        // The closed range [low, low + rng]; high - 1 - low always fits in u64.
        let rng = (i128::from(high) - 1 - i128::from(low)) as u64;
        Ok((low as u64).wrapping_add(self.bounded_masked(rng)) as i64)
    }

    /// A value in [0, rng] (numpy's `random_bounded_uint64_fill`, masked).
    fn bounded_masked(&mut self, rng: u64) -> u64 {
        if rng == 0 {
            return 0;
        }
        let mut mask = rng;
        for shift in [1, 2, 4, 8, 16, 32] {
            mask |= mask >> shift;
        }
        if rng <= u64::from(u32::MAX) {
            // 32-bit draws; for rng == 2^32 - 1 the mask keeps every bit and nothing is rejected.
            let (rng, mask) = (rng as u32, mask as u32);
            loop {
                let v = self.next_u32() & mask;
                if v <= rng {
                    return u64::from(v);
                }
            }
        }
        loop {
            let v = self.next_u64() & mask;
            if v <= rng {
                return v;
            }
        }
    }

    /// `random_sample(size=n)`.
    pub fn random_sample_vec(&mut self, n: usize) -> Vec<f64> {
        (0..n).map(|_| self.random_sample()).collect()
    }

    /// `uniform(low, high, size=n)`.
    pub fn uniform_vec(&mut self, low: f64, high: f64, n: usize) -> Vec<f64> {
        (0..n).map(|_| self.uniform(low, high)).collect()
    }

    /// `standard_normal(size=n)` (= `randn(n)`); the cached value carries over between calls as
    /// in numpy.
    pub fn standard_normal_vec(&mut self, n: usize) -> Vec<f64> {
        (0..n).map(|_| self.standard_normal()).collect()
    }

    /// `normal(loc, scale, size=n)`.
    pub fn normal_vec(&mut self, loc: f64, scale: f64, n: usize) -> Vec<f64> {
        (0..n).map(|_| self.normal(loc, scale)).collect()
    }

    /// `randint(low, high, size=n)`: numpy's array fill draws the same values as `n` calls.
    pub fn randint_vec(&mut self, low: i64, high: i64, n: usize) -> Result<Vec<i64>, RngError> {
        (0..n).map(|_| self.randint(low, high)).collect()
    }
}

impl TryFrom<LegacyState> for RandomState {
    type Error = RngError;
    fn try_from(state: LegacyState) -> Result<Self, RngError> {
        RandomState::from_state(state)
    }
}

impl From<RandomState> for LegacyState {
    fn from(rs: RandomState) -> Self {
        rs.state()
    }
}
