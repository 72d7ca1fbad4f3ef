//! On-policy training as a library: each iteration is a full rollout (act, step the envs,
//! normalise, record) and then one update. `sa train` wraps run directories, metric files and
//! checkpoints around it; the examples and the tests use it as it is, so they cannot drift.
//!
//! ```
//! use burn::tensor::Device;
//! use sa_core::{VecEnv, VecNormalize, rng::seeded};
//! use sa_ppo::{Agent, Outcome, PpoConfig, Trainer};
//! # use sa_core::{BoxSpace, Env, EnvError, Space, Step};
//! # struct Walk { x: f64, o: BoxSpace, a: Space }
//! # impl Env for Walk {
//! #     fn id(&self) -> &str { "Walk-v0" }
//! #     fn observation_space(&self) -> &BoxSpace { &self.o }
//! #     fn action_space(&self) -> &Space { &self.a }
//! #     fn reset(&mut self, _: Option<u64>) -> Vec<f64> { self.x = 0.0; vec![0.0] }
//! #     fn step(&mut self, a: &[f64]) -> Result<Step, EnvError> {
//! #         self.x += a[0];
//! #         Ok(Step { obs: vec![self.x], reward: -self.x.abs(), terminated: false,
//! #                   truncated: false, info: vec![] })
//! #     }
//! # }
//! # struct Still { steps: usize }
//! # impl Agent for Still {
//! #     fn algo(&self) -> &'static str { "still" }
//! #     fn act(&mut self, obs: &[f32], _: &mut sa_core::rng::Rng) -> Vec<f64> { vec![0.0; obs.len()] }
//! #     fn record(&mut self, _: &Outcome) { self.steps += 1 }
//! #     fn rollout_full(&self) -> bool { self.steps >= 8 }
//! #     fn update(&mut self, _: &[f32], _: &mut sa_core::rng::Rng) -> Result<sa_ppo::Metrics, sa_ppo::UpdateError> {
//! #         self.steps = 0; Ok(vec![])
//! #     }
//! #     fn act_eval(&mut self, obs: &[f32], _: bool, _: &mut sa_core::rng::Rng) -> Vec<f64> { vec![0.0; obs.len()] }
//! #     fn episode_end(&mut self, _: usize) {}
//! #     fn state(&self) -> sa_ppo::AgentState {
//! #         let adam = sa_ppo::AdamState { step: 0, moments: vec![] };
//! #         sa_ppo::AgentState { params: vec![], adam, extra: serde_json::Value::Null }
//! #     }
//! #     fn load_state(&mut self, _: &sa_ppo::AgentState) -> Result<(), String> { Ok(()) }
//! # }
//! # let walk = || Walk { x: 0.0, o: BoxSpace::symmetric(1, f64::INFINITY),
//! #                      a: Space::Box(BoxSpace::symmetric(1, 1.0)) };
//! // Any `Agent` (SaAgent, PpoAgent, ...) on any `VecEnv`:
//! let envs = VecNormalize::new(VecEnv::new(vec![walk(), walk()]));
//! let mut trainer = Trainer::new(Still { steps: 0 }, envs, 7);
//! let metrics = trainer.iteration(|_step, _episodes| {}).unwrap();
//! assert_eq!(trainer.global_step, 16); // 8 steps of 2 envs
//! assert!(metrics.iter().any(|(k, _)| k == "charts/SPS"));
//! ```

use crate::agent::{Agent, Metrics, Outcome, UpdateError};
use sa_core::rng::{Rng, seeded};
use sa_core::{Env, EnvError, EpisodeInfo, VecNormalize};
use sa_run::metrics::{ITERATION, ROLLOUT_SECONDS, SPS, UPDATE_SECONDS};
use std::time::Instant;

