use crate::rng::Rng;
use rand::RngExt;

/// A categorical distribution given by unnormalised log-probabilities (logits).
#[derive(Debug, Clone, PartialEq)]
pub struct Categorical {
    log_probs: Vec<f64>,
}

impl Categorical {
    /// Panics on an empty logits vector.
    pub fn from_logits(logits: &[f64]) -> Self {
        assert!(!logits.is_empty(), "Categorical needs at least one logit");
        let max = logits.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let lse = max + logits.iter().map(|l| (l - max).exp()).sum::<f64>().ln();
        Self {
            log_probs: logits.iter().map(|l| l - lse).collect(),
        }
    }

    pub fn num_classes(&self) -> usize {
        self.log_probs.len()
    }

    pub fn log_prob(&self, k: usize) -> f64 {
        self.log_probs[k]
    }

    pub fn probs(&self) -> Vec<f64> {
        self.log_probs.iter().map(|l| l.exp()).collect()
    }

    /// `-sum_k p_k ln p_k`.
    pub fn entropy(&self) -> f64 {
        -self
            .log_probs
            .iter()
            .map(|l| if l.is_finite() { l.exp() * l } else { 0.0 })
            .sum::<f64>()
    }

    /// Inverse-CDF sampling with one uniform draw.
    pub fn sample(&self, rng: &mut Rng) -> usize {
        let u: f64 = rng.random::<f64>();
        let mut acc = 0.0;
        for (k, l) in self.log_probs.iter().enumerate() {
            acc += l.exp();
            if u < acc {
                return k;
            }
        }
        // Rounding left `acc` a hair below 1: the last class with non-zero mass.
        self.log_probs
            .iter()
            .rposition(|l| l.is_finite())
            .unwrap_or(self.log_probs.len() - 1)
    }

    /// The most likely class (deterministic evaluation).
    pub fn mode(&self) -> usize {
        let mut best = 0;
        for (k, l) in self.log_probs.iter().enumerate() {
            if *l > self.log_probs[best] {
                best = k;
            }
        }
        best
    }
}

/// A batch of categorical distributions from `logits [B, K]`.
#[cfg(feature = "tensor")]
#[derive(Debug, Clone)]
pub struct CategoricalTensor {
    /// Normalised log-probabilities `[B, K]`.
    pub log_probs: burn::Tensor<2>,
}

#[cfg(feature = "tensor")]
impl CategoricalTensor {
    pub fn from_logits(logits: burn::Tensor<2>) -> Self {
        Self {
            // One recorded op on the autodiff flex device (`crate::fused`, the same bits).
            log_probs: crate::fused::log_softmax(logits),
        }
    }

    pub fn probs(&self) -> burn::Tensor<2> {
        self.log_probs.clone().exp()
    }

    /// `log p(k_b)` for class indices `[B]`: `[B]`.
    pub fn log_prob(&self, classes: burn::Tensor<1, burn::tensor::Int>) -> burn::Tensor<1> {
        let [b, _] = self.log_probs.dims();
        self.log_probs
            .clone()
            .gather(1, classes.reshape([b, 1]))
            .reshape([b])
    }

    /// `[B]`.
    pub fn entropy(&self) -> burn::Tensor<1> {
        // One recorded op on the autodiff flex device (`crate::fused`, the same bits).
        if let Some(h) = crate::fused::categorical_entropy(&self.log_probs) {
            return h;
        }
        let [b, _] = self.log_probs.dims();
        (self.probs() * self.log_probs.clone())
            .sum_dim(1)
            .reshape([b])
            .neg()
    }
}
