//! The training configuration: defaults, a TOML file, explicit flags, `--set key=value`
//! overrides (in that order of precedence), validation.

mod bugs;
mod keys;

use sa_baselines::{FlatPpoConfig, OptionsConfig};
use sa_ppo::{ConfigError, PpoConfig};
use serde::{Deserialize, Serialize};
use skill_action::SaConfig;

pub use crate::algo::Algo;

/// The settings a resumed run may change (applied and recorded in its `config.toml`); any
/// other difference from the run's own config is refused.
pub const CHANGEABLE_ON_RESUME: &[&str] = &[
    "total_steps",
    "checkpoint_every",
    "log_every",
    "keep_checkpoints",
    "allow_metrics_gap",
];

/// CPU backends, chosen at run time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Backend {
    Flex,
    Ndarray,
}

impl Backend {
    pub fn device(self) -> burn::tensor::Device {
        match self {
            Backend::Flex => burn::tensor::Device::flex(),
            // Deprecated upstream in 0.22 in favour of flex; kept as the second backend.
            #[allow(deprecated)]
            Backend::Ndarray => burn::tensor::Device::ndarray(),
        }
    }

    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "flex" => Ok(Backend::Flex),
            "ndarray" => Ok(Backend::Ndarray),
            other => Err(format!(
                "unknown backend `{other}`; known backends: flex, ndarray"
            )),
        }
    }
}

/// Every setting of a training run; `config.toml` in the run directory holds it resolved.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    pub algo: Algo,
    pub env: String,
    pub total_steps: u64,
    /// A second task (`--then-env`): after `switch_at` env steps the run abandons its running
    /// episodes and trains on this env, networks, optimiser and normaliser carried over. Empty:
    /// one task.
    #[serde(default)]
    pub then_env: String,
    /// When the second task starts: at the end of the first iteration that reaches this step.
    #[serde(default)]
    pub switch_at: u64,
    /// Start from the networks of another run's checkpoint (`--init-from`; same algorithm,
    /// same observation and action sizes), with a fresh optimiser, frozen as a switch to a
    /// second task freezes (`sa.transfer_freeze`). Empty: fresh networks.
    #[serde(default)]
    pub init_from: String,
    /// With `init_from`: also start from that run's observation normaliser.
    #[serde(default = "yes")]
    pub init_normalizer: bool,
    pub seed: u64,
    /// A free-form name of this run's variant (e.g. `two_phase`): a grid's run directory is
    /// `ALGO-LABEL__ENV__sSEED` and its report groups runs by `ALGO-LABEL`. Empty: none.
    #[serde(default)]
    pub label: String,
    pub backend: Backend,
    /// Write a checkpoint every this many updates (and at the end).
    pub checkpoint_every: u64,
    /// Write the update's losses to the metrics every this many updates (episode returns are
    /// always written). OC updates every 20 steps, so it logs every 100th.
    #[serde(default = "one")]
    pub log_every: u64,
    /// Older checkpoints kept beside `latest.ckpt` (`previous.ckpt`, `previous-2.ckpt`, ...);
    /// `--resume` falls back to them when the latest is missing or corrupt.
    #[serde(default = "one")]
    pub keep_checkpoints: u64,
    /// Also write a TensorBoard event file (`events.out.tfevents.*.sa`) with every metric.
    #[serde(default = "yes")]
    pub tensorboard: bool,
    /// `--resume` even where a metrics file ends before the checkpoint's step (cut or deleted
    /// since): the gap is recorded in `status.json`. Without it that is refused.
    #[serde(default)]
    pub allow_metrics_gap: bool,
    pub ppo: PpoConfig,
    pub sa: SaConfig,
    pub flat_ppo: FlatPpoConfig,
    /// Settings of the option baselines (dac, ahp, ppoc, oc).
    #[serde(default)]
    pub options: OptionsConfig,
}

fn one() -> u64 {
    1
}

fn yes() -> bool {
    true
}

impl TrainConfig {
    /// Whether a run at `global_step` (a checkpoint's) has switched to its second task: the
    /// switch comes at the end of the first iteration that reaches `switch_at`, before its
    /// checkpoint.
    pub fn switched_at(&self, global_step: u64) -> bool {
        !self.then_env.is_empty() && global_step >= self.switch_at
    }

