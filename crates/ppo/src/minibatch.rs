//! Seeded minibatch shuffling.

use sa_core::rng::{Rng, permutation};

/// Split a fresh random permutation of `0..n` into minibatches of `size` (the last one shorter
/// if `size` does not divide `n`, as DAC's sampler yields it).
pub fn minibatches(rng: &mut Rng, n: usize, size: usize) -> Vec<Vec<usize>> {
    assert!(size > 0, "minibatch size must be positive");
    permutation(rng, n)
        .chunks(size)
        .map(|c| c.to_vec())
        .collect()
}
