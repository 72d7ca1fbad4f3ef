//! Random-action env-steps/s of our `HalfCheetah-v5` (feature `mujoco`), one thread.
//! `cargo run -p sa-envs --features mujoco --example mujoco_speed`
fn main() {
    #[cfg(feature = "mujoco")]
    {
        use sa_core::Env;
        use sa_core::rng::{seeded, uniform};
        let mut env = sa_envs::mujoco::HalfCheetahV5::new().expect("run cargo xtask setup-mujoco");
        let mut rng = seeded(0, 0);
        env.reset(Some(0));
        let n = 100_000;
        let t = std::time::Instant::now();
        let mut steps = 0;
        for _ in 0..n {
            let a: Vec<f64> = (0..6).map(|_| uniform(&mut rng, -1.0, 1.0)).collect();
            env.step(&a).unwrap();
            steps += 1;
            if steps == 1000 {
                env.reset(None);
                steps = 0;
            }
        }
        println!(
            "HalfCheetah-v5 (ours): {:.0} env-steps/s",
            n as f64 / t.elapsed().as_secs_f64()
        );
    }
    #[cfg(not(feature = "mujoco"))]
    println!("build with --features mujoco");
}
