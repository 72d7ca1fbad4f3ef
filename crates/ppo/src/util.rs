//! Small helpers the agents share: tensors from rollout buffers, metric averaging, the
//! finite-loss check.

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

/// Averages named scalars over the minibatches of an update.
#[derive(Default)]
pub struct MeanMetrics {
    names: Vec<&'static str>,
    sums: Vec<f64>,
    count: usize,
}

impl MeanMetrics {
    /// Read back `parts` (each a `[1]` tensor) in one transfer, fail if the first (the total
    /// loss) or any other is not finite, and add them to the running means.
    pub fn add(
        &mut self,
        parts: Vec<(&'static str, Tensor<1>)>,
        update: u64,
        epoch: usize,
    ) -> Result<(), UpdateError> {
        let (names, tensors): (Vec<_>, Vec<_>) = parts.into_iter().unzip();
        let values = sa_core::nn::to_vec(Tensor::cat(tensors, 0));
        if let Some(v) = values.iter().find(|v| !v.is_finite()) {
            return Err(UpdateError::NonFinite {
                update,
                epoch,
                value: *v as f64,
            });
        }
        if self.names.is_empty() {
            self.names = names;
            self.sums = vec![0.0; values.len()];
        }
        for (s, v) in self.sums.iter_mut().zip(&values) {
            *s += *v as f64;
        }
        self.count += 1;
        Ok(())
    }

    pub fn into_metrics(self) -> Metrics {
        let n = self.count.max(1) as f64;
        self.names
            .into_iter()
            .zip(self.sums)
            .map(|(k, s)| (k.to_string(), s / n))
            .collect()
    }
}
