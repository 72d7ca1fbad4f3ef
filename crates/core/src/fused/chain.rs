//! A chain of layers `act_k(... act_1(x W_1 + b_1) ... W_k + b_k)` (an [`Mlp`](crate::nn::Mlp)'s
//! layers, and its output head where one follows), recorded as one autodiff node instead of two
//! per layer (burn-autodiff's linear node, then the activation's), with burn-flex's values and
//! gradients bit for bit. [`super::linear_act`] is a chain of one layer.
//!
//! The forward runs each layer's burn-flex `linear`, then its activation's kernels (a
//! [`Gate`]; none for a head). The backward runs each layer's backward from the last to the
//! first, as the separate nodes do: the activation's backward, then burn-autodiff's linear
//! backward, `linear_x_backward` (the gradient into the layer's input, which is the next step's
//! gradient), `linear_weight_backward` and `linear_bias_backward`. An intermediate's gradient
//! has one consumer, the next layer, so it is the same tensor the separate nodes would have
//! consumed; every parameter's gradient is registered once.

use super::linear_act::Gate;
use super::{AdFloat, default_autodiff, record};
use crate::nn::Activation;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, NodeGuard, Ops};
use burn::backend::ops::ModuleOps;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Flex};
use burn::nn::Linear;
use burn::tensor::Tensor;

/// The longest chain recorded as one node (an Mlp of three hidden layers and its head); a
/// longer one is recorded a layer at a time.
const MAX_LAYERS: usize = 4;

/// `layers` applied in order to `x`, each followed by its activation (`None`: a head, no
/// activation): one recorded node on the autodiff flex device when every layer has a bias
/// (`fused_chain_equals_the_layer_nodes_bit_for_bit`), a node per layer anywhere else.
pub fn chain(x: Tensor<2>, layers: &[(&Linear, Option<Activation>)]) -> Tensor<2> {
    if default_autodiff(&x)
        && let Some(out) = recorded(&x, layers)
    {
        return Tensor::from_primitive::<Autodiff<Flex>>(out);
    }
    layers
        .iter()
        .fold(x, |x, &(layer, activation)| match activation {
            Some(activation) => activation.apply(super::linear(layer, x)),
            None => super::linear(layer, x),
        })
}

fn recorded(x: &Tensor<2>, layers: &[(&Linear, Option<Activation>)]) -> Option<AdFloat> {
    if layers.is_empty() || layers.len() > MAX_LAYERS {
        return None;
    }
    let prim = |t: Tensor<2>| t.try_into_primitive::<Autodiff<Flex>>().ok();
    let x = prim(x.clone())?;
    let mut params = Vec::with_capacity(layers.len());
    for (layer, _) in layers {
        let bias = layer
            .bias
            .as_ref()?
            .val()
            .try_into_primitive::<Autodiff<Flex>>();
        params.push((prim(layer.weight.val())?, bias.ok()?));
    }
    // Whether each layer's input is tracked: the chain's input, or any parameter before it.
    let mut input_tracked = x.is_tracked();
    let (mut h, x_node) = x.into_parts();
    let mut nodes = vec![x_node];
    let mut steps = Vec::with_capacity(layers.len());
    for ((w, b), &(_, activation)) in params.into_iter().zip(layers) {
        let w_tracked = w.is_tracked();
        let next_tracked = input_tracked || w_tracked || b.is_tracked();
        let ((w, w_node), (b, b_node)) = (w.into_parts(), b.into_parts());
        nodes.extend([w_node, b_node]);
        // Each operand kept only for the other's gradient, as burn's linear node keeps them.
        let x_kept = w_tracked.then(|| h.clone());
        let w_kept = input_tracked.then(|| w.clone());
        let pre = <Flex as ModuleOps<Flex>>::linear(h, w, Some(b));
        let (gate, out) = match activation {
            Some(activation) => {
                let (gate, out) = Gate::forward(activation, pre);
                (Some(gate), out)
            }
            None => (None, pre),
        };
        steps.push(Step {
            x: x_kept,
            w: w_kept,
            gate,
            input_tracked,
        });
        h = out;
        input_tracked = next_tracked;
    }
    Some(match nodes.len() {
        3 => record(Chain, parents::<3>(nodes), steps, h),
        5 => record(Chain, parents::<5>(nodes), steps, h),
        7 => record(Chain, parents::<7>(nodes), steps, h),
        _ => record(Chain, parents::<9>(nodes), steps, h),
    })
}

fn parents<const N: usize>(nodes: Vec<NodeGuard>) -> [NodeGuard; N] {
    match nodes.try_into() {
        Ok(nodes) => nodes,
        Err(_) => unreachable!("fused::chain: 1 + 2 nodes per layer"),
    }
}

#[derive(Debug)]
struct Chain;

/// What one layer's backward reads.
#[derive(Debug, Clone)]
struct Step {
    /// The layer's input, where its weight takes a gradient.
    x: Option<FloatTensor<Flex>>,
    /// The weight, where the layer's input takes a gradient.
    w: Option<FloatTensor<Flex>>,
    /// The activation, `None` for a head.
    gate: Option<Gate>,
    /// Whether the layer's input takes a gradient (the chain's input, or an intermediate behind
    /// a tracked parameter).
    input_tracked: bool,
}

