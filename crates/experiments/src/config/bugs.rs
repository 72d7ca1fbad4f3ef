//! The switches that turn a reference code's bug on: each belongs to one algorithm.

use super::{Algo, ConfigError, ConfigLoadError, TrainConfig};

impl TrainConfig {
    /// A bug switch on an algorithm that does not have the bug is refused, naming the fix.
    pub(super) fn validate_bug_switches(&self) -> Result<(), ConfigLoadError> {
        if self.options.dac_pi_hat_row0_bug && self.algo != Algo::Dac {
            return Err(ConfigError::new(
            "options.dac_pi_hat_row0_bug",
            true,
            &format!("is a bug of DAC+PPO's update, which {} does not have; use --algo dac or leave it out", self.algo),
        )
        .into());
        }
        for (key, on) in [
            ("sa.rollout_dropout_bug", self.sa.rollout_dropout_bug),
            ("sa.action_redraw_bug", self.sa.action_redraw_bug),
        ] {
            if on && self.algo != Algo::Sa {
                return Err(ConfigError::new(
                key,
                true,
                &format!("is a bug of the SA authors' code, which {} does not have; use --algo sa or leave it out", self.algo),
            )
            .into());
            }
        }
        Ok(())
    }
}
