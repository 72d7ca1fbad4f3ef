//! The training configuration: defaults, a TOML file, `--set key=value` overrides, validation.

use sa_baselines::{FlatPpoConfig, OptionsConfig};
use sa_ppo::{ConfigError, PpoConfig};
use serde::{Deserialize, Serialize};
use skill_action::SaConfig;

/// The algorithms `train --algo` knows.
pub const ALGOS: &[&str] = &["sa", "ppo", "dac", "ahp", "ppoc", "oc"];

/// The option baselines (continuous actions only, reference.md §2.0).
pub const OPTION_ALGOS: &[&str] = &["dac", "ahp", "ppoc", "oc"];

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
    pub algo: String,
    pub env: String,
    pub total_steps: u64,
    pub seed: u64,
    pub backend: Backend,
    /// Write a checkpoint every this many updates (and at the end).
    pub checkpoint_every: u64,
    /// Write the update's losses to the metrics every this many updates (episode returns are
    /// always written). OC updates every 20 steps, so it logs every 100th.
    #[serde(default = "one")]
    pub log_every: u64,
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

impl TrainConfig {
    /// The defaults for `algo`: reference.md §2.6. OC runs 4 workers x 5-step rollouts; the
    /// others 1 x 2048.
    pub fn defaults_for(algo: &str) -> Self {
        let mut cfg = Self {
            algo: algo.to_string(),
            ..Self::default()
        };
        if algo == "oc" {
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
            algo: "sa".into(),
            env: "Pendulum-v1".into(),
            total_steps: 1_000_000,
            seed: 1,
            backend: Backend::Flex,
            checkpoint_every: 5,
            log_every: 1,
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
    #[error("cannot read config file {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("config file {path} is not valid TOML: {message}")]
    Parse { path: String, message: String },
    #[error("`--set {0}` is not of the form key=value")]
    BadSet(String),
    #[error("config key `{key}` has the wrong type: {message}")]
    Type { key: String, message: String },
    #[error(transparent)]
    Invalid(#[from] ConfigError),
    #[error("unknown algorithm `{0}`; known algorithms: {known}", known = ALGOS.join(", "))]
    UnknownAlgo(String),
    #[error(transparent)]
    UnknownEnv(#[from] sa_envs::MakeError),
}

fn flatten(prefix: &str, v: &toml::Value, out: &mut Vec<String>) {
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&key, v, out);
            }
        }
        _ => out.push(prefix.to_string()),
    }
}

fn levenshtein(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut prev = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let cur = row[j + 1];
            row[j + 1] = (prev + usize::from(ca != *cb))
                .min(row[j] + 1)
                .min(row[j + 1] + 1);
            prev = cur;
        }
    }
    row[b.len()]
}

/// `key` is not a known key: the nearest known one, as a hint.
fn nearest(key: &str, known: &[String]) -> String {
    let best = known.iter().min_by_key(|k| {
        let leaf = k.rsplit('.').next().unwrap_or(k);
        let kleaf = key.rsplit('.').next().unwrap_or(key);
        levenshtein(key, k).min(levenshtein(kleaf, leaf) + 1)
    });
    match best {
        Some(b) => format!("; did you mean `{b}`?"),
        None => String::new(),
    }
}

fn set_path(root: &mut toml::Value, key: &str, value: toml::Value) {
    let mut cur = root;
    let parts: Vec<&str> = key.split('.').collect();
    for p in &parts[..parts.len() - 1] {
        if !cur.get(*p).is_some_and(|v| v.is_table()) {
            if let Some(t) = cur.as_table_mut() {
                t.insert(p.to_string(), toml::Value::Table(Default::default()));
            }
        }
        cur = match cur.get_mut(*p) {
            Some(c) => c,
            None => return,
        };
    }
    if let Some(t) = cur.as_table_mut() {
        t.insert(parts[parts.len() - 1].to_string(), value);
    }
}

