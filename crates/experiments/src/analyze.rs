//! `analyze`: the data behind the paper's skill figures (§4.2-4.3, A.3) from an SA checkpoint.
//!
//! - the skill activation sequence of `episodes` independent episodes of the trained agent
//!   (Figure 3b/8), each with its return;
//! - the skill context matrix `W_S` (Figure 4a/9);
//! - the perturbation analysis (Figure 4b/10/11): for every skill `k` and embedding dimension
//!   `d`, offsets -0.1, -0.09, ..., 0.09 added to `W_S[k, d]`, decoded by the action decoder
//!   into mean primary actions, averaged over (up to [`MAX_STATES`]) states at which the agent
//!   chose skill `k` in those episodes (all visited states for a skill it never chose);
//! - per skill, the dimensions whose perturbation moves the actions most.
//!
//! The per-skill durations over training (Figure 3a/7) are the run's `skill/duration_K`
//! metrics in `metrics.csv`. `cargo xtask analyze` draws the figures from `skills.json`.

use crate::checkpoint::write_atomic;
use anyhow::{Context, Result, anyhow, bail};
use sa_core::Env;
use sa_core::rng::seeded;
use sa_ppo::Agent;
use skill_action::SaAgent;
use std::path::Path;

/// Offsets added to one dimension of a skill vector: -0.1 to 0.09 in steps of 0.01 (A.3.3).
pub fn offsets() -> Vec<f32> {
    (0..20).map(|i| (i as f32 - 10.0) / 100.0).collect()
}

/// States (per skill) the decoded actions are averaged over.
pub const MAX_STATES: usize = 64;

/// Longest episode the analysis runs (every registered env has a shorter time limit).
pub const MAX_EPISODE_STEPS: usize = 100_000;

/// Dimensions listed per skill as "mattering most".
pub const TOP_DIMS: usize = 5;

/// The schema of `skills.json`, shared with its readers (`sa-report`).
pub use sa_run::skills::{Episode, SkillAnalysis, SkillPerturbation};

/// Runs the analysis of the SA checkpoint at `path` and writes `out_dir/skills.json`.
pub fn analyze(
    path: &Path,
    out_dir: &Path,
    episodes: usize,
    deterministic: bool,
    seed: u64,
) -> Result<SkillAnalysis> {
    if episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let (ck, mut env) = crate::eval::open(path)?;
    let cfg = ck.config.clone();
    if cfg.algo != crate::config::Algo::Sa {
        bail!(
            "checkpoint {} is a `{}` run; the skill analysis needs an SA checkpoint (`sa train --algo sa`)",
            path.display(),
            cfg.algo
        );
    }
    let device = cfg.backend.device();
    let mut init_rng = seeded(cfg.seed, 3);
    let mut agent = SaAgent::new(
        ck.obs_dim,
        ck.action_space.clone(),
        cfg.sa.clone(),
        cfg.ppo.clone(),
        &mut init_rng,
        &device,
    );
    agent
        .load_state(&ck.agent)
        .map_err(|e| anyhow!("checkpoint {}: {e}", path.display()))?;
    let mut norm = ck.state.normalizer.clone();
    norm.frozen = true;
    let m = cfg.sa.num_skills;
    let e = cfg.sa.embed_dim;
    let s = ck.obs_dim;

    // Episodes: skills per step and the (normalised) states where each skill was chosen.
    let mut rng = seeded(seed, 11);
    let mut eps = Vec::with_capacity(episodes);
    let mut states_of: Vec<Vec<f32>> = vec![Vec::new(); m];
    let mut all_states: Vec<f32> = Vec::new();
    for k in 0..episodes {
        let ep_seed = seed.wrapping_add(k as u64);
        agent.episode_end(0);
        let mut obs = norm.normalize(&env.reset(Some(ep_seed)));
        let (mut ret, mut skills) = (0.0, Vec::new());
        loop {
            let (chosen, action) = agent.act_with_skills(&obs, deterministic, &mut rng);
            let skill = chosen[0];
            skills.push(skill);
            states_of[skill].extend_from_slice(&obs);
            all_states.extend_from_slice(&obs);
            let step = env.step(&action)?;
            ret += step.reward;
            if step.terminated || step.truncated {
                break;
            }
            if skills.len() >= MAX_EPISODE_STEPS {
                bail!(
                    "{}: an episode ran {MAX_EPISODE_STEPS} steps without ending; the analysis needs \
                     an env with a time limit",
                    cfg.env
                );
            }
            obs = norm.normalize(&step.obs);
        }
        eps.push(Episode {
            seed: ep_seed,
            ret,
            length: skills.len(),
            skills,
        });
    }
    let (mean_duration, usage) = durations(&eps, m);

    // W_S and the perturbation analysis.
    let w_s = agent.context_matrix();
    let offs = offsets();
    let mut perturbation = Vec::with_capacity(m);
    for (k, w_k) in w_s.iter().enumerate() {
        let active = !states_of[k].is_empty();
        let pool = if active { &states_of[k] } else { &all_states };
        let states = spread(pool, s, MAX_STATES);
        let n = states.len() / s;
        let mut obs_rows = Vec::with_capacity(e * offs.len() * n * s);
        let mut ctx_rows = Vec::with_capacity(e * offs.len() * n * e);
        for d in 0..e {
            for &off in &offs {
                let mut ctx = w_k.clone();
                ctx[d] += off;
                for i in 0..n {
                    obs_rows.extend_from_slice(&states[i * s..(i + 1) * s]);
                    ctx_rows.extend_from_slice(&ctx);
                }
            }
        }
        let means = agent.decode_means(&obs_rows, &ctx_rows).ok_or_else(|| {
            anyhow!(
                "{} has a discrete action space: the perturbation analysis decodes mean continuous actions",
                cfg.env
            )
        })?;
        let a = means.len() / (e * offs.len() * n).max(1);
        // Average over the n states: actions[d][i][j].
        let mut actions = vec![vec![vec![0f32; a]; offs.len()]; e];
        for (row, chunk) in means.chunks(a.max(1)).enumerate() {
            let (d, i) = (row / (offs.len() * n), (row / n) % offs.len());
            for (j, v) in chunk.iter().enumerate() {
                actions[d][i][j] += v / n as f32;
            }
        }
        let effect: Vec<f32> = actions
            .iter()
            .map(|per_off| {
                let (lo, hi) = (&per_off[0], &per_off[offs.len() - 1]);
                lo.iter().zip(hi).map(|(l, h)| (h - l).abs()).sum()
            })
            .collect();
        let mut order: Vec<usize> = (0..e).collect();
        order.sort_by(|&x, &y| effect[y].total_cmp(&effect[x]));
        order.truncate(TOP_DIMS.min(e));
        perturbation.push(SkillPerturbation {
            skill: k,
            states: n,
            states_where_active: active,
            actions,
            effect,
            top_dims: order,
        });
    }
    let action_dim = perturbation
        .first()
        .and_then(|p| p.actions.first())
        .and_then(|d| d.first())
        .map_or(0, Vec::len);

    let analysis = SkillAnalysis {
        env: cfg.env_at(ck.state.global_step).to_owned(),
        checkpoint: path.display().to_string(),
        global_step: ck.state.global_step,
        num_skills: m,
        embed_dim: e,
        action_dim,
        deterministic,
        episodes: eps,
        mean_duration,
        usage,
        w_s,
        offsets: offs,
        perturbation,
    };
    std::fs::create_dir_all(out_dir)
        .with_context(|| format!("cannot create {}", out_dir.display()))?;
    let json = serde_json::to_string(&analysis).context("cannot serialise the analysis")?;
    let target = out_dir.join(sa_run::paths::SKILLS_JSON);
    write_atomic(&target, json.as_bytes())
        .with_context(|| format!("cannot write {}", target.display()))?;
    Ok(analysis)
}

