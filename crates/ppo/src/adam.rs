//! Adam (PyTorch's update rule) with a *global* gradient-norm clip, as
//! `torch.nn.utils.clip_grad_norm_` + `torch.optim.Adam` do it.
//!
//! burn's own `GradientClippingConfig::Norm` clips each parameter tensor separately, which is a
//! different (weaker) operation; this optimiser reads back one scalar, the global norm, per
//! step. Its state is indexed by the order in which the module visits its parameters, so it
//! can be saved with the model and restored exactly.

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::optim::GradientsParams;
use burn::tensor::Gradients;
use burn::tensor::{Tensor, TensorData};
use serde::{Deserialize, Serialize};

/// Adam hyperparameters; DAC/SA: lr 3e-4, eps 1e-5, clip 0.5.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AdamConfig {
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    /// Global gradient-norm clip; `None` disables it.
    pub max_grad_norm: Option<f64>,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self {
            lr: 3e-4,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-5,
            max_grad_norm: Some(0.5),
        }
    }
}

/// The optimiser: moments per parameter, the step count, and the config.
pub struct Adam {
    pub config: AdamConfig,
    step: u64,
    moments: Vec<Option<(Tensor<1>, Tensor<1>)>>,
    /// Moments loaded from a checkpoint, moved onto the gradients' device at the next step.
    pending: Vec<Option<(Vec<f32>, Vec<f32>)>>,
}

/// Adam's state as plain numbers (checkpoints).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AdamState {
    pub step: u64,
    /// Per parameter, in visit order: first and second moments, flattened.
    pub moments: Vec<Option<(Vec<f32>, Vec<f32>)>>,
}

struct NormVisitor<'a> {
    grads: &'a GradientsParams,
    sq_sums: Vec<Tensor<1>>,
}

impl ModuleVisitor for NormVisitor<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.grads.get::<D>(param.id) {
            self.sq_sums.push(g.square().sum());
        }
    }
}

struct StepMapper<'a> {
    grads: &'a mut GradientsParams,
    moments: &'a mut Vec<Option<(Tensor<1>, Tensor<1>)>>,
    pending: &'a mut Vec<Option<(Vec<f32>, Vec<f32>)>>,
    index: usize,
    scale: f64,
    config: AdamConfig,
    bias1: f64,
    bias2_sqrt: f64,
}

impl ModuleMapper for StepMapper<'_> {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let i = self.index;
        self.index += 1;
        if self.moments.len() <= i {
            self.moments.resize(i + 1, None);
        }
        let (id, tensor, mapper) = param.consume();
        let Some(grad) = self.grads.remove::<D>(id) else {
            return Param::from_mapped_value(id, tensor, mapper);
        };
        let shape = tensor.shape();
        let require_grad = tensor.is_require_grad();
        let n = shape.num_elements();
        let c = self.config;
        let g: Tensor<1> = grad.reshape([n]).mul_scalar(self.scale);
        if let Some((m, v)) = self.pending.get_mut(i).and_then(Option::take) {
            let dev = g.device();
            self.moments[i] = Some((
                Tensor::from_data(TensorData::new(m, [n]), &dev),
                Tensor::from_data(TensorData::new(v, [n]), &dev),
            ));
        }
        let (m, v) = match self.moments[i].take() {
            Some((m, v)) => (
                m.mul_scalar(c.beta1) + g.clone().mul_scalar(1.0 - c.beta1),
                v.mul_scalar(c.beta2) + g.square().mul_scalar(1.0 - c.beta2),
            ),
            None => (
                g.clone().mul_scalar(1.0 - c.beta1),
                g.square().mul_scalar(1.0 - c.beta2),
            ),
        };
        // p -= lr / (1 - b1^t) * m / (sqrt(v) / sqrt(1 - b2^t) + eps)
        let denom = v
            .clone()
            .sqrt()
            .div_scalar(self.bias2_sqrt)
            .add_scalar(c.eps);
        let update = (m.clone() / denom).mul_scalar(c.lr / self.bias1);
        let p = tensor.inner().reshape([n]) - update;
        self.moments[i] = Some((m, v));
        let mut p: Tensor<D> = Tensor::from_inner(p.reshape(shape));
        if require_grad {
            p = p.require_grad();
        }
        Param::from_mapped_value(id, p, mapper)
    }
}

impl Adam {
    pub fn new(config: AdamConfig) -> Self {
        Self {
            config,
            step: 0,
            moments: Vec::new(),
            pending: Vec::new(),
        }
    }

    pub fn steps(&self) -> u64 {
        self.step
    }

    /// One optimisation step from the gradients of a loss. Returns the updated module and the
    /// global gradient norm before clipping.
    pub fn step<M: Module>(&mut self, module: M, grads: Gradients) -> (M, f64) {
        let mut grads = GradientsParams::from_grads(grads, &module);
        let mut norm_visitor = NormVisitor {
            grads: &grads,
            sq_sums: Vec::new(),
        };
        module.visit(&mut norm_visitor);
        let norm = if norm_visitor.sq_sums.is_empty() {
            0.0
        } else {
            let total: f64 = Tensor::cat(norm_visitor.sq_sums, 0)
                .sum()
                .into_scalar::<f32>() as f64;
            total.sqrt()
        };
        let scale = match self.config.max_grad_norm {
            // torch: clip_coef = max_norm / (total_norm + 1e-6), clamped to 1.
            Some(max) => (max / (norm + 1e-6)).min(1.0),
            None => 1.0,
        };
        self.step += 1;
        let t = self.step as i32;
        let mut mapper = StepMapper {
            grads: &mut grads,
            moments: &mut self.moments,
            pending: &mut self.pending,
            index: 0,
            scale,
            config: self.config,
            bias1: 1.0 - self.config.beta1.powi(t),
            bias2_sqrt: (1.0 - self.config.beta2.powi(t)).sqrt(),
        };
        let module = module.map(&mut mapper);
        (module, norm)
    }

    pub fn state(&self) -> AdamState {
        let n = self.moments.len().max(self.pending.len());
        let moments = (0..n)
            .map(|i| {
                if let Some(Some((m, v))) = self.moments.get(i) {
                    Some((
                        sa_core::nn::to_vec(m.clone()),
                        sa_core::nn::to_vec(v.clone()),
                    ))
                } else {
                    self.pending.get(i).cloned().flatten()
                }
            })
            .collect();
        AdamState {
            step: self.step,
            moments,
        }
    }

    /// Restore a saved state (the moments move to the device at the next step).
    pub fn from_state(config: AdamConfig, state: AdamState) -> Self {
        Self {
            config,
            step: state.step,
            moments: Vec::new(),
            pending: state.moments,
        }
    }
}
