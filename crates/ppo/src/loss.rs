//! The PPO clipped surrogate objective (Schulman et al. 2017, Eq. 7) and the critic's loss.

use burn::Tensor;
use sa_core::fused::Sign;

/// The clipped surrogate loss and its diagnostics, all scalar tensors (`[1]`).
pub struct Surrogate {
    /// `-E[min(rho A, clip(rho, 1 - eps, 1 + eps) A)]`.
    pub loss: Tensor<1>,
    /// `E[(rho - 1) - ln rho]` (the low-variance estimator CleanRL logs as `approx_kl`).
    pub approx_kl: Tensor<1>,
    /// Fraction of samples where `|rho - 1| > eps`.
    pub clipfrac: Tensor<1>,
}

/// `new_logp`, `old_logp`, `adv`: `[B]`. `old_logp` and `adv` carry no gradient.
pub fn clipped_surrogate(
    new_logp: Tensor<1>,
    old_logp: Tensor<1>,
    adv: Tensor<1>,
    clip: f64,
) -> Surrogate {
    // One recorded op on the autodiff flex device, the diagnostics element by element
    // (`sa_core::fused`, the same bits); the formula below everywhere else.
    if let Some((loss, approx_kl, clipfrac)) =
        sa_core::fused::clipped_surrogate(&new_logp, &old_logp, &adv, clip)
    {
        return Surrogate {
            loss,
            approx_kl,
            clipfrac,
        };
    }
    let log_ratio = new_logp - old_logp;
    let ratio = log_ratio.clone().exp();
    let unclipped = ratio.clone() * adv.clone();
    let clipped = ratio.clone().clamp(1.0 - clip, 1.0 + clip) * adv;
    let loss = unclipped.min_pair(clipped).mean().neg();
    let (ratio_d, log_ratio_d) = (ratio.detach(), log_ratio.detach());
    let approx_kl = ((ratio_d.clone() - 1.0) - log_ratio_d).mean();
    let clipfrac = (ratio_d - 1.0).abs().greater_elem(clip).float().mean();
    Surrogate {
        loss,
        approx_kl,
        clipfrac,
    }
}

/// The critic's loss `1/2 E[(v - target)^2]`, `[1]` (no value clipping, as in the DAC code and
/// SA's released code).
pub fn value_loss(v: Tensor<1>, target: Tensor<1>) -> Tensor<1> {
    // One recorded op on the autodiff flex device (`sa_core::fused`, the same bits).
    sa_core::fused::value_loss(&v, &target)
        .unwrap_or_else(|| (v - target).square().mean().mul_scalar(0.5))
}

/// `a + c x` or `a - c x`, one recorded op on the autodiff flex device (`sa_core::fused`, the
/// same bits as the two ops below).
pub fn plus_scaled(a: &Tensor<1>, x: &Tensor<1>, c: f64, sign: Sign) -> Tensor<1> {
    sa_core::fused::add_scaled(a, x, c, sign).unwrap_or_else(|| match sign {
        Sign::Plus => a.clone() + x.clone().mul_scalar(c),
        Sign::Minus => a.clone() - x.clone().mul_scalar(c),
    })
}
