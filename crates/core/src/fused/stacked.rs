//! The option networks' stacked layer `act(x W + b)` (M options' layers as one batched
//! product), recorded as one autodiff node instead of three, with burn-flex's values and
//! gradients bit for bit.
//!
//! Unfused, burn-autodiff records the batched product, the broadcast bias add and the activation
//! as a node each. This node's forward runs the same burn-flex kernels on the same operands; its
//! backward runs the activation's backward (as [`super::linear_act`] does), the add's backward (the bias gradient summed over the rows, as `broadcast_shape` does it) and
//! then the product's (`g W^T` and `x^T g`, each summed over a broadcast batch dimension), the
//! same kernels in the same order, registering the bias's gradient first as the add would.

use super::linear_act::Gate;
use super::{AdFloat, default_autodiff, record};
use crate::nn::Activation;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, broadcast_shape};
use burn::backend::ops::FloatTensorOps;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Flex};
use burn::tensor::{Shape, Tensor};

/// `x.matmul(w) + b` for `x [1 or M, B, in]`, `w [M, in, out]`, `b [M, 1, out]`, then
/// `activation` where there is one: one recorded node on the autodiff flex device
/// (`fused_stacked_linear_equals_the_separate_ops_bit_for_bit`), the separate ops anywhere else.
pub fn stacked_linear(
    x: Tensor<3>,
    w: &Tensor<3>,
    b: &Tensor<3>,
    activation: Option<Activation>,
) -> Tensor<3> {
    if default_autodiff(&x) {
        let prim = |t: &Tensor<3>| t.clone().try_into_primitive::<Autodiff<Flex>>().ok();
        if let (Some(xp), Some(wp), Some(bp)) = (prim(&x), prim(w), prim(b)) {
            return Tensor::from_primitive::<Autodiff<Flex>>(recorded(xp, wp, bp, activation));
        }
    }
    let out = x.matmul(w.clone()) + b.clone();
    match activation {
        Some(activation) => activation.apply(out),
        None => out,
    }
}

fn recorded(x: AdFloat, w: AdFloat, b: AdFloat, activation: Option<Activation>) -> AdFloat {
    let (x_tracked, w_tracked) = (x.is_tracked(), w.is_tracked());
    let ((x, x_node), (w, w_node), (b, b_node)) = (x.into_parts(), w.into_parts(), b.into_parts());
    let (x_shape, b_shape) = (x.layout().shape().clone(), b.layout().shape().clone());
    // The product's backward keeps each operand only for the other's gradient, as burn's does.
    let x_kept = w_tracked.then(|| x.clone());
    let w_kept = x_tracked.then(|| w.clone());
    let product = Flex::float_matmul(x, w);
    let product_shape = product.layout().shape().clone();
    let out = Flex::float_add(product, b);
    let (gate, out) = match activation {
        Some(activation) => {
            let (gate, out) = Gate::forward(activation, out);
            (Some(gate), out)
        }
        None => (None, out),
    };
    let state = StackedState {
        x: x_kept,
        w: w_kept,
        x_shape,
        product_shape,
        b_shape,
        gate,
    };
    record(StackedLinear, [x_node, w_node, b_node], state, out)
}

#[derive(Debug)]
struct StackedLinear;

#[derive(Debug, Clone)]
struct StackedState {
    /// `x`, where `w` takes a gradient.
    x: Option<FloatTensor<Flex>>,
    /// `w`, where `x` takes a gradient.
    w: Option<FloatTensor<Flex>>,
    x_shape: Shape,
    product_shape: Shape,
    b_shape: Shape,
    /// The activation after the add, where there is one.
    gate: Option<Gate>,
}

impl Backward<Flex, 3> for StackedLinear {
    type State = StackedState;

