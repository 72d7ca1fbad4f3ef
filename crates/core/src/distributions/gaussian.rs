use super::LN_SQRT_2PI;
use crate::rng::{Rng, standard_normal};

/// A diagonal Gaussian `N(mean, diag(std^2))` over one action vector.
#[derive(Debug, Clone, PartialEq)]
pub struct DiagGaussian<'a> {
    pub mean: &'a [f64],
    pub std: &'a [f64],
}

impl<'a> DiagGaussian<'a> {
    pub fn new(mean: &'a [f64], std: &'a [f64]) -> Self {
        assert_eq!(
            mean.len(),
            std.len(),
            "DiagGaussian: mean and std lengths differ"
        );
        Self { mean, std }
    }

    /// `sum_i -((a_i - mu_i) / sigma_i)^2 / 2 - ln sigma_i - ln sqrt(2 pi)`.
    pub fn log_prob(&self, a: &[f64]) -> f64 {
        a.iter()
            .zip(self.mean)
            .zip(self.std)
            .map(|((a, m), s)| {
                let z = (a - m) / s;
                -0.5 * z * z - s.ln() - LN_SQRT_2PI
            })
            .sum()
    }

    /// `sum_i 1/2 + ln sqrt(2 pi) + ln sigma_i`.
    pub fn entropy(&self) -> f64 {
        self.std.iter().map(|s| 0.5 + LN_SQRT_2PI + s.ln()).sum()
    }

    pub fn sample(&self, rng: &mut Rng) -> Vec<f64> {
        self.mean
            .iter()
            .zip(self.std)
            .map(|(m, s)| m + s * standard_normal(rng))
            .collect()
    }

    /// The mode (for deterministic evaluation).
    pub fn mode(&self) -> Vec<f64> {
        self.mean.to_vec()
    }
}

/// A batch of diagonal Gaussians on tensors: `mean [B, A]`, `std [B, A]` (or `[1, A]`,
/// broadcast: the state-independent std of the paper's policies).
#[cfg(feature = "tensor")]
#[derive(Debug, Clone)]
pub struct DiagGaussianTensor {
    pub mean: burn::Tensor<2>,
    pub std: burn::Tensor<2>,
}

#[cfg(feature = "tensor")]
impl DiagGaussianTensor {
    pub fn new(mean: burn::Tensor<2>, std: burn::Tensor<2>) -> Self {
        Self { mean, std }
    }

    /// Log-density of `actions [B, A]`, summed over action dimensions: `[B]`.
    pub fn log_prob(&self, actions: burn::Tensor<2>) -> burn::Tensor<1> {
        let [b, a] = self.mean.dims();
        let std = self.std.clone().expand([b, a]);
        let z = (actions - self.mean.clone()) / std.clone();
        let lp = z.square().mul_scalar(-0.5) - std.log() - LN_SQRT_2PI;
        lp.sum_dim(1).reshape([b])
    }

    /// Entropy per row: `[B]`.
    pub fn entropy(&self) -> burn::Tensor<1> {
        let [b, a] = self.mean.dims();
        let h = self.std.clone().expand([b, a]).log() + (0.5 + LN_SQRT_2PI);
        h.sum_dim(1).reshape([b])
    }
}