/// Why an iteration stopped.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error(transparent)]
    Env(#[from] EnvError),
    #[error(transparent)]
    Update(#[from] UpdateError),
}

/// An agent, its envs and everything the loop carries from one iteration to the next.
pub struct Trainer<A, E> {
    pub agent: A,
    pub envs: VecNormalize<E>,
    /// The current normalised observations of every env.
    pub obs: Vec<f32>,
    /// Draws of the rollouts (actions) and of the updates (minibatches), kept apart so that
    /// one does not shift the other.
    pub rng_policy: Rng,
    pub rng_update: Rng,
    /// Env steps of all envs so far.
    pub global_step: u64,
    pub iteration: u64,
    pub episodes: u64,
    /// Where `charts/SPS` counts from: this process's first step.
    started: (Instant, u64),
}

impl<A: Agent, E: Env> Trainer<A, E> {
    /// A fresh run: the envs reset with `seed` (env `i` with `seed + i`), the policy draws
    /// from stream 1 of `seed`, the updates from stream 2.
    pub fn new(agent: A, mut envs: VecNormalize<E>, seed: u64) -> Self {
        let obs = envs.reset(Some(seed));
        Self {
            agent,
            envs,
            obs,
            rng_policy: seeded(seed, 1),
            rng_update: seeded(seed, 2),
            global_step: 0,
            iteration: 0,
            episodes: 0,
            started: (Instant::now(), 0),
        }
    }

    /// Continue a run from its saved pieces (a checkpoint).
    #[allow(clippy::too_many_arguments)]
    pub fn resume(
        agent: A,
        envs: VecNormalize<E>,
        obs: Vec<f32>,
        (rng_policy, rng_update): (Rng, Rng),
        (global_step, iteration, episodes): (u64, u64, u64),
    ) -> Self {
        Self {
            agent,
            envs,
            obs,
            rng_policy,
            rng_update,
            global_step,
            iteration,
            episodes,
            started: (Instant::now(), global_step),
        }
    }

    /// Env steps per second since this process started the run (or resumed it).
    pub fn steps_per_second(&self) -> f64 {
        let (t0, step0) = self.started;
        (self.global_step - step0) as f64 / t0.elapsed().as_secs_f64().max(1e-9)
    }

    /// Act and step until the agent's rollout is full; `on_step(global_step, episodes)` runs
    /// after every env step with the episodes that ended in it. Returns the seconds it took.
    pub fn rollout(
        &mut self,
        mut on_step: impl FnMut(u64, &[EpisodeInfo]),
    ) -> Result<f64, EnvError> {
        let t0 = Instant::now();
        let n = self.envs.num_envs() as u64;
        while !self.agent.rollout_full() {
            let actions = self.agent.act(&self.obs, &mut self.rng_policy);
            let step = self.envs.step(&actions)?;
            self.agent.record(&Outcome {
                rewards: &step.raw.rewards,
                terminated: &step.raw.terminated,
                truncated: &step.raw.truncated,
                final_obs: &step.final_obs,
            });
            self.obs = step.obs;
            self.global_step += n;
            self.episodes += step.raw.episodes.len() as u64;
            on_step(self.global_step, &step.raw.episodes);
        }
        Ok(t0.elapsed().as_secs_f64())
    }

    /// Learn from the full rollout (the agent's metrics alone).
    pub fn update(&mut self) -> Result<Metrics, UpdateError> {
        let m = self.agent.update(&self.obs, &mut self.rng_update)?;
        self.iteration += 1;
        Ok(m)
    }

    /// One iteration: a rollout, then the update. The agent's metrics come back with
    /// `charts/SPS`, `perf/rollout_seconds`, `perf/update_seconds` and `charts/iteration`.
    pub fn iteration(
        &mut self,
        on_step: impl FnMut(u64, &[EpisodeInfo]),
    ) -> Result<Metrics, TrainError> {
        let rollout_s = self.rollout(on_step)?;
        let t0 = Instant::now();
        let mut m = self.update()?;
        let update_s = t0.elapsed().as_secs_f64();
        m.push((SPS.into(), self.steps_per_second()));
        m.push((ROLLOUT_SECONDS.into(), rollout_s));
        m.push((UPDATE_SECONDS.into(), update_s));
        m.push((ITERATION.into(), self.iteration as f64));
        Ok(m)
    }
}
