//! A hidden layer `act(x W + b)` of an [`Mlp`](crate::nn::Mlp), recorded as one autodiff node
//! instead of two (burn-autodiff's linear node, then the activation's), with burn-flex's values
//! and gradients bit for bit.
//!
//! The forward runs burn-flex's `linear` and then the activation's kernels ([`super::tanh`]'s
//! for tanh, burn-flex's `relu`). The backward runs the activation's backward (the tanh's chain,
//! or burn-flex's `relu_backward` on the layer's pre-activation, which is what burn-autodiff's
//! relu keeps) and then burn-autodiff's linear backward: `linear_x_backward`,
//! `linear_weight_backward` and `linear_bias_backward`, registered in that order, as its node
//! does.

use super::{AdFloat, default_autodiff, record, tanh_backward, tanh_kernels};
use crate::nn::Activation;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops};
use burn::backend::ops::{ActivationOps, ModuleOps};
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Flex};
use burn::nn::Linear;
use burn::tensor::Tensor;

/// `activation.apply(fused::linear(layer, x))` as one recorded node on the autodiff flex device
/// for a layer with a bias (`fused_linear_act_equals_the_two_nodes_bit_for_bit`); the two ops
/// anywhere else.
pub fn linear_act(layer: &Linear, x: Tensor<2>, activation: Activation) -> Tensor<2> {
    if default_autodiff(&x)
        && let Some(out) = recorded(layer, &x, activation)
    {
        return Tensor::from_primitive::<Autodiff<Flex>>(out);
    }
    activation.apply(super::linear(layer, x))
}

fn recorded(layer: &Linear, x: &Tensor<2>, activation: Activation) -> Option<AdFloat> {
    let prim = |t: Tensor<2>| t.try_into_primitive::<Autodiff<Flex>>().ok();
    let bias = layer.bias.as_ref()?.val();
    let (x, w, b) = (prim(x.clone())?, prim(layer.weight.val())?, bias);
    let b = b.try_into_primitive::<Autodiff<Flex>>().ok()?;
    let (x_tracked, w_tracked) = (x.is_tracked(), w.is_tracked());
    let ((x, x_node), (w, w_node), (b, b_node)) = (x.into_parts(), w.into_parts(), b.into_parts());
    // The linear's backward keeps each operand only for the other's gradient, as burn's does.
    let x_kept = w_tracked.then(|| x.clone());
    let w_kept = x_tracked.then(|| w.clone());
    let pre = <Flex as ModuleOps<Flex>>::linear(x, w, Some(b));
    let (gate, out) = Gate::forward(activation, pre);
    let state = LinearActState {
        x: x_kept,
        w: w_kept,
        gate,
    };
    Some(record(LinearAct, [x_node, w_node, b_node], state, out))
}

#[derive(Debug)]
struct LinearAct;

/// An activation inside a fused node: what its backward reads.
#[derive(Debug, Clone)]
pub(super) enum Gate {
    /// `sigmoid(2 pre)`, as [`super::tanh`] keeps it.
    Tanh(FloatTensor<Flex>),
    /// The pre-activation, as burn-autodiff's relu keeps its input.
    Relu(FloatTensor<Flex>),
}

impl Gate {
    /// The activation of `pre` by its own op's kernels, and what its backward keeps.
    pub(super) fn forward(
        activation: Activation,
        pre: FloatTensor<Flex>,
    ) -> (Self, FloatTensor<Flex>) {
        match activation {
            Activation::Tanh => {
                let (s, out) = tanh_kernels(pre);
                (Gate::Tanh(s), out)
            }
            Activation::Relu => (Gate::Relu(pre.clone()), Flex::relu(pre)),
        }
    }

    /// The gradient into the pre-activation, as the activation's own node computes it.
    pub(super) fn backward(self, grad: FloatTensor<Flex>) -> FloatTensor<Flex> {
        match self {
            Gate::Tanh(s) => tanh_backward(grad, s),
            Gate::Relu(pre) => Flex::relu_backward(pre, grad),
        }
    }
}

