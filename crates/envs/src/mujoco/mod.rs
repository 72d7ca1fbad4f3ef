//! The MuJoCo backend (feature `mujoco`): Gymnasium's `*-v5` envs on the same libmujoco 3.17.0
//! and the same MJCF files, read from the installed `gymnasium` package.
//!
//! [`MjEnv`] runs any [`MjTask`]; `tasks.rs` has one per Gymnasium class. Set up with
//! `cargo xtask setup-mujoco` (`.cargo/config.toml` points the build at its `.mujoco/lib`).

mod tasks;

pub use tasks::{
    Ant, HalfCheetah, Hopper, Humanoid, HumanoidStandup, InvertedDoublePendulum, InvertedPendulum,
    Reacher, Swimmer, Walker2d,
};

pub(crate) use crate::TaskOutcome;
use mujoco_rs::prelude::*;
use sa_core::rng::{Rng, seeded};
use sa_core::{BoxSpace, Env, EnvError, Space, Step, check_action, check_physical_state};
use serde::{Deserialize, Serialize, de::DeserializeOwned};
use std::path::PathBuf;
use std::sync::Arc;

/// A missing or unusable MuJoCo installation.
#[derive(Debug, thiserror::Error)]
pub enum MujocoError {
    #[error(
        "the MJCF file {0} (of the installed gymnasium or dm_control package) is missing: run \
         `cargo xtask setup-mujoco` (or set SA_MUJOCO_DIR to an installation made by it)"
    )]
    MissingAsset(PathBuf),
    #[error("MuJoCo could not load {path}: {reason}")]
    Load { path: PathBuf, reason: String },
}

/// Load the MJCF file at `path`. MuJoCo's warnings go to `tracing`, but for one: Gymnasium's and
/// dm_control's cheetah models set the `settotalmass` compiler attribute, which MuJoCo 3.17 calls
/// deprecated at every load of them; the models are theirs and load as they always did.
pub(crate) fn load_model(path: PathBuf) -> Result<MjModel, MujocoError> {
    static HANDLER: std::sync::Once = std::sync::Once::new();
    HANDLER.call_once(|| {
        // SAFETY: set once, before any model is loaded here; MuJoCo calls it with a
        // NUL-terminated message.
        unsafe { mujoco_rs::mujoco_c::mju_user_warning = Some(on_warning) };
    });
    MjModel::from_xml(&path).map_err(|e| MujocoError::Load {
        path,
        reason: e.to_string(),
    })
}

unsafe extern "C" fn on_warning(msg: *const std::os::raw::c_char) {
    if msg.is_null() {
        return;
    }
    // SAFETY: MuJoCo passes a NUL-terminated string that lives for the call.
    let text = unsafe { std::ffi::CStr::from_ptr(msg) }.to_string_lossy();
    if !text.contains("'settotalmass' is deprecated") {
        tracing::warn!("MuJoCo: {text}");
    }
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

/// The simulation state a task reads.
pub type Data = MjData<Arc<MjModel>>;

/// One Gymnasium MuJoCo class.
pub trait MjTask: Send + Default + Serialize + DeserializeOwned + 'static {
    const ID: &'static str;
    const XML: &'static str;
    const FRAME_SKIP: usize;
    const MAX_EPISODE_STEPS: usize;
    /// Whether the task reads `cfrc_ext` (contact forces), which needs `mj_rnePostConstraint`
    /// after the step. Gymnasium calls it on every step; it changes nothing else, so tasks that
    /// do not read it skip it.
    const READS_CONTACT_FORCES: bool = false;
    fn obs_dim() -> usize;
    /// Initial `(qpos, qvel)` from the model's `init_qpos`/`init_qvel`, drawing in Gymnasium's order.
    fn initial_state(
        &mut self,
        init_qpos: &[f64],
        init_qvel: &[f64],
        rng: &mut Rng,
    ) -> (Vec<f64>, Vec<f64>);
    fn observe(&self, d: &Data) -> Vec<f64>;
    /// Called after `set_state` and after every step: record what the next step compares
    /// against (Gymnasium reads some quantities, such as `xpos`, before the physics, and they lag
    /// `qpos` after `mj_step`). What it records is part of the saved state.
    fn after_physics(&mut self, d: &Data) {
        let _ = d;
    }
    /// Reward and termination after a step from `qpos_before` with the action as given.
    fn outcome(&self, qpos_before: &[f64], d: &Data, dt: f64, action: &[f64]) -> TaskOutcome;
}

/// A Gymnasium `*-v5` env on libmujoco.
pub struct MjEnv<T: MjTask> {
    data: Data,
    task: T,
    init_qpos: Vec<f64>,
    init_qvel: Vec<f64>,
    rng: Rng,
    ready: bool,
    obs_space: BoxSpace,
    act_space: Space,
}

