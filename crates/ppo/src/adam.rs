//! Adam (PyTorch's update rule) with a *global* gradient-norm clip, as
//! `torch.nn.utils.clip_grad_norm_` + `torch.optim.Adam` do it.
//!
//! burn's own `GradientClippingConfig::Norm` clips each parameter tensor separately, which is a
//! different (weaker) operation. This optimiser works on one flat buffer: the gradients of all
//! parameters are concatenated (in the module's visit order), the norm is one reduction and one
//! scalar read back, and the moments and the update are one loop over plain numbers for the
//! whole network (the same IEEE operations on the same `f32` values as burn-flex's element-wise
//! kernels, so bit for bit the tensor form it replaced); each parameter takes its slice of the
//! update, in its own buffer where nothing else holds it (`sa_core::nn::minus_values`). The
//! gradients are read straight from their buffers into the flat one (`extend_values`). Small
//! networks are bound by the per-op overhead, so this is far fewer ops than a per-tensor
//! optimiser. A parameter without a gradient in a step is treated as having a zero
//! gradient.

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param, ParamId};
use burn::tensor::Gradients;
use burn::tensor::{Device, Tensor, TensorData};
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

/// The optimiser: flat first and second moments, the step count, and the config.
pub struct Adam {
    pub config: AdamConfig,
    step: u64,
    /// `(m, v)` over all parameters, concatenated in visit order.
    moments: Option<(Vec<f32>, Vec<f32>)>,
    /// Number of elements of each parameter, in visit order (set at the first step).
    sizes: Vec<usize>,
    /// Moments loaded from a checkpoint, taken up at the next step.
    pending: Vec<Option<(Vec<f32>, Vec<f32>)>>,
    /// Parameters that no step moves (a transfer's frozen parts); their moments still update.
    frozen: Vec<ParamId>,
}

/// Adam's state as plain numbers (checkpoints).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AdamState {
    pub step: u64,
    /// Per parameter, in visit order: first and second moments, flattened.
    pub moments: Vec<Option<(Vec<f32>, Vec<f32>)>>,
}

/// Collects every parameter's gradient into one flat buffer, in visit order (zeros where a
/// parameter has none), taking each out of the backward's gradients as burn's
/// `GradientsParams::from_grads` does, without the second map it builds.
struct Gather<'a> {
    grads: &'a mut Gradients,
    flat: Vec<f32>,
    sizes: Vec<usize>,
    /// The gradients' device (the parameters' inner one), from the first parameter.
    device: Option<Device>,
}

impl ModuleVisitor for Gather<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let n = param.shape().num_elements();
        if self.device.is_none() {
            self.device = Some(param.val().inner().device());
        }
        // `grad_remove` is only for tensors that track gradients (as in `from_grads`).
        let grad = match param.is_require_grad() {
            true => param.val().grad_remove(self.grads),
            false => None,
        };
        match grad {
            Some(g) => sa_core::nn::extend_values(&mut self.flat, g),
            None => self.flat.resize(self.flat.len() + n, 0.0),
        }
        self.sizes.push(n);
    }
}

/// Subtracts each parameter's slice of the flat update (none from a frozen one).
struct Apply<'a> {
    update: &'a [f32],
    offset: usize,
    frozen: &'a [ParamId],
}

