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
        // One recorded op on the autodiff flex device (`crate::fused`, the same bits).
        crate::fused::gaussian_log_prob(&self.mean, &self.std, &actions)
            .unwrap_or_else(|| log_prob_formula(self.mean.clone(), self.std.clone(), actions))
    }

    /// The mean of the std over the rows and the action dimensions (a `[1, A]` std counts
    /// as every row's).
    pub fn mean_std(&self) -> f64 {
        f64::from(crate::nn::to_vec(self.std.clone().mean())[0])
    }

    /// Entropy per row: `[B]`.
    pub fn entropy(&self) -> burn::Tensor<1> {
        let [b, _] = self.mean.dims();
        crate::fused::gaussian_entropy(&self.std, b)
            .unwrap_or_else(|| entropy_formula(self.std.clone(), b))
    }
}

/// [`DiagGaussianTensor::log_prob`] as separate tensor ops: `mean [B, A]`, `std [1, A]` or
/// `[B, A]`, `actions [B, A]`: `[B]`.
#[cfg(feature = "tensor")]
pub fn log_prob_formula(
    mean: burn::Tensor<2>,
    std: burn::Tensor<2>,
    actions: burn::Tensor<2>,
) -> burn::Tensor<1> {
    let [b, a] = mean.dims();
    let std = std.expand([b, a]);
    let z = (actions - mean) / std.clone();
    let lp = z.square().mul_scalar(-0.5) - std.log() - LN_SQRT_2PI;
    lp.sum_dim(1).reshape([b])
}

/// [`DiagGaussianTensor::entropy`] as separate tensor ops, for `std [1, A]` or `[rows, A]`.
#[cfg(feature = "tensor")]
pub fn entropy_formula(std: burn::Tensor<2>, rows: usize) -> burn::Tensor<1> {
    let [_, a] = std.dims();
    let h = std.expand([rows, a]).log() + (0.5 + LN_SQRT_2PI);
    h.sum_dim(1).reshape([rows])
}

/// The log-density of `actions [B, A]` under each of M diagonal Gaussians, from the means
/// `[B, M, A]` and stds `[M, A]` (the same for every row): `[B, M]`.
#[cfg(feature = "tensor")]
pub fn log_prob_per_group(
    mean: burn::Tensor<3>,
    std: burn::Tensor<2>,
    actions: burn::Tensor<2>,
) -> burn::Tensor<2> {
    // One recorded op on the autodiff flex device (`crate::fused`, the same bits).
    crate::fused::gaussian_log_prob_per_group(&mean, &std, &actions)
        .unwrap_or_else(|| log_prob_per_group_formula(mean, std, actions))
}

/// [`log_prob_per_group`] as separate tensor ops.
#[cfg(feature = "tensor")]
pub fn log_prob_per_group_formula(
    mean: burn::Tensor<3>,
    std: burn::Tensor<2>,
    actions: burn::Tensor<2>,
) -> burn::Tensor<2> {
    let [b, m, a] = mean.dims();
    let std = std.unsqueeze_dim::<3>(0).expand([b, m, a]);
    let z = (actions.unsqueeze_dim::<3>(1).expand([b, m, a]) - mean) / std.clone();
    (z.square().mul_scalar(-0.5) - std.log() - LN_SQRT_2PI)
        .sum_dim(2)
        .reshape([b, m])
}
