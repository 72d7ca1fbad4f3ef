//! What one burn op costs at the sizes of these networks, against the same arithmetic in plain
//! Rust: the floor under an update's minibatch step (docs/benchmarks.md, "burn's per-op cost").
//!
//! ```text
//! cargo build --workspace --example op_cost && RAYON_NUM_THREADS=1 target/debug/examples/op_cost
//! ```
//!
//! For each size it times an element-wise add and a linear layer (`x W + b`, `W` of 64 x 64):
//! on burn-flex's plain device, in plain Rust (`sa_core::plain`, the same gemm call for the
//! layer), and on the autodiff device, where a chain of 50 such ops is recorded and then
//! differentiated: the forward's cost per op (recording included) and the backward's. Then
//! the tanh gate, with its sigmoid's `expf` per element and on `sa_core::expf`'s lanes; and
//! the layer recorded as one node (`sa_core::fused::linear`).

use burn::nn::Linear;
use burn::tensor::{Device, Tensor, TensorData};
use sa_core::nn::{Activation, Init, linear};
use sa_core::plain::PlainLinear;
use sa_core::rng::seeded;
use std::hint::black_box;
use std::time::Instant;

/// Ops per timing loop, and ops per recorded chain on the autodiff device.
const OPS: usize = 20_000;
const CHAIN: usize = 50;

fn main() {
    let flex = Device::flex();
    let autodiff = flex.clone().autodiff();
    println!(
        "| op | rows x cols | burn-flex (us) | plain Rust (us) | autodiff forward (us) | autodiff backward (us) |"
    );
    println!("|---|---|---:|---:|---:|---:|");
    for rows in [1, 64] {
        let cols = 64;
        let data: Vec<f32> = (0..rows * cols)
            .map(|i| (i % 7) as f32 * 0.1 - 0.3)
            .collect();
        let x =
            |dev: &Device| Tensor::<2>::from_data(TensorData::new(data.clone(), [rows, cols]), dev);

        let flex_add = per_op(|| {
            let (a, mut y) = (x(&flex), x(&flex));
            for _ in 0..OPS {
                y = y + a.clone();
            }
            black_box(y.into_data());
        });
        let plain_add = per_op(|| {
            let mut y = data.clone();
            for _ in 0..OPS {
                y = y.iter().zip(&data).map(|(a, b)| a + b).collect();
            }
            black_box(y);
        });
        let (fwd, bwd) = chain(x(&autodiff), |y, a| y + a);
        row("add", rows, cols, flex_add, plain_add, fwd, bwd);

        let mut rng = seeded(1, 1);
        let layer = linear(cols, cols, Init::Orthogonal { gain: 0.5 }, &mut rng, &flex);
        let plain = PlainLinear::new(&layer);
        let flex_linear = per_op(|| {
            let mut y = x(&flex);
            for _ in 0..OPS {
                y = layer.forward(y);
            }
            black_box(y.into_data());
        });
        let plain_linear = per_op(|| {
            let mut y = data.clone();
            for _ in 0..OPS {
                y = plain.forward(&y, rows);
            }
            black_box(y);
        });
        let layer_ad: Linear = linear(
            cols,
            cols,
            Init::Orthogonal { gain: 0.5 },
            &mut rng,
            &autodiff,
        );
        let (fwd, bwd) = chain(x(&autodiff), |y, _| layer_ad.forward(y));
        row(
            "linear 64 -> 64",
            rows,
            cols,
            flex_linear,
            plain_linear,
            fwd,
            bwd,
        );
        // The same layer recorded as burn-autodiff's one linear node (`sa_core::fused::linear`)
        // instead of burn-dispatch's matrix product, bias reshape and add.
        let (fwd, bwd) = chain(x(&autodiff), |y, _| sa_core::fused::linear(&layer_ad, y));
        let name = "linear 64 -> 64, one node";
        row(name, rows, cols, flex_linear, plain_linear, fwd, bwd);

        // tanh as `2 sigmoid(2x) - 1`: burn-flex's four kernels (its sigmoid calls the C
        // library's `expf` per element); in plain Rust per element with that `expf`, and on
        // `sa_core::expf`'s vector lanes (the same bits); recorded as `sa_core::fused::tanh`.
        let flex_tanh = per_op(|| {
            let mut y = x(&flex);
            for _ in 0..OPS {
                y = sa_core::fused::unfused_tanh(y);
            }
            black_box(y.into_data());
        });
        let scalar_tanh = per_op(|| {
            let mut y = data.clone();
            for _ in 0..OPS {
                for v in y.iter_mut() {
                    let z = *v * 2.0;
                    let s = if z >= 0.0 {
                        1.0 / (1.0 + (-z).exp())
                    } else {
                        let e = z.exp();
                        e / (1.0 + e)
                    };
                    *v = s * 2.0 - 1.0;
                }
            }
            black_box(y);
        });
        let vector_tanh = per_op(|| {
            let mut y = data.clone();
            for _ in 0..OPS {
                sa_core::plain::activate(&mut y, Activation::Tanh);
            }
            black_box(y);
        });
        let (fwd, bwd) = chain(x(&autodiff), |y, _| sa_core::nn::tanh(y));
        let name = "tanh, plain: per element with libm's expf";
        row(name, rows, cols, flex_tanh, scalar_tanh, fwd, bwd);
        let name = "tanh, plain: sa_core::expf lanes";
        row(name, rows, cols, flex_tanh, vector_tanh, fwd, bwd);
    }
}

/// Seconds per op of `run`, which performs `OPS` ops.
fn per_op(run: impl Fn()) -> f64 {
    run(); // warm-up
    let t = Instant::now();
    run();
    t.elapsed().as_secs_f64() / OPS as f64
}

/// Chains of `CHAIN` ops `y = op(y, a)` from a tensor that requires a gradient, summed, then
/// differentiated: seconds per op of the forward (with its recording) and of the backward.
fn chain(a: Tensor<2>, op: impl Fn(Tensor<2>, Tensor<2>) -> Tensor<2>) -> (f64, f64) {
    let a = a.require_grad();
    let (mut fwd, mut bwd) = (0.0, 0.0);
    let chains = OPS / CHAIN;
    for _ in 0..chains {
        let t = Instant::now();
        let mut y = a.clone();
        for _ in 0..CHAIN {
            y = op(y, a.clone());
        }
        let loss = y.sum();
        let t1 = Instant::now();
        black_box(loss.backward());
        fwd += (t1 - t).as_secs_f64();
        bwd += t1.elapsed().as_secs_f64();
    }
    let ops = (chains * CHAIN) as f64;
    (fwd / ops, bwd / ops)
}

fn row(op: &str, rows: usize, cols: usize, flex: f64, plain: f64, fwd: f64, bwd: f64) {
    let us = |s: f64| s * 1e6;
    println!(
        "| {op} | {rows} x {cols} | {:.2} | {:.3} | {:.2} | {:.2} |",
        us(flex),
        us(plain),
        us(fwd),
        us(bwd)
    );
}
