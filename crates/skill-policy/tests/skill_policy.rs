//! The skill policy `P(o_t | s_t, o_hat_{t-1})` in the paper's terms (docs/decisions.md §4.1,
//! Eq. 10-12): shapes, the context table with the start vector, the initialisation convention,
//! the attention of Eq. 11 written out by hand, and where gradients go.

use burn::module::Module;
use burn::tensor::{Device, Int, Tensor, TensorData};
use sa_core::nn::to_vec;
use sa_core::rng::{seeded, uniform};
use sa_skill_policy::{SkillPolicy, SkillPolicyConfig};

const OBS: usize = 3;
const M: usize = 5;
const E: usize = 8;

fn dev() -> Device {
    Device::flex()
}

fn policy(d: &Device) -> SkillPolicy {
    SkillPolicyConfig::new(OBS)
        .with_num_skills(M)
        .with_embed_dim(E)
        .with_hidden(vec![16, 16])
        .with_seed(7)
        .init(d)
}

fn obs(b: usize, seed: u64, d: &Device) -> Tensor<2> {
    let mut rng = seeded(seed, 1);
    let v: Vec<f32> = (0..b * OBS)
        .map(|_| uniform(&mut rng, -2.0, 2.0) as f32)
        .collect();
    Tensor::from_data(TensorData::new(v, [b, OBS]), d)
}

fn skills(v: &[i64], d: &Device) -> Tensor<1, Int> {
    Tensor::from_data(TensorData::new(v.to_vec(), [v.len()]), d)
}

fn rows(t: Tensor<2>) -> Vec<Vec<f32>> {
    let [_, c] = t.dims();
    to_vec(t).chunks(c).map(|r| r.to_vec()).collect()
}

#[test]
fn probs_are_a_distribution_over_the_m_skills_in_every_row() {
    let d = dev();
    let p = policy(&d);
    let prev = skills(&[0, 1, 2, 3, 4, M as i64], &d);
    let x = obs(6, 1, &d);
    let probs = p.probs(x.clone(), p.contexts(prev.clone()));
    assert_eq!(probs.dims(), [6, M]);
    for row in rows(probs.clone()) {
        assert!(row.iter().all(|q| *q >= 0.0 && q.is_finite()), "{row:?}");
        let s: f32 = row.iter().sum();
        assert!((s - 1.0).abs() < 1e-5, "row sums to {s}");
    }
    // log_probs is the log of the same distribution (log_softmax of the logits).
    let lp = to_vec(p.log_probs(x.clone(), p.contexts(prev.clone())));
    for (l, q) in lp.iter().zip(to_vec(probs)) {
        assert!((l.exp() - q).abs() < 1e-6);
    }
    let out = p.forward(x, p.contexts(prev));
    assert_eq!(out.logits.dims(), [6, M]);
    for (row, lp) in rows(out.logits).iter().zip(lp.chunks(M)) {
        let lse = row.iter().map(|z| (*z as f64).exp()).sum::<f64>().ln();
        for (z, l) in row.iter().zip(lp) {
            assert!((*l as f64 - (*z as f64 - lse)).abs() < 1e-5);
        }
    }
}

#[test]
fn context_table_is_the_rows_of_w_s_then_the_start_vector_at_index_m() {
    let d = dev();
    let p = policy(&d);
    assert_eq!(p.num_skills(), M);
    assert_eq!(p.embed_dim(), E);
    let table = p.context_table();
    assert_eq!(table.dims(), [M + 1, E]);
    let table = rows(table);
    let w_s = rows(p.w_s.val());
    let start = to_vec(p.start.val());
    for o in 0..M {
        assert_eq!(table[o], w_s[o], "row {o} of the table is W_S[{o}]");
    }
    assert_eq!(table[M], start, "row M is the start vector");
    // contexts() selects rows of that table by skill index, in batch order (Eq. 1: o_hat = W_S^T o).
    let ctx = rows(p.contexts(skills(&[M as i64, 2, 0, 2], &d)));
    assert_eq!(
        ctx,
        vec![start, w_s[2].clone(), w_s[0].clone(), w_s[2].clone()]
    );
}

