//! Running mean/std observation normaliser (OpenAI baselines' `RunningMeanStd`, as DAC uses it).

use serde::{Deserialize, Serialize};

/// Normalises `x` to `clip((x - mean) / sqrt(var + 1e-8), -clip, clip)` with statistics updated
/// from every batch it sees, unless frozen (evaluation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObsNormalizer {
    pub mean: Vec<f64>,
    pub var: Vec<f64>,
    pub count: f64,
    pub clip: f64,
    pub frozen: bool,
}

impl ObsNormalizer {
    /// Mean 0, variance 1, count 1e-4, clip 10 (the DAC/baselines initial values).
    pub fn new(dim: usize) -> Self {
        Self {
            mean: vec![0.0; dim],
            var: vec![1.0; dim],
            count: 1e-4,
            clip: 10.0,
            frozen: false,
        }
    }

    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Fold a batch of `rows x dim` observations into the statistics (parallel-variance update).
    pub fn update(&mut self, batch: &[f64]) {
        let d = self.dim();
        if self.frozen || d == 0 || batch.is_empty() {
            return;
        }
        let n = (batch.len() / d) as f64;
        for j in 0..d {
            let col = batch.iter().skip(j).step_by(d);
            let b_mean = col.clone().sum::<f64>() / n;
            let b_var = col.map(|x| (x - b_mean).powi(2)).sum::<f64>() / n;
            let delta = b_mean - self.mean[j];
            let tot = self.count + n;
            let new_mean = self.mean[j] + delta * n / tot;
            let m2 = self.var[j] * self.count + b_var * n + delta * delta * self.count * n / tot;
            self.mean[j] = new_mean;
            self.var[j] = m2 / tot;
        }
        self.count += n;
    }

    /// Normalise a batch (`rows x dim`) without touching the statistics.
    pub fn normalize(&self, batch: &[f64]) -> Vec<f32> {
        let d = self.dim();
        batch
            .iter()
            .enumerate()
            .map(|(i, x)| {
                let j = i % d;
                ((x - self.mean[j]) / (self.var[j] + 1e-8).sqrt()).clamp(-self.clip, self.clip)
                    as f32
            })
            .collect()
    }

    /// Update with the batch (unless frozen), then normalise it: what a rollout does.
    pub fn observe(&mut self, batch: &[f64]) -> Vec<f32> {
        self.update(batch);
        self.normalize(batch)
    }
}
