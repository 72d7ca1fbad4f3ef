//! The action policy of the Skill-Action architecture, `P(a_t | s_t, o_hat_t)` (paper §3.3,
//! Eq. 13-14): one FFN decoder shared by every skill, fed the state and the active skill's
//! context vector.
//!
//! Heads: [`ActionHead::Gaussian`] (continuous; mean `tanh(Linear(h))`, state-independent std
//! `softplus(param)` as in every baseline, or `softplus(Linear(h))` with `state_dependent_std`)
//! and [`ActionHead::Categorical`] (discrete logits).
//!
//! ```
//! use burn::tensor::{Device, Tensor};
//! use sa_action_decoder::{ActionDecoderConfig, ActionDist, ActionHead};
//!
//! let device = Device::flex();
//! let decoder = ActionDecoderConfig::new(3, 40, ActionHead::Gaussian { dim: 1 }).init(&device);
//! let dist = decoder.forward(Tensor::zeros([5, 3], &device), Tensor::zeros([5, 40], &device));
//! match dist {
//!     ActionDist::Gaussian(g) => assert_eq!(g.mean.dims(), [5, 1]),
//!     ActionDist::Categorical(_) => unreachable!(),
//! }
//! ```

use burn::config::Config;
use burn::module::{Module, Param};
use burn::nn::Linear;
use burn::tensor::{Device, Int, Tensor, TensorData};
use sa_core::distributions::{CategoricalTensor, DiagGaussianTensor};
use sa_core::fused::softplus;
use sa_core::nn::{Activation, Init, Mlp, linear};
use sa_core::plain::PlainGaussian;
use sa_core::rng::{Rng, seeded};

/// The output distribution of the decoder.
#[derive(Config, Debug, Copy, PartialEq)]
pub enum ActionHead {
    /// A diagonal Gaussian over `dim` continuous actions.
    Gaussian { dim: usize },
    /// A categorical distribution over `n` discrete actions.
    Categorical { n: usize },
}

impl ActionHead {
    pub fn output_dim(&self) -> usize {
        match *self {
            ActionHead::Gaussian { dim } => dim,
            ActionHead::Categorical { n } => n,
        }
    }
}

#[derive(Config, Debug)]
pub struct ActionDecoderConfig {
    pub obs_dim: usize,
    /// Size of the skill context vector `E`.
    pub embed_dim: usize,
    pub head: ActionHead,
    #[config(default = "vec![64, 64]")]
    pub hidden: Vec<usize>,
    /// Initial value of the std parameter before softplus (0 gives std 0.693, as DAC).
    #[config(default = 0.0)]
    pub std_init: f64,
    /// Gaussian only: `std = softplus(Linear(h))`, a function of the state and the skill (the
    /// SA authors' released code), instead of a parameter. Its bias starts at `std_init`.
    #[config(default = false)]
    pub state_dependent_std: bool,
    #[config(default = 0)]
    pub seed: u64,
}

/// `FFN(concat[s_t, o_hat_t])` with a Gaussian or categorical head.
#[derive(Module, Debug)]
pub struct ActionDecoder {
    pub body: Mlp,
    /// Gaussian mean (before tanh) or categorical logits.
    pub out: Linear,
    /// Gaussian, state-independent std: `std = softplus(std_param)`, `[A]`.
    pub std_param: Option<Param<Tensor<1>>>,
    /// Gaussian, state-dependent std: `std = softplus(std_out(h))`.
    pub std_out: Option<Linear>,
}

/// The decoded distribution over actions.
#[derive(Debug, Clone)]
pub enum ActionDist {
    Gaussian(DiagGaussianTensor),
    Categorical(CategoricalTensor),
}

impl ActionDist {
    /// `log P(a | s, o_hat)`, `[B]`. Continuous actions `[B, A]`; discrete: `[B, 1]` holding
    /// class indices as floats.
    pub fn log_prob(&self, actions: Tensor<2>) -> Tensor<1> {
        match self {
            ActionDist::Gaussian(g) => g.log_prob(actions),
            ActionDist::Categorical(c) => {
                let [b, _] = actions.dims();
                c.log_prob(actions.reshape([b]).int())
            }
        }
    }

    pub fn entropy(&self) -> Tensor<1> {
        match self {
            ActionDist::Gaussian(g) => g.entropy(),
            ActionDist::Categorical(c) => c.entropy(),
        }
    }

    /// The Gaussian's mean std over rows and action dimensions; `None` for discrete actions.
    pub fn mean_std(&self) -> Option<f64> {
        match self {
            ActionDist::Gaussian(g) => Some(g.mean_std()),
            ActionDist::Categorical(_) => None,
        }
    }
}

impl ActionDecoderConfig {
    pub fn init(&self, device: &Device) -> ActionDecoder {
        self.init_with(&mut seeded(self.seed, 0xdec0), device)
    }

