//! The training loop: rollouts, updates, metrics, checkpoints, resume, clean stops.
//! What survives which fault is written down in `docs/reliability.md`.

use crate::agents::make_agent;
use crate::checkpoint::{Checkpoint, LoopState, write_atomic};
use crate::config::{CHANGEABLE_ON_RESUME, TrainConfig};
use crate::fault;
use crate::metrics::{MetricsWriter, truncate_after};
use crate::progress::Progress;
use crate::run_dir::{RunDir, RunState};
use crate::signals::{self, StopRequest};
use anyhow::{Result, anyhow, bail};
use sa_core::rng::seeded;
use sa_core::{Env, ObsNormalizer, VecEnv};
use sa_ppo::Outcome;
use std::collections::VecDeque;
use std::panic::AssertUnwindSafe;
use std::path::Path;
use std::time::Instant;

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

/// A run stopped by SIGINT or SIGTERM after writing its checkpoint (`sa` exits with
/// 128 + the signal's number).
#[derive(Debug, thiserror::Error)]
#[error(
    "stopped by {} at step {step}; the checkpoint holds it: continue with `sa train --resume --out {dir}`",
    signals::name(*.signal)
)]
pub struct Interrupted {
    pub signal: i32,
    pub step: u64,
    pub dir: String,
}

/// The config a resumed run continues with: `asked` where only the keys that may change
/// differ from the run's own `stored` config; anything else is an error naming the key.
fn resume_config(stored: &TrainConfig, asked: &TrainConfig, dir: &Path, step: u64) -> Result<()> {
    if stored.algo != asked.algo || stored.env != asked.env {
        bail!(
            "--resume: {} holds a run of `{}` on `{}`, not `{}` on `{}`; pick another --out",
            dir.display(),
            stored.algo,
            stored.env,
            asked.algo,
            asked.env
        );
    }
    let (safe, fixed): (Vec<_>, Vec<_>) = stored
        .differences(asked)
        .into_iter()
        .partition(|(k, _, _)| CHANGEABLE_ON_RESUME.contains(&k.as_str()));
    if !fixed.is_empty() {
        let list: Vec<String> = fixed
            .iter()
            .map(|(k, run, new)| format!("`{k}` = {new} (the run has {run})"))
            .collect();
        bail!(
            "--resume: {} asks for {}; a resumed run keeps its settings, only {} can change. Drop those flags, or start a new run with another --out",
            dir.display(),
            list.join(", "),
            CHANGEABLE_ON_RESUME.join(", ")
        );
    }
    if asked.total_steps < step {
        bail!(
            "--resume --steps {}: the run in {} is already at step {step}; pass --steps {step} or more, or leave --steps out",
            asked.total_steps,
            dir.display()
        );
    }
    for (k, run, new) in safe {
        tracing::info!("--resume: {k} changes from {run} to {new}");
    }
    Ok(())
}

/// Whether `metrics.csv` in `dir` holds any row (the run trained, so it had a checkpoint).
fn has_metric_rows(dir: &Path) -> bool {
    std::fs::read_to_string(dir.join("metrics.csv")).is_ok_and(|t| {
        t.lines()
            .any(|l| !l.starts_with("global_step,") && !l.is_empty())
    })
}

/// Train `cfg` into `dir`; with `resume`, continue from `dir`'s checkpoint (falling back to
/// an older one if the latest is missing or corrupt). Takes `dir`'s lock for the whole run;
/// SIGINT or SIGTERM end it cleanly with a checkpoint ([`Interrupted`]); any other error
/// leaves `status.json` `failed` with the message.
pub fn train(cfg: TrainConfig, dir: &Path, resume: bool) -> Result<()> {
    let run = RunDir::lock(dir)?;
    let stop = signals::install().map_err(anyhow::Error::msg)?;
    let result = std::panic::catch_unwind(AssertUnwindSafe(|| run_loop(cfg, &run, resume, stop)))
        .unwrap_or_else(|panic| {
            let what = panic
                .downcast_ref::<String>()
                .map(String::as_str)
                .or_else(|| panic.downcast_ref::<&str>().copied())
                .unwrap_or("(no message)");
            Err(anyhow!("training panicked: {what}"))
        });
    if let Err(e) = &result {
        if !e.is::<Interrupted>() {
            run.finish_with(RunState::Failed, &format!("{e:#}"));
        }
    }
    result
}

