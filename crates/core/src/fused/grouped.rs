//! The option networks' layer at one option per row: `act(x_i W_{g_i} + b_{g_i})` for `x [B,
//! in]`, M weights `w [M, in, out]` and a group `g_i` per row, recorded as one autodiff node.
//!
//! The option baselines' losses read each option's MLP at one option per row (the policy at
//! `o_t`, the termination at `o_{t-1}` or `o_t`), but [`super::stacked_linear`] runs all M on
//! every row and the loss picks one: M times the products, and in the backward M - 1 of them
//! multiplied by a zero gradient. Here each group's rows go through their own option's weights
//! alone, one `gemm` call per group, and the backward runs the three products on the group's
//! rows only: `g W^T`, `x^T g` and the bias's column sums. That is the same arithmetic less the
//! zeros, but not the same bits: gemm picks its kernel and its packing by the number of rows
//! (a group's, here, against the whole minibatch's), and some of those paths sum a row's
//! products in another order. So values and gradients equal the stacked layer's followed by the
//! pick up to float rounding (`fused_grouped_linear_equals_the_stacked_layer_and_the_pick`).

use super::linear_act::Gate;
use super::{AdFloat, default_autodiff, f32_tensor, record, values};
use crate::nn::Activation;
use crate::plain::matmul_strided;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops};
use burn::backend::{Autodiff, Flex};
use burn::tensor::{Int, Shape, Tensor, TensorData};
use std::sync::Arc;

/// Which of M groups each of B rows belongs to, with the rows sorted by group once (stable: a
/// group's rows in their order), for every layer of a minibatch.
#[derive(Debug, Clone)]
pub struct Groups {
    inner: Arc<GroupsInner>,
}

#[derive(Debug)]
struct GroupsInner {
    of_row: Vec<usize>,
    /// The rows, group by group.
    order: Vec<usize>,
    /// Group `g`'s rows are `order[starts[g]..starts[g + 1]]`.
    starts: Vec<usize>,
}

impl Groups {
    /// `of_row[i]`: row `i`'s group, below `m`.
    ///
    /// # Panics
    /// If a group is `m` or more (the callers' option indices are in range by construction).
    pub fn new(of_row: Vec<usize>, m: usize) -> Self {
        let mut counts = vec![0usize; m + 1];
        for &g in &of_row {
            assert!(g < m, "Groups: row group {g} with {m} groups");
            counts[g + 1] += 1;
        }
        for g in 0..m {
            counts[g + 1] += counts[g];
        }
        let starts = counts;
        let mut next = starts.clone();
        let mut order = vec![0usize; of_row.len()];
        for (i, &g) in of_row.iter().enumerate() {
            order[next[g]] = i;
            next[g] += 1;
        }
        Self {
            inner: Arc::new(GroupsInner {
                of_row,
                order,
                starts,
            }),
        }
    }

    /// From per-row indices (`i64`, as the algorithms store options).
    ///
    /// # Panics
    /// If an index is negative or `m` or more.
    pub fn from_i64(of_row: &[i64], m: usize) -> Self {
        let rows = of_row
            .iter()
            .map(|&g| usize::try_from(g).unwrap_or(usize::MAX))
            .collect();
        Self::new(rows, m)
    }

    /// The number of rows.
    pub fn len(&self) -> usize {
        self.inner.of_row.len()
    }

    /// Whether there are no rows.
    pub fn is_empty(&self) -> bool {
        self.inner.of_row.is_empty()
    }

    /// The number of groups.
    pub fn count(&self) -> usize {
        self.inner.starts.len() - 1
    }

    /// Each row's group.
    pub fn of_row(&self) -> &[usize] {
        &self.inner.of_row
    }

    /// Group `g`'s rows, in order.
    fn rows(&self, g: usize) -> &[usize] {
        let s = &self.inner.starts;
        &self.inner.order[s[g]..s[g + 1]]
    }

    /// The groups as an index tensor `[B]`.
    pub fn tensor(&self, device: &burn::tensor::Device) -> Tensor<1, Int> {
        let v: Vec<i64> = self.inner.of_row.iter().map(|&g| g as i64).collect();
        let b = v.len();
        Tensor::from_data(TensorData::new(v, [b]), device)
    }
}

