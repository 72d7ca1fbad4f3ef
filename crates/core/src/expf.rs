//! `e^x` and the logistic sigmoid over slices of `f32`, eight lanes at a time, with the values of
//! glibc's `expf` bit for bit.
//!
//! burn-flex's `sigmoid` (and so [`crate::nn::tanh`], `2 sigmoid(2x) - 1`) calls the scalar
//! `expf` of the C library once per element, through a closure the loop cannot vectorise: in a
//! profile of flat PPO on HalfCheetah-v5 the sigmoid inside the tanh gates was 14 % of the run
//! (docs/benchmarks.md). glibc's `expf` (the algorithm of ARM's optimized-routines) computes in
//! double precision: `x / ln 2 = k / 32 + r` with `|r| <= 1/64`, `2^(k/32)` from a 32-entry table,
//! `2^r` from a cubic, one rounding to `f32` at the end. Every step is an IEEE operation, so the
//! same steps on AVX2 lanes (the table read by a gather, the multiply-adds fused exactly where
//! glibc's x86-64 FMA build fuses them) give the same bits. [`exp_in_place`] and
//! [`sigmoid_in_place`] take that path on CPUs with AVX2 and FMA and call `f32::exp` per element
//! elsewhere. `exp_equals_the_c_librarys_expf` checks that the two agree (every input where `e^x`
//! is not 1 or saturated, a sample of the rest), `exp_equals_expf_on_all_2_32_floats` (ignored:
//! 46 s) on all 2^32 inputs.

/// `e^x` of every element, in place.
pub fn exp_in_place(xs: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if vector_path() {
        // SAFETY: the CPU has AVX2 and FMA (checked just now).
        unsafe { x86::exp_slice(xs) };
        return;
    }
    for x in xs.iter_mut() {
        *x = x.exp();
    }
}

/// burn-flex's logistic sigmoid of every element, in place: `1 / (1 + e^-x)` for `x >= 0`,
/// `e^x / (1 + e^x)` otherwise, in `f32`, with [`exp_in_place`]'s `e^x`.
pub fn sigmoid_in_place(xs: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if vector_path() {
        // SAFETY: as above.
        unsafe { x86::sigmoid_slice(xs) };
        return;
    }
    for x in xs.iter_mut() {
        *x = sigmoid_scalar(*x, f32::exp);
    }
}

/// The sigmoid of one value (the rollout's batch-of-one path), the same as [`sigmoid_in_place`].
pub fn sigmoid(x: f32) -> f32 {
    let mut v = [x];
    sigmoid_in_place(&mut v);
    v[0]
}

/// burn-flex's formula around an `exp`.
fn sigmoid_scalar(x: f32, exp: impl Fn(f32) -> f32) -> f32 {
    if x >= 0.0 {
        1.0 / (1.0 + exp(-x))
    } else {
        let e = exp(x);
        e / (1.0 + e)
    }
}

