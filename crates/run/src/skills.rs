//! `skills.json`: the skill analysis of an SA checkpoint (paper §4.2-4.3, A.3), written by
//! `sa analyze`, drawn by `sa-report`. One definition for both sides; the field order is the
//! file's.

use std::path::Path;

use serde::{Deserialize, Serialize};

/// One episode of the trained agent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    pub seed: u64,
    #[serde(rename = "return")]
    pub ret: f64,
    pub length: usize,
    /// The skill chosen at every step.
    pub skills: Vec<usize>,
}

/// The perturbation analysis of one skill.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkillPerturbation {
    pub skill: usize,
    /// How many states the actions are averaged over, and whether they are states where the
    /// agent chose this skill (false: it never did; all visited states are used).
    pub states: usize,
    pub states_where_active: bool,
    /// `actions[d][i][j]`: mean action dimension `j` with offset `i` on embedding dimension `d`.
    pub actions: Vec<Vec<Vec<f32>>>,
    /// Per embedding dimension: the action change from the lowest to the highest offset,
    /// summed over action dimensions in absolute value.
    pub effect: Vec<f32>,
    /// The dimensions with the largest `effect`, largest first.
    pub top_dims: Vec<usize>,
}

/// Everything `skills.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkillAnalysis {
    pub env: String,
    pub checkpoint: String,
    pub global_step: u64,
    pub num_skills: usize,
    pub embed_dim: usize,
    pub action_dim: usize,
    pub deterministic: bool,
    pub episodes: Vec<Episode>,
    /// Per skill: mean length of its runs (consecutive steps) over the episodes; None if unused.
    pub mean_duration: Vec<Option<f64>>,
    /// Per skill: fraction of all steps.
    pub usage: Vec<f64>,
    pub w_s: Vec<Vec<f32>>,
    pub offsets: Vec<f32>,
    pub perturbation: Vec<SkillPerturbation>,
}

/// Why a `skills.json` cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum SkillsError {
    #[error("cannot read {path}: {error}")]
    Io { path: String, error: std::io::Error },
    #[error("{path} is not a skill analysis written by `sa analyze`: {error}")]
    Malformed {
        path: String,
        error: serde_json::Error,
    },
    #[error(
        "{path} is inconsistent (its arrays do not match num_skills, embed_dim, action_dim); \
         write it again with `sa analyze`"
    )]
    Inconsistent { path: String },
}

impl SkillAnalysis {
    /// The file's JSON text.
    pub fn to_json(&self) -> Result<String, serde_json::Error> {
        serde_json::to_string(self)
    }

    /// Whether the arrays have the sizes the header declares (readers index them by those).
    pub fn is_consistent(&self) -> bool {
        let a = self.action_dim;
        self.w_s.len() == self.num_skills
            && self.w_s.iter().all(|r| r.len() == self.embed_dim)
            && self
                .episodes
                .iter()
                .all(|e| e.skills.iter().all(|&k| k < self.num_skills))
            && self.perturbation.iter().all(|p| {
                p.actions.len() == self.embed_dim
                    && p.actions
                        .iter()
                        .all(|d| d.len() == self.offsets.len() && d.iter().all(|v| v.len() == a))
            })
    }

    /// Reads and checks a `skills.json`.
    pub fn read(path: &Path) -> Result<SkillAnalysis, SkillsError> {
        let shown = || path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|error| SkillsError::Io {
            path: shown(),
            error,
        })?;
        let data: SkillAnalysis =
            serde_json::from_str(&text).map_err(|error| SkillsError::Malformed {
                path: shown(),
                error,
            })?;
        if !data.is_consistent() {
            return Err(SkillsError::Inconsistent { path: shown() });
        }
        Ok(data)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> SkillAnalysis {
        SkillAnalysis {
            env: "Pendulum-v1".into(),
            checkpoint: "RUN/checkpoints/latest.ckpt".into(),
            global_step: 10,
            num_skills: 2,
            embed_dim: 1,
            action_dim: 1,
            deterministic: true,
            episodes: vec![Episode {
                seed: 0,
                ret: -1.5,
                length: 2,
                skills: vec![0, 1],
            }],
            mean_duration: vec![Some(1.0), None],
            usage: vec![0.5, 0.5],
            w_s: vec![vec![0.25], vec![-0.5]],
            offsets: vec![-0.1, 0.0],
            perturbation: vec![SkillPerturbation {
                skill: 0,
                states: 1,
                states_where_active: true,
                actions: vec![vec![vec![0.5], vec![0.75]]],
                effect: vec![0.25],
                top_dims: vec![0],
            }],
        }
    }

    #[test]
    fn the_file_format_is_fixed_and_round_trips() {
        let json = tiny().to_json().unwrap();
        assert!(json.starts_with(
            r#"{"env":"Pendulum-v1","checkpoint":"RUN/checkpoints/latest.ckpt","global_step":10,"#
        ));
        assert!(
            json.contains(r#""episodes":[{"seed":0,"return":-1.5,"length":2,"skills":[0,1]}]"#)
        );
        assert!(json.contains(r#""mean_duration":[1.0,null]"#));
        let back: SkillAnalysis = serde_json::from_str(&json).unwrap();
        assert_eq!(back, tiny());
        assert!(back.is_consistent());
        let mut bad = tiny();
        bad.episodes[0].skills.push(5);
        assert!(!bad.is_consistent());
    }
}