/// Mean run length and usage fraction of each of `m` skills over `episodes`.
pub fn durations(episodes: &[Episode], m: usize) -> (Vec<Option<f64>>, Vec<f64>) {
    let mut runs: Vec<Vec<usize>> = vec![Vec::new(); m];
    let mut counts = vec![0usize; m];
    let mut total = 0usize;
    for ep in episodes {
        let mut i = 0;
        while i < ep.skills.len() {
            let k = ep.skills[i];
            let mut j = i;
            while j < ep.skills.len() && ep.skills[j] == k {
                j += 1;
            }
            runs[k].push(j - i);
            counts[k] += j - i;
            total += j - i;
            i = j;
        }
    }
    let mean = runs
        .iter()
        .map(|r| (!r.is_empty()).then(|| r.iter().sum::<usize>() as f64 / r.len() as f64))
        .collect();
    let usage = counts
        .iter()
        .map(|&c| c as f64 / total.max(1) as f64)
        .collect();
    (mean, usage)
}

/// Up to `max` rows of `rows` (each `width` long), evenly spread.
fn spread(rows: &[f32], width: usize, max: usize) -> Vec<f32> {
    let n = rows.len() / width.max(1);
    if n <= max {
        return rows.to_vec();
    }
    (0..max)
        .flat_map(|i| {
            let r = i * n / max;
            rows[r * width..(r + 1) * width].iter().copied()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offsets_are_the_papers() {
        let o = offsets();
        assert_eq!(o.len(), 20);
        assert!((o[0] + 0.1).abs() < 1e-7 && (o[19] - 0.09).abs() < 1e-7);
        assert!((o[10]).abs() < 1e-7);
    }

    #[test]
    fn durations_of_known_sequences() {
        let eps = vec![
            Episode {
                seed: 0,
                ret: 0.0,
                length: 6,
                skills: vec![0, 0, 1, 1, 1, 0],
            },
            Episode {
                seed: 1,
                ret: 0.0,
                length: 2,
                skills: vec![1, 1],
            },
        ];
        let (mean, usage) = durations(&eps, 3);
        // skill 0: runs 2, 1; skill 1: runs 3, 2; skill 2: none.
        assert_eq!(mean, vec![Some(1.5), Some(2.5), None]);
        assert_eq!(usage, vec![3.0 / 8.0, 5.0 / 8.0, 0.0]);
    }

    #[test]
    fn spread_keeps_rows_whole() {
        let rows: Vec<f32> = (0..20).map(|v| v as f32).collect(); // 10 rows of 2
        assert_eq!(spread(&rows, 2, 20), rows);
        assert_eq!(spread(&rows, 2, 2), vec![0.0, 1.0, 10.0, 11.0]);
    }
}
