//! The rapier locomotion suite, simulated for real: determinism, exact resume, robustness under
//! random actions, action checks, and one physical sanity check per task at least.

use sa_core::rng::{Rng, seeded, uniform};
use sa_core::{Env, EnvError};
use sa_envs::humanoid::HumanoidStandup;
use sa_envs::planar::{
    HalfCheetah, HalfCheetahBackward, Hopper, PlanarEnv, PlanarTask, Reacher, Swimmer, Walker2d,
};

fn random_action(rng: &mut Rng, n: usize, bound: f64) -> Vec<f64> {
    (0..n).map(|_| uniform(rng, -bound, bound)).collect()
}

/// Observations and rewards of `steps` random steps from `reset(seed)`, resetting on episode end.
fn rollout(env: &mut dyn Env, seed: u64, steps: usize) -> Vec<u64> {
    let n = env.action_space().action_len();
    let mut rng = seeded(seed, 7);
    let mut trace: Vec<u64> = env.reset(Some(seed)).iter().map(|x| x.to_bits()).collect();
    let limit = env.max_episode_steps().unwrap_or(usize::MAX);
    let mut t = 0;
    for _ in 0..steps {
        let s = env.step(&random_action(&mut rng, n, 1.0)).unwrap();
        t += 1;
        trace.extend(s.obs.iter().map(|x| x.to_bits()));
        trace.push(s.reward.to_bits());
        trace.push(s.terminated as u64);
        if s.terminated || t >= limit {
            trace.extend(env.reset(None).iter().map(|x| x.to_bits()));
            t = 0;
        }
    }
    trace
}

const IDS: [&str; 6] = [
    "rapier/HalfCheetah-v0",
    "rapier/Swimmer-v0",
    "rapier/Reacher-v0",
    "rapier/Hopper-v0",
    "rapier/Walker2d-v0",
    "rapier/HumanoidStandup-v0",
];

#[test]
fn same_seed_gives_the_same_trajectory_bit_for_bit() {
    for id in IDS {
        let a = rollout(&mut *sa_envs::make(id).unwrap(), 3, 300);
        let b = rollout(&mut *sa_envs::make(id).unwrap(), 3, 300);
        assert!(a == b, "{id}: two runs with seed 3 differ");
        let c = rollout(&mut *sa_envs::make(id).unwrap(), 4, 300);
        assert!(a != c, "{id}: seeds 3 and 4 gave the same trajectory");
    }
}

#[test]
fn saved_state_resumes_exactly() {
    for id in IDS {
        let mut env = sa_envs::make(id).unwrap();
        let n = env.action_space().action_len();
        env.reset(Some(11));
        let mut rng = seeded(11, 1);
        for _ in 0..40 {
            let s = env.step(&random_action(&mut rng, n, 1.0)).unwrap();
            if s.terminated {
                env.reset(None);
            }
        }
        let state = env.save_state().unwrap();
        // Through JSON text, as a checkpoint stores it.
        let state: serde_json::Value =
            serde_json::from_str(&serde_json::to_string(&state).unwrap()).unwrap();
        let actions: Vec<Vec<f64>> = (0..30).map(|_| random_action(&mut rng, n, 1.0)).collect();
        let run = |env: &mut dyn Env| -> Vec<u64> {
            let mut out = Vec::new();
            for a in &actions {
                let s = env.step(a).unwrap();
                out.extend(s.obs.iter().map(|x| x.to_bits()));
                out.push(s.reward.to_bits());
                if s.terminated {
                    out.extend(env.reset(None).iter().map(|x| x.to_bits()));
                }
            }
            out
        };
        let expected = run(&mut *env);
        let mut fresh = sa_envs::make(id).unwrap();
        fresh.load_state(&state).unwrap();
        assert!(run(&mut *fresh) == expected, "{id}: resumed run differs");
        let err = fresh
            .load_state(&serde_json::json!({"sim": 1}))
            .unwrap_err();
        assert!(matches!(err, EnvError::BadState { .. }), "{id}: {err}");
    }
}

