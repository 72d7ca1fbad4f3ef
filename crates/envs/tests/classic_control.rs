use sa_core::Env;
use sa_envs::{CartPole, Pendulum, angle_normalize, make, registry};

#[test]
fn pendulum_step_matches_gymnasium_equations() {
    let mut env = Pendulum::new();
    env.reset(Some(0));
    env.set_state(0.5, -1.0);
    let u = 1.5;
    let s = env.step(&[u]).unwrap();
    let (th, thdot) = (0.5f64, -1.0f64);
    let cost = th * th + 0.1 * thdot * thdot + 0.001 * u * u;
    let new_thdot = thdot + (3.0 * 10.0 / 2.0 * th.sin() + 3.0 * u) * 0.05;
    let new_th = th + new_thdot * 0.05;
    assert!((s.reward + cost).abs() < 1e-12);
    assert_eq!(env.state().unwrap(), [new_th, new_thdot]);
    assert_eq!(
        s.obs,
        vec![
            new_th.cos() as f32 as f64,
            new_th.sin() as f32 as f64,
            new_thdot as f32 as f64
        ]
    );
    // torque clipped to 2, speed clipped to 8
    env.set_state(0.0, 7.9);
    env.step(&[100.0]).unwrap();
    assert_eq!(env.state().unwrap()[1], 8.0);
    assert!((angle_normalize(3.0 * std::f64::consts::PI) + std::f64::consts::PI).abs() < 1e-12);
}

#[test]
fn pendulum_is_deterministic_and_resets_in_bounds() {
    let run = |seed| {
        let mut env = make("Pendulum-v1").unwrap();
        let mut obs = vec![env.reset(Some(seed))];
        for t in 0..50 {
            obs.push(env.step(&[(t as f64 * 0.1).sin()]).unwrap().obs);
        }
        obs
    };
    assert_eq!(run(7), run(7));
    assert_ne!(run(7), run(8));
    let mut env = Pendulum::new();
    for s in 0..100 {
        env.reset(Some(s));
        let [th, thdot] = env.state().unwrap();
        assert!(th.abs() <= std::f64::consts::PI && thdot.abs() <= 1.0);
    }
}

#[test]
fn env_state_round_trips_mid_episode() {
    let mut a = make("Pendulum-v1").unwrap();
    a.reset(Some(3));
    for _ in 0..17 {
        a.step(&[0.3]).unwrap();
    }
    let state = a.save_state().unwrap();
    let mut b = make("Pendulum-v1").unwrap();
    b.load_state(&state).unwrap();
    for _ in 0..200 {
        let (sa, sb) = (a.step(&[0.1]).unwrap(), b.step(&[0.1]).unwrap());
        assert_eq!(sa, sb);
        if sa.truncated {
            assert_eq!(a.reset(None), b.reset(None));
        }
    }
}

#[test]
fn cartpole_falls_and_terminates() {
    let mut env = make("CartPole-v1").unwrap();
    env.reset(Some(0));
    let mut steps = 0;
    loop {
        let s = env.step(&[1.0]).unwrap();
        steps += 1;
        assert_eq!(s.reward, 1.0);
        if s.terminated {
            break;
        }
        assert!(steps < 100, "pushing right forever must topple the pole");
    }
    assert!(env.step(&[2.0]).is_err());
    let _ = CartPole::new();
}

#[test]
fn registry_lists_sizes_and_unknown_ids_name_the_known_ones() {
    let ids: Vec<&str> = registry().iter().map(|s| s.id).collect();
    // The pure-Rust envs come first, then Gymnasium's ten v5 envs and the DeepMind Control
    // Suite's twelve tasks (registered in every build; built only with the `mujoco` feature).
    assert_eq!(ids.len(), 9 + 10 + 12, "{ids:?}");
    assert!(ids[9..19].iter().all(|id| id.ends_with("-v5")), "{ids:?}");
    assert!(ids[19..].iter().all(|id| id.starts_with("dmc/")), "{ids:?}");
    assert_eq!(
        ids[..9],
        [
            "Pendulum-v1",
            "CartPole-v1",
            "rapier/HalfCheetah-v0",
            "rapier/HalfCheetahBackward-v0",
            "rapier/Swimmer-v0",
            "rapier/Reacher-v0",
            "rapier/Hopper-v0",
            "rapier/Walker2d-v0",
            "rapier/HumanoidStandup-v0"
        ]
    );
    let p = make("Pendulum-v1").unwrap();
    assert_eq!(
        (p.observation_space().dim(), p.action_space().action_len()),
        (3, 1)
    );
    assert_eq!(p.max_episode_steps(), Some(200));
    let e = make("HalfCheetah-v9").err().unwrap().to_string();
    assert!(
        e.contains("Pendulum-v1") && e.contains("CartPole-v1"),
        "{e}"
    );
}