    pub fn init_with(&self, rng: &mut Rng, device: &Device) -> ActionDecoder {
        // Orthogonal layers, the output layer scaled by 1e-3 (docs/decisions.md §0.4).
        let init = Init::Orthogonal { gain: 1.0 };
        let mut sizes = vec![self.obs_dim + self.embed_dim];
        sizes.extend(&self.hidden);
        let last = *sizes.last().unwrap_or(&0);
        let out_init = Init::Orthogonal { gain: 1e-3 };
        let out = linear(last, self.head.output_dim(), out_init, rng, device);
        let std_values = |dim| TensorData::new(vec![self.std_init as f32; dim], [dim]);
        let std_param = match self.head {
            ActionHead::Gaussian { dim } if !self.state_dependent_std => {
                Some(Param::from_data(std_values(dim), device))
            }
            _ => None,
        };
        let body = Mlp::new(&sizes, Activation::Relu, init, rng, device);
        // Drawn after everything else, so that the default decoder's draws stay as they were.
        let std_out = match self.head {
            ActionHead::Gaussian { dim } if self.state_dependent_std => {
                let mut l = linear(last, dim, out_init, rng, device);
                l.bias = Some(Param::from_data(std_values(dim), device));
                Some(l)
            }
            _ => None,
        };
        ActionDecoder {
            body,
            out,
            std_param,
            std_out,
        }
    }
}

impl ActionDecoder {
    /// Eq. 13-14: the action distribution for `obs [B, S]` and skill contexts `[B, E]`.
    pub fn forward(&self, obs: Tensor<2>, context: Tensor<2>) -> ActionDist {
        let x = Tensor::cat(vec![obs, context], 1);
        let (out, std) = match &self.std_out {
            // The body's output feeds two heads.
            Some(l) => {
                let h = self.body.forward(x);
                let out = sa_core::fused::linear(&self.out, h.clone());
                (out, Some(softplus(sa_core::fused::linear(l, h), 1.0)))
            }
            None => (self.body.forward_head(x, &self.out), None),
        };
        let std = match (&self.std_param, std) {
            (Some(p), _) => {
                let a = p.shape()[0];
                softplus(p.val(), 1.0).reshape([1, a])
            }
            (None, Some(std)) => std,
            (None, None) => return ActionDist::Categorical(CategoricalTensor::from_logits(out)),
        };
        ActionDist::Gaussian(DiagGaussianTensor::new(sa_core::nn::tanh(out), std))
    }

    /// The rollout's plain copy of a Gaussian decoder with a state-independent std
    /// (`sa_core::plain`, bit for bit this decoder's mean and std on burn-flex): `None` for
    /// the other heads or another backend, which act through burn.
    pub fn plain(&self) -> Option<PlainGaussian> {
        match (&self.std_param, &self.std_out) {
            (Some(p), None) => PlainGaussian::new(&self.body, &self.out, softplus(p.val(), 1.0)),
            _ => None,
        }
    }

    /// Class indices `[B]` as an int tensor, for discrete heads.
    pub fn classes(actions: Tensor<2>) -> Tensor<1, Int> {
        let [b, _] = actions.dims();
        actions.reshape([b]).int()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sa_core::nn::{tensor2, to_vec};
    use sa_core::plain::cat_cols;
    use sa_core::rng::uniform;

    /// Guards the rollout's bit-for-bit claim for the decoder: the plain mean and std are
    /// `forward`'s exactly; the heads it does not cover have no plain copy.
    #[test]
    fn plain_decoder_equals_burn_bit_for_bit() {
        let dev = Device::flex();
        let (s, e, a) = (17, 40, 6);
        let decoder = ActionDecoderConfig::new(s, e, ActionHead::Gaussian { dim: a })
            .with_std_init(-0.3)
            .init(&dev);
        let plain = decoder
            .plain()
            .expect("a Gaussian head with a std parameter");
        let mut rng = seeded(9, 1);
        for rows in [1, 4] {
            let mut draw = |n: usize| -> Vec<f32> {
                (0..n)
                    .map(|_| uniform(&mut rng, -2.0, 2.0) as f32)
                    .collect()
            };
            let (obs, ctx) = (draw(rows * s), draw(rows * e));
            let ActionDist::Gaussian(g) = decoder.forward(
                tensor2(obs.clone(), rows, s, &dev),
                tensor2(ctx.clone(), rows, e, &dev),
            ) else {
                unreachable!("Gaussian head")
            };
            assert_eq!(plain.mean(cat_cols(&obs, s, &ctx, e), rows), to_vec(g.mean));
            assert_eq!(plain.std, to_vec(g.std));
        }
        let categorical =
            ActionDecoderConfig::new(s, e, ActionHead::Categorical { n: 3 }).init(&dev);
        assert!(categorical.plain().is_none());
        let state_std = ActionDecoderConfig::new(s, e, ActionHead::Gaussian { dim: a })
            .with_state_dependent_std(true)
            .init(&dev);
        assert!(state_std.plain().is_none());
    }
}
