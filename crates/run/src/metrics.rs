//! The metric names that more than one crate knows: `sa train` writes them into `metrics.csv`
//! (long format, [`CSV_HEADER`]) and `metrics.jsonl`; the report, the skill figures and the
//! benchmark read them. CleanRL's names where CleanRL has one.

/// The header of `metrics.csv`.
pub const CSV_HEADER: &str = "global_step,metric,value";
/// The columns of `metrics.csv`.
pub const CSV_COLUMNS: [&str; 3] = ["global_step", "metric", "value"];

/// The return of one finished episode (one row per episode, at the step it ended).
pub const EPISODIC_RETURN: &str = "charts/episodic_return";
/// The length of one finished episode.
pub const EPISODIC_LENGTH: &str = "charts/episodic_length";
/// Which task an episode was, in a two-task (transfer) run: 0 the first, 1 the second.
pub const EPISODIC_TASK: &str = "charts/episodic_task";
/// Env-steps per second of the iteration.
pub const SPS: &str = "charts/SPS";
/// The iteration (rollout + update) count.
pub const ITERATION: &str = "charts/iteration";
/// Seconds of the iteration's rollout (timing: differs between identical runs).
pub const ROLLOUT_SECONDS: &str = "perf/rollout_seconds";
/// Seconds of the iteration's update (timing).
pub const UPDATE_SECONDS: &str = "perf/update_seconds";
/// The mean std of the Gaussians the rollout's actions were drawn from, over its steps and
/// action dimensions, logged at every iteration by every algorithm with a Gaussian policy: a
/// policy whose std has collapsed stops exploring (the test of a failed transfer).
pub const ACTION_STD: &str = "policy/action_std";
/// The mean entropy (nats) of the skill policy (SA) or the option policy (DAC+PPO's `pi_hat`)
/// at the rollout's states, as it chose, logged at every iteration.
pub const SKILL_ENTROPY: &str = "policy/skill_entropy";
/// The prefix of the per-iteration policy diagnostics ([`ACTION_STD`], [`SKILL_ENTROPY`]).
pub const POLICY_PREFIX: &str = "policy/";
/// Per skill `K`: the mean length of its runs in the rollout (`skill/duration_K`).
pub const SKILL_DURATION_PREFIX: &str = "skill/duration_";
/// Per skill `K`: the fraction of the rollout's steps it was chosen (`skill/usage_K`).
pub const SKILL_USAGE_PREFIX: &str = "skill/usage_";

/// `skill/duration_K`.
pub fn skill_duration(k: usize) -> String {
    format!("{SKILL_DURATION_PREFIX}{k}")
}

/// `skill/usage_K`.
pub fn skill_usage(k: usize) -> String {
    format!("{SKILL_USAGE_PREFIX}{k}")
}

/// The `K` of a `skill/duration_K` metric.
pub fn parse_skill_duration(metric: &str) -> Option<usize> {
    metric.strip_prefix(SKILL_DURATION_PREFIX)?.parse().ok()
}

/// Whether `metric` is a timing, which differs between otherwise identical runs.
pub fn is_timing(metric: &str) -> bool {
    matches!(metric, SPS | ROLLOUT_SECONDS | UPDATE_SECONDS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn skill_metric_names_round_trip() {
        assert_eq!(skill_duration(3), "skill/duration_3");
        assert_eq!(parse_skill_duration(&skill_duration(3)), Some(3));
        assert_eq!(parse_skill_duration(&skill_usage(3)), None);
        assert!(is_timing(SPS) && !is_timing(EPISODIC_RETURN));
    }
}
