//! Observation and action spaces (Gymnasium's `Box` and `Discrete`).

use serde::{Deserialize, Serialize};

/// A box `[low, high]^n` of real vectors (Gymnasium's `spaces.Box`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BoxSpace {
    pub low: Vec<f64>,
    pub high: Vec<f64>,
}

impl BoxSpace {
    /// A box with per-dimension bounds. Panics if the lengths differ or `low > high` anywhere:
    /// spaces are written by env authors, not users.
    pub fn new(low: Vec<f64>, high: Vec<f64>) -> Self {
        assert_eq!(
            low.len(),
            high.len(),
            "BoxSpace: low and high differ in length"
        );
        assert!(
            low.iter().zip(&high).all(|(l, h)| l <= h),
            "BoxSpace: low > high"
        );
        Self { low, high }
    }

    /// The same bound `[-b, b]` in every one of `n` dimensions (`b` may be infinite).
    pub fn symmetric(n: usize, b: f64) -> Self {
        Self::new(vec![-b; n], vec![b; n])
    }

    pub fn dim(&self) -> usize {
        self.low.len()
    }

    /// Clip `x` into the box, in place.
    pub fn clip(&self, x: &mut [f64]) {
        for ((v, l), h) in x.iter_mut().zip(&self.low).zip(&self.high) {
            *v = v.clamp(*l, *h);
        }
    }

    pub fn contains(&self, x: &[f64]) -> bool {
        x.len() == self.dim()
            && x.iter()
                .zip(&self.low)
                .zip(&self.high)
                .all(|((v, l), h)| *v >= *l && *v <= *h)
    }
}

/// An action space: continuous box or `n` discrete choices.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Space {
    Box(BoxSpace),
    /// `n` actions `0..n`. A discrete action is passed to [`crate::Env::step`] as a one-element
    /// slice holding the index as a float.
    Discrete(usize),
}

impl Space {
    /// The length of the action slice `step` expects (the box dimension, or 1 for discrete).
    pub fn action_len(&self) -> usize {
        match self {
            Space::Box(b) => b.dim(),
            Space::Discrete(_) => 1,
        }
    }

    /// The size of a policy's output: box dimension, or the number of discrete choices.
    pub fn policy_dim(&self) -> usize {
        match self {
            Space::Box(b) => b.dim(),
            Space::Discrete(n) => *n,
        }
    }

    pub fn is_discrete(&self) -> bool {
        matches!(self, Space::Discrete(_))
    }
}