fn run_loop(cfg: TrainConfig, run: &RunDir, resume: bool, stop: &StopRequest) -> Result<()> {
    let dir = run.path();
    let resumed = if resume { run.resumable()? } else { None };
    let resumed = match resumed {
        Some(r) => {
            resume_config(
                &r.checkpoint.config,
                &cfg,
                dir,
                r.checkpoint.state.global_step,
            )?;
            Some(r)
        }
        None if resume && has_metric_rows(dir) => bail!(
            "--resume: {} has metrics but no checkpoint ({} and {} are missing); nothing to resume from. Retrain with another --out, or delete the directory",
            dir.display(),
            run.latest().display(),
            run.previous(1).display()
        ),
        None if !resume && (dir.join("metrics.csv").exists() || run.latest().exists()) => bail!(
            "{} already holds a run; pass --resume to continue it, or choose another --out",
            dir.display()
        ),
        None => None,
    };
    // From here on the run is this process's: any error marks it `failed`.
    let resumed_at = resumed
        .as_ref()
        .map_or(0, |r| r.checkpoint.state.global_step);
    run.status(RunState::Running, resumed_at, cfg.total_steps, "")?;
    let config_path = dir.join("config.toml");
    let header = format!(
        "# skill-action training run\n# git commit (of the build): {}\n# backend: {:?}\n",
        git_commit(),
        cfg.backend
    );
    write_atomic(
        &config_path,
        format!("{header}{}", cfg.to_toml()).as_bytes(),
    )?;

    let mut venv = make_envs(&cfg)?;
    let obs_dim = venv.obs_dim();
    let action_space = venv.action_space().clone();
    let mut agent = make_agent(&cfg, obs_dim, &action_space);
    let n = venv.num_envs();

    let mut st = match resumed {
        Some(r) => {
            let (ck, ckpt_path) = (r.checkpoint, r.path);
            if ck.obs_dim != obs_dim || ck.action_space != action_space {
                bail!(
                    "checkpoint {} was written for other observation/action sizes",
                    ckpt_path.display()
                );
            }
            agent
                .load_state(&ck.agent)
                .map_err(|e| anyhow!("checkpoint {}: {e}", ckpt_path.display()))?;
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
            tracing::info!(
                "resumed {} at step {} from {}",
                dir.display(),
                state.global_step,
                ckpt_path.display()
            );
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
                venv: &VecEnv<Box<dyn Env>>,
                metrics: Option<&mut MetricsWriter>|
     -> Result<()> {
        // Every row the checkpoint's step covers is on disk before the checkpoint is.
        if let Some(m) = metrics {
            m.sync()?;
        }
        // An env without save_state gives a checkpoint that resumes with fresh episodes.
        st.envs = venv.save_state().unwrap_or(serde_json::Value::Null);
        let ck = Checkpoint {
            config: cfg.clone(),
            obs_dim,
            action_space: action_space.clone(),
            state: st.clone(),
            agent: agent.state(),
        };
        run.save_checkpoint(&ck, cfg.keep_checkpoints)
    };
    if st.iteration == 0 {
        // The initial state is the first "last good" checkpoint.
        save(&mut st, agent.as_ref(), &venv, None)?;
    }
    let mut metrics = MetricsWriter::open(dir, cfg.tensorboard)?;
    // TensorBoard's Text tab shows the settings this invocation ran with.
    metrics.text(
        st.global_step,
        "config",
        &format!("```toml\n{}```", cfg.to_toml()),
    );
    run.status(RunState::Running, st.global_step, cfg.total_steps, "")?;
    let mut progress = Progress::new(cfg.total_steps, st.global_step);
    let mut recent: VecDeque<f64> = VecDeque::with_capacity(20);
    let start = Instant::now();
    let start_step = st.global_step;

    while st.global_step < cfg.total_steps {
        let t_rollout = Instant::now();
        while !agent.rollout_full() {
            let actions = agent.act(&st.obs, &mut st.rng_policy);
            let step = venv.step(&actions)?;
            fault::point("step");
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
        run.at(st.global_step, cfg.total_steps);
        let act_s = t_rollout.elapsed().as_secs_f64();
        let t_update = Instant::now();
        let mut m = agent.update(&st.obs, &mut st.rng_update).map_err(|e| {
            anyhow!(
                "training stopped at iteration {}: {e}. The last good checkpoint is {} (it is kept).",
                st.iteration + 1,
                run.latest().display()
            )
        })?;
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
        fault::point("metrics.flushed");
        let recent_ret =
            (!recent.is_empty()).then(|| recent.iter().sum::<f64>() / recent.len() as f64);
        progress.update(st.global_step, sps, recent_ret);
        let stopping = stop.signal();
        if st.iteration % cfg.checkpoint_every == 0
            || st.global_step >= cfg.total_steps
            || stopping.is_some()
        {
            if stopping.is_some() {
                fault::point("stopping");
            }
            save(&mut st, agent.as_ref(), &venv, Some(&mut metrics))?;
            run.status(RunState::Running, st.global_step, cfg.total_steps, "")?;
        }
        if let Some(signal) = stopping {
            progress.finish();
            let stopped = Interrupted {
                signal,
                step: st.global_step,
                dir: dir.display().to_string(),
            };
            run.status(
                RunState::Interrupted,
                st.global_step,
                cfg.total_steps,
                &stopped.to_string(),
            )?;
            return Err(stopped.into());
        }
    }
    progress.finish();
    let sps = (st.global_step - start_step) as f64 / start.elapsed().as_secs_f64().max(1e-9);
    run.status(RunState::Finished, st.global_step, cfg.total_steps, "")?;
    tracing::info!(
        "finished {}: {} steps, {} episodes, {:.0} SPS, checkpoint {}",
        dir.display(),
        st.global_step,
        st.episodes,
        sps,
        run.latest().display()
    );
    Ok(())
}
