//! Small helpers the agents share: tensors from rollout buffers, metric averaging, the
//! finite-loss check, sampling from the distributions' numbers.

use crate::agent::{Metrics, UpdateError};
use burn::tensor::{Device, Int, Tensor, TensorData};

pub fn float1(v: Vec<f32>, device: &Device) -> Tensor<1> {
    let n = v.len();
    Tensor::from_data(TensorData::new(v, [n]), device)
}

pub fn float2(v: Vec<f32>, cols: usize, device: &Device) -> Tensor<2> {
    let rows = v.len() / cols.max(1);
    Tensor::from_data(TensorData::new(v, [rows, cols]), device)
}

pub fn int1(v: Vec<i64>, device: &Device) -> Tensor<1, Int> {
    let n = v.len();
    Tensor::from_data(TensorData::new(v, [n]), device)
}

/// Averages named scalars over the minibatches of an update. The values stay on the device
/// and are read back once per epoch ([`MeanMetrics::check`]), not once per minibatch.
#[derive(Default)]
pub struct MeanMetrics {
    names: Vec<&'static str>,
    sum: Option<Tensor<1>>,
    count: usize,
}

impl MeanMetrics {
    /// Add one minibatch's `parts` (each a `[1]` tensor, the total loss first).
    pub fn add(&mut self, parts: Vec<(&'static str, Tensor<1>)>) {
        let (names, tensors): (Vec<_>, Vec<_>) = parts.into_iter().unzip();
        let stacked = Tensor::cat(tensors, 0);
        self.sum = Some(match self.sum.take() {
            Some(s) => s + stacked,
            None => stacked,
        });
        if self.names.is_empty() {
            self.names = names;
        }
        self.count += 1;
    }

    /// Read the sums back (one transfer) and fail if any is not finite: a NaN or infinity in
    /// any minibatch so far makes its sum non-finite.
    pub fn check(&self, update: u64, epoch: usize) -> Result<Vec<f32>, UpdateError> {
        let values = self
            .sum
            .clone()
            .map(sa_core::nn::to_vec)
            .unwrap_or_default();
        match values.iter().find(|v| !v.is_finite()) {
            Some(v) => Err(UpdateError::NonFinite {
                update,
                epoch,
                value: *v as f64,
            }),
            None => Ok(values),
        }
    }

    pub fn into_metrics(self, update: u64, epoch: usize) -> Result<Metrics, UpdateError> {
        let sums = self.check(update, epoch)?;
        let n = self.count.max(1) as f64;
        Ok(self
            .names
            .into_iter()
            .zip(sums)
            .map(|(k, s)| (k.to_string(), s as f64 / n))
            .collect())
    }
}

/// Sample (or take the mode of) one class per row of `logits` (`rows x k`, row-major; log
/// probabilities work as well).
pub fn sample_classes(
    logits: &[f32],
    k: usize,
    rng: &mut sa_core::rng::Rng,
    deterministic: bool,
) -> Vec<usize> {
    logits
        .chunks(k.max(1))
        .map(|row| {
            let row: Vec<f64> = row.iter().map(|v| *v as f64).collect();
            let c = sa_core::distributions::Categorical::from_logits(&row);
            if deterministic {
                c.mode()
            } else {
                c.sample(rng)
            }
        })
        .collect()
}

/// Sample (or take the mean of) a diagonal Gaussian per row of `mean` (`rows x a`) with `std`:
/// shared (`a` values) or one row per mean row (`rows x a`, a state-dependent std).
pub fn sample_gaussian(
    mean: &[f32],
    std: &[f32],
    a: usize,
    rng: &mut sa_core::rng::Rng,
    deterministic: bool,
) -> Vec<f32> {
    let a = a.max(1);
    let std: Vec<f64> = std.iter().map(|v| *v as f64).collect();
    let per_row = std.len() == mean.len() && std.len() != a;
    mean.chunks(a)
        .enumerate()
        .flat_map(|(row, mu)| {
            let mu: Vec<f64> = mu.iter().map(|v| *v as f64).collect();
            let sd = if per_row {
                &std[row * a..(row + 1) * a]
            } else {
                &std[..]
            };
            let d = sa_core::distributions::DiagGaussian::new(&mu, sd);
            let x = if deterministic {
                d.mode()
            } else {
                d.sample(rng)
            };
            x.into_iter().map(|v| v as f32)
        })
        .collect()
}