/// `act(x_i w[g_i] + b[g_i])` per row for `x [B, in]`, `w [M, in, out]`, `b [M, 1, out]`:
/// `[B, out]`. One recorded node on the autodiff flex device; elsewhere the stacked layer on
/// every row and the pick ([`grouped_linear_formula`]).
///
/// # Panics
/// If `groups` is not of `B` rows in `M` groups, or `x` is not `in` wide.
pub fn grouped_linear(
    x: Tensor<2>,
    w: &Tensor<3>,
    b: &Tensor<3>,
    groups: &Groups,
    activation: Option<Activation>,
) -> Tensor<2> {
    let ([rows, d_in], [m, w_in, _]) = (x.dims(), w.dims());
    assert!(
        rows == groups.len() && m == groups.count() && d_in == w_in,
        "grouped_linear: {} rows in {} groups for a [{rows}, {d_in}] input and [{m}, {w_in}, _] \
         weights",
        groups.len(),
        groups.count()
    );
    if default_autodiff(&x) {
        let prim = |t: &Tensor<3>| t.clone().try_into_primitive::<Autodiff<Flex>>().ok();
        if let (Ok(xp), Some(wp), Some(bp)) = (
            x.clone().try_into_primitive::<Autodiff<Flex>>(),
            prim(w),
            prim(b),
        ) {
            let out = recorded(xp, wp, bp, groups, activation);
            return Tensor::from_primitive::<Autodiff<Flex>>(out);
        }
    }
    grouped_linear_formula(x, w, b, groups, activation)
}

/// [`grouped_linear`] as burn ops: every row through all M layers ([`super::stacked_linear`]),
/// then each row's own group picked.
pub fn grouped_linear_formula(
    x: Tensor<2>,
    w: &Tensor<3>,
    b: &Tensor<3>,
    groups: &Groups,
    activation: Option<Activation>,
) -> Tensor<2> {
    let [rows, _] = x.dims();
    let out = super::stacked_linear(x.unsqueeze_dim::<3>(0), w, b, activation); // [M, B, out]
    let [m, _, d_out] = out.dims();
    let device = out.device();
    // Row i of group g sits at (g, i) in the stacked output; flattened, at g * B + i.
    let at: Vec<i64> = (0..rows)
        .map(|i| (groups.of_row()[i] * rows + i) as i64)
        .collect();
    out.reshape([m * rows, d_out])
        .select(0, Tensor::from_data(TensorData::new(at, [rows]), &device))
}

fn recorded(
    x: AdFloat,
    w: AdFloat,
    b: AdFloat,
    groups: &Groups,
    activation: Option<Activation>,
) -> AdFloat {
    let (x_tracked, w_tracked) = (x.is_tracked(), w.is_tracked());
    let ((x, x_node), (w, w_node), (b, b_node)) = (x.into_parts(), w.into_parts(), b.into_parts());
    let w_shape = w.layout().shape().clone();
    let (d_in, d_out) = (w_shape[1], w_shape[2]);
    let (xv, wv, bv) = (values(x), values(w), values(b));
    let n = groups.len();
    let mut pre = vec![0f32; n * d_out];
    // Each group's rows, gathered: the product's input, kept where the weights take a gradient.
    let mut x_sorted = Vec::with_capacity(n * d_in);
    for g in 0..groups.count() {
        let rows = groups.rows(g);
        if rows.is_empty() {
            continue;
        }
        let start = x_sorted.len();
        for &r in rows {
            x_sorted.extend_from_slice(&xv[r * d_in..(r + 1) * d_in]);
        }
        let w_g = &wv[g * d_in * d_out..(g + 1) * d_in * d_out];
        let (k, x_rows) = (d_in as isize, &x_sorted[start..]);
        let y = matmul_strided(
            x_rows,
            rows.len(),
            d_in,
            (k, 1),
            w_g,
            d_out,
            (d_out as isize, 1),
        );
        let b_g = &bv[g * d_out..(g + 1) * d_out];
        for (j, &r) in rows.iter().enumerate() {
            let (dst, src) = (&mut pre[r * d_out..(r + 1) * d_out], &y[j * d_out..]);
            for ((p, y), b) in dst.iter_mut().zip(src).zip(b_g) {
                *p = y + b;
            }
        }
    }
    let pre = f32_tensor(pre, Shape::new([n, d_out]));
    let (gate, out) = match activation {
        Some(activation) => {
            let (gate, out) = Gate::forward(activation, pre);
            (Some(gate), out)
        }
        None => (None, pre),
    };
    let state = GroupedState {
        x_sorted: w_tracked.then_some(x_sorted),
        w: x_tracked.then_some(wv),
        groups: groups.clone(),
        dims: (d_in, d_out),
        gate,
    };
    record(GroupedLinear, [x_node, w_node, b_node], state, out)
}