/// 100k steps of random actions (half of them out of bounds) without NaN or explosion.
fn stays_finite_and_bounded<T: PlanarTask>(max_speed_bound: f64) {
    let mut env = PlanarEnv::<T>::new();
    let n = env.action_space().action_len();
    let mut rng = seeded(5, 5);
    env.reset(Some(5));
    let (mut t, mut top) = (0, 0.0f64);
    for _ in 0..100_000 {
        let s = env.step(&random_action(&mut rng, n, 2.0)).unwrap();
        assert!(
            s.obs.iter().all(|x| x.is_finite()) && s.reward.is_finite(),
            "{}: NaN",
            T::ID
        );
        top = top.max(env.sim().max_speed());
        t += 1;
        if s.terminated || t >= T::MAX_EPISODE_STEPS {
            env.reset(None);
            t = 0;
        }
    }
    assert!(
        top < max_speed_bound,
        "{}: a body reached speed {top}",
        T::ID
    );
}

#[test]
fn random_actions_for_100k_steps_stay_finite_and_bounded() {
    stays_finite_and_bounded::<HalfCheetah>(100.0);
    stays_finite_and_bounded::<Swimmer>(100.0);
    stays_finite_and_bounded::<Reacher>(100.0);
    stays_finite_and_bounded::<Hopper>(100.0);
    stays_finite_and_bounded::<Walker2d>(100.0);
    // The humanoid, 100k steps too.
    let mut env = HumanoidStandup::new();
    let mut rng = seeded(5, 5);
    env.reset(Some(5));
    let (mut t, mut top) = (0, 0.0f64);
    for _ in 0..100_000 {
        let s = env.step(&random_action(&mut rng, 17, 0.8)).unwrap();
        assert!(
            s.obs.iter().all(|x| x.is_finite()) && s.reward.is_finite(),
            "humanoid: NaN"
        );
        top = top.max(env.sim().max_speed());
        t += 1;
        if t >= 1000 {
            env.reset(None);
            t = 0;
        }
    }
    assert!(top < 100.0, "humanoid: a body reached speed {top}");
}

#[test]
fn out_of_bound_actions_are_clipped_and_bad_actions_are_errors() {
    for id in IDS {
        let mut a = sa_envs::make(id).unwrap();
        let mut b = sa_envs::make(id).unwrap();
        let n = a.action_space().action_len();
        assert_eq!(
            a.step(&vec![0.0; n]).unwrap_err(),
            EnvError::NotReset(id.into())
        );
        a.reset(Some(2));
        b.reset(Some(2));
        let bound = match a.action_space() {
            sa_core::Space::Box(b) => b.high[0],
            sa_core::Space::Discrete(_) => unreachable!(),
        };
        let big: Vec<f64> = (0..n)
            .map(|i| if i % 2 == 0 { 7.0 } else { -3.0 })
            .collect();
        let unit: Vec<f64> = (0..n)
            .map(|i| if i % 2 == 0 { bound } else { -bound })
            .collect();
        let (sa, sb) = (a.step(&big).unwrap(), b.step(&unit).unwrap());
        assert_eq!(sa.obs, sb.obs, "{id}");
        // As in Gymnasium, the control cost is charged on the action as given.
        assert!(
            sa.reward < sb.reward,
            "{id}: out-of-bound action not penalised more"
        );
        let mut nan = vec![0.0; n];
        nan[n - 1] = f64::NAN;
        assert!(
            matches!(a.step(&nan), Err(EnvError::NonFiniteAction { .. })),
            "{id}"
        );
        assert!(
            matches!(
                a.step(&vec![0.0; n + 1]),
                Err(EnvError::ActionLength { .. })
            ),
            "{id}"
        );
    }
}

#[test]
fn observation_and_action_sizes_and_limits_are_as_documented() {
    for (id, obs, act, limit) in [
        ("rapier/HalfCheetah-v0", 17, 6, 1000),
        ("rapier/Swimmer-v0", 8, 2, 1000),
        ("rapier/Reacher-v0", 10, 2, 50),
        ("rapier/Hopper-v0", 11, 3, 1000),
        ("rapier/Walker2d-v0", 17, 6, 1000),
        ("rapier/HumanoidStandup-v0", 348, 17, 1000),
    ] {
        let mut env = sa_envs::make(id).unwrap();
        assert_eq!(env.observation_space().dim(), obs, "{id}");
        assert_eq!(env.action_space().action_len(), act, "{id}");
        assert_eq!(env.max_episode_steps(), Some(limit), "{id}");
        assert_eq!(env.reset(Some(0)).len(), obs, "{id}");
        // Infinite-horizon tasks are only ended by the time limit.
        let mut steps = 0;
        loop {
            let s = env.step(&vec![0.0; act]).unwrap();
            steps += 1;
            if s.terminated || s.truncated {
                break;
            }
        }
        if !id.contains("Hopper") && !id.contains("Walker") {
            assert_eq!(steps, limit, "{id}");
        }
    }
}