impl<T: MjTask> MjEnv<T> {
    pub fn new() -> Result<Self, MujocoError> {
        let path = asset(T::XML)?;
        let model = load_model(path).map(Arc::new)?;
        let data = MjData::new(model.clone());
        let (low, high): (Vec<f64>, Vec<f64>) = model
            .actuator_ctrlrange()
            .iter()
            .map(|r| (r[0], r[1]))
            .unzip();
        let d = T::obs_dim();
        Ok(Self {
            init_qpos: data.qpos().to_vec(),
            init_qvel: data.qvel().to_vec(),
            data,
            task: T::default(),
            rng: seeded(0, 0),
            ready: false,
            obs_space: BoxSpace::new(vec![f64::NEG_INFINITY; d], vec![f64::INFINITY; d]),
            act_space: Space::Box(BoxSpace::new(low, high)),
        })
    }

    /// Gymnasium's `set_state`: qpos, qvel, then `mj_forward`.
    pub fn set_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Vec<f64> {
        self.data.reset();
        self.data.qpos_mut().copy_from_slice(qpos);
        self.data.qvel_mut().copy_from_slice(qvel);
        self.data.forward();
        self.task.after_physics(&self.data);
        self.ready = true;
        self.task.observe(&self.data)
    }

    /// Gymnasium's `do_simulation` alone: set `ctrl`, then `frame_skip` x `mj_step`. No
    /// observation, reward or `mj_rnePostConstraint` (the physics floor of one env step).
    pub fn simulate(&mut self, action: &[f64]) {
        self.data.ctrl_mut().copy_from_slice(action);
        for _ in 0..T::FRAME_SKIP {
            self.data.step();
        }
    }

    pub fn data(&self) -> &Data {
        &self.data
    }

    pub fn task_mut(&mut self) -> &mut T {
        &mut self.task
    }

    fn bad_state(reason: impl Into<String>) -> EnvError {
        EnvError::BadState {
            env: T::ID.into(),
            reason: reason.into(),
        }
    }

    fn dt(&self) -> f64 {
        self.data.model().opt().timestep * T::FRAME_SKIP as f64
    }
}

impl<T: MjTask> Env for MjEnv<T> {
    fn id(&self) -> &str {
        T::ID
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
        let (qpos, qvel) = self
            .task
            .initial_state(&self.init_qpos, &self.init_qvel, &mut self.rng);
        self.set_state(&qpos, &qvel)
    }
    fn step(&mut self, action: &[f64]) -> Result<Step, EnvError> {
        if !self.ready {
            return Err(EnvError::NotReset(T::ID.into()));
        }
        // Validate (NaN, length). MuJoCo clamps ctrl to ctrlrange itself, as under Gymnasium.
        check_action(T::ID, &self.act_space, action)?;
        let before = self.data.qpos().to_vec();
        self.data.ctrl_mut().copy_from_slice(action);
        for _ in 0..T::FRAME_SKIP {
            self.data.step();
        }
        // Gymnasium's do_simulation ends with mj_rnePostConstraint (cacc, cfrc_int, cfrc_ext).
        if T::READS_CONTACT_FORCES {
            self.data.rne_post_constraint();
        }
        let out = self.task.outcome(&before, &self.data, self.dt(), action);
        self.task.after_physics(&self.data);
        Ok(Step {
            obs: self.task.observe(&self.data),
            reward: out.reward,
            terminated: out.terminated,
            truncated: false,
            info: out.info,
        })
    }
    fn max_episode_steps(&self) -> Option<usize> {
        Some(T::MAX_EPISODE_STEPS)
    }
    /// MuJoCo's whole integration state (`mj_getState(mjSTATE_INTEGRATION)`: time, qpos, qvel,
    /// act, the solver's warm start, ctrl, applied forces, ...) as exact f64 bits in hex, plus the
    /// task's record, the RNG and the reset flag.
    fn save_state(&self) -> Result<serde_json::Value, EnvError> {
        serde_json::to_value(State {
            mj_state_hex: crate::hex::encode_f64(&self.data.state(STATE_SPEC)),
            task: &self.task,
            rng: &self.rng,
            ready: self.ready,
        })
        .map_err(|e| Self::bad_state(e.to_string()))
    }
    fn load_state(&mut self, state: &serde_json::Value) -> Result<(), EnvError> {
        let s: State<T, Rng, String> =
            serde_json::from_value(state.clone()).map_err(|e| Self::bad_state(e.to_string()))?;
        let mj = crate::hex::decode_f64(&s.mj_state_hex).map_err(Self::bad_state)?;
        let want = self.data.model().state_size(STATE_SPEC);
        if mj.len() != want {
            return Err(Self::bad_state(format!(
                "the saved MuJoCo state has {} numbers, this model's has {want} (a state of another env?)",
                mj.len()
            )));
        }
        self.data
            .set_state(&mj, STATE_SPEC)
            .map_err(|e| Self::bad_state(e.to_string()))?;
        self.task = s.task;
        self.rng = s.rng;
        self.ready = s.ready;
        Ok(())
    }
    fn physical_state(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        self.ready
            .then(|| (self.data.qpos().to_vec(), self.data.qvel().to_vec()))
    }
    fn set_physical_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<Vec<f64>, EnvError> {
        let (nq, nv) = (self.data.qpos().len(), self.data.qvel().len());
        check_physical_state(T::ID, qpos, qvel, nq, nv)?;
        Ok(self.set_state(qpos, qvel))
    }
}