    /// The task a run trains on at `global_step`: `env`, or `then_env` once switched.
    pub fn env_at(&self, global_step: u64) -> &str {
        if self.switched_at(global_step) {
            &self.then_env
        } else {
            &self.env
        }
    }

    /// The defaults for `algo`: docs/decisions.md §2.6. OC runs 4 workers x 5-step rollouts; the
    /// others 1 x 2048.
    pub fn defaults_for(algo: Algo) -> Self {
        let mut cfg = Self {
            algo,
            ..Self::default()
        };
        if algo == Algo::Oc {
            cfg.ppo.num_envs = 4;
            cfg.ppo.rollout_length = 5;
            cfg.ppo.minibatch_size = 20; // one gradient step on the whole 4 x 5 batch
            // 20 steps per update: checkpoint every 10,000 steps and log every 2,000, as the
            // 2048-step algorithms do with their defaults.
            cfg.checkpoint_every = 500;
            cfg.log_every = 100;
        }
        cfg
    }
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            algo: Algo::Sa,
            env: "Pendulum-v1".into(),
            total_steps: 1_000_000,
            then_env: String::new(),
            switch_at: 0,
            init_from: String::new(),
            init_normalizer: true,
            seed: 1,
            label: String::new(),
            backend: Backend::Flex,
            checkpoint_every: 5,
            log_every: 1,
            keep_checkpoints: 1,
            tensorboard: true,
            allow_metrics_gap: false,
            ppo: PpoConfig::default(),
            sa: SaConfig::default(),
            flat_ppo: FlatPpoConfig::default(),
            options: OptionsConfig::default(),
        }
    }
}

