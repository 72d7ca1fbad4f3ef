//! A [`VecEnv`] whose observations come normalised by a running [`ObsNormalizer`], the one
//! place where training normalises observations (SB3's `VecNormalize`, observations only).

use crate::{Env, Space};
use crate::{EnvError, EpisodeInfo, ObsNormalizer, VecEnv, VecStep};

/// What [`VecNormalize::step`] returns: the raw step, plus its next and final observations
/// normalised with the statistics *after* they were updated with this step's observations.
#[derive(Debug, Clone, PartialEq)]
pub struct NormalizedStep {
    /// The raw step (its `obs` and `final_obs` unnormalised).
    pub raw: VecStep,
    /// Next observations, normalised, `n_envs x obs_dim`.
    pub obs: Vec<f32>,
    /// The final observation of each episode that ended this step, normalised.
    pub final_obs: Vec<Option<Vec<f32>>>,
}

impl NormalizedStep {
    pub fn rewards(&self) -> &[f64] {
        &self.raw.rewards
    }

    pub fn episodes(&self) -> &[EpisodeInfo] {
        &self.raw.episodes
    }
}

/// `envs` and the running statistics of their observations. Each step first folds the new
/// observations into the statistics, then normalises the next and the final observations with
/// the same statistics, as SB3's `VecNormalize` does. Freeze the normaliser to evaluate.
pub struct VecNormalize<E> {
    pub envs: VecEnv<E>,
    pub normalizer: ObsNormalizer,
}

impl<E: Env> VecNormalize<E> {
    /// Fresh statistics (mean 0, variance 1).
    pub fn new(envs: VecEnv<E>) -> Self {
        let normalizer = ObsNormalizer::new(envs.obs_dim());
        Self { envs, normalizer }
    }

    pub fn num_envs(&self) -> usize {
        self.envs.num_envs()
    }

    pub fn obs_dim(&self) -> usize {
        self.envs.obs_dim()
    }

    pub fn action_space(&self) -> &Space {
        self.envs.action_space()
    }

    /// Reset every env (env `i` with seed `seed + i`); returns the first observations,
    /// normalised after the statistics took them in.
    pub fn reset(&mut self, seed: Option<u64>) -> Vec<f32> {
        let raw = self.envs.reset(seed).to_vec();
        self.normalizer.observe(&raw)
    }

    /// Step every env (auto-reset) and normalise.
    pub fn step(&mut self, actions: &[f64]) -> Result<NormalizedStep, EnvError> {
        let raw = self.envs.step(actions)?;
        self.normalizer.update(&raw.obs);
        let final_obs = raw
            .final_obs
            .iter()
            .map(|f| f.as_ref().map(|o| self.normalizer.normalize(o)))
            .collect();
        let obs = self.normalizer.normalize(&raw.obs);
        Ok(NormalizedStep {
            raw,
            obs,
            final_obs,
        })
    }
}
