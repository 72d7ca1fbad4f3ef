//! What the SA test files share: a small network, seeded inputs, a minibatch, gradient checks.
#![allow(dead_code)]

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::GradientsParams;
use burn::tensor::{Device, Int, Tensor, TensorData};
use sa_core::Space;
use sa_core::nn::to_vec;
use sa_core::rng::{seeded, standard_normal};
use skill_action::loss::Batch;
use skill_action::{SaConfig, SaNet};

pub const S: usize = 5;
pub const B: usize = 8;

pub fn net(device: &Device, space: &Space) -> SaNet {
    SaNet::new(S, space, &SaConfig::default(), &mut seeded(0, 0), device)
}

pub fn randn(rows: usize, cols: usize, seed: u64, device: &Device) -> Tensor<2> {
    let mut rng = seeded(seed, 9);
    let v: Vec<f32> = (0..rows * cols)
        .map(|_| standard_normal(&mut rng) as f32)
        .collect();
    Tensor::from_data(TensorData::new(v, [rows, cols]), device)
}

pub fn ints(v: Vec<i64>, device: &Device) -> Tensor<1, Int> {
    let n = v.len();
    Tensor::from_data(TensorData::new(v, [n]), device)
}

pub struct GradCheck<'a> {
    pub grads: &'a GradientsParams,
    pub path: Vec<String>,
    pub missing: Vec<String>,
    pub count: usize,
}

impl ModuleVisitor for GradCheck<'_> {
    fn enter_module(&mut self, name: &str, _: &str) {
        self.path.push(name.into());
    }
    fn exit_module(&mut self, _: &str, _: &str) {
        self.path.pop();
    }
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        self.count += 1;
        let nonzero = self
            .grads
            .get::<D>(param.id)
            .map(|g| to_vec(g.abs().sum())[0] > 0.0)
            .unwrap_or(false);
        if !nonzero {
            self.missing.push(self.path.join("."));
        }
    }
}

pub fn minibatch(d: &Device, space: &Space) -> Batch {
    let aw = space.action_len();
    let action = match space {
        Space::Box(_) => randn(B, aw, 3, d),
        Space::Discrete(_) => Tensor::from_data(
            TensorData::new((0..B).map(|i| (i % 2) as f32).collect::<Vec<_>>(), [B, 1]),
            d,
        ),
    };
    let f = |seed: u64| randn(B, 1, seed, d).reshape([B]);
    Batch {
        obs: randn(B, S, 2, d),
        prev_skill: ints(vec![4, 0, 1, 2, 3, 4, 0, 1], d),
        skill: ints(vec![0, 1, 2, 3, 0, 1, 2, 3], d),
        action,
        old_logp_skill: f(4).sub_scalar(1.5),
        old_logp_action: f(5).sub_scalar(1.0),
        adv_skill: f(6),
        adv_action: f(7),
        returns: f(8),
        returns_skill: Some(f(9)),
    }
}

/// Whether `loss` sends a non-zero gradient into `W_S`.
pub fn reaches_w_s(n: &SaNet, loss: Tensor<1>) -> bool {
    let grads = GradientsParams::from_grads(loss.backward(), n);
    grads
        .get::<2>(n.skill_policy.w_s.id)
        .is_some_and(|g| to_vec(g.abs().sum())[0] > 0.0)
}

/// The parameters of `module` that `grads` gives no non-zero gradient (by path), and how many
/// parameter tensors it has.
pub fn gradients_missing<M: Module>(grads: &GradientsParams, module: &M) -> (Vec<String>, usize) {
    let mut check = GradCheck {
        grads,
        path: vec![],
        missing: vec![],
        count: 0,
    };
    module.visit(&mut check);
    (check.missing, check.count)
}
