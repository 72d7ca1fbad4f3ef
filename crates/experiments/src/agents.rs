//! Building an agent from a config: the one place that knows every algorithm.

use crate::config::{Algo, TrainConfig};
use sa_core::Space;
use sa_core::rng::seeded;
use sa_ppo::Agent;

/// A fresh agent for `cfg.algo` (initialised from `cfg.seed`).
pub fn make_agent(cfg: &TrainConfig, obs_dim: usize, action_space: &Space) -> Box<dyn Agent> {
    let device = cfg.backend.device();
    let mut rng = seeded(cfg.seed, 3);
    let (space, opt, ppo) = (action_space.clone(), cfg.options.clone(), cfg.ppo.clone());
    match cfg.algo {
        Algo::Ppo => Box::new(sa_baselines::PpoAgent::new(
            obs_dim,
            space,
            cfg.flat_ppo.clone(),
            ppo,
            &mut rng,
            &device,
        )),
        Algo::Dac => Box::new(sa_baselines::DacAgent::new(
            obs_dim, space, opt, ppo, &mut rng, &device,
        )),
        Algo::Ahp => Box::new(sa_baselines::AhpAgent::new(
            obs_dim, space, opt, ppo, &mut rng, &device,
        )),
        Algo::Ppoc => Box::new(sa_baselines::PpocAgent::new(
            obs_dim, space, opt, ppo, &mut rng, &device,
        )),
        Algo::Oc => Box::new(sa_baselines::OcAgent::new(
            obs_dim, space, opt, ppo, &mut rng, &device,
        )),
        Algo::Sa => Box::new(skill_action::SaAgent::new(
            obs_dim,
            action_space.clone(),
            cfg.sa.clone(),
            cfg.ppo.clone(),
            &mut rng,
            &device,
        )),
    }
}