impl<const N: usize> Backward<Flex, N> for Chain {
    type State = Vec<Step>;

    fn backward(self, ops: Ops<Self::State, N>, grads: &mut Gradients, _: &mut Checkpointer) {
        let mut grad = grads.consume::<Flex>(&ops.node);
        // parents = [x, w_1, b_1, ..., w_k, b_k]
        let (x_parent, params) = ops.parents.split_first().expect("a chain has an input");
        for (i, step) in ops.state.into_iter().enumerate().rev() {
            let Step {
                x,
                w,
                gate,
                input_tracked,
            } = step;
            if let Some(gate) = gate {
                grad = gate.backward(grad);
            }
            let (w_parent, b_parent) = (&params[2 * i], &params[2 * i + 1]);
            // The per-layer node's order: the input's gradient, the weight's, the bias's.
            let grad_x = match (input_tracked, w) {
                (true, Some(w)) => Some(<Flex as ModuleOps<Flex>>::linear_x_backward(
                    w,
                    grad.clone(),
                )),
                _ => None,
            };
            if let (Some(node), Some(x)) = (w_parent, x) {
                let g = <Flex as ModuleOps<Flex>>::linear_weight_backward(x, grad.clone());
                grads.register::<Flex>(node.id, g);
            }
            if let Some(node) = b_parent {
                let g = <Flex as ModuleOps<Flex>>::linear_bias_backward(grad);
                grads.register::<Flex>(node.id, g);
            }
            match grad_x {
                Some(g) if i == 0 => {
                    if let Some(node) = x_parent {
                        grads.register::<Flex>(node.id, g);
                    }
                    return;
                }
                Some(g) => grad = g,
                // Nothing before this layer takes a gradient.
                None => return,
            }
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

    /// Guards every MLP and the heads after them (SA's skill FFN, decoder and critic, PPO's and
    /// DAC's bodies): the one node's values and the gradients of the input and of every weight
    /// and bias equal the separate ops' (`fused::linear`, then the activation, per layer) bit
    /// for bit, for tanh and relu, one to four layers, with and without a head, and with the
    /// input tracked or not.
    #[test]
    fn fused_chain_equals_the_layer_nodes_bit_for_bit() {
        let device = Device::flex().autodiff();
        let mut rng = seeded(23, 0);
        for (rows, sizes) in [
            (1, vec![3, 4]),
            (64, vec![57, 64, 64, 1]),
            (64, vec![17, 64, 64, 6]),
            (5, vec![8, 16, 16, 16, 2]),
        ] {
            let layers: Vec<Linear> = sizes
                .windows(2)
                .map(|w| linear(w[0], w[1], Init::TorchDefault, &mut rng, &device))
                .collect();
            let d_in = sizes[0];
            let mut v: Vec<f32> = (0..rows * d_in)
                .map(|_| standard_normal(&mut rng) as f32)
                .collect();
            v[..d_in].iter_mut().for_each(|v| *v = 0.0);
            let x0 = Tensor::<2>::from_data(TensorData::new(v, [rows, d_in]), &device);
            for act in [Activation::Tanh, Activation::Relu] {
                for head in [false, true] {
                    for tracked_input in [true, false] {
                        let k = layers.len();
                        let chain_of: Vec<(&Linear, Option<Activation>)> = layers
                            .iter()
                            .enumerate()
                            .map(|(i, l)| (l, (!(head && i + 1 == k)).then_some(act)))
                            .collect();
                        let run = |fused: bool| {
                            let x0 = match tracked_input {
                                true => x0.clone().require_grad(),
                                false => x0.clone(),
                            };
                            let x = x0.clone().mul_scalar(1.5);
                            let y = match fused {
                                true => chain(x, &chain_of),
                                // A node per layer and one per activation.
                                false => chain_of.iter().fold(x, |x, &(l, a)| match a {
                                    Some(a) => a.apply(super::super::linear(l, x)),
                                    None => super::super::linear(l, x),
                                }),
                            };
                            let grads = (y.clone() * y.clone()).sum().backward();
                            let grad = |t: Tensor<2>| t.grad(&grads).map(bits);
                            let params: Vec<_> = layers
                                .iter()
                                .map(|l| {
                                    let b = l.bias.as_ref().and_then(|b| b.val().grad(&grads));
                                    (grad(l.weight.val()), b.map(bits))
                                })
                                .collect();
                            (bits(y), grad(x0), params)
                        };
                        let (fused, unfused) = (run(true), run(false));
                        let what = format!("{act:?}, head {head}, {rows} x {sizes:?}");
                        assert_eq!(fused.1.is_some(), tracked_input, "input gradient, {what}");
                        assert!(fused.2.iter().all(|(w, b)| w.is_some() && b.is_some()));
                        assert_eq!(fused.0, unfused.0, "values, {what}");
                        assert_eq!(fused.1, unfused.1, "input gradient, {what}");
                        assert_eq!(fused.2, unfused.2, "parameter gradients, {what}");
                    }
                }
            }
        }
    }
}