#[test]
fn init_gives_orthonormal_skill_rows_a_unit_start_vector_and_near_uniform_probs() {
    let d = dev();
    let p = policy(&d);
    let w_s = rows(p.w_s.val());
    for i in 0..M {
        for j in 0..M {
            let dot: f64 = (0..E).map(|k| (w_s[i][k] * w_s[j][k]) as f64).sum();
            let want = if i == j { 1.0 } else { 0.0 };
            assert!((dot - want).abs() < 1e-5, "W_S rows {i}, {j}: {dot}");
        }
    }
    let n: f64 = to_vec(p.start.val())
        .iter()
        .map(|x| (*x as f64).powi(2))
        .sum();
    assert!((n.sqrt() - 1.0).abs() < 1e-5);
    // The logits layer is scaled by 1e-3: the first skill probabilities are nearly uniform.
    let probs = to_vec(p.probs(obs(8, 2, &d), p.contexts(skills(&[M as i64; 8], &d))));
    for q in probs {
        assert!((q - 1.0 / M as f32).abs() < 1e-2, "{q}");
    }
    // Same seed, same network; another seed, another one.
    assert_eq!(to_vec(policy(&d).w_s.val()), to_vec(p.w_s.val()));
    let other = SkillPolicyConfig::new(OBS)
        .with_num_skills(M)
        .with_embed_dim(E)
        .with_seed(8)
        .init(&d);
    assert_ne!(to_vec(other.w_s.val()), to_vec(p.w_s.val()));
}

#[test]
fn logits_depend_on_the_previous_skills_context() {
    let d = dev();
    let p = policy(&d);
    // One observation, every possible previous skill (the M skills and the start vector).
    let x = obs(1, 3, &d).repeat_dim(0, M + 1);
    let prev: Vec<i64> = (0..=M as i64).collect();
    let logits = rows(p.forward(x, p.contexts(skills(&prev, &d))).logits);
    for i in 0..=M {
        for j in i + 1..=M {
            let diff = logits[i]
                .iter()
                .zip(&logits[j])
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max);
            // Logits are ~1e-3 at init; f32 noise on them is ~1e-10.
            assert!(
                diff > 1e-7,
                "previous skills {i} and {j} give the same logits"
            );
        }
    }
}

#[test]
fn each_row_is_computed_independently_of_the_rest_of_the_batch() {
    // W_S's keys and values are computed once per call for the whole batch: a row's result must
    // not depend on which other rows are in the batch.
    let d = dev();
    let p = policy(&d);
    let x = obs(4, 4, &d);
    let prev = skills(&[M as i64, 1, 3, 1], &d);
    let all = rows(p.probs(x.clone(), p.contexts(prev)));
    let xs = rows(x);
    for (b, (xb, ob)) in xs.iter().zip([M as i64, 1, 3, 1]).enumerate() {
        let one = Tensor::from_data(TensorData::new(xb.clone(), [1, OBS]), &d);
        let alone = to_vec(p.probs(one, p.contexts(skills(&[ob], &d))));
        for (a, c) in alone.iter().zip(&all[b]) {
            assert!((a - c).abs() < 1e-6, "row {b}: {alone:?} vs {:?}", all[b]);
        }
    }
}

#[test]
fn attention_is_eq_11_softmax_of_query_times_keys_of_w_s_over_sqrt_e() {
    // Eq. 10-11 written out in f64 from the layers' weights: s_hat = Linear(concat[s, o_hat_prev]),
    // q = Wq s_hat, k_o = Wk W_S[o], weights = softmax(q . k_o / sqrt(E)) over the M skills.
    let d = dev();
    let p = policy(&d);
    let x = obs(3, 5, &d);
    let prev_idx = [M as i64, 0, 4];
    let prev = p.contexts(skills(&prev_idx, &d));
    let att = rows(p.forward(x.clone(), prev.clone()).attention);
    assert_eq!(att.len(), 3);
    let lin = |l: &burn::nn::Linear, input: &[f64]| -> Vec<f64> {
        let [i, o] = l.weight.shape().dims();
        let w = to_vec(l.weight.val());
        let b = to_vec(l.bias.as_ref().unwrap().val());
        (0..o)
            .map(|c| b[c] as f64 + (0..i).map(|r| input[r] * w[r * o + c] as f64).sum::<f64>())
            .collect()
    };
    let w_s = rows(p.w_s.val());
    let keys: Vec<Vec<f64>> = w_s
        .iter()
        .map(|r| lin(&p.attn_k, &r.iter().map(|v| *v as f64).collect::<Vec<_>>()))
        .collect();
    for (b, (xb, cb)) in rows(x).iter().zip(rows(prev)).enumerate() {
        let input: Vec<f64> = xb.iter().chain(&cb).map(|v| *v as f64).collect();
        let s_hat = lin(p.query.as_ref().expect("the paper's query"), &input);
        let q = lin(&p.attn_q, &s_hat);
        let scores: Vec<f64> = keys
            .iter()
            .map(|k| q.iter().zip(k).map(|(a, b)| a * b).sum::<f64>() / (E as f64).sqrt())
            .collect();
        let mx = scores.iter().cloned().fold(f64::MIN, f64::max);
        let z: f64 = scores.iter().map(|s| (s - mx).exp()).sum();
        let sum: f32 = att[b].iter().sum();
        assert!((sum - 1.0).abs() < 1e-5);
        for (o, s) in scores.iter().enumerate() {
            let want = (s - mx).exp() / z;
            assert!(
                (att[b][o] as f64 - want).abs() < 1e-5,
                "row {b} skill {o}: {} vs {want}",
                att[b][o]
            );
        }
    }
}

