//! Step counts as users write them: `20480`, `100_000`, `1e6`, `1.5e5`.

/// The largest step count: every whole number up to 2^53 is exact in the f64 that `1e6`
/// parses to (and fits the config's TOML integer).
pub const MAX_STEPS: u64 = 1 << 53;

/// Why a text is not a step count.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum StepsError {
    #[error("{0:?} is not a number of steps (use e.g. 100000, 100_000 or 1e6)")]
    NotANumber(String),
    #[error("{0:?}: must be a whole number from 1 to 9007199254740992 (2^53), e.g. 1e6")]
    OutOfRange(String),
}

/// Parses a positive whole step count, at most [`MAX_STEPS`]; `_` separators are allowed.
///
/// ```
/// assert_eq!(sa_run::parse_steps("2e6"), Ok(2_000_000));
/// assert_eq!(sa_run::parse_steps("100_000"), Ok(100_000));
/// assert!(sa_run::parse_steps("1.5").is_err());
/// ```
pub fn parse_steps(text: &str) -> Result<u64, StepsError> {
    let cleaned: String = text.trim().chars().filter(|&c| c != '_').collect();
    let in_range = |n: u64| (1..=MAX_STEPS).contains(&n);
    if let Ok(n) = cleaned.parse::<u64>() {
        return if in_range(n) {
            Ok(n)
        } else {
            Err(StepsError::OutOfRange(text.to_owned()))
        };
    }
    let value: f64 = cleaned
        .parse()
        .map_err(|_| StepsError::NotANumber(text.to_owned()))?;
    if !(value >= 1.0 && value <= MAX_STEPS as f64 && value.fract() == 0.0) {
        return Err(StepsError::OutOfRange(text.to_owned()));
    }
    Ok(value as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_parsing() {
        assert_eq!(parse_steps("20480"), Ok(20480));
        assert_eq!(parse_steps("100_000"), Ok(100_000));
        assert_eq!(parse_steps(" 2e6 "), Ok(2_000_000));
        assert_eq!(parse_steps("1.5e5"), Ok(150_000));
        assert_eq!(parse_steps("9007199254740992"), Ok(MAX_STEPS));
        for bad in ["0", "-3", "1.5", "1e20", "9007199254740993", "inf", "nan"] {
            assert!(
                matches!(parse_steps(bad), Err(StepsError::OutOfRange(_))),
                "{bad}"
            );
        }
        assert_eq!(
            parse_steps("abc"),
            Err(StepsError::NotANumber("abc".into()))
        );
        assert!(
            parse_steps("1e20")
                .unwrap_err()
                .to_string()
                .contains("from 1 to 9007199254740992")
        );
    }
}