/// A configuration that cannot be used, with the fix in the message.
#[derive(Debug, thiserror::Error)]
pub enum ConfigLoadError {
    #[error("unknown config key `{key}`{hint}")]
    UnknownKey { key: String, hint: String },
    #[error("cannot read config file {path}: {error}")]
    Read { path: String, error: std::io::Error },
    #[error("config file {path} is not valid TOML: {message}")]
    Parse { path: String, message: String },
    #[error("`--set {0}` is not of the form key=value (e.g. --set ppo.lr=1e-4)")]
    BadSet(String),
    #[error("config key `{key}`: {message}")]
    Type { key: String, message: String },
    #[error(transparent)]
    Invalid(#[from] ConfigError),
    #[error("unknown algorithm `{0}`; known algorithms: {known}", known = Algo::known())]
    UnknownAlgo(String),
    #[error(transparent)]
    UnknownEnv(#[from] sa_envs::MakeError),
    #[error(transparent)]
    Memory(#[from] crate::memory::MemoryError),
}

/// What a user asked for: a TOML file, explicit flags (as config keys) and `--set`s. The
/// precedence is defaults < file < flags < `--set`, for every key.
#[derive(Debug, Clone, Default)]
pub struct ConfigRequest {
    pub file: Option<std::path::PathBuf>,
    /// Explicit command-line flags as `(key, value)`, e.g. `("seed", 99)`.
    pub flags: Vec<(String, toml::Value)>,
    /// `key=value` strings of `--set`.
    pub sets: Vec<String>,
}

impl ConfigRequest {
    fn file_table(&self) -> Result<Option<toml::Value>, ConfigLoadError> {
        let Some(path) = &self.file else {
            return Ok(None);
        };
        let text = std::fs::read_to_string(path).map_err(|error| ConfigLoadError::Read {
            path: path.display().to_string(),
            error,
        })?;
        toml::from_str::<toml::Table>(&text)
            .map(|t| Some(toml::Value::Table(t)))
            .map_err(|e| ConfigLoadError::Parse {
                path: path.display().to_string(),
                message: e.to_string(),
            })
    }

    fn parsed_sets(&self) -> Result<Vec<(String, toml::Value)>, ConfigLoadError> {
        self.sets
            .iter()
            .map(|s| {
                let (k, v) = s
                    .split_once('=')
                    .ok_or_else(|| ConfigLoadError::BadSet(s.clone()))?;
                let k = k.trim();
                if k.is_empty() || k.split('.').any(str::is_empty) {
                    return Err(ConfigLoadError::BadSet(s.clone()));
                }
                Ok((k.to_string(), keys::parse_set_value(v.trim())))
            })
            .collect()
    }

    /// The config this request gives on top of `base` (a resumed run's own config), or on top
    /// of the defaults of the algorithm it names (`sa` if none).
    pub fn resolve(&self, base: Option<&TrainConfig>) -> Result<TrainConfig, ConfigLoadError> {
        let file = self.file_table()?;
        let sets = self.parsed_sets()?;
        let base = match base {
            Some(b) => b.clone(),
            None => {
                // The algorithm picks the defaults (OC's differ), so find it first, by precedence.
                let named = |v: Option<&toml::Value>| v.and_then(|v| v.as_str()).map(String::from);
                let algo = sets
                    .iter()
                    .chain(&self.flags)
                    .rev()
                    .find(|(k, _)| k == "algo")
                    .and_then(|(_, v)| named(Some(v)))
                    .or_else(|| named(file.as_ref().and_then(|f| f.get("algo"))))
                    .unwrap_or_else(|| "sa".into());
                TrainConfig::defaults_for(
                    Algo::from_name(&algo).ok_or(ConfigLoadError::UnknownAlgo(algo))?,
                )
            }
        };
        let mut overrides: Vec<(String, toml::Value)> = Vec::new();
        if let Some(f) = &file {
            let mut leaves = Vec::new();
            keys::leaves("", f, &mut leaves);
            overrides.extend(leaves.into_iter().map(|(k, v)| (k, v.clone())));
        }
        overrides.extend(self.flags.iter().cloned());
        overrides.extend(sets);
        base.with_overrides(&overrides)
    }
}

/// `overrides` with every `sa.variant` replaced by the switches it stands for, first (so that a
/// switch given anywhere, in a file, a flag or a `--set`, overrides the variant).
fn expand_sa_variant(
    overrides: &[(String, toml::Value)],
) -> Result<Vec<(String, toml::Value)>, ConfigLoadError> {
    let mut out = Vec::new();
    for (_, given) in overrides
        .iter()
        .filter(|(k, _)| k == sa_run::config::SA_VARIANT)
    {
        let pairs = given
            .as_str()
            .and_then(sa_run::config::sa_variant)
            .ok_or_else(|| ConfigLoadError::Type {
                key: sa_run::config::SA_VARIANT.into(),
                message: format!("unknown variant {given}, expected `paper` or `released`"),
            })?;
        out.extend(
            pairs
                .iter()
                .map(|(k, v)| (k.to_string(), keys::parse_set_value(v))),
        );
    }
    let rest = overrides
        .iter()
        .filter(|(k, _)| k != sa_run::config::SA_VARIANT);
    out.extend(rest.cloned());
    Ok(out)
}

/// The first override that alone makes `reference` fail to deserialise (an unknown variant of
/// an enum-valued key, say), to name it in the error.
fn culprit(reference: &toml::Value, overrides: &[(String, toml::Value)]) -> String {
    overrides
        .iter()
        .find(|(key, given)| {
            let mut one = reference.clone();
            keys::set_path(&mut one, keys::current_name(key), given.clone());
            one.try_into::<TrainConfig>().is_err()
        })
        .map_or_else(|| "(one of the settings)".into(), |(key, _)| key.clone())
}

impl TrainConfig {
    /// Defaults, then the file, then each `key=value`; every key checked against the known ones.
    pub fn load(
        base: TrainConfig,
        file: Option<&std::path::Path>,
        sets: &[String],
    ) -> Result<TrainConfig, ConfigLoadError> {
        ConfigRequest {
            file: file.map(Into::into),
            flags: Vec::new(),
            sets: sets.to_vec(),
        }
        .resolve(Some(&base))
    }

    /// `self` with each `(dotted key, value)` applied in order: unknown keys get a hint, values
    /// are checked against the type of the key's default, then the whole is validated.
    pub fn with_overrides(
        &self,
        overrides: &[(String, toml::Value)],
    ) -> Result<TrainConfig, ConfigLoadError> {
        let mut value = toml::Value::try_from(self).map_err(|e| ConfigLoadError::Type {
            key: "(the starting config)".into(),
            message: e.to_string(),
        })?;
        let reference = value.clone();
        let overrides = &expand_sa_variant(overrides)?;
        let mut known_leaves = Vec::new();
        keys::leaves("", &reference, &mut known_leaves);
        let known: Vec<String> = known_leaves.into_iter().map(|(k, _)| k).collect();
        for (key, given) in overrides {
            let key = &keys::current_name(key).to_string();
            let Some(default) = keys::get(&reference, key) else {
                return Err(ConfigLoadError::UnknownKey {
                    hint: keys::nearest(key, &known),
                    key: key.clone(),
                });
            };
            if default.is_table() {
                // A whole section (`ppo = {}` or `--set ppo=...`): only a table fits.
                if !given.is_table() {
                    return Err(ConfigLoadError::Type {
                        key: key.clone(),
                        message: "this is a section; set one of its keys, e.g. `ppo.lr`".into(),
                    });
                }
                continue;
            }
            let v = keys::coerce(key, given.clone(), default)?;
            if key == "algo"
                && let Some(name) = v.as_str()
                && Algo::from_name(name).is_none()
            {
                return Err(ConfigLoadError::UnknownAlgo(name.to_string()));
            }
            keys::set_path(&mut value, key, v);
        }
        let cfg: TrainConfig =
            value
                .try_into()
                .map_err(|e: toml::de::Error| ConfigLoadError::Type {
                    key: culprit(&reference, overrides),
                    message: e.message().to_string(),
                })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// The settings in which `asked` differs from `self` (a resumed run's own config), as
    /// `(key, run's value, asked value)`.
    pub fn differences(&self, asked: &TrainConfig) -> Vec<(String, String, String)> {
        let (a, b) = (toml::Value::try_from(self), toml::Value::try_from(asked));
        let (Ok(a), Ok(b)) = (a, b) else {
            return vec![("(config)".into(), "?".into(), "?".into())];
        };
        let (mut la, mut lb) = (Vec::new(), Vec::new());
        keys::leaves("", &a, &mut la);
        keys::leaves("", &b, &mut lb);
        la.into_iter()
            .filter_map(|(k, va)| {
                let vb = keys::get(&b, &k);
                (vb != Some(va)).then(|| {
                    let shown = vb.map_or("(absent)".into(), |v| v.to_string());
                    (k, va.to_string(), shown)
                })
            })
            .collect()
    }

    /// Reject impossible values before anything runs.
    pub fn validate(&self) -> Result<(), ConfigLoadError> {
        // Every number must be finite: TOML and `--set` accept `inf` and `nan`.
        if let Ok(tree) = toml::Value::try_from(self) {
            let mut leaves = Vec::new();
            keys::leaves("", &tree, &mut leaves);
            for (key, v) in leaves {
                let finite = |v: &toml::Value| v.as_float().is_none_or(f64::is_finite);
                let ok = match v {
                    toml::Value::Array(items) => items.iter().all(finite),
                    other => finite(other),
                };
                if !ok {
                    return Err(ConfigError::new(&key, v, "must be a finite number").into());
                }
            }
        }
        let env = sa_envs::make(&self.env)?;
        if self.algo.is_option_baseline() && env.action_space().is_discrete() {
            return Err(ConfigError::new(
                "algo",
                self.algo,
                &format!(
                    "the option baselines need a continuous (Box) action space and {} is discrete; use sa or ppo there",
                    self.env
                ),
            )
            .into());
        }
        if let Err(e) = self.options.validate("options.") {
            return Err(ConfigError::new("options", "", &e).into());
        }
        self.validate_bug_switches()?;
        if let Err(why) = sa_run::config::check_label(&self.label) {
            return Err(ConfigError::new("label", &self.label, why).into());
        }
        if self.total_steps == 0 {
            return Err(ConfigError::new("total_steps", 0, "must be at least 1").into());
        }
        self.validate_transfer(env.as_ref())?;
        self.validate_init_from(env.as_ref())?;
        if self.checkpoint_every == 0 {
            return Err(ConfigError::new("checkpoint_every", 0, "must be at least 1").into());
        }
        if self.log_every == 0 {
            return Err(ConfigError::new("log_every", 0, "must be at least 1").into());
        }
        self.ppo.validate("ppo.")?;
        if self.algo == Algo::Sa {
            self.sa.validate("sa.", &self.ppo)?;
        }
        crate::memory::check(self, env.observation_space().dim(), env.action_space())?;
        let iteration = self.ppo.batch_size() as u64;
        if self.total_steps < iteration {
            return Err(ConfigError::new(
                "total_steps",
                self.total_steps,
                &format!(
                    "is less than one iteration (ppo.num_envs x ppo.rollout_length = {} x {} = \
                     {iteration} env steps), and a run trains whole iterations; give at least \
                     {iteration}, or fewer envs or a shorter rollout",
                    self.ppo.num_envs, self.ppo.rollout_length
                ),
            )
            .into());
        }
        if self.flat_ppo.hidden.iter().any(|h| *h == 0) || !(self.flat_ppo.entropy_coef >= 0.0) {
            return Err(ConfigError::new(
                "flat_ppo",
                format!("{:?}", self.flat_ppo),
                "hidden sizes must be at least 1 and entropy_coef not negative",
            )
            .into());
        }
        Ok(())
    }

    /// `init_from` must be a checkpoint of this algorithm whose networks fit this env.
    fn validate_init_from(&self, env: &dyn sa_core::Env) -> Result<(), ConfigLoadError> {
        if self.init_from.is_empty() {
            return Ok(());
        }
        let bad = |why: String| ConfigError::new("init_from", &self.init_from, &why).into();
        let path = std::path::Path::new(&self.init_from);
        if !path.is_file() {
            return Err(bad(
                "no such checkpoint file (a run's checkpoints/latest.ckpt)".into(),
            ));
        }
        let ck = crate::checkpoint::Checkpoint::load(path).map_err(|e| bad(e.to_string()))?;
        if ck.config.algo != self.algo {
            return Err(bad(format!(
                "a {} checkpoint cannot start a {} run",
                ck.config.algo, self.algo
            )));
        }
        let obs = env.observation_space().dim();
        if ck.obs_dim != obs || &ck.action_space != env.action_space() {
            return Err(bad(format!(
                "its networks are for {} ({} observations, {:?}), not for {} ({obs}, {:?})",
                ck.config.env,
                ck.obs_dim,
                ck.action_space,
                self.env,
                env.action_space()
            )));
        }
        Ok(())
    }

    /// A second task must fit the first's networks, and switch inside the run.
    fn validate_transfer(&self, first: &dyn sa_core::Env) -> Result<(), ConfigLoadError> {
        if self.then_env.is_empty() {
            if self.switch_at != 0 {
                return Err(ConfigError::new(
                    "switch_at",
                    self.switch_at,
                    "there is no second task: set then_env (--then-env) too",
                )
                .into());
            }
            return Ok(());
        }
        if self.switch_at == 0 {
            return Err(ConfigError::new(
                "switch_at",
                0,
                &format!(
                    "the switch to {} must come after step 0 (--switch-at N)",
                    self.then_env
                ),
            )
            .into());
        }
        if self.switch_at >= self.total_steps {
            // A run trained in parts may stop before its switch and continue past it.
            tracing::warn!(
                "the run ends (step {}) before its switch to {} (step {}); --resume with more --steps continues past it",
                self.total_steps,
                self.then_env,
                self.switch_at
            );
        }
        let second = sa_envs::make(&self.then_env)?;
        let (o1, o2) = (
            first.observation_space().dim(),
            second.observation_space().dim(),
        );
        if o1 != o2 || first.action_space() != second.action_space() {
            return Err(ConfigError::new(
                "then_env",
                &self.then_env,
                &format!(
                    "its observations ({o2}) and actions ({:?}) must have the sizes of {}'s ({o1}, {:?}): the networks carry over",
                    second.action_space(),
                    self.env,
                    first.action_space()
                ),
            )
            .into());
        }
        Ok(())
    }

    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_else(|e| format!("# cannot serialise: {e}\n"))
    }
}

#[cfg(test)]
mod variant_tests;