#[test]
fn start_vector_gets_a_gradient_only_from_rows_that_start_an_episode() {
    let d = dev().autodiff();
    let p = policy(&d);
    let x = obs(3, 6, &d);
    let w = Tensor::<2>::from_data(
        TensorData::new(
            (0..3 * M).map(|i| i as f32 - 6.0).collect::<Vec<_>>(),
            [3, M],
        ),
        &d,
    );
    let grad_norms = |prev: &[i64]| {
        let lp = p.log_probs(x.clone(), p.contexts(skills(prev, &d)));
        let grads = (lp * w.clone()).sum().backward();
        let norm = |g: Option<Vec<f32>>| {
            g.map(|g| g.iter().map(|v| (*v as f64).powi(2)).sum::<f64>().sqrt())
                .unwrap_or(0.0)
        };
        (
            norm(p.start.val().grad(&grads).map(to_vec)),
            norm(p.w_s.val().grad(&grads).map(to_vec)),
            norm(
                p.query
                    .as_ref()
                    .expect("query")
                    .weight
                    .val()
                    .grad(&grads)
                    .map(to_vec),
            ),
        )
    };
    // No row at an episode start: the start vector is not used, its gradient is zero (or absent);
    // W_S still learns through the keys and values of Eq. 11 and the previous contexts.
    let (start, w_s, query) = grad_norms(&[0, 1, 2]);
    assert_eq!(start, 0.0);
    assert!(w_s > 0.0 && query > 0.0, "{w_s} {query}");
    // One row at the start: the start vector is trained.
    let (start, _, _) = grad_norms(&[M as i64, 1, 2]);
    assert!(start > 0.0);
}

/// `policy(d)` with the logits layer scaled up by 1e3 (undoing the init's 1e-3), so that the
/// log-probabilities, and their gradients, are of order one.
fn sharp_policy(d: &Device) -> SkillPolicy {
    let mut p = policy(d);
    let w = p.logits.weight.val().mul_scalar(1e3).into_data();
    p.logits.weight = burn::module::Param::from_data(w, d);
    p
}

#[test]
fn w_s_gradient_through_the_attention_keys_and_values_matches_finite_differences() {
    // Every row starts an episode (previous context = the start vector), so W_S enters only as
    // the keys and values of Eq. 11: its gradient must be the whole derivative through both.
    let b = 4;
    let weights: Vec<f32> = (0..b * M)
        .map(|i| ((i * 7 % 11) as f32 - 5.0) / 5.0)
        .collect();
    let loss = |p: &SkillPolicy, d: &Device| {
        let lp = p.log_probs(obs(b, 8, d), p.contexts(skills(&[M as i64; 4], d)));
        let w = Tensor::<2>::from_data(TensorData::new(weights.clone(), [b, M]), d);
        (lp * w).sum()
    };
    let ad = dev().autodiff();
    let p = sharp_policy(&ad);
    let grads = loss(&p, &ad).backward();
    let g = to_vec(p.w_s.val().grad(&grads).expect("W_S gets a gradient"));
    let d = dev();
    let mut p = sharp_policy(&d);
    let w0 = to_vec(p.w_s.val());
    let h = 1e-2f32;
    let mut at = |i: usize, dx: f32| {
        let mut w = w0.clone();
        w[i] += dx;
        p.w_s = burn::module::Param::from_data(TensorData::new(w, [M, E]), &d);
        to_vec(loss(&p, &d))[0] as f64
    };
    let scale = g.iter().fold(0.0f32, |a, v| a.max(v.abs())) as f64;
    assert!(scale > 1e-2, "gradient too small to test: {scale}");
    for (i, gi) in g.iter().enumerate() {
        let fd = (at(i, h) - at(i, -h)) / (2.0 * h as f64);
        assert!(
            (fd - *gi as f64).abs() < 2e-2 * scale,
            "dL/dW_S[{}, {}]: autodiff {gi} vs finite difference {fd}",
            i / E,
            i % E
        );
    }
}

