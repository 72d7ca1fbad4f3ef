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
/// longer one is recorded a layer at a time. `recorded` has an arm per length up to it.
const MAX_LAYERS: usize = 4;
const _: () = assert!(
    MAX_LAYERS == 4,
    "fused::chain: one `record` arm per chain length"
);

/// `layers` applied in order to `x`, each followed by its activation (`None`: a head, no
/// activation): one recorded node on the autodiff flex device when every layer has a bias
/// (`fused_chain_equals_the_layer_nodes_bit_for_bit`). A longer chain, or one with a layer
/// without a bias, takes a node per layer (that layer: burn's linear node and the activation's);
/// anywhere else, the separate ops.
pub fn chain(x: Tensor<2>, layers: &[(&Linear, Option<Activation>)]) -> Tensor<2> {
    if default_autodiff(&x)
        && let Some(out) = recorded(&x, layers)
    {
        return Tensor::from_primitive::<Autodiff<Flex>>(out);
    }
    match *layers {
        [(layer, Some(activation))] => activation.apply(super::linear(layer, x)),
        [(layer, None)] => super::linear(layer, x),
        _ => layers
            .iter()
            .fold(x, |x, layer| chain(x, std::slice::from_ref(layer))),
    }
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
        9 => record(Chain, parents::<9>(nodes), steps, h),
        n => unreachable!("fused::chain: {n} parents for at most {MAX_LAYERS} layers"),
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
            // The per-layer node's order: the input's gradient, the weight's, the bias's. The
            // forward kept the weight where the input is tracked, the input where the weight is.
            let grad_x = input_tracked.then(|| {
                let w = w.expect("fused::chain: the weight is kept where the input is tracked");
                <Flex as ModuleOps<Flex>>::linear_x_backward(w, grad.clone())
            });
            if let Some(node) = w_parent {
                let x = x.expect("fused::chain: the input is kept where the weight is tracked");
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
    use burn::module::Module;
    use burn::tensor::{Device, TensorData};

    /// Guards every MLP and the heads after them (SA's skill FFN, decoder and critic, PPO's and
    /// DAC's bodies): the one node's values and the gradients of the input and of every weight
    /// and bias equal the separate ops' (`fused::linear`, then the activation, per layer) bit
    /// for bit, for tanh and relu, one to five layers (five: a node per layer), a layer without
    /// a bias, with and without a head, with the input tracked or not, and with frozen layers
    /// (`no_grad`: none, all, the first, a middle one, the last), whose gradients stay absent.
    #[test]
    fn fused_chain_equals_the_layer_nodes_bit_for_bit() {
        let device = Device::flex().autodiff();
        let mut rng = seeded(23, 0);
        for (rows, sizes, no_bias) in [
            (1, vec![3, 4], None),
            (64, vec![57, 64, 64, 1], None),
            (64, vec![17, 64, 64, 6], Some(1)),
            (5, vec![8, 16, 16, 16, 2], None),
            (3, vec![4, 8, 8, 8, 8, 2], None),
        ] {
            let layers: Vec<Linear> = sizes
                .windows(2)
                .enumerate()
                .map(|(i, w)| {
                    let mut l = linear(w[0], w[1], Init::TorchDefault, &mut rng, &device);
                    if no_bias == Some(i) {
                        l.bias = None;
                    }
                    l
                })
                .collect();
            let k = layers.len();
            let d_in = sizes[0];
            let mut v: Vec<f32> = (0..rows * d_in)
                .map(|_| standard_normal(&mut rng) as f32)
                .collect();
            v[..d_in].iter_mut().for_each(|v| *v = 0.0);
            let x0 = Tensor::<2>::from_data(TensorData::new(v, [rows, d_in]), &device);
            let frozen_sets = [vec![], (0..k).collect(), vec![0], vec![k / 2], vec![k - 1]];
            for act in [Activation::Tanh, Activation::Relu] {
                for head in [false, true] {
                    for tracked_input in [true, false] {
                        for frozen in &frozen_sets {
                            let live: Vec<Linear> = layers
                                .iter()
                                .enumerate()
                                .map(|(i, l)| match frozen.contains(&i) {
                                    true => l.clone().no_grad(),
                                    false => l.clone(),
                                })
                                .collect();
                            let chain_of: Vec<(&Linear, Option<Activation>)> = live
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
                                let tracked = tracked_input || frozen.len() < k;
                                if !tracked {
                                    return (bits(y), None, vec![]);
                                }
                                let grads = (y.clone() * y.clone()).sum().backward();
                                let grad = |t: Tensor<2>| t.grad(&grads).map(bits);
                                let params: Vec<_> = live
                                    .iter()
                                    .map(|l| {
                                        let b = l.bias.as_ref().and_then(|b| b.val().grad(&grads));
                                        (grad(l.weight.val()), b.map(bits))
                                    })
                                    .collect();
                                (bits(y), grad(x0), params)
                            };
                            let (fused, unfused) = (run(true), run(false));
                            let what = format!(
                                "{act:?}, head {head}, {rows} x {sizes:?}, frozen {frozen:?}"
                            );
                            assert_eq!(fused.1.is_some(), tracked_input, "input gradient, {what}");
                            for (i, (w, b)) in fused.2.iter().enumerate() {
                                let live = !frozen.contains(&i);
                                assert_eq!(w.is_some(), live, "weight {i}, {what}");
                                assert_eq!(b.is_some(), live && no_bias != Some(i), "bias {i}");
                            }
                            assert_eq!(fused.0, unfused.0, "values, {what}");
                            assert_eq!(fused.1, unfused.1, "input gradient, {what}");
                            assert_eq!(fused.2, unfused.2, "parameter gradients, {what}");
                        }
                    }
                }
            }
        }
    }
}
