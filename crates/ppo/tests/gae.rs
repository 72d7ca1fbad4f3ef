use sa_ppo::{GaeInput, gae, normalize};

fn close(a: &[f32], b: &[f32]) {
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        assert!((x - y).abs() < 1e-5, "{a:?} != {b:?}");
    }
}

/// gamma 0.9, lambda 0.8; the episode is truncated after step 1 (its final obs is worth 4.0),
/// a new one starts at step 2 and is cut by the rollout end (bootstrap value 2.0).
#[test]
fn gae_matches_a_hand_computed_rollout_with_a_truncated_episode() {
    let input = GaeInput {
        num_envs: 1,
        rewards: &[1.0, 2.0, 3.0],
        values: &[0.5, 1.0, 1.5],
        next_values: &[1.0, 4.0, 2.0],
        terminated: &[false, false, false],
        done: &[false, true, false],
        gamma: 0.9,
        lambda: 0.8,
    };
    let out = gae(&input);
    // deltas: 1 + .9*1 - .5 = 1.4 ; 2 + .9*4 - 1 = 4.6 ; 3 + .9*2 - 1.5 = 3.3
    close(&out.advantages, &[1.4 + 0.72 * 4.6, 4.6, 3.3]);
    close(&out.lambda_returns, &[4.712 + 0.5, 5.6, 4.8]);
    close(&out.discounted_returns, &[1.0 + 0.9 * 5.6, 5.6, 4.8]);

    // The same episode *terminated* at step 1: no bootstrap from its final observation.
    let term = gae(&GaeInput {
        terminated: &[false, true, false],
        ..input
    });
    close(&term.advantages, &[1.4 + 0.72 * 1.0, 1.0, 3.3]);
    close(&term.discounted_returns, &[1.0 + 0.9 * 2.0, 2.0, 4.8]);
}

#[test]
fn gae_keeps_env_columns_apart() {
    // Two envs, time-major: env 0 gets reward 1 each step, env 1 gets 0.
    let out = gae(&GaeInput {
        num_envs: 2,
        rewards: &[1.0, 0.0, 1.0, 0.0],
        values: &[0.0; 4],
        next_values: &[0.0; 4],
        terminated: &[false; 4],
        done: &[false; 4],
        gamma: 1.0,
        lambda: 1.0,
    });
    close(&out.advantages, &[2.0, 0.0, 1.0, 0.0]);
}

#[test]
fn normalize_gives_zero_mean_unit_sample_std() {
    let mut x = vec![1.0, 2.0, 3.0, 4.0];
    normalize(&mut x);
    let mean: f32 = x.iter().sum::<f32>() / 4.0;
    let var: f32 = x.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / 3.0;
    assert!(mean.abs() < 1e-6 && (var - 1.0).abs() < 1e-5);
}