impl ModuleMapper for Apply<'_> {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let n = param.shape().num_elements();
        let u = &self.update[self.offset..self.offset + n];
        self.offset += n;
        if self.frozen.contains(&param.id) {
            return param;
        }
        let (id, tensor, mapper) = param.consume();
        let require_grad = tensor.is_require_grad();
        let mut p: Tensor<D> = Tensor::from_inner(sa_core::nn::minus_values(tensor.inner(), u));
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
            moments: None,
            sizes: Vec::new(),
            pending: Vec::new(),
            frozen: Vec::new(),
        }
    }

    /// From now on no step moves the parameters `ids` (their values stay bit for bit).
    pub fn freeze(&mut self, ids: Vec<ParamId>) {
        self.frozen = ids;
    }

    pub fn frozen(&self) -> &[ParamId] {
        &self.frozen
    }

    pub fn steps(&self) -> u64 {
        self.step
    }

    /// One optimisation step from the gradients of a loss. Returns the updated module and the
    /// global gradient norm before clipping.
    pub fn step<M: Module>(&mut self, module: M, mut grads: Gradients) -> (M, f64) {
        let mut gather = Gather {
            grads: &mut grads,
            flat: Vec::with_capacity(self.sizes.iter().sum()),
            sizes: Vec::with_capacity(self.sizes.len()),
            device: None,
        };
        module.visit(&mut gather);
        let (g, sizes) = (gather.flat, gather.sizes);
        let Some(device) = gather.device else {
            return (module, 0.0);
        };
        // burn's `square` is `g g`; the norm is burn's sum over the whole flat buffer, so it is
        // the same reduction, in the same order, as over the concatenated gradients it replaced.
        let g2: Vec<f32> = g.iter().map(|g| g * g).collect();
        let g2 = Tensor::<1>::from_data(TensorData::new(g2, [g.len()]), &device);
        let norm = (g2.clone().sum().into_scalar::<f32>() as f64).sqrt();
        let g2 = sa_core::nn::to_vec(g2);
        if !norm.is_finite() {
            // NaN or infinite gradients: leave parameters and moments as they are; the caller
            // sees the norm and stops.
            return (module, norm);
        }
        let scale = match self.config.max_grad_norm {
            // torch: clip_coef = max_norm / (total_norm + 1e-6), clamped to 1.
            Some(max) => (max / (norm + 1e-6)).min(1.0),
            None => 1.0,
        };
        if self.moments.is_none() && !self.pending.is_empty() {
            let (m, v): (Vec<f32>, Vec<f32>) = self
                .pending
                .drain(..)
                .zip(&sizes)
                .flat_map(|(mv, n)| {
                    let (m, v) = mv.unwrap_or_else(|| (vec![0.0; *n], vec![0.0; *n]));
                    m.into_iter().zip(v)
                })
                .unzip();
            if m.len() == g.len() {
                self.moments = Some((m, v));
            }
        }
        let c = self.config;
        self.step += 1;
        let t = self.step as i32;
        // Each scalar rounded to f32 once, as burn's `mul_scalar` and `add_scalar` take it.
        let f = |x: f64| x as f32;
        // m = b1 m + (1 - b1) s g ; v = b2 v + (1 - b2) s^2 g^2   (s: the clip scale)
        let (g_coef, g2_coef) = (
            f((1.0 - c.beta1) * scale),
            f((1.0 - c.beta2) * scale * scale),
        );
        let (m, v) = match self.moments.take() {
            Some((mut m, mut v)) => {
                let (b1, b2) = (f(c.beta1), f(c.beta2));
                lanes::moments(&mut m, &g, b1, g_coef);
                lanes::moments(&mut v, &g2, b2, g2_coef);
                (m, v)
            }
            None => (
                g.iter().map(|g| g * g_coef).collect(),
                g2.iter().map(|g2| g2 * g2_coef).collect(),
            ),
        };
        // p -= lr / (1 - b1^t) * m / (sqrt(v) / sqrt(1 - b2^t) + eps)
        //    = (lr sqrt(1 - b2^t) / (1 - b1^t)) * m / (sqrt(v) + eps sqrt(1 - b2^t))
        let bias1 = 1.0 - c.beta1.powi(t);
        let bias2_sqrt = (1.0 - c.beta2.powi(t)).sqrt();
        let (lr_t, eps_t) = (f(c.lr * bias2_sqrt / bias1), f(c.eps * bias2_sqrt));
        let update = lanes::update(&m, &v, lr_t, eps_t);
        self.moments = Some((m, v));
        self.sizes = sizes;
        let module = module.map(&mut Apply {
            update: &update,
            offset: 0,
            frozen: &self.frozen,
        });
        (module, norm)
    }

    pub fn state(&self) -> AdamState {
        let moments = match &self.moments {
            Some((m, v)) => {
                let mut off = 0;
                self.sizes
                    .iter()
                    .map(|n| {
                        let r = off..off + n;
                        off += n;
                        Some((m[r.clone()].to_vec(), v[r].to_vec()))
                    })
                    .collect()
            }
            None => self.pending.clone(),
        };
        AdamState {
            step: self.step,
            moments,
        }
    }

    /// Restore a saved state (the moments are taken up at the next step).
    pub fn from_state(config: AdamConfig, state: AdamState) -> Self {
        Self {
            config,
            step: state.step,
            moments: None,
            sizes: Vec::new(),
            pending: state.moments,
            frozen: Vec::new(),
        }
    }
}

