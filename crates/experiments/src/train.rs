//! The training loop: rollouts, updates, metrics, checkpoints, resume.

use crate::agents::make_agent;
use crate::checkpoint::{Checkpoint, LoopState, write_atomic};
use crate::config::TrainConfig;
use crate::metrics::{MetricsWriter, truncate_after};
use crate::progress::Progress;
use anyhow::{Context, Result, bail};
use sa_core::rng::seeded;
use sa_core::{Env, ObsNormalizer, VecEnv};
use sa_ppo::Outcome;
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Where a run writes.
pub struct RunDir(pub PathBuf);

impl RunDir {
    pub fn checkpoint(&self) -> PathBuf {
        self.0.join("checkpoints").join("latest.ckpt")
    }
    fn status(&self, state: &str, global_step: u64, total: u64, message: &str) -> Result<()> {
        let s = serde_json::json!({
            "state": state, "global_step": global_step, "total_steps": total, "message": message,
        });
        write_atomic(&self.0.join("status.json"), s.to_string().as_bytes())
            .context("writing status.json")
    }
}

/// The commit the binary was built from (see build.rs).
fn git_commit() -> &'static str {
    env!("SA_GIT_COMMIT")
}

pub fn make_envs(cfg: &TrainConfig) -> Result<VecEnv<Box<dyn Env>>> {
    let envs = (0..cfg.ppo.num_envs)
        .map(|_| sa_envs::make(&cfg.env))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(VecEnv::new(envs))
}