fn merge(base: &mut toml::Value, over: &toml::Value) {
    if let (Some(b), Some(o)) = (base.as_table_mut(), over.as_table()) {
        for (k, v) in o {
            match (b.get_mut(k), v) {
                (Some(bv), toml::Value::Table(_)) if bv.is_table() => merge(bv, v),
                _ => {
                    b.insert(k.clone(), v.clone());
                }
            }
        }
    }
}

/// Parse the value of `--set key=value` as TOML (`3e-4`, `true`, `[64, 64]`, `"x"`), or as a
/// bare string (`--set algo=ppo`).
fn parse_set_value(raw: &str) -> toml::Value {
    match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(raw.into())),
        Err(_) => toml::Value::String(raw.to_string()),
    }
}

impl TrainConfig {
    /// Defaults, then the file, then each `key=value`; every key checked against the known ones.
    pub fn load(
        base: TrainConfig,
        file: Option<&std::path::Path>,
        sets: &[String],
    ) -> Result<TrainConfig, ConfigLoadError> {
        let mut value = toml::Value::try_from(&base).map_err(|e| ConfigLoadError::Type {
            key: "<defaults>".into(),
            message: e.to_string(),
        })?;
        let mut known = Vec::new();
        flatten("", &value, &mut known);
        let check = |v: &toml::Value| -> Result<(), ConfigLoadError> {
            let mut keys = Vec::new();
            flatten("", v, &mut keys);
            for k in keys {
                // A key naming a whole section (e.g. `ppo = {}`) or a known leaf is fine.
                if !known
                    .iter()
                    .any(|n| *n == k || n.starts_with(&format!("{k}.")))
                {
                    return Err(ConfigLoadError::UnknownKey {
                        hint: nearest(&k, &known),
                        key: k,
                    });
                }
            }
            Ok(())
        };
        if let Some(path) = file {
            let text = std::fs::read_to_string(path).map_err(|source| ConfigLoadError::Read {
                path: path.display().to_string(),
                source,
            })?;
            let over: toml::Value = toml::from_str::<toml::Table>(&text)
                .map(toml::Value::Table)
                .map_err(|e| ConfigLoadError::Parse {
                    path: path.display().to_string(),
                    message: e.to_string(),
                })?;
            check(&over)?;
            merge(&mut value, &over);
        }
        for s in sets {
            let (k, v) = s
                .split_once('=')
                .ok_or_else(|| ConfigLoadError::BadSet(s.clone()))?;
            let k = k.trim();
            let mut over = toml::Value::Table(Default::default());
            set_path(&mut over, k, parse_set_value(v.trim()));
            check(&over)?;
            merge(&mut value, &over);
        }
        let cfg: TrainConfig =
            value
                .try_into()
                .map_err(|e: toml::de::Error| ConfigLoadError::Type {
                    key: String::new(),
                    message: e.to_string(),
                })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Reject impossible values before anything runs.
    pub fn validate(&self) -> Result<(), ConfigLoadError> {
        if !ALGOS.contains(&self.algo.as_str()) {
            return Err(ConfigLoadError::UnknownAlgo(self.algo.clone()));
        }
        let env = sa_envs::make(&self.env)?;
        if OPTION_ALGOS.contains(&self.algo.as_str()) && env.action_space().is_discrete() {
            return Err(ConfigError::new(
                "algo",
                &self.algo,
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
        if self.total_steps == 0 {
            return Err(ConfigError::new("total_steps", 0, "must be at least 1").into());
        }
        if self.checkpoint_every == 0 {
            return Err(ConfigError::new("checkpoint_every", 0, "must be at least 1").into());
        }
        if self.log_every == 0 {
            return Err(ConfigError::new("log_every", 0, "must be at least 1").into());
        }
        self.ppo.validate("ppo.")?;
        if self.algo == "sa" {
            self.sa.validate("sa.", &self.ppo)?;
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

    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_else(|e| format!("# cannot serialise: {e}\n"))
    }
}