    fn backward(self, ops: Ops<Self::State, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
        let StackedState {
            x,
            w,
            x_shape,
            product_shape,
            b_shape,
            gate,
        } = ops.state;
        let grad = grads.consume::<Flex>(&ops.node);
        // The activation's node first, where there is one.
        let grad = match gate {
            Some(gate) => gate.backward(grad),
            None => grad,
        };
        let [x_parent, w_parent, b_parent] = ops.parents;
        // The add: its rhs, the bias, registered first.
        if let Some(node) = b_parent {
            grads.register::<Flex>(node.id, broadcast_shape::<Flex>(grad.clone(), &b_shape));
        }
        if x_parent.is_none() && w_parent.is_none() {
            return;
        }
        // The add's lhs, the product: the same shape, so `broadcast_shape` passes it on.
        let grad = broadcast_shape::<Flex>(grad, &product_shape);
        if let (Some(node), Some(w)) = (x_parent, w) {
            let g = Flex::float_matmul(grad.clone(), Flex::float_transpose(w));
            grads.register::<Flex>(node.id, broadcast_shape::<Flex>(g, &x_shape));
        }
        if let (Some(node), Some(x)) = (w_parent, x) {
            let g = Flex::float_matmul(Flex::float_transpose(x), grad);
            let w_shape = Shape::new([product_shape[0], x_shape[2], product_shape[2]]);
            grads.register::<Flex>(node.id, broadcast_shape::<Flex>(g, &w_shape));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::bits;
    use super::*;
    use crate::rng::{seeded, standard_normal};
    use burn::tensor::{Device, TensorData};

    /// Guards the option networks' layers: values and the gradients of the input, the weights
    /// and the biases equal burn's separate ops bit for bit, without an activation and with tanh
    /// or relu, for the first layer's broadcast input `[1, B, in]` and a later layer's `[M, B, h]`.
    #[test]
    fn fused_stacked_linear_equals_the_separate_ops_bit_for_bit() {
        let device = Device::flex().autodiff();
        let mut rng = seeded(11, 0);
        let mut draw = |shape: [usize; 3]| {
            let n = shape.iter().product();
            let v: Vec<f32> = (0..n).map(|_| standard_normal(&mut rng) as f32).collect();
            Tensor::<3>::from_data(TensorData::new(v, shape), &device).require_grad()
        };
        let cases = [(1, 4, 7, 5, 3), (4, 4, 9, 6, 6), (1, 1, 3, 2, 4)];
        let gates = [None, Some(Activation::Tanh), Some(Activation::Relu)];
        for ((x_lead, m, rows, d_in, d_out), act) in
            cases.into_iter().flat_map(|c| gates.map(|g| (c, g)))
        {
            let (x0, w, b) = (
                draw([x_lead, rows, d_in]),
                draw([m, d_in, d_out]),
                draw([m, 1, d_out]),
            );
            // A layer before the input, so that its gradient flows on as in a network.
            let run = |fused: bool| {
                let x = crate::fused::tanh(x0.clone());
                let out = match (fused, act) {
                    (true, _) => stacked_linear(x.clone(), &w, &b, act),
                    (false, None) => x.clone().matmul(w.clone()) + b.clone(),
                    (false, Some(a)) => a.apply(x.clone().matmul(w.clone()) + b.clone()),
                };
                let loss = (out.clone() * out.clone()).sum();
                let grads = loss.backward();
                let grad = |t: &Tensor<3>| t.grad(&grads).map(bits).unwrap_or_default();
                (bits(out), grad(&x0), grad(&w), grad(&b))
            };
            let (fused, unfused) = (run(true), run(false));
            assert!(!fused.1.is_empty() && !fused.2.is_empty() && !fused.3.is_empty());
            let (f, u) = (fused, unfused);
            let pairs = [("values", f.0, u.0), ("input gradient", f.1, u.1)];
            let pairs = pairs
                .into_iter()
                .chain([("weight gradient", f.2, u.2), ("bias gradient", f.3, u.3)]);
            for (what, f, u) in pairs {
                assert_eq!(f, u, "{what}, m = {m}, x lead {x_lead}, {act:?}");
            }
        }
    }
}