/// Adam's per-parameter loops, on AVX-512 or AVX2 lanes where the CPU has them. Multiplication, addition,
/// division and the square root are correctly rounded IEEE operations in every vector width,
/// and Rust never fuses a multiply with an add, so the lanes give the scalar loop's bits; the
/// gain is that the scalar build (x86-64's SSE2 baseline) takes the square root one element at
/// a time, which made the update loop 8 % of an SA run.
mod lanes {
    /// `x = x b + g c`, element by element.
    pub fn moments(x: &mut [f32], g: &[f32], b: f32, c: f32) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F (checked above).
            return unsafe { moments_avx512(x, g, b, c) };
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked above).
            return unsafe { moments_avx2(x, g, b, c) };
        }
        moments_any(x, g, b, c)
    }

    /// `m lr / (sqrt(v) + eps)`, element by element.
    pub fn update(m: &[f32], v: &[f32], lr: f32, eps: f32) -> Vec<f32> {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F (checked above).
            return unsafe { update_avx512(m, v, lr, eps) };
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked above).
            return unsafe { update_avx2(m, v, lr, eps) };
        }
        update_any(m, v, lr, eps)
    }

    #[inline(always)]
    fn moments_any(x: &mut [f32], g: &[f32], b: f32, c: f32) {
        x.iter_mut().zip(g).for_each(|(x, g)| *x = *x * b + g * c);
    }

    #[inline(always)]
    fn update_any(m: &[f32], v: &[f32], lr: f32, eps: f32) -> Vec<f32> {
        // A loop into a buffer rather than `collect`, so that the loop is compiled inside the
        // AVX2 function (`collect`'s code is shared, built for the baseline).
        let mut out = vec![0.0; m.len().min(v.len())];
        for ((out, m), v) in out.iter_mut().zip(m).zip(v) {
            *out = m * lr / (v.sqrt() + eps);
        }
        out
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn moments_avx2(x: &mut [f32], g: &[f32], b: f32, c: f32) {
        moments_any(x, g, b, c)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn update_avx2(m: &[f32], v: &[f32], lr: f32, eps: f32) -> Vec<f32> {
        update_any(m, v, lr, eps)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn moments_avx512(x: &mut [f32], g: &[f32], b: f32, c: f32) {
        moments_any(x, g, b, c)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn update_avx512(m: &[f32], v: &[f32], lr: f32, eps: f32) -> Vec<f32> {
        update_any(m, v, lr, eps)
    }

    #[cfg(test)]
    mod tests {
        use super::*;

        /// Guards every algorithm's optimiser step: the vector loops give the scalar loops'
        /// bits, on lengths that leave a tail, with zeros, subnormals and large values.
        #[test]
        fn adam_lanes_equal_the_scalar_loops_bit_for_bit() {
            let mut state = 0x9e37_79b9_7f4a_7c15_u64;
            let mut next = || {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                let unit = (state >> 40) as f32 / (1u64 << 24) as f32;
                (unit - 0.5) * 10f32.powi((state % 13) as i32 - 8)
            };
            for n in [1, 7, 8, 9, 31, 1000, 4099] {
                let mut g: Vec<f32> = (0..n).map(|_| next()).collect();
                g[0] = 0.0;
                if n > 2 {
                    g[1] = f32::MIN_POSITIVE / 8.0;
                    g[2] = -0.0;
                }
                let g2: Vec<f32> = g.iter().map(|g| g * g).collect();
                let (mut m, mut v) = (g.clone(), g2.clone());
                let (mut m_ref, mut v_ref) = (m.clone(), v.clone());
                moments(&mut m, &g, 0.9, 0.1);
                moments(&mut v, &g2, 0.999, 0.001);
                moments_any(&mut m_ref, &g, 0.9, 0.1);
                moments_any(&mut v_ref, &g2, 0.999, 0.001);
                let bits = |x: &[f32]| x.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&m), bits(&m_ref), "first moment, n = {n}");
                assert_eq!(bits(&v), bits(&v_ref), "second moment, n = {n}");
                let (u, u_ref) = (update(&m, &v, 3e-4, 1e-8), update_any(&m, &v, 3e-4, 1e-8));
                assert_eq!(bits(&u), bits(&u_ref), "update, n = {n}");
                assert!(n < 4 || u.iter().any(|u| *u != 0.0));
                // Each width this CPU has, not only the one `update` picks.
                #[cfg(target_arch = "x86_64")]
                for (feature, width) in [("avx2", 8), ("avx512f", 16)] {
                    let has = match width {
                        8 => std::arch::is_x86_feature_detected!("avx2"),
                        _ => std::arch::is_x86_feature_detected!("avx512f"),
                    };
                    if !has {
                        continue;
                    }
                    let (mut m_w, mut v_w) = (g.clone(), g2.clone());
                    // SAFETY: the CPU has the feature (checked above).
                    let u_w = unsafe {
                        match width {
                            8 => {
                                moments_avx2(&mut m_w, &g, 0.9, 0.1);
                                moments_avx2(&mut v_w, &g2, 0.999, 0.001);
                                update_avx2(&m_w, &v_w, 3e-4, 1e-8)
                            }
                            _ => {
                                moments_avx512(&mut m_w, &g, 0.9, 0.1);
                                moments_avx512(&mut v_w, &g2, 0.999, 0.001);
                                update_avx512(&m_w, &v_w, 3e-4, 1e-8)
                            }
                        }
                    };
                    assert_eq!(bits(&m_w), bits(&m_ref), "{feature}: first moment, n = {n}");
                    assert_eq!(
                        bits(&v_w),
                        bits(&v_ref),
                        "{feature}: second moment, n = {n}"
                    );
                    assert_eq!(bits(&u_w), bits(&u_ref), "{feature}: update, n = {n}");
                }
            }
        }
    }
}
