//! The algorithms `sa train --algo` knows, as a type: an unknown name is an error where it is
//! parsed, never a fallback.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Algo {
    /// Skill-Action.
    Sa,
    /// Flat PPO.
    Ppo,
    /// DAC+PPO.
    Dac,
    /// AHP+PPO.
    Ahp,
    /// PPOC.
    Ppoc,
    /// Option-critic.
    Oc,
}

/// A name that is not one of [`Algo::ALL`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown algorithm `{0}`; known algorithms: {known}", known = Algo::known())]
pub struct UnknownAlgo(pub String);

impl Algo {
    /// Every algorithm, in the paper's order (the report's too).
    pub const ALL: [Algo; 6] = [
        Algo::Sa,
        Algo::Ppo,
        Algo::Dac,
        Algo::Ahp,
        Algo::Ppoc,
        Algo::Oc,
    ];

    /// The command-line and config name (`sa`, `ppo`, `dac`, `ahp`, `ppoc`, `oc`).
    pub fn name(self) -> &'static str {
        match self {
            Algo::Sa => "sa",
            Algo::Ppo => "ppo",
            Algo::Dac => "dac",
            Algo::Ahp => "ahp",
            Algo::Ppoc => "ppoc",
            Algo::Oc => "oc",
        }
    }

    /// The paper's label.
    pub fn label(self) -> &'static str {
        match self {
            Algo::Sa => "SA",
            Algo::Ppo => "PPO",
            Algo::Dac => "DAC+PPO",
            Algo::Ahp => "AHP+PPO",
            Algo::Ppoc => "PPOC",
            Algo::Oc => "OC",
        }
    }

    /// The option baselines: continuous actions only (docs/decisions.md §2.0).
    pub fn is_option_baseline(self) -> bool {
        matches!(self, Algo::Dac | Algo::Ahp | Algo::Ppoc | Algo::Oc)
    }

    /// `name` as an algorithm, if it is one.
    pub fn from_name(name: &str) -> Option<Algo> {
        Algo::ALL.into_iter().find(|a| a.name() == name)
    }

    /// Every name, for messages: "sa, ppo, dac, ahp, ppoc, oc".
    pub fn known() -> String {
        Algo::ALL.map(Algo::name).join(", ")
    }
}

impl std::fmt::Display for Algo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Algo {
    type Err = UnknownAlgo;

    fn from_str(name: &str) -> Result<Self, Self::Err> {
        Algo::from_name(name).ok_or_else(|| UnknownAlgo(name.to_owned()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_through_serde_and_unknown_ones_are_refused() {
        for a in Algo::ALL {
            assert_eq!(Algo::from_name(a.name()), Some(a));
            assert_eq!(a.name().parse::<Algo>(), Ok(a));
            assert_eq!(
                serde_json::to_string(&a).unwrap(),
                format!("\"{}\"", a.name())
            );
        }
        assert_eq!(Algo::from_name("dqn"), None);
        let err = "dqn".parse::<Algo>().unwrap_err().to_string();
        assert!(err.contains("`dqn`") && err.contains("sa, ppo, dac, ahp, ppoc, oc"));
        assert!(serde_json::from_str::<Algo>("\"dqn\"").is_err());
    }
}