/// Whether [`exp_in_place`] runs on AVX2 lanes here (the check is cached by std).
pub fn vector_path() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// glibc's `__exp2f_data`: `T[i] = bits(2^(i/32)) - (i << 47)`, so that adding `k << 47` to
/// `T[k % 32]` gives the bits of `2^(k/32)`.
const TABLE: [u64; 32] = [
    0x3ff0000000000000,
    0x3fefd9b0d3158574,
    0x3fefb5586cf9890f,
    0x3fef9301d0125b51,
    0x3fef72b83c7d517b,
    0x3fef54873168b9aa,
    0x3fef387a6e756238,
    0x3fef1e9df51fdee1,
    0x3fef06fe0a31b715,
    0x3feef1a7373aa9cb,
    0x3feedea64c123422,
    0x3feece086061892d,
    0x3feebfdad5362a27,
    0x3feeb42b569d4f82,
    0x3feeab07dd485429,
    0x3feea47eb03a5585,
    0x3feea09e667f3bcd,
    0x3fee9f75e8ec5f74,
    0x3feea11473eb0187,
    0x3feea589994cce13,
    0x3feeace5422aa0db,
    0x3feeb737b0cdc5e5,
    0x3feec49182a3f090,
    0x3feed503b23e255d,
    0x3feee89f995ad3ad,
    0x3feeff76f2fb5e47,
    0x3fef199bdd85529c,
    0x3fef3720dcef9069,
    0x3fef5818dcfba487,
    0x3fef7c97337b9b5f,
    0x3fefa4afa2a490da,
    0x3fefd0765b6e4540,
];
/// `32 / ln 2`.
const INV_LN2_N: u64 = 0x40471547652b82fe;
/// `1.5 * 2^52`: adding it rounds to an integer, ties to even.
const SHIFT: u64 = 0x4338000000000000;
/// The cubic for `2^(r/32)`: `C0 r^3 + C1 r^2 + C2 r + 1`.
const C: [u64; 3] = [0x3ebc6af84b912394, 0x3f2ebfce50fac4f3, 0x3f962e42ff0c52d6];

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{C, INV_LN2_N, SHIFT, TABLE};
    use std::arch::x86_64::*;

    /// `|x| >= 88`, infinities and NaN take glibc's special cases (one element at a time).
    fn special(x: f32) -> bool {
        (x.to_bits() >> 20) & 0x7ff > 0x42a
    }

    /// glibc's special cases, for the elements [`special`] picks: the formula below for those
    /// in range, saturated results (with the same underflow rounding) outside.
    #[target_feature(enable = "avx2,fma")]
    fn exp_one(x: f32) -> f32 {
        if special(x) {
            if x == f32::NEG_INFINITY {
                return 0.0;
            }
            if (x.to_bits() >> 20) & 0x7ff > 0x7f7 {
                return x + x; // +inf, NaN
            }
            if x > f32::from_bits(0x42b17217) {
                return f32::INFINITY; // x > ln(2^128)
            }
            if x < f32::from_bits(0xc2cff1b4) {
                return 0.0; // x < ln(2^-150)
            }
            if x < f32::from_bits(0xc2ce8ecf) {
                // x < ln(2^-149): glibc's `__math_may_uflowf`, 0x1.4p-75f squared.
                let y = f32::from_bits(0x1a20_0000);
                return y * y;
            }
        }
        _mm256_cvtss_f32(exp8(_mm256_set1_ps(x)))
    }

    /// `e^x` of four lanes, none of them special: glibc's steps, lane by lane.
    #[target_feature(enable = "avx2,fma")]
    fn exp4(xd: __m256d) -> __m256d {
        let inv_ln2_n = _mm256_set1_pd(f64::from_bits(INV_LN2_N));
        let shift = _mm256_set1_pd(f64::from_bits(SHIFT));
        // x * 32/ln2 = k + r: k rounded to an integer (in the low bits of kd's pattern).
        let kd = _mm256_fmadd_pd(inv_ln2_n, xd, shift);
        let ki = _mm256_castpd_si256(kd);
        let kd = _mm256_sub_pd(kd, shift);
        let r = _mm256_fmsub_pd(inv_ln2_n, xd, kd);
        // s = 2^(k/32) = T[k % 32] + (k << 47)
        let index = _mm256_and_si256(ki, _mm256_set1_epi64x(31));
        // SAFETY: every index is in 0..32, inside TABLE.
        let t = unsafe { _mm256_i64gather_epi64::<8>(TABLE.as_ptr() as *const i64, index) };
        let s = _mm256_castsi256_pd(_mm256_add_epi64(t, _mm256_slli_epi64::<47>(ki)));
        let c = |i: usize| _mm256_set1_pd(f64::from_bits(C[i]));
        let z = _mm256_fmadd_pd(r, c(0), c(1));
        let r2 = _mm256_mul_pd(r, r);
        let y = _mm256_fmadd_pd(r, c(2), _mm256_set1_pd(1.0));
        let y = _mm256_fmadd_pd(z, r2, y);
        _mm256_mul_pd(y, s)
    }

    /// `e^x` of eight lanes, none of them special (two halves in double precision).
    #[target_feature(enable = "avx2,fma")]
    fn exp8(x: __m256) -> __m256 {
        let lo = exp4(_mm256_cvtps_pd(_mm256_castps256_ps128(x)));
        let hi = exp4(_mm256_cvtps_pd(_mm256_extractf128_ps::<1>(x)));
        _mm256_set_m128(_mm256_cvtpd_ps(hi), _mm256_cvtpd_ps(lo))
    }

    /// Whether any of eight lanes needs [`exp_one`]'s special cases ([`special`]).
    #[target_feature(enable = "avx2,fma")]
    fn any_special(x: __m256) -> bool {
        let top = _mm256_and_si256(
            _mm256_srli_epi32::<20>(_mm256_castps_si256(x)),
            _mm256_set1_epi32(0x7ff),
        );
        _mm256_movemask_epi8(_mm256_cmpgt_epi32(top, _mm256_set1_epi32(0x42a))) != 0
    }

    /// # Safety
    /// The CPU has AVX2 and FMA.
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn exp_slice(xs: &mut [f32]) {
        let mut chunks = xs.chunks_exact_mut(8);
        for c in &mut chunks {
            // SAFETY: a chunk of eight f32, read and written unaligned.
            let x = unsafe { _mm256_loadu_ps(c.as_ptr()) };
            if any_special(x) {
                c.iter_mut().for_each(|v| *v = exp_one(*v));
            } else {
                unsafe { _mm256_storeu_ps(c.as_mut_ptr(), exp8(x)) };
            }
        }
        chunks
            .into_remainder()
            .iter_mut()
            .for_each(|v| *v = exp_one(*v));
    }

    /// # Safety
    /// The CPU has AVX2 and FMA.
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn sigmoid_slice(xs: &mut [f32]) {
        let one = _mm256_set1_ps(1.0);
        let mut chunks = xs.chunks_exact_mut(8);
        for c in &mut chunks {
            // SAFETY: a chunk of eight f32, read and written unaligned.
            let x = unsafe { _mm256_loadu_ps(c.as_ptr()) };
            // burn-flex's formula: x >= 0 (false for NaN): 1 / (1 + e^-x); else e^x / (1 + e^x).
            let ge = _mm256_cmp_ps::<_CMP_GE_OQ>(x, _mm256_setzero_ps());
            let neg = _mm256_xor_ps(x, _mm256_set1_ps(-0.0));
            let arg = _mm256_blendv_ps(x, neg, ge);
            if any_special(arg) {
                c.iter_mut().for_each(|v| *v = sigmoid_one(*v));
                continue;
            }
            let e = exp8(arg);
            let y = _mm256_div_ps(_mm256_blendv_ps(e, one, ge), _mm256_add_ps(one, e));
            unsafe { _mm256_storeu_ps(c.as_mut_ptr(), y) };
        }
        chunks
            .into_remainder()
            .iter_mut()
            .for_each(|v| *v = sigmoid_one(*v));
    }

    /// burn-flex's sigmoid of one value with [`exp_one`].
    #[target_feature(enable = "avx2,fma")]
    fn sigmoid_one(x: f32) -> f32 {
        if x >= 0.0 {
            1.0 / (1.0 + exp_one(-x))
        } else {
            let e = exp_one(x);
            e / (1.0 + e)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Compares [`exp_in_place`] with the C library's `expf` and [`sigmoid_in_place`] with
    /// burn-flex's formula around it, bit for bit (NaN inputs give NaN), on the `f32` patterns
    /// `bits` picks, split over the cores; returns the first mismatches.
    fn mismatches(bits: impl Fn(u64) -> Option<u32> + Sync, count: u64) -> Vec<String> {
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get()) as u64;
        let per = count.div_ceil(threads);
        let bits = &bits;
        std::thread::scope(|scope| {
            let handles: Vec<_> = (0..threads)
                .map(|t| {
                    scope.spawn(move || {
                        let mut bad = Vec::new();
                        let (lo, hi) = (t * per, ((t + 1) * per).min(count));
                        // Blocks of 4093: odd lengths, so that the remainder path runs too.
                        for start in (lo..hi).step_by(4093) {
                            let block: Vec<f32> = (start..(start + 4093).min(hi))
                                .filter_map(bits)
                                .map(f32::from_bits)
                                .collect();
                            let (mut e, mut s) = (block.clone(), block.clone());
                            exp_in_place(&mut e);
                            sigmoid_in_place(&mut s);
                            let same = |a: f32, b: f32| {
                                a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
                            };
                            for ((x, e), s) in block.iter().zip(e).zip(s) {
                                if !same(x.exp(), e) && bad.len() < 5 {
                                    bad.push(format!("exp({x:e}) = {e:e}, expf {:e}", x.exp()));
                                }
                                let want = sigmoid_scalar(*x, f32::exp);
                                if !same(want, s) && bad.len() < 5 {
                                    bad.push(format!("sigmoid({x:e}) = {s:e}, want {want:e}"));
                                }
                            }
                        }
                        bad
                    })
                })
                .collect();
            handles
                .into_iter()
                .flat_map(|h| {
                    h.join()
                        .unwrap_or_else(|_| vec!["a thread panicked".into()])
                })
                .collect()
        })
    }

    /// Guards the speed-up's promise of unchanged results: every `f32` with `2^-27 <= |x| <
    /// 2^8` (where `e^x` is neither 1 nor saturated, 587M patterns) and every 4099th pattern
    /// elsewhere, zeros, subnormals, infinities and NaN among them. Where the vector path does not
    /// run, both sides are the scalar call itself. `exp_equals_expf_on_all_2_32_floats` is the
    /// sweep over every pattern (46 s on two cores).
    #[test]
    fn exp_equals_the_c_librarys_expf() {
        assert!(
            !cfg!(all(
                target_arch = "x86_64",
                target_os = "linux",
                target_env = "gnu"
            )) || vector_path(),
            "the machines this project tests on (x86-64 Linux) have AVX2 and FMA"
        );
        // Exponent fields 100..=134 of both signs, in full.
        let (lo, n) = (100u64 << 23, 35u64 << 23);
        let dense = |i: u64| {
            let sign = (i / n) << 31;
            Some((sign | (lo + i % n)) as u32)
        };
        assert_eq!(mismatches(dense, 2 * n), Vec::<String>::new());
        let sparse = |i: u64| Some((i * 4099) as u32);
        let extremes = [
            0u32,
            0x8000_0000,
            1,
            0x7f80_0000,
            0xff80_0000,
            0x7fc0_0000,
            0x42b1_7218,
        ];
        assert_eq!(
            mismatches(sparse, (1 << 32) / 4099 + 1),
            Vec::<String>::new()
        );
        assert_eq!(
            mismatches(|i| Some(extremes[i as usize]), 7),
            Vec::<String>::new()
        );
        assert_eq!(sigmoid(0.0), 0.5);
    }

    #[test]
    #[ignore = "46 s on two cores: run with --ignored after touching expf"]
    fn exp_equals_expf_on_all_2_32_floats() {
        assert_eq!(
            mismatches(|i| Some(i as u32), 1 << 32),
            Vec::<String>::new()
        );
    }
}
