use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::GradientsParams;
use burn::tensor::{Device, Int, Tensor, TensorData};
use sa_core::nn::to_vec;
use sa_core::rng::{seeded, standard_normal};
use sa_core::{BoxSpace, Space};
use sa_critic::v_arrival;
use sa_ppo::PpoConfig;
use skill_action::loss::{Batch, sa_loss};
use skill_action::{SaConfig, SaNet};

const S: usize = 5;
const B: usize = 8;

fn net(device: &Device, space: &Space) -> SaNet {
    SaNet::new(S, space, &SaConfig::default(), &mut seeded(0, 0), device)
}

fn randn(rows: usize, cols: usize, seed: u64, device: &Device) -> Tensor<2> {
    let mut rng = seeded(seed, 9);
    let v: Vec<f32> = (0..rows * cols)
        .map(|_| standard_normal(&mut rng) as f32)
        .collect();
    Tensor::from_data(TensorData::new(v, [rows, cols]), device)
}

fn ints(v: Vec<i64>, device: &Device) -> Tensor<1, Int> {
    let n = v.len();
    Tensor::from_data(TensorData::new(v, [n]), device)
}

#[test]
fn skill_probabilities_sum_to_one_and_v_is_the_expectation_of_q() {
    let d = Device::flex();
    let space = Space::Box(BoxSpace::symmetric(2, 1.0));
    let n = net(&d, &space);
    let obs = randn(B, S, 1, &d);
    let prev = ints(vec![4, 0, 1, 2, 3, 4, 0, 1], &d); // index 4 = the start vector
    let ctx = n.skill_policy.contexts(prev);
    assert_eq!(ctx.dims(), [B, 40]);
    let probs = n.skill_policy.probs(obs.clone(), ctx);
    assert_eq!(probs.dims(), [B, 4]);
    for s in to_vec(probs.clone().sum_dim(1)) {
        assert!((s - 1.0).abs() < 1e-5);
    }
    let q = n.critic.q_all(obs.clone(), n.skill_policy.w_s.val());
    assert_eq!(q.dims(), [B, 4]);
    // q_all's column k equals Q_O(s, W_S[k]) evaluated one skill at a time.
    for k in 0..4 {
        let ctx_k = n.skill_policy.contexts(ints(vec![k; B], &d));
        let qk = to_vec(n.critic.forward(obs.clone(), ctx_k));
        let col = to_vec(q.clone().slice([0..B, k as usize..k as usize + 1]));
        for (a, b) in qk.iter().zip(&col) {
            assert!((a - b).abs() < 1e-5);
        }
    }
    let v = to_vec(v_arrival(probs.clone(), q.clone()));
    let (p, q) = (to_vec(probs), to_vec(q));
    for b in 0..B {
        let manual: f32 = (0..4).map(|k| p[b * 4 + k] * q[b * 4 + k]).sum();
        assert!((v[b] - manual).abs() < 1e-5);
    }
}

struct GradCheck<'a> {
    grads: &'a GradientsParams,
    path: Vec<String>,
    missing: Vec<String>,
    count: usize,
}

impl ModuleVisitor for GradCheck<'_> {
    fn enter_module(&mut self, name: &str, _: &str) {
        self.path.push(name.into());
    }
    fn exit_module(&mut self, _: &str, _: &str) {
        self.path.pop();
    }
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        self.count += 1;
        let nonzero = self
            .grads
            .get::<D>(param.id)
            .map(|g| to_vec(g.abs().sum())[0] > 0.0)
            .unwrap_or(false);
        if !nonzero {
            self.missing.push(self.path.join("."));
        }
    }
}

fn minibatch(d: &Device, space: &Space) -> Batch {
    let aw = space.action_len();
    let action = match space {
        Space::Box(_) => randn(B, aw, 3, d),
        Space::Discrete(_) => Tensor::from_data(
            TensorData::new((0..B).map(|i| (i % 2) as f32).collect::<Vec<_>>(), [B, 1]),
            d,
        ),
    };
    let f = |seed: u64| randn(B, 1, seed, d).reshape([B]);
    Batch {
        obs: randn(B, S, 2, d),
        prev_skill: ints(vec![4, 0, 1, 2, 3, 4, 0, 1], d),
        skill: ints(vec![0, 1, 2, 3, 0, 1, 2, 3], d),
        action,
        old_logp_skill: f(4).sub_scalar(1.5),
        old_logp_action: f(5).sub_scalar(1.0),
        adv_skill: f(6),
        adv_action: f(7),
        returns: f(8),
    }
}

#[test]
fn gradients_reach_every_parameter_w_s_included() {
    for space in [Space::Box(BoxSpace::symmetric(2, 1.0)), Space::Discrete(3)] {
        let d = Device::flex().autodiff();
        let n = net(&d, &space);
        let loss = sa_loss(
            &n,
            minibatch(&d, &space),
            &SaConfig::default(),
            &PpoConfig::default(),
        );
        let grads = GradientsParams::from_grads(loss.total.backward(), &n);
        let mut check = GradCheck {
            grads: &grads,
            path: vec![],
            missing: vec![],
            count: 0,
        };
        n.visit(&mut check);
        assert!(check.count >= 20, "{} parameter tensors", check.count);
        assert!(
            check.missing.is_empty(),
            "no gradient for {:?} ({space:?})",
            check.missing
        );
    }
}

#[test]
fn same_seed_same_network_and_loss() {
    let d = Device::flex();
    let space = Space::Box(BoxSpace::symmetric(2, 1.0));
    let a = sa_ppo::snapshot(&net(&d, &space));
    let b = sa_ppo::snapshot(&net(&d, &space));
    assert_eq!(a, b);
    let other = sa_ppo::snapshot(&SaNet::new(
        S,
        &space,
        &SaConfig::default(),
        &mut seeded(1, 0),
        &d,
    ));
    assert_ne!(a, other);
}
