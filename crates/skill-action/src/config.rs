//! SA's hyperparameters (paper A.8; docs/decisions.md §4.3 and §0.1).

use sa_ppo::{ConfigError, PpoConfig};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SaConfig {
    /// Number of skills `M`.
    pub num_skills: usize,
    /// Skill embedding size `E`.
    pub embed_dim: usize,
    /// Hidden sizes of the skill-policy FFN, the action decoder and the critic.
    pub hidden: Vec<usize>,
    /// Entropy bonus of the skill policy.
    pub skill_entropy_coef: f64,
    /// Entropy bonus of the action policy.
    pub action_entropy_coef: f64,
    /// Initial std parameter (before softplus) of a Gaussian action head.
    pub std_init: f64,
}

impl Default for SaConfig {
    fn default() -> Self {
        Self {
            num_skills: 4,
            embed_dim: 40,
            hidden: vec![64, 64],
            skill_entropy_coef: 0.01,
            action_entropy_coef: 0.0,
            std_init: 0.0,
        }
    }
}

impl SaConfig {
    pub fn validate(&self, prefix: &str, ppo: &PpoConfig) -> Result<(), ConfigError> {
        let _ = ppo;
        let k = |s: &str| format!("{prefix}{s}");
        if self.num_skills == 0 {
            return Err(ConfigError::new(
                &k("num_skills"),
                0,
                "SA needs at least one skill",
            ));
        }
        if self.embed_dim == 0 {
            return Err(ConfigError::new(&k("embed_dim"), 0, "must be at least 1"));
        }
        if self.hidden.iter().any(|h| *h == 0) {
            return Err(ConfigError::new(
                &k("hidden"),
                format!("{:?}", self.hidden),
                "layer sizes must be at least 1",
            ));
        }
        for (name, v) in [
            ("skill_entropy_coef", self.skill_entropy_coef),
            ("action_entropy_coef", self.action_entropy_coef),
        ] {
            if !(v >= 0.0) {
                return Err(ConfigError::new(&k(name), v, "must not be negative"));
            }
        }
        Ok(())
    }
}
