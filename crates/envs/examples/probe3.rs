use sa_core::Env;
use sa_envs::humanoid::HumanoidStandup;
fn main() {
    let mut env = HumanoidStandup::new();
    let q0 = env.sim().qpos();
    println!("init qpos {:?}", q0.iter().map(|x| (x*1000.0).round()/1000.0).collect::<Vec<_>>());
    // round trip
    let mut qpos = q0.clone(); for (i, q) in qpos.iter_mut().enumerate().skip(7) { *q += 0.05 * ((i % 3) as f64 - 1.0); }
    let qvel: Vec<f64> = (0..23).map(|i| 0.1 * ((i % 5) as f64 - 2.0)).collect();
    env.set_state(&qpos, &qvel);
    let q = env.sim().qpos(); let qd = env.sim().qvel();
    println!("qpos err {:?}", q.iter().zip(&qpos).map(|(a,b)| ((a-b)*1e4).round()/1e4).collect::<Vec<_>>());
    println!("qvel err {:?}", qd.iter().zip(&qvel).map(|(a,b)| ((a-b)*1e4).round()/1e4).collect::<Vec<_>>());
    env.reset(Some(0));
    let mut ret = 0.0;
    for t in 0..1000 { let s = env.step(&[0.0; 17]).unwrap(); ret += s.reward; if t % 200 == 199 { println!("zero t{t}: z {:.3} r {:.1} impact {:.3} maxspeed {:.3}", s.obs[0], s.reward, s.info[5].1, env.sim().max_speed()); } }
    println!("zero-action return {ret:.0}");
    let mut rng = sa_core::rng::seeded(1, 0);
    env.reset(Some(1)); let t0 = std::time::Instant::now(); let mut zmax: f64 = 0.0; let mut ret = 0.0;
    for _ in 0..5000 { let a: Vec<f64> = (0..17).map(|_| sa_core::rng::uniform(&mut rng, -0.4, 0.4)).collect(); let s = env.step(&a).unwrap(); zmax = zmax.max(s.obs[0]); ret += s.reward; if s.truncated { env.reset(None);} }
    println!("random: {:.0} steps/s, zmax {zmax:.3}, mean reward {:.1}, maxspeed {:.2}", 5000.0 / t0.elapsed().as_secs_f64(), ret / 5000.0, env.sim().max_speed());
}
