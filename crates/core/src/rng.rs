//! The seeded, serialisable random generator every crate of the workspace uses.

use rand::{RngExt, SeedableRng};

/// ChaCha8: fast, reproducible across platforms, and serialisable (checkpoints store it).
pub type Rng = rand_chacha::ChaCha8Rng;

/// A generator for `stream` of a run seeded with `seed` (separate streams for the policy,
/// the minibatch shuffling and each env keep them independent).
pub fn seeded(seed: u64, stream: u64) -> Rng {
    let mut rng = Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    rng
}

/// One standard-normal sample (Box-Muller; deterministic given the generator state).
pub fn standard_normal(rng: &mut Rng) -> f64 {
    // 1 - U is in (0, 1], so the log is finite.
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// A uniform sample in `[lo, hi)`.
pub fn uniform(rng: &mut Rng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.random::<f64>()
}

/// A uniformly random permutation of `0..n` (Fisher-Yates).
pub fn permutation(rng: &mut Rng, n: usize) -> Vec<usize> {
    let mut p: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        let j = rng.random_range(0..=i);
        p.swap(i, j);
    }
    p
}
