//! Environments for the skill-action workspace, behind [`sa_core::Env`].
//!
//! The dependency-free classic-control tasks: [`Pendulum`] (`Pendulum-v1`,
//! continuous) and [`CartPole`] (`CartPole-v1`, discrete), both exactly as Gymnasium defines
//! them; the rapier locomotion suite ([`planar`], [`humanoid`]); and Gymnasium's ten MuJoCo v5
//! envs ([`MUJOCO_IDS`]) and twelve DeepMind Control Suite tasks ([`DMC_IDS`], [`dmc`]),
//! registered in every build but built only with the `mujoco` feature (see [`EnvFamily`]).
//! [`make`] builds a registered env with its time limit; [`registry`] lists them.
//! This crate does not depend on burn.
//!
//! ```
//! use sa_core::Env;
//!
//! let mut env = sa_envs::make("Pendulum-v1").unwrap();
//! let obs = env.reset(Some(42));
//! assert_eq!(obs.len(), 3);
//! let mut steps = 0;
//! loop {
//!     let s = env.step(&[0.0]).unwrap();
//!     steps += 1;
//!     if s.terminated || s.truncated { break; }
//! }
//! assert_eq!(steps, 200);
//! assert!(sa_envs::make("Pendulum-v0").err().unwrap().to_string().contains("Pendulum-v1"));
//! ```

mod cartpole;
pub mod dmc;
mod hex;
pub mod humanoid;
#[cfg(feature = "mujoco")]
pub mod mujoco;
mod pendulum;
pub mod planar;

pub use cartpole::CartPole;

/// What one step of a task produced, before its env wraps it into a [`sa_core::Step`]: the
/// planar (rapier) and the MuJoCo tasks both return it.
pub struct TaskOutcome {
    pub reward: f64,
    pub terminated: bool,
    /// Reward terms and diagnostics, Gymnasium's names (`reward_forward`, `x_velocity`, ...).
    pub info: Vec<(&'static str, f64)>,
}
pub use pendulum::{Pendulum, angle_normalize};

use planar::PlanarEnv;
use sa_core::{Env, TimeLimit};

/// Which kind of environment a spec is, and so what a build needs to provide it. Defined with
/// the id table in `sa-run` ([`sa_run::envs`]), which tools that do not link the envs read;
/// `tests/registry.rs` checks that the two agree.
pub use sa_run::envs::EnvFamily;

/// A registered environment: its id, its family and how to build it.
pub struct EnvSpec {
    pub id: &'static str,
    pub description: &'static str,
    pub family: EnvFamily,
    build: fn(&'static str) -> Result<Box<dyn Env>, MakeError>,
}

impl EnvSpec {
    /// Build the env wrapped in its registered time limit.
    pub fn make(&self) -> Result<Box<dyn Env>, MakeError> {
        (self.build)(self.id)
    }