/// A skill policy frozen by a transfer (`TransferFreeze::SkillPolicy`) records no graph on an
/// autodiff device: its logits are a constant (not tracked), the unfrozen logits up to rounding. A
/// detached output instead left every forward's graph registered against the live parameters,
/// which burn-autodiff swept at each `backward`: the released variant's first update after a
/// switch then ran for minutes (found on the cheetah transfer pair).
#[test]
fn a_frozen_skill_policy_records_no_graph_and_gives_the_same_logits() {
    use sa_skill_policy::TransferFreeze;
    let d = dev().autodiff();
    for config in [
        SkillPolicyConfig::new(OBS),
        SkillPolicyConfig::new(OBS).with_query(sa_skill_policy::SkillQuery::TwoTokens),
    ] {
        let mut p = config
            .with_num_skills(M)
            .with_embed_dim(E)
            .with_hidden(vec![16, 16])
            .with_seed(7)
            .init(&d);
        let x = obs(4, 2, &d);
        let prev = skills(&[0, 1, M as i64, 3], &d);
        let at =
            |p: &SkillPolicy| p.logits_at(x.clone(), prev.clone(), p.contexts(prev.clone()), None);
        let live = at(&p);
        assert!(live.is_tracked());
        p.frozen = Some(TransferFreeze::SkillPolicy);
        let frozen = at(&p);
        assert!(
            !frozen.is_tracked(),
            "a frozen skill policy's logits carry a graph"
        );
        // The plain copy's logits, exactly: those a rollout (on `valid()`) computes, so a frozen
        // skill's probability ratio is exactly 1. The autodiff device's own differ in the last bits.
        let plain = p.valid();
        let xp = x.clone().inner();
        let pp = prev.clone().inner();
        let rollout = plain.logits_at(xp, pp.clone(), plain.contexts(pp), None);
        assert_eq!(rows(frozen.clone()), rows(rollout));
        for (a, b) in to_vec(frozen).iter().zip(to_vec(live)) {
            assert!((a - b).abs() <= 1e-6 * b.abs().max(1e-3), "{a} vs {b}");
        }
    }
}

/// Guards `block::layer_norm`: the one-node LayerNorm is given each module's epsilon (burn keeps
/// it private, so the policy passes `LayerNormConfig`'s default), checked on every LayerNorm of
/// the paper's form and of the released code's transformer block and state token: on the
/// autodiff device its values are the module's own `forward`, bit for bit.
#[test]
fn the_one_node_layer_norm_uses_each_modules_own_epsilon() {
    use sa_skill_policy::{AttentionBlock, SkillQuery, block::layer_norm};
    let d = dev().autodiff();
    let released = SkillPolicyConfig::new(OBS)
        .with_query(SkillQuery::TwoTokens)
        .with_attention_block(AttentionBlock::Transformer);
    for config in [SkillPolicyConfig::new(OBS), released] {
        let p = config
            .with_num_skills(M)
            .with_embed_dim(E)
            .with_hidden(vec![16, 16])
            .with_seed(7)
            .init(&d);
        let mut norms = vec![&p.norm];
        norms.extend(p.state_token.as_ref().map(|t| &t.norm));
        if let Some(t) = &p.transformer {
            norms.extend([&t.norm_ffn, &t.norm_final]);
        }
        // Small rows, where epsilon moves the result most.
        let x = obs(4, 3, &d)
            .matmul(Tensor::ones([OBS, E], &d))
            .mul_scalar(1e-3)
            + 0.5;
        let x = x.require_grad();
        for norm in norms {
            let fused = layer_norm(norm, x.clone());
            assert!(fused.is_tracked());
            let bits = |t: Tensor<2>| to_vec(t).iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(fused), bits(norm.forward(x.clone())));
        }
    }
}