#[derive(Debug)]
struct GroupedLinear;

#[derive(Debug, Clone)]
struct GroupedState {
    /// The input rows in group order, where the weights take a gradient.
    x_sorted: Option<Vec<f32>>,
    /// The weights' values, where the input takes a gradient.
    w: Option<Vec<f32>>,
    groups: Groups,
    dims: (usize, usize),
    gate: Option<Gate>,
}

impl Backward<Flex, 3> for GroupedLinear {
    type State = GroupedState;

    fn backward(self, ops: Ops<Self::State, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
        let GroupedState {
            x_sorted,
            w,
            groups,
            dims: (d_in, d_out),
            gate,
        } = ops.state;
        let grad = grads.consume::<Flex>(&ops.node);
        let grad = match gate {
            Some(gate) => gate.backward(grad),
            None => grad,
        };
        let grad = values(grad);
        let [x_parent, w_parent, b_parent] = ops.parents;
        let (m, n) = (groups.count(), groups.len());
        // Each group's rows of the gradient, gathered.
        let mut g_sorted = Vec::with_capacity(n * d_out);
        let mut spans = Vec::with_capacity(m);
        for g in 0..m {
            let start = g_sorted.len();
            for &r in groups.rows(g) {
                g_sorted.extend_from_slice(&grad[r * d_out..(r + 1) * d_out]);
            }
            spans.push(start..g_sorted.len());
        }
        // The bias first, as the stacked layer's add registers it: column sums over the rows.
        if let Some(node) = b_parent {
            let mut db = vec![0f32; m * d_out];
            for (g, span) in spans.iter().enumerate() {
                let sum = &mut db[g * d_out..(g + 1) * d_out];
                for row in g_sorted[span.clone()].chunks(d_out) {
                    sum.iter_mut().zip(row).for_each(|(s, v)| *s += v);
                }
            }
            grads.register::<Flex>(node.id, f32_tensor(db, Shape::new([m, 1, d_out])));
        }
        // The input: g W^T per group, back in row order.
        if let (Some(node), Some(w)) = (x_parent, w) {
            let mut dx = vec![0f32; n * d_in];
            for (g, span) in spans.iter().enumerate() {
                let rows = groups.rows(g);
                if rows.is_empty() {
                    continue;
                }
                let w_g = &w[g * d_in * d_out..(g + 1) * d_in * d_out];
                // W^T [out, in] read from W [in, out]: row stride 1, column stride `out`.
                let v = matmul_strided(
                    &g_sorted[span.clone()],
                    rows.len(),
                    d_out,
                    (d_out as isize, 1),
                    w_g,
                    d_in,
                    (1, d_out as isize),
                );
                for (j, &r) in rows.iter().enumerate() {
                    dx[r * d_in..(r + 1) * d_in].copy_from_slice(&v[j * d_in..(j + 1) * d_in]);
                }
            }
            grads.register::<Flex>(node.id, f32_tensor(dx, Shape::new([n, d_in])));
        }
        // The weights: x^T g per group (zeros for a group without rows).
        if let (Some(node), Some(x)) = (w_parent, x_sorted) {
            let mut dw = vec![0f32; m * d_in * d_out];
            let mut offset = 0;
            for (g, span) in spans.iter().enumerate() {
                let k = groups.rows(g).len();
                if k == 0 {
                    continue;
                }
                // x^T [in, k] read from the group's rows [k, in]: row stride 1, column stride
                // `in`.
                let v = matmul_strided(
                    &x[offset..offset + k * d_in],
                    d_in,
                    k,
                    (1, d_in as isize),
                    &g_sorted[span.clone()],
                    d_out,
                    (d_out as isize, 1),
                );
                dw[g * d_in * d_out..(g + 1) * d_in * d_out].copy_from_slice(&v);
                offset += k * d_in;
            }
            grads.register::<Flex>(node.id, f32_tensor(dw, Shape::new([m, d_in, d_out])));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::to_vec;
    use crate::rng::{seeded, standard_normal};
    use burn::tensor::Device;

    /// Guards the option baselines' updates at one option per row: the grouped layer's values
    /// and the gradients of its input, weights and biases equal the stacked layer on every row
    /// followed by the pick (burn's ops) to float rounding, with and without an activation, for
    /// a group of one row, an empty group, and a minibatch's and an observation's sizes.
    #[test]
    fn fused_grouped_linear_equals_the_stacked_layer_and_the_pick() {
        let device = Device::flex().autodiff();
        let mut rng = seeded(23, 0);
        let cases = [
            (4, 64, 17, 64),
            (4, 64, 64, 6),
            (16, 20, 64, 1),
            (4, 7, 348, 64),
        ];
        let gates = [None, Some(Activation::Tanh), Some(Activation::Relu)];
        for ((m, rows, d_in, d_out), act) in cases.into_iter().flat_map(|c| gates.map(|g| (c, g))) {
            let mut draw = |shape: Vec<usize>| {
                let n = shape.iter().product();
                let v: Vec<f32> = (0..n).map(|_| standard_normal(&mut rng) as f32).collect();
                TensorData::new(v, shape)
            };
            let x0 = Tensor::<2>::from_data(draw(vec![rows, d_in]), &device).require_grad();
            let w = Tensor::<3>::from_data(draw(vec![m, d_in, d_out]), &device).require_grad();
            let b = Tensor::<3>::from_data(draw(vec![m, 1, d_out]), &device).require_grad();
            // Group 1 left empty; row 0 alone in the last group.
            let of_row: Vec<usize> = (0..rows)
                .map(|i| {
                    if i == 0 {
                        m - 1
                    } else {
                        [0, 2, 0, 3][i % 4] % (m - 1)
                    }
                })
                .collect();
            let groups = Groups::new(of_row, m);
            let run = |fused: bool| {
                let x = crate::fused::tanh(x0.clone());
                let out = if fused {
                    grouped_linear(x, &w, &b, &groups, act)
                } else {
                    grouped_linear_formula(x, &w, &b, &groups, act)
                };
                let loss = (out.clone() * out.clone()).sum();
                let grads = loss.backward();
                let values = |t: Option<Vec<f32>>| t.unwrap_or_default();
                [
                    to_vec(out),
                    values(x0.grad(&grads).map(to_vec)),
                    values(w.grad(&grads).map(to_vec)),
                    values(b.grad(&grads).map(to_vec)),
                ]
            };
            let (f, u) = (run(true), run(false));
            let names = [
                "values",
                "input gradient",
                "weight gradient",
                "bias gradient",
            ];
            for ((what, f), u) in names.iter().zip(&f).zip(&u) {
                assert!(!f.is_empty() && f.len() == u.len(), "{what}");
                let scale = u.iter().fold(1f32, |s, v| s.max(v.abs()));
                for (i, (a, e)) in f.iter().zip(u).enumerate() {
                    assert!(
                        (a - e).abs() <= 1e-5 * scale,
                        "{what}[{i}]: {a} against {e}, m = {m}, {rows} x {d_in} -> {d_out}, {act:?}"
                    );
                }
            }
            // The empty group takes no gradient.
            let dw = &f[2][d_in * d_out..2 * d_in * d_out];
            assert!(dw.iter().all(|v| *v == 0.0), "group 1's weight gradient");
        }
    }

    /// Guards against a minibatch's groups reaching a layer of another size: a clear panic,
    /// not an index past the stacked output.
    #[test]
    #[should_panic(expected = "grouped_linear: 3 rows in 4 groups")]
    fn grouped_linear_rejects_groups_of_another_shape() {
        let device = Device::flex().autodiff();
        let x = Tensor::<2>::zeros([5, 2], &device);
        let (w, b) = (
            Tensor::<3>::zeros([4, 2, 3], &device),
            Tensor::<3>::zeros([4, 1, 3], &device),
        );
        grouped_linear(x, &w, &b, &Groups::new(vec![0, 1, 3], 4), None);
    }
}