    /// Whether this env runs on MuJoCo (and so needs the `mujoco` feature).
    pub fn needs_mujoco(&self) -> bool {
        self.family.needs_mujoco()
    }
}

/// Gymnasium's ten MuJoCo `-v5` env ids, in registry order. They are registered in every build;
/// with the `mujoco` feature each is built by its `mujoco::MjTask`, whose `ID` is the same.
pub use sa_run::envs::MUJOCO_IDS;

/// The DeepMind Control Suite task ids (`dmc/<domain>-<task>`), in registry order; with the
/// `mujoco` feature each is built by [`dmc::make_task`].
pub use sa_run::envs::DMC_IDS;

/// Why `make` gave no env.
#[derive(Debug, thiserror::Error)]
pub enum MakeError {
    #[error(transparent)]
    Unknown(#[from] UnknownEnv),
    /// A registered env whose backend is not in this build (a MuJoCo id without the `mujoco`
    /// feature) or is not installed.
    #[error("{id} cannot be built: {reason}")]
    Unavailable { id: String, reason: String },
}

fn with_limit<E: Env + 'static>(env: E) -> Box<dyn Env> {
    match env.max_episode_steps() {
        Some(n) => Box::new(TimeLimit::new(env, n)),
        None => Box::new(env),
    }
}

/// Every environment this crate provides.
pub fn registry() -> &'static [EnvSpec] {
    static REGISTRY: std::sync::OnceLock<Vec<EnvSpec>> = std::sync::OnceLock::new();
    REGISTRY.get_or_init(|| {
    let mut specs = vec![
        EnvSpec {
            id: "Pendulum-v1",
            description: "classic control, continuous torque, 200-step limit",
            family: EnvFamily::ClassicControl,
            build: |_| Ok(with_limit(Pendulum::new())),
        },
        EnvSpec {
            id: "CartPole-v1",
            description: "classic control, 2 discrete actions, 500-step limit",
            family: EnvFamily::ClassicControl,
            build: |_| Ok(with_limit(CartPole::new())),
        },
        EnvSpec {
            id: "rapier/HalfCheetah-v0",
            description: "planar runner (rapier2d), 17 obs, 6 actions, 1000-step limit",
            family: EnvFamily::Rapier,
            build: |_| Ok(with_limit(PlanarEnv::<planar::HalfCheetah>::new())),
        },
        EnvSpec {
            id: "rapier/HalfCheetahBackward-v0",
            description: "the planar runner rewarded for running backward (transfer from rapier/HalfCheetah-v0)",
            family: EnvFamily::Rapier,
            build: |_| Ok(with_limit(PlanarEnv::<planar::HalfCheetahBackward>::new())),
        },
        EnvSpec {
            id: "rapier/Swimmer-v0",
            description: "3-link swimmer in a viscous fluid (rapier2d), 8 obs, 2 actions, 1000-step limit",
            family: EnvFamily::Rapier,
            build: |_| Ok(with_limit(PlanarEnv::<planar::Swimmer>::new())),
        },
        EnvSpec {
            id: "rapier/Reacher-v0",
            description: "2-link arm reaching a random target (rapier2d), 10 obs, 2 actions, 50-step limit",
            family: EnvFamily::Rapier,
            build: |_| Ok(with_limit(PlanarEnv::<planar::Reacher>::new())),
        },
        EnvSpec {
            id: "rapier/Hopper-v0",
            description: "one-legged hopper (rapier2d), 11 obs, 3 actions, terminates when unhealthy, 1000-step limit",
            family: EnvFamily::Rapier,
            build: |_| Ok(with_limit(PlanarEnv::<planar::Hopper>::new())),
        },
        EnvSpec {
            id: "rapier/Walker2d-v0",
            description: "planar biped (rapier2d), 17 obs, 6 actions, terminates when unhealthy, 1000-step limit",
            family: EnvFamily::Rapier,
            build: |_| Ok(with_limit(PlanarEnv::<planar::Walker2d>::new())),
        },
        EnvSpec {
            id: "rapier/HumanoidStandup-v0",
            description: "3-D humanoid standing up from the floor (rapier3d multibody), 348 obs, 17 actions, 1000-step limit",
            family: EnvFamily::Rapier,
            build: |_| Ok(with_limit(humanoid::HumanoidStandup::new())),
        },
    ];
    specs.extend(mujoco_specs());
    specs.extend(dmc_specs());
    specs
    })
}

/// Gymnasium's ten MuJoCo `-v5` envs (feature `mujoco`), in the order of [`MUJOCO_IDS`].
#[cfg(feature = "mujoco")]
fn mujoco_specs() -> Vec<EnvSpec> {
    use mujoco::*;
    fn build<T: MjTask>(_id: &'static str) -> Result<Box<dyn Env>, MakeError> {
        MjEnv::<T>::new()
            .map(with_limit)
            .map_err(|e| MakeError::Unavailable {
                id: T::ID.to_string(),
                reason: e.to_string(),
            })
    }
    macro_rules! spec {
        ($t:ty, $d:expr) => {
            EnvSpec {
                id: <$t as MjTask>::ID,
                description: $d,
                family: EnvFamily::Mujoco,
                build: build::<$t>,
            }
        };
    }
    vec![
        spec!(HalfCheetah, "MuJoCo, Gymnasium HalfCheetah-v5 exactly"),
        spec!(Hopper, "MuJoCo, Gymnasium Hopper-v5 exactly"),
        spec!(Walker2d, "MuJoCo, Gymnasium Walker2d-v5 exactly"),
        spec!(Swimmer, "MuJoCo, Gymnasium Swimmer-v5 exactly"),
        spec!(Reacher, "MuJoCo, Gymnasium Reacher-v5 exactly"),
        spec!(Ant, "MuJoCo, Gymnasium Ant-v5 exactly"),
        spec!(Humanoid, "MuJoCo, Gymnasium Humanoid-v5 exactly"),
        spec!(
            HumanoidStandup,
            "MuJoCo, Gymnasium HumanoidStandup-v5 exactly"
        ),
        spec!(
            InvertedPendulum,
            "MuJoCo, Gymnasium InvertedPendulum-v5 exactly"
        ),
        spec!(
            InvertedDoublePendulum,
            "MuJoCo, Gymnasium InvertedDoublePendulum-v5 exactly"
        ),
    ]
}

/// Why a MuJoCo-backed id cannot be built without the `mujoco` feature.
#[cfg(not(feature = "mujoco"))]
fn unavailable(id: &'static str) -> Result<Box<dyn Env>, MakeError> {
    Err(MakeError::Unavailable {
        id: id.to_string(),
        reason: format!(
            "this build has no MuJoCo backend: `{id}` needs the `mujoco` feature. Install \
             MuJoCo with `cargo xtask setup-mujoco`, then build and run with \
             `--features mujoco`, e.g. \
             `cargo run -p sa-experiments --features mujoco --bin sa -- train --env {id}`"
        ),
    })
}

/// Without the `mujoco` feature: the ten MuJoCo ids, registered so that `make` says what they
/// need instead of "unknown env id".
#[cfg(not(feature = "mujoco"))]
fn mujoco_specs() -> Vec<EnvSpec> {
    MUJOCO_IDS
        .iter()
        .map(|&id| EnvSpec {
            id,
            description: "MuJoCo, Gymnasium v5 (needs the `mujoco` feature)",
            family: EnvFamily::Mujoco,
            build: unavailable,
        })
        .collect()
}

/// The DeepMind Control Suite tasks (feature `mujoco`), in the order of [`DMC_IDS`].
#[cfg(feature = "mujoco")]
fn dmc_specs() -> Vec<EnvSpec> {
    fn build(id: &'static str) -> Result<Box<dyn Env>, MakeError> {
        let unavailable = |reason: String| MakeError::Unavailable {
            id: id.to_string(),
            reason,
        };
        match dmc::make_task(id) {
            Some(Ok(env)) => Ok(with_limit(env)),
            Some(Err(e)) => Err(unavailable(e.to_string())),
            None => Err(unavailable("not a ported dm_control task".into())),
        }
    }
    DMC_IDS
        .iter()
        .map(|&id| EnvSpec {
            id,
            description: dmc_description(id),
            family: EnvFamily::Dmc,
            build,
        })
        .collect()
}

/// Without the `mujoco` feature: the suite ids, registered so that `make` says what they need.
#[cfg(not(feature = "mujoco"))]
fn dmc_specs() -> Vec<EnvSpec> {
    DMC_IDS
        .iter()
        .map(|&id| EnvSpec {
            id,
            description: "DeepMind Control Suite on MuJoCo (needs the `mujoco` feature)",
            family: EnvFamily::Dmc,
            build: unavailable,
        })
        .collect()
}

/// What `sa list-envs` says of a suite task.
#[cfg_attr(not(feature = "mujoco"), allow(dead_code))]
fn dmc_description(id: &str) -> &'static str {
    match id {
        "dmc/cheetah-backward"
        | "dmc/walker-squat"
        | "dmc/walker-backward"
        | "dmc/fish-downleft" => {
            "MuJoCo, a dm_control 1.0.50 domain with the DAC code base's reward, 1000-step limit"
        }
        _ => "MuJoCo, dm_control 1.0.50's suite task exactly, 1000-step limit",
    }
}

/// An env id that is not registered.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("unknown env id `{id}`; known ids: {known}")]
pub struct UnknownEnv {
    pub id: String,
    pub known: String,
}

/// Build a registered env (with its time limit) by id.
pub fn make(id: &str) -> Result<Box<dyn Env>, MakeError> {
    match registry().iter().find(|s| s.id == id) {
        Some(spec) => spec.make(),
        None => Err(UnknownEnv {
            id: id.to_string(),
            known: registry()
                .iter()
                .map(|s| s.id)
                .collect::<Vec<_>>()
                .join(", "),
        }
        .into()),
    }
}