/// Env-steps/s of the physics alone for the registered MuJoCo env `id` (`None` for other ids):
/// the ceiling of an env step on this libmujoco. The env first runs `env_steps` uniformly random
/// actions from `reset(seed)`, resetting when an episode ends (as `sa env-speed` does); then
/// each episode's actions are replayed from its initial state with [`MjEnv::simulate`] alone
/// (`ctrl`, `frame_skip` x `mj_step`), and only that replay is timed. Same trajectories, same
/// resets, no env logic.
pub fn physics_rate(id: &str, env_steps: u64, seed: u64) -> Option<Result<f64, MujocoError>> {
    fn rate<T: MjTask>(steps: u64, seed: u64) -> Result<f64, MujocoError> {
        let mut env = MjEnv::<T>::new()?;
        let (low, high) = match &env.act_space {
            Space::Box(b) => (b.low.clone(), b.high.clone()),
            Space::Discrete(_) => unreachable!("MuJoCo envs have box actions"),
        };
        let mut rng = seeded(seed, 99);
        // (qpos, qvel, actions) of every episode.
        let mut episodes: Vec<(Vec<f64>, Vec<f64>, Vec<f64>)> = Vec::new();
        let mut action = vec![0.0; low.len()];
        let new_episode = |env: &mut MjEnv<T>, seed: Option<u64>| {
            env.reset(seed);
            (
                env.data.qpos().to_vec(),
                env.data.qvel().to_vec(),
                Vec::new(),
            )
        };
        let mut current = new_episode(&mut env, Some(seed));
        for _ in 0..steps {
            for (i, a) in action.iter_mut().enumerate() {
                *a = sa_core::rng::uniform(&mut rng, low[i], high[i]);
            }
            current.2.extend_from_slice(&action);
            let s = env.step(&action).map_err(|e| MujocoError::Load {
                path: T::XML.into(),
                reason: e.to_string(),
            })?;
            if s.terminated || current.2.len() / low.len() >= T::MAX_EPISODE_STEPS {
                episodes.push(std::mem::replace(&mut current, new_episode(&mut env, None)));
            }
        }
        episodes.push(current);
        let mut seconds = 0.0;
        for (qpos, qvel, actions) in &episodes {
            env.set_state(qpos, qvel);
            let start = std::time::Instant::now();
            for a in actions.chunks_exact(low.len()) {
                env.simulate(a);
            }
            seconds += start.elapsed().as_secs_f64();
        }
        Ok(steps as f64 / f64::max(seconds, 1e-12))
    }
    type Rate = fn(u64, u64) -> Result<f64, MujocoError>;
    let table: [(&str, Rate); 10] = [
        (HalfCheetah::ID, rate::<HalfCheetah>),
        (Hopper::ID, rate::<Hopper>),
        (Walker2d::ID, rate::<Walker2d>),
        (Swimmer::ID, rate::<Swimmer>),
        (Reacher::ID, rate::<Reacher>),
        (Ant::ID, rate::<Ant>),
        (Humanoid::ID, rate::<Humanoid>),
        (HumanoidStandup::ID, rate::<HumanoidStandup>),
        (InvertedPendulum::ID, rate::<InvertedPendulum>),
        (InvertedDoublePendulum::ID, rate::<InvertedDoublePendulum>),
    ];
    table
        .iter()
        .find(|(k, _)| *k == id)
        .map(|(_, f)| f(env_steps, seed))
}

/// What [`MjEnv::save_state`] keeps of MuJoCo's data.
const STATE_SPEC: u32 = MjtState::mjSTATE_INTEGRATION as u32;

#[derive(Serialize, Deserialize)]
struct State<T, R, H> {
    mj_state_hex: H,
    task: T,
    rng: R,
    ready: bool,
}

/// `HalfCheetah-v5`.
pub type HalfCheetahV5 = MjEnv<HalfCheetah>;
