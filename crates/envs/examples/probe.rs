use sa_core::Env;
use sa_core::rng::{seeded, uniform};
fn main() {
    for id in ["rapier/HalfCheetah-v0","rapier/Swimmer-v0","rapier/Reacher-v0","rapier/Hopper-v0","rapier/Walker2d-v0"] {
        let mut env = sa_envs::make(id).unwrap();
        let n = env.action_space().action_len();
        let obs = env.reset(Some(0));
        println!("{id}: obs0 {:?}", obs.iter().map(|x| (x*1000.0).round()/1000.0).collect::<Vec<_>>());
        // zero action
        let mut ret = 0.0; let mut steps = 0;
        loop { let s = env.step(&vec![0.0; n]).unwrap(); ret += s.reward; steps += 1; if s.terminated || s.truncated { println!("  zero: steps {steps} ret {ret:.2} obs {:?}", s.obs.iter().take(4).map(|x| (x*1000.0).round()/1000.0).collect::<Vec<_>>()); break; } }
        let mut rng = seeded(1, 0);
        let t = std::time::Instant::now(); let mut total = 0; let mut eps = 0; let mut rets = 0.0;
        env.reset(Some(1));
        while total < 20000 { let a: Vec<f64> = (0..n).map(|_| uniform(&mut rng, -1.0, 1.0)).collect(); let s = env.step(&a).unwrap(); total += 1; rets += s.reward; if s.terminated || s.truncated { eps += 1; env.reset(None); } }
        println!("  random: {:.0} steps/s, {eps} episodes, mean ret {:.2}", total as f64 / t.elapsed().as_secs_f64(), rets / eps.max(1) as f64);
    }
}
