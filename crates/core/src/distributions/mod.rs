//! Probability distributions for policies.
//!
//! Two forms of each: on `f64` slices (sampling in rollouts, tests against closed forms), and,
//! with the `tensor` feature, on burn tensors (log-probabilities and entropies inside losses,
//! differentiable).

mod categorical;
mod gaussian;

pub use categorical::Categorical;
pub use gaussian::DiagGaussian;

#[cfg(feature = "tensor")]
pub use categorical::CategoricalTensor;
#[cfg(feature = "tensor")]
pub use gaussian::{
    DiagGaussianTensor, entropy_formula, log_prob_formula, log_prob_per_group,
    log_prob_per_group_formula,
};

/// `ln(1 + e^x)`, stable for large |x| (PyTorch's `softplus`, threshold 20).
pub fn softplus(x: f64) -> f64 {
    if x > 20.0 { x } else { x.exp().ln_1p() }
}

/// `ln(sqrt(2 pi))`.
pub const LN_SQRT_2PI: f64 = 0.918_938_533_204_672_8;