#[test]
fn generalised_coordinates_round_trip_through_the_bodies() {
    // Guards the sign conventions and the forward kinematics of set_state.
    fn check<T: PlanarTask>(qpos: &[f64], qvel: &[f64]) {
        let mut env = PlanarEnv::<T>::new();
        env.set_state(qpos, qvel);
        for (got, want) in env.sim().qpos().iter().zip(qpos) {
            assert!((got - want).abs() < 1e-5, "{}: qpos {got} vs {want}", T::ID);
        }
        for (got, want) in env.sim().qvel().iter().zip(qvel) {
            assert!((got - want).abs() < 1e-4, "{}: qvel {got} vs {want}", T::ID);
        }
    }
    check::<HalfCheetah>(
        &[0.3, 0.1, 0.2, 0.4, -0.3, 0.2, -0.5, 0.6, -0.2],
        &[1.0, -0.5, 0.7, 2.0, -1.0, 0.5, 1.5, -2.0, 0.3],
    );
    check::<Swimmer>(&[0.5, -0.2, 2.5, 0.8, -1.2], &[0.3, 0.2, -0.4, 1.0, -0.5]);
    check::<Reacher>(&[1.0, -2.0], &[3.0, -1.0]);
    check::<Hopper>(
        &[0.1, 1.2, 0.1, -0.5, -0.7, 0.3],
        &[1.0, 0.2, -0.3, 1.0, 2.0, -1.0],
    );
    check::<Walker2d>(
        &[0.0, 1.25, -0.1, -0.2, -0.3, 0.1, -0.4, -0.5, 0.2],
        &[0.5, 0.0, 0.2, 1.0, -1.0, 0.5, -0.5, 1.0, 0.0],
    );
    // The humanoid: a tilted torso, every hinge within its range, every velocity non-zero.
    let mut env = HumanoidStandup::new();
    let mut qpos = env.sim().qpos();
    let (w, x) = (0.2f64.cos(), 0.2f64.sin());
    qpos[2] = 0.3;
    qpos[3..7].copy_from_slice(&[w, x, 0.0, 0.0]);
    for (k, q) in qpos[7..].iter_mut().enumerate() {
        *q = -0.1 - 0.01 * k as f64;
    }
    let qvel: Vec<f64> = (0..23).map(|i| 0.1 * ((i % 5) as f64 - 2.0)).collect();
    env.set_state(&qpos, &qvel);
    for (i, (got, want)) in env.sim().qpos().iter().zip(&qpos).enumerate() {
        assert!(
            (got - want).abs() < 1e-5,
            "humanoid qpos[{i}]: {got} vs {want}"
        );
    }
    for (i, (got, want)) in env.sim().qvel().iter().zip(&qvel).enumerate() {
        assert!(
            (got - want).abs() < 1e-4,
            "humanoid qvel[{i}]: {got} vs {want}"
        );
    }
}

#[test]
fn humanoid_with_zero_action_stays_on_the_ground() {
    let mut env = HumanoidStandup::new();
    let start = env.reset(Some(0))[0];
    for _ in 0..1000 {
        let s = env.step(&[0.0; 17]).unwrap();
        // Torso height: lying, never rising.
        assert!(s.obs[0] < 0.15, "torso rose to {}", s.obs[0]);
        // Reward = height / 0.003 - costs + 1.
        let linup = s.info.iter().find(|(k, _)| *k == "reward_linup").unwrap().1;
        assert!((linup - s.obs[0] / 0.003).abs() < 1e-9);
    }
    assert!(
        start > 0.09,
        "starts lying at torso height 0.105 (+-0.01): {start}"
    );
    assert!(env.sim().max_speed() < 0.5);
}

