//! A layer `act(x W + b)`, recorded as one autodiff node instead of two (burn-autodiff's linear
//! node, then the activation's), with burn-flex's values and gradients bit for bit, and the
//! activation inside a fused node ([`Gate`]), which [`super::chain`] and
//! [`super::stacked_linear`] share.
//!
//! A gate's forward is the activation's kernels ([`super::tanh`]'s for tanh, burn-flex's `relu`);
//! its backward is the activation's backward (the tanh's chain, or burn-flex's `relu_backward` on
//! the layer's pre-activation, which is what burn-autodiff's relu keeps).

use super::{tanh_backward, tanh_kernels};
use crate::nn::Activation;
use burn::backend::Flex;
use burn::backend::ops::ActivationOps;
use burn::backend::tensor::FloatTensor;
use burn::nn::Linear;
use burn::tensor::Tensor;

/// `activation.apply(fused::linear(layer, x))` as one recorded node on the autodiff flex device
/// for a layer with a bias (`fused_linear_act_equals_the_two_nodes_bit_for_bit`): a
/// [`super::chain`] of one layer. The two ops anywhere else.
pub fn linear_act(layer: &Linear, x: Tensor<2>, activation: Activation) -> Tensor<2> {
    super::chain(x, &[(layer, Some(activation))])
}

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