#[derive(Debug, Clone)]
struct LinearActState {
    /// `x`, where the weight takes a gradient.
    x: Option<FloatTensor<Flex>>,
    /// The weight, where `x` takes a gradient.
    w: Option<FloatTensor<Flex>>,
    gate: Gate,
}

impl Backward<Flex, 3> for LinearAct {
    type State = LinearActState;

    fn backward(self, ops: Ops<Self::State, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
        let LinearActState { x, w, gate } = ops.state;
        let grad = grads.consume::<Flex>(&ops.node);
        // The activation's node, then the linear's.
        let grad = gate.backward(grad);
        let [x_parent, w_parent, b_parent] = ops.parents;
        if let (Some(node), Some(w)) = (x_parent, w) {
            let g = <Flex as ModuleOps<Flex>>::linear_x_backward(w, grad.clone());
            grads.register::<Flex>(node.id, g);
        }
        if let (Some(node), Some(x)) = (w_parent, x) {
            let g = <Flex as ModuleOps<Flex>>::linear_weight_backward(x, grad.clone());
            grads.register::<Flex>(node.id, g);
        }
        if let Some(node) = b_parent {
            grads.register::<Flex>(
                node.id,
                <Flex as ModuleOps<Flex>>::linear_bias_backward(grad),
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::bits;
    use super::*;
    use crate::nn::{Init, linear};
    use crate::rng::{seeded, standard_normal};
    use burn::tensor::{Device, TensorData};

    /// Guards every MLP's hidden layers (the critics', PPO's and DAC's bodies, SA's FFNs): the
    /// one node's values and the gradients of the input, the weight and the bias equal the two
    /// nodes' (`fused::linear`, then the activation) bit for bit, for tanh and relu, with rows
    /// at zero for relu's mask.
    #[test]
    fn fused_linear_act_equals_the_two_nodes_bit_for_bit() {
        let device = Device::flex().autodiff();
        let mut rng = seeded(17, 0);
        for (rows, d_in, d_out) in [(1, 3, 4), (64, 17, 64), (5, 64, 1)] {
            let layer = linear(d_in, d_out, Init::TorchDefault, &mut rng, &device);
            let mut v: Vec<f32> = (0..rows * d_in)
                .map(|_| standard_normal(&mut rng) as f32)
                .collect();
            v[..d_in].iter_mut().for_each(|v| *v = 0.0);
            let x0 =
                Tensor::<2>::from_data(TensorData::new(v, [rows, d_in]), &device).require_grad();
            for act in [Activation::Tanh, Activation::Relu] {
                let run = |fused: bool| {
                    // A layer before the input, so that its gradient flows on as in a network.
                    let x = x0.clone().mul_scalar(1.5);
                    let y = match fused {
                        true => linear_act(&layer, x, act),
                        false => act.apply(super::super::linear(&layer, x)),
                    };
                    let grads = (y.clone() * y.clone()).sum().backward();
                    let grad = |t: Tensor<2>| t.grad(&grads).map(bits).unwrap_or_default();
                    let b = layer.bias.as_ref().map(|b| b.val().grad(&grads).map(bits));
                    (bits(y), grad(x0.clone()), grad(layer.weight.val()), b)
                };
                let (fused, unfused) = (run(true), run(false));
                assert!(!fused.1.is_empty() && !fused.2.is_empty());
                assert!(matches!(&fused.3, Some(Some(b)) if !b.is_empty()));
                let what = format!("{act:?}, {rows}x{d_in} -> {d_out}");
                assert_eq!(fused.0, unfused.0, "values, {what}");
                assert_eq!(fused.1, unfused.1, "input gradient, {what}");
                assert_eq!(fused.2, unfused.2, "weight gradient, {what}");
                assert_eq!(fused.3, unfused.3, "bias gradient, {what}");
            }
        }
    }
}
