use sa_core::Env;
use sa_envs::planar::{PlanarEnv, HalfCheetah};
fn main() {
    let mut env = PlanarEnv::<HalfCheetah>::new();
    env.reset(Some(1));
    for _ in 0..1000 { env.step(&[0.0; 6]).unwrap(); }
    println!("max speed at rest {}", env.sim().max_speed());
    for &(w, ph) in &[(12.0, 1.0), (10.0, 1.0), (14.0, 1.0), (12.0, 0.7), (8.0, 0.7), (16.0, 1.0), (12.0, 1.4)] {
        for dir in [1.0, -1.0] {
            let mut xs = vec![];
            for seed in 0..5 { env.reset(Some(seed));
            let mut x = 0.0;
            for t in 0..400 { let tt = t as f64 * 0.05;
                let a: Vec<f64> = (0..6).map(|j| (w * tt + dir * ph * (j % 3) as f64 + if j>=3 {std::f64::consts::PI} else {0.0}).sin()).collect();
                let s = env.step(&a).unwrap(); x = s.info[0].1; }
            xs.push((x*10.0).round()/10.0); }
            print!("w{w} ph{} : x {xs:?} | ", dir*ph);
        }
        println!();
    }
}
