//! The env catalogue: every id `sa-envs` registers and its [`EnvFamily`], so that tools that
//! do not link the envs (xtask, the report) know what a build needs to run an env, without
//! guessing from its name. `sa-envs` tests that its registry and this table agree.

/// Which kind of environment an id is, and so what a build needs to provide it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EnvFamily {
    /// The dependency-free classic-control tasks (`Pendulum-v1`, `CartPole-v1`).
    ClassicControl,
    /// The pure-Rust locomotion suite on rapier (`rapier/...-v0`).
    Rapier,
    /// Gymnasium's MuJoCo `-v5` envs ([`MUJOCO_IDS`]): registered in every build, built only
    /// with `sa-envs`' `mujoco` feature.
    Mujoco,
    /// The DeepMind Control Suite tasks on MuJoCo ([`DMC_IDS`], `dmc/<domain>-<task>`): like
    /// [`EnvFamily::Mujoco`], registered in every build and built only with the `mujoco` feature.
    Dmc,
}

impl EnvFamily {
    /// Whether a build needs the `mujoco` feature for envs of this family.
    pub fn needs_mujoco(self) -> bool {
        matches!(self, EnvFamily::Mujoco | EnvFamily::Dmc)
    }
}

/// Gymnasium's ten MuJoCo `-v5` env ids, in registry order.
pub const MUJOCO_IDS: [&str; 10] = [
    "HalfCheetah-v5",
    "Hopper-v5",
    "Walker2d-v5",
    "Swimmer-v5",
    "Reacher-v5",
    "Ant-v5",
    "Humanoid-v5",
    "HumanoidStandup-v5",
    "InvertedPendulum-v5",
    "InvertedDoublePendulum-v5",
];

/// The DeepMind Control Suite tasks (dm_control 1.0.50, four of them the DAC code base's custom
/// ones), `dmc/<domain>-<task>` with dm_control's domain and task names, in registry order.
pub const DMC_IDS: [&str; 12] = [
    "dmc/cartpole-balance",
    "dmc/cartpole-balance_sparse",
    "dmc/reacher-easy",
    "dmc/reacher-hard",
    "dmc/cheetah-run",
    "dmc/cheetah-backward",
    "dmc/walker-stand",
    "dmc/walker-walk",
    "dmc/walker-squat",
    "dmc/walker-backward",
    "dmc/fish-upright",
    "dmc/fish-downleft",
];

/// The envs that are not MuJoCo ones, in registry order, with their families.
pub const OTHER_ENVS: [(&str, EnvFamily); 9] = [
    ("Pendulum-v1", EnvFamily::ClassicControl),
    ("CartPole-v1", EnvFamily::ClassicControl),
    ("rapier/HalfCheetah-v0", EnvFamily::Rapier),
    ("rapier/HalfCheetahBackward-v0", EnvFamily::Rapier),
    ("rapier/Swimmer-v0", EnvFamily::Rapier),
    ("rapier/Reacher-v0", EnvFamily::Rapier),
    ("rapier/Hopper-v0", EnvFamily::Rapier),
    ("rapier/Walker2d-v0", EnvFamily::Rapier),
    ("rapier/HumanoidStandup-v0", EnvFamily::Rapier),
];

/// Every registered env id with its family, in registry order.
pub fn catalogue() -> impl Iterator<Item = (&'static str, EnvFamily)> {
    OTHER_ENVS
        .into_iter()
        .chain(MUJOCO_IDS.into_iter().map(|id| (id, EnvFamily::Mujoco)))
        .chain(DMC_IDS.into_iter().map(|id| (id, EnvFamily::Dmc)))
}

/// The family of a registered env id; `None` for an id that is not registered.
pub fn family(id: &str) -> Option<EnvFamily> {
    catalogue().find(|(i, _)| *i == id).map(|(_, f)| f)
}

/// Whether `id` runs on MuJoCo (one of Gymnasium's MuJoCo envs or a DeepMind Control Suite
/// task) and so needs the `mujoco` feature.
pub fn needs_mujoco(id: &str) -> bool {
    family(id).is_some_and(EnvFamily::needs_mujoco)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_catalogue_has_unique_ids_and_knows_the_families() {
        let ids: Vec<&str> = catalogue().map(|(id, _)| id).collect();
        let mut unique = ids.clone();
        unique.sort_unstable();
        unique.dedup();
        assert_eq!(unique.len(), ids.len());
        assert_eq!(family("Pendulum-v1"), Some(EnvFamily::ClassicControl));
        assert_eq!(family("rapier/Hopper-v0"), Some(EnvFamily::Rapier));
        assert_eq!(family("Ant-v5"), Some(EnvFamily::Mujoco));
        assert_eq!(family("Pong-v5"), None);
        assert!(needs_mujoco("HalfCheetah-v5") && !needs_mujoco("rapier/HalfCheetah-v0"));
        assert!(!needs_mujoco("Pong-v5"));
        assert_eq!(family("dmc/walker-walk"), Some(EnvFamily::Dmc));
        assert!(needs_mujoco("dmc/cartpole-balance"));
    }
}