#[test]
fn cheetah_with_zero_action_settles_and_stays() {
    let mut env = PlanarEnv::<HalfCheetah>::new();
    env.reset(Some(1));
    let (mut heights, mut xs) = (Vec::new(), Vec::new());
    for t in 0..1000 {
        let s = env.step(&[0.0; 6]).unwrap();
        if t >= 800 {
            heights.push(s.obs[0]);
            xs.push(s.info[0].1);
            let v = s.info.iter().find(|(k, _)| *k == "x_velocity").unwrap().1;
            assert!(v.abs() < 0.02, "still moving at step {t}: {v} m/s");
        }
    }
    let (lo, hi) = heights
        .iter()
        .fold((f64::MAX, f64::MIN), |(l, h), &z| (l.min(z), h.max(z)));
    assert!(hi - lo < 1e-3, "torso height still changes: {lo}..{hi}");
    let drift = xs.last().unwrap() - xs[0];
    assert!(
        drift.abs() < 0.01,
        "the resting cheetah crept {drift} m in 200 steps"
    );
    // No body moves faster than a slow jitter of its springs.
    assert!(env.sim().max_speed() < 0.5, "{}", env.sim().max_speed());
}

/// Travelling-wave torques: joint j of each leg lags by `phase` x j, the legs in anti-phase.
fn cheetah_gait(phase: f64, seed: u64) -> (f64, f64) {
    let mut env = PlanarEnv::<HalfCheetah>::new();
    env.reset(Some(seed));
    let (mut forward, mut x) = (0.0, 0.0);
    for t in 0..400 {
        let time = t as f64 * 0.05;
        let a: Vec<f64> = (0..6)
            .map(|j| {
                let leg = if j >= 3 { std::f64::consts::PI } else { 0.0 };
                (10.0 * time + phase * (j % 3) as f64 + leg).sin()
            })
            .collect();
        let s = env.step(&a).unwrap();
        forward += s
            .info
            .iter()
            .find(|(k, _)| *k == "reward_forward")
            .unwrap()
            .1;
        x = s.info[0].1;
    }
    (forward, x)
}

#[test]
fn cheetah_open_loop_gait_runs_forward_and_its_mirror_backward() {
    for seed in 0..3 {
        let (fwd, x) = cheetah_gait(-1.0, seed);
        assert!(
            fwd > 0.0 && x > 2.0,
            "seed {seed}: forward gait: forward reward {fwd}, x {x}"
        );
        let (fwd, x) = cheetah_gait(1.0, seed);
        assert!(
            fwd < 0.0 && x < -1.0,
            "seed {seed}: mirrored gait: forward reward {fwd}, x {x}"
        );
    }
}

#[test]
fn the_backward_cheetah_rewards_the_mirrored_gait_and_only_the_reward_differs() {
    // A faster travelling wave than `cheetah_gait`'s (14 rad/s, a lag of 1.5 per joint) at 0.7
    // of the torque, found by a small sweep: it runs backward for more than its control cost.
    let gait = |t: usize| -> Vec<f64> {
        let time = t as f64 * 0.05;
        (0..6)
            .map(|j| {
                let leg = if j >= 3 { std::f64::consts::PI } else { 0.0 };
                0.7 * (14.0 * time - 1.5 * (j % 3) as f64 + leg).sin()
            })
            .collect()
    };
    for seed in 0..3 {
        let mut fwd = PlanarEnv::<HalfCheetah>::new();
        let mut back = PlanarEnv::<HalfCheetahBackward>::new();
        assert_eq!(fwd.reset(Some(seed)), back.reset(Some(seed)));
        let (mut total_fwd, mut total_back) = (0.0, 0.0);
        for t in 0..400 {
            let a = gait(t);
            let (f, b) = (fwd.step(&a).unwrap(), back.step(&a).unwrap());
            assert_eq!(f.obs, b.obs, "seed {seed}: the physics is the same");
            let ctrl = f.info[3].1;
            assert_eq!(b.reward, -f.info[1].1 + ctrl);
            total_fwd += f.reward;
            total_back += b.reward;
        }
        assert!(
            total_back > 100.0 && total_fwd < 0.0,
            "seed {seed}: backward env {total_back}, forward env {total_fwd}"
        );
    }
}

