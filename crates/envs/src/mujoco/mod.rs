//! The MuJoCo backend (feature `mujoco`): Gymnasium's `*-v5` envs on the same libmujoco 3.17.0
//! and the same MJCF files, read from the installed `gymnasium` package.
//!
//! So far: `HalfCheetah-v5`. Set up with `cargo xtask setup-mujoco`, then `source .mujoco/env.sh`.

use mujoco_rs::prelude::*;
use sa_core::rng::{Rng, seeded, standard_normal, uniform};
use sa_core::{BoxSpace, Env, EnvError, Space, Step, check_action};
use std::path::PathBuf;
use std::sync::Arc;

/// A missing or unusable MuJoCo installation.
#[derive(Debug, thiserror::Error)]
pub enum MujocoError {
    #[error(
        "Gymnasium's MJCF file {0} is missing: run `cargo xtask setup-mujoco` (and `source .mujoco/env.sh`, \
         or set SA_MUJOCO_DIR to its directory)"
    )]
    MissingAsset(PathBuf),
    #[error("MuJoCo could not load {path}: {reason}")]
    Load { path: PathBuf, reason: String },
}

/// The installation directory: `SA_MUJOCO_DIR`, else this workspace's `.mujoco`.
pub fn mujoco_dir() -> PathBuf {
    match std::env::var_os("SA_MUJOCO_DIR") {
        Some(d) if !d.is_empty() => PathBuf::from(d),
        _ => PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../.mujoco")),
    }
}

/// Gymnasium's MJCF file `name` from the installed package.
pub fn asset(name: &str) -> Result<PathBuf, MujocoError> {
    let p = mujoco_dir()
        .join("python/gymnasium/envs/mujoco/assets")
        .join(name);
    if p.is_file() {
        Ok(p)
    } else {
        Err(MujocoError::MissingAsset(p))
    }
}

fn load(name: &str) -> Result<Arc<MjModel>, MujocoError> {
    let path = asset(name)?;
    MjModel::from_xml(&path)
        .map(Arc::new)
        .map_err(|e| MujocoError::Load {
            path,
            reason: e.to_string(),
        })
}

/// `HalfCheetah-v5` exactly: the same model, `frame_skip` 5, obs `qpos[1:]` + `qvel`, reward
/// `forward_reward_weight x (x' - x) / dt - 0.1 |a|^2`, reset noise U(+-0.1) on qpos and
/// 0.1 N(0, 1) on qvel.
pub struct HalfCheetahV5 {
    data: MjData<Arc<MjModel>>,
    init_qpos: Vec<f64>,
    init_qvel: Vec<f64>,
    rng: Rng,
    ready: bool,
    obs_space: BoxSpace,
    act_space: Space,
}

const FRAME_SKIP: usize = 5;

impl HalfCheetahV5 {
    pub const ID: &'static str = "HalfCheetah-v5";

    pub fn new() -> Result<Self, MujocoError> {
        let model = load("half_cheetah.xml")?;
        let data = MjData::new(model.clone());
        let init_qpos = data.qpos().to_vec();
        let init_qvel = data.qvel().to_vec();
        let nu = data.ctrl().len();
        Ok(Self {
            data,
            init_qpos,
            init_qvel,
            rng: seeded(0, 0),
            ready: false,
            obs_space: BoxSpace::new(vec![f64::NEG_INFINITY; 17], vec![f64::INFINITY; 17]),
            act_space: Space::Box(BoxSpace::symmetric(nu, 1.0)),
        })
    }

    /// Gymnasium's `set_state`: qpos, qvel, then `mj_forward`.
    pub fn set_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Vec<f64> {
        self.data.reset();
        self.data.qpos_mut().copy_from_slice(qpos);
        self.data.qvel_mut().copy_from_slice(qvel);
        self.data.forward();
        self.ready = true;
        self.obs()
    }

    pub fn qpos(&self) -> &[f64] {
        self.data.qpos()
    }

    pub fn qvel(&self) -> &[f64] {
        self.data.qvel()
    }

    fn dt(&self) -> f64 {
        self.data.model().opt().timestep * FRAME_SKIP as f64
    }

    fn obs(&self) -> Vec<f64> {
        let mut o = self.data.qpos()[1..].to_vec();
        o.extend_from_slice(self.data.qvel());
        o
    }
}

impl Env for HalfCheetahV5 {
    fn id(&self) -> &str {
        Self::ID
    }
    fn observation_space(&self) -> &BoxSpace {
        &self.obs_space
    }
    fn action_space(&self) -> &Space {
        &self.act_space
    }
    fn reset(&mut self, seed: Option<u64>) -> Vec<f64> {
        if let Some(s) = seed {
            self.rng = seeded(s, 0);
        }
        let qpos: Vec<f64> = self
            .init_qpos
            .iter()
            .map(|q| q + uniform(&mut self.rng, -0.1, 0.1))
            .collect();
        let qvel: Vec<f64> = self
            .init_qvel
            .iter()
            .map(|v| v + 0.1 * standard_normal(&mut self.rng))
            .collect();
        self.set_state(&qpos, &qvel)
    }
    fn step(&mut self, action: &[f64]) -> Result<Step, EnvError> {
        if !self.ready {
            return Err(EnvError::NotReset(Self::ID.into()));
        }
        // Validate (NaN, length); MuJoCo clamps ctrl to ctrlrange itself, as in Gymnasium.
        check_action(Self::ID, &self.act_space, action)?;
        let x_before = self.data.qpos()[0];
        self.data.ctrl_mut().copy_from_slice(action);
        for _ in 0..FRAME_SKIP {
            self.data.step();
        }
        self.data.rne_post_constraint();
        let x_after = self.data.qpos()[0];
        let x_velocity = (x_after - x_before) / self.dt();
        let ctrl_cost = 0.1 * action.iter().map(|a| a * a).sum::<f64>();
        Ok(Step {
            obs: self.obs(),
            reward: x_velocity - ctrl_cost,
            terminated: false,
            truncated: false,
            info: vec![
                ("x_position", x_after),
                ("x_velocity", x_velocity),
                ("reward_forward", x_velocity),
                ("reward_ctrl", -ctrl_cost),
            ],
        })
    }
    fn max_episode_steps(&self) -> Option<usize> {
        Some(1000)
    }
}