/// Train `cfg` into `dir`; with `resume`, continue from `dir`'s checkpoint.
pub fn train(mut cfg: TrainConfig, dir: &Path, resume: bool) -> Result<()> {
    let run = RunDir(dir.to_path_buf());
    let ckpt_path = run.checkpoint();
    let resumed = if resume && ckpt_path.exists() {
        let ck = Checkpoint::load(&ckpt_path)?;
        if ck.config.algo != cfg.algo || ck.config.env != cfg.env {
            bail!(
                "--resume: {} holds a run of `{}` on `{}`, not `{}` on `{}`; pick another --out",
                dir.display(),
                ck.config.algo,
                ck.config.env,
                cfg.algo,
                cfg.env
            );
        }
        let total = cfg.total_steps;
        cfg = ck.config.clone();
        cfg.total_steps = total;
        Some(ck)
    } else {
        if dir.join("metrics.csv").exists() && !resume {
            bail!(
                "{} already holds a run; pass --resume to continue it, or choose another --out",
                dir.display()
            );
        }
        None
    };
    std::fs::create_dir_all(dir.join("checkpoints"))
        .with_context(|| format!("creating run directory {}", dir.display()))?;
    let header = format!(
        "# skill-action training run\n# git commit (of the build): {}\n# backend: {:?}\n",
        git_commit(),
        cfg.backend
    );
    write_atomic(
        &dir.join("config.toml"),
        format!("{header}{}", cfg.to_toml()).as_bytes(),
    )?;

    let mut venv = make_envs(&cfg)?;
    let obs_dim = venv.obs_dim();
    let action_space = venv.action_space().clone();
    let mut agent = make_agent(&cfg, obs_dim, &action_space);
    let n = venv.num_envs();

    let mut st = match resumed {
        Some(ck) => {
            if ck.obs_dim != obs_dim || ck.action_space != action_space {
                bail!(
                    "checkpoint {} was written for other observation/action sizes",
                    ckpt_path.display()
                );
            }
            agent
                .load_state(&ck.agent)
                .map_err(|e| anyhow::anyhow!("checkpoint {}: {e}", ckpt_path.display()))?;
            let mut state = ck.state;
            if state.envs.is_null() {
                // The env cannot save its state: start fresh episodes (not bit-exact).
                tracing::warn!(
                    "{} cannot restore its state; resuming with new episodes, so this run will not match an uninterrupted one exactly",
                    cfg.env
                );
                let raw = venv
                    .reset(Some(cfg.seed.wrapping_add(state.global_step)))
                    .to_vec();
                state.obs = state.normalizer.observe(&raw);
                (0..n).for_each(|i| agent.episode_end(i));
            } else {
                venv.load_state(&state.envs)?;
            }
            truncate_after(dir, state.global_step)?;
            tracing::info!("resumed {} at step {}", dir.display(), state.global_step);
            state
        }
        None => {
            // A run that died before its first checkpoint starts over.
            truncate_after(dir, 0)?;
            let mut normalizer = ObsNormalizer::new(obs_dim);
            let raw = venv.reset(Some(cfg.seed)).to_vec();
            let obs = normalizer.observe(&raw);
            LoopState {
                global_step: 0,
                iteration: 0,
                episodes: 0,
                rng_policy: seeded(cfg.seed, 1),
                rng_update: seeded(cfg.seed, 2),
                obs,
                normalizer,
                envs: serde_json::Value::Null,
            }
        }
    };
    let save = |st: &mut LoopState,
                agent: &dyn sa_ppo::Agent,
                venv: &VecEnv<Box<dyn Env>>|
     -> Result<()> {
        // An env without save_state gives a checkpoint that resumes with fresh episodes.
        st.envs = venv.save_state().unwrap_or(serde_json::Value::Null);
        Checkpoint {
            config: cfg.clone(),
            obs_dim,
            action_space: action_space.clone(),
            state: st.clone(),
            agent: agent.state(),
        }
        .save(&ckpt_path)
        .context("writing checkpoint")
    };
    if st.iteration == 0 {
        // The initial state is the first "last good" checkpoint.
        save(&mut st, agent.as_ref(), &venv)?;
    }
    let mut metrics = MetricsWriter::open(dir)?;
    run.status("running", st.global_step, cfg.total_steps, "")?;
    let mut progress = Progress::new(cfg.total_steps, st.global_step);
    let mut recent: VecDeque<f64> = VecDeque::with_capacity(20);
    let start = Instant::now();
    let start_step = st.global_step;

    while st.global_step < cfg.total_steps {
        let t_rollout = Instant::now();
        while !agent.rollout_full() {
            let actions = agent.act(&st.obs, &mut st.rng_policy);
            let step = venv.step(&actions)?;
            // Update the statistics first, then normalise the next and the final observations
            // with the same statistics (as SB3's VecNormalize does).
            st.normalizer.update(&step.obs);
            let final_obs: Vec<Option<Vec<f32>>> = step
                .final_obs
                .iter()
                .map(|f| f.as_ref().map(|o| st.normalizer.normalize(o)))
                .collect();
            st.obs = st.normalizer.normalize(&step.obs);
            agent.record(&Outcome {
                rewards: &step.rewards,
                terminated: &step.terminated,
                truncated: &step.truncated,
                final_obs: &final_obs,
            });
            st.global_step += n as u64;
            for ep in &step.episodes {
                st.episodes += 1;
                if recent.len() == 20 {
                    recent.pop_front();
                }
                recent.push_back(ep.ret);
                metrics.write(
                    st.global_step,
                    &[
                        ("charts/episodic_return".into(), ep.ret),
                        ("charts/episodic_length".into(), ep.length as f64),
                    ],
                )?;
            }
        }
        let act_s = t_rollout.elapsed().as_secs_f64();
        let t_update = Instant::now();
        let mut m = match agent.update(&st.obs, &mut st.rng_update) {
            Ok(m) => m,
            Err(e) => {
                metrics.flush()?;
                let msg = format!(
                    "training stopped at iteration {}: {e}. The last good checkpoint is {} (it is kept).",
                    st.iteration + 1,
                    ckpt_path.display()
                );
                run.status("failed", st.global_step, cfg.total_steps, &msg)?;
                bail!(msg);
            }
        };
        let update_s = t_update.elapsed().as_secs_f64();
        st.iteration += 1;
        let sps = (st.global_step - start_step) as f64 / start.elapsed().as_secs_f64().max(1e-9);
        m.push(("charts/SPS".into(), sps));
        m.push(("perf/rollout_seconds".into(), act_s));
        m.push(("perf/update_seconds".into(), update_s));
        m.push(("charts/iteration".into(), st.iteration as f64));
        if st.iteration % cfg.log_every == 0 || st.global_step >= cfg.total_steps {
            metrics.write(st.global_step, &m)?;
        }
        metrics.flush()?;
        let recent_ret =
            (!recent.is_empty()).then(|| recent.iter().sum::<f64>() / recent.len() as f64);
        progress.update(st.global_step, sps, recent_ret);
        if st.iteration % cfg.checkpoint_every == 0 || st.global_step >= cfg.total_steps {
            save(&mut st, agent.as_ref(), &venv)?;
            run.status("running", st.global_step, cfg.total_steps, "")?;
        }
    }
    progress.finish();
    let sps = (st.global_step - start_step) as f64 / start.elapsed().as_secs_f64().max(1e-9);
    run.status("finished", st.global_step, cfg.total_steps, "")?;
    tracing::info!(
        "finished {}: {} steps, {} episodes, {:.0} SPS, checkpoint {}",
        dir.display(),
        st.global_step,
        st.episodes,
        sps,
        ckpt_path.display()
    );
    Ok(())
}