#[test]
fn swimmer_travelling_wave_swims_forward() {
    let mut env = PlanarEnv::<Swimmer>::new();
    env.reset(Some(0));
    let mut ret = 0.0;
    for t in 0..500 {
        let time = t as f64 * 0.04;
        let s = env
            .step(&[(3.0 * time).sin(), (3.0 * time - 1.5).sin()])
            .unwrap();
        ret += s.reward;
    }
    let x = env.sim().qpos()[0];
    assert!(ret > 1.0 && x > 0.5, "return {ret}, x {x}");
}

#[test]
fn reacher_reward_is_zero_exactly_at_the_target() {
    let mut env = PlanarEnv::<Reacher>::new();
    env.reset(Some(0));
    env.set_state(&[0.7, -1.1], &[0.0, 0.0]);
    env.task_mut().goal = Reacher::fingertip(env.sim());
    // The reward function itself: exactly 0 with the fingertip on the target and no torque.
    let before = env.sim().qpos();
    let out = env.task().outcome(&before, env.sim(), &[0.0, 0.0]);
    assert_eq!(out.reward, 0.0, "{:?}", out.info);
    // A step with zero action from rest keeps it there (up to the joint solver's drift).
    let s = env.step(&[0.0, 0.0]).unwrap();
    assert!(s.reward.abs() < 1e-6, "{:?}", s.info);
    // One unit of torque away from it costs exactly |a|^2 = 1 in control.
    let s = env.step(&[1.0, 0.0]).unwrap();
    assert_eq!(s.info[1], ("reward_ctrl", -1.0));
    assert!(s.info[0].1 < 0.0);
}

#[test]
fn hopper_and_walker_that_fall_terminate() {
    let mut hopper = PlanarEnv::<Hopper>::new();
    hopper.reset(Some(0));
    let steps = (1..=1000).find(|_| hopper.step(&[0.0; 3]).unwrap().terminated);
    assert!(steps.is_some(), "an unactuated hopper never fell");
    assert!(!Hopper::is_healthy(hopper.sim()));
    let mut walker = PlanarEnv::<Walker2d>::new();
    walker.reset(Some(0));
    let steps = (1..=1000).find(|_| walker.step(&[0.0; 6]).unwrap().terminated);
    assert!(steps.is_some(), "an unactuated walker never fell");
    assert!(!Walker2d::is_healthy(walker.sim()));
    // Healthy while standing at the start.
    hopper.reset(Some(0));
    assert!(Hopper::is_healthy(hopper.sim()));
    let s = hopper.step(&[0.0; 3]).unwrap();
    assert!(
        !s.terminated
            && s.info
                .iter()
                .any(|&(k, v)| k == "reward_survive" && v == 1.0)
    );
}

#[test]
fn humanoid_com_based_observations_hold_the_mass_and_the_weight() {
    let mut env = HumanoidStandup::new();
    env.reset(Some(3));
    let mut obs = Vec::new();
    for _ in 0..300 {
        obs = env.step(&[0.0; 17]).unwrap().obs;
    }
    assert_eq!(obs.len(), 348);
    // cinert: 13 bodies x 10 from entry 45; entry 9 of each is the body's mass.
    let cinert = &obs[45..175];
    let mass: f64 = (0..13).map(|b| cinert[10 * b + 9]).sum();
    // MuJoCo's humanoid (density 1000 capsules and spheres) weighs about 45 kg.
    assert!((40.0..50.0).contains(&mass), "total mass {mass}");
    // The mass-weighted offsets from the c-frame origin (the centre of mass) cancel.
    for k in 0..3 {
        let first_moment: f64 = (0..13).map(|b| cinert[10 * b + 6 + k]).sum();
        assert!(first_moment.abs() < 1e-3, "axis {k}: {first_moment}");
    }
    // cvel: lying still, every body nearly at rest.
    let cvel = &obs[175..253];
    assert!(cvel.iter().all(|v| v.abs() < 0.5), "{cvel:?}");
    // qfrc_actuator: zero action, zero force.
    assert!(obs[253..270].iter().all(|&f| f == 0.0));
    // cfrc_ext: the floor carries the weight.
    let cfrc = &obs[270..348];
    let lift: f64 = (0..13).map(|b| cfrc[6 * b + 5]).sum();
    let weight = mass * 9.81;
    assert!(
        (lift - weight).abs() < 0.05 * weight,
        "contact lift {lift} N vs weight {weight} N"
    );
}
