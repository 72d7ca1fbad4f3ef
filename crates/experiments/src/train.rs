//! `sa train`: the library's training iteration ([`sa_ppo::Trainer`]) inside a run directory,
//! with metrics, checkpoints, resume and clean stops. What survives which fault is written
//! down in `docs/reliability.md`.

use crate::agents::make_agent;
use crate::checkpoint::{Checkpoint, LoopState, write_atomic};
use crate::config::{CHANGEABLE_ON_RESUME, TrainConfig};
use crate::fault;
use crate::metrics::{MetricsWriter, truncate_after};
use crate::progress::Progress;
use crate::run_dir::{Resumable, RunDir, RunState};
use crate::signals::{self, StopRequest};
use anyhow::{Context, Result, anyhow, bail};
use sa_core::{Env, VecEnv, VecNormalize};
use sa_ppo::{Agent, Metrics, TrainError, Trainer};
use sa_run::Status;
use sa_run::config::config_header;
use sa_run::metrics::{EPISODIC_LENGTH, EPISODIC_RETURN, EPISODIC_TASK};
use sa_run::paths::{CONFIG_TOML, METRICS_CSV};
use std::collections::VecDeque;
use std::panic::AssertUnwindSafe;
use std::path::Path;

/// The commit the binary was built from (see build.rs).
fn git_commit() -> &'static str {
    env!("SA_GIT_COMMIT")
}

pub fn make_envs(cfg: &TrainConfig) -> Result<VecEnv<Box<dyn Env>>> {
    make_envs_of(cfg, &cfg.env)
}

fn make_envs_of(cfg: &TrainConfig, id: &str) -> Result<VecEnv<Box<dyn Env>>> {
    let envs = (0..cfg.ppo.num_envs)
        .map(|_| sa_envs::make(id))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(VecEnv::new(envs))
}

/// `--init-from` (its algorithm and sizes checked with the config): the networks (and the
/// normaliser, with `init_normalizer`) of another run's checkpoint, a fresh optimiser, and the
/// freeze of a transfer.
fn init_from(
    cfg: &TrainConfig,
    agent: &mut dyn Agent,
    envs: &mut VecNormalize<Box<dyn Env>>,
) -> Result<()> {
    let path = Path::new(&cfg.init_from);
    let ck = Checkpoint::load(path).with_context(|| format!("--init-from {}", path.display()))?;
    let networks = sa_ppo::AgentState {
        params: ck.agent.params,
        ..agent.state()
    };
    agent
        .load_state(&networks)
        .map_err(|e| anyhow!("--init-from {}: {e}", path.display()))?;
    if cfg.init_normalizer {
        envs.normalizer = ck.state.normalizer;
    }
    agent.switch_task();
    tracing::info!("started from the networks of {}", path.display());
    Ok(())
}

/// The switch to the second task (reference: the DAC code's transfer runs): the running
/// episodes are abandoned (none is logged), the second task's envs reset with the seed
/// `seed + switch_at` (env `i` with `+ i`), the agent's per-episode state starts afresh, and
/// the agent freezes what a transfer freezes. Networks, optimiser and normaliser carry over.
fn switch_task(cfg: &TrainConfig, t: &mut RunTrainer) -> Result<()> {
    t.envs.envs = make_envs_of(cfg, &cfg.then_env)?;
    t.obs = t.envs.reset(Some(cfg.seed.wrapping_add(cfg.switch_at)));
    (0..t.envs.num_envs()).for_each(|i| t.agent.episode_end(i));
    t.agent.switch_task();
    tracing::info!(
        "step {}: switched from {} to {}",
        t.global_step,
        cfg.env,
        cfg.then_env
    );
    Ok(())
}

/// A run stopped by SIGINT, SIGTERM or SIGHUP after writing its checkpoint (`sa` exits with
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
        // A difference the run's own config.toml holds too came from that file (edited by
        // hand, or a checkpoint of another run put in its place), not from a flag.
        let written = dir.join(CONFIG_TOML);
        let on_disk: Option<TrainConfig> = std::fs::read_to_string(&written)
            .ok()
            .and_then(|t| toml::from_str(&t).ok());
        let from_file: Vec<&String> = on_disk.as_ref().map_or(Vec::new(), |c| {
            let edited = stored.differences(c);
            fixed
                .iter()
                .filter(|(k, _, new)| edited.iter().any(|(e, _, v)| e == k && v == new))
                .map(|(k, _, _)| k)
                .collect()
        });
        let list = |file: bool| -> Vec<String> {
            fixed
                .iter()
                .filter(|(k, _, _)| from_file.contains(&k) == file)
                .map(|(k, run, new)| format!("`{k}` = {new} (the checkpoint's run has {run})"))
                .collect()
        };
        let (in_file, flags) = (list(true), list(false));
        if !in_file.is_empty() {
            bail!(
                "--resume: {} holds {}, and the checkpoint in {} was trained with other \
                 settings: config.toml was edited, or the checkpoint is another run's. A resumed \
                 run keeps its settings (only {} can change): put those values back in \
                 config.toml, or start a new run with another --out",
                written.display(),
                in_file.join(", "),
                dir.join("checkpoints").display(),
                CHANGEABLE_ON_RESUME.join(", ")
            );
        }
        bail!(
            "--resume: {} asks for {}; a resumed run keeps its settings, only {} can change. Drop those flags, or start a new run with another --out",
            dir.display(),
            flags.join(", "),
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

/// Each metrics file must reach the last step the checkpoint's run logged before it (the last
/// iteration that wrote its losses, `log_every`; the end itself at a run's last step): a file cut
/// or deleted since would leave a silent gap. Refused, naming the file and the steps, unless
/// `allow_metrics_gap`; then the gap is kept in `status.json` (with any an earlier resume kept).
fn check_metrics_reach(cfg: &TrainConfig, run: &RunDir, ck: &Checkpoint) -> Result<()> {
    let (step, iteration) = (ck.state.global_step, ck.state.iteration);
    let c = &ck.config;
    let logged = if step >= c.total_steps {
        step
    } else {
        let every = c.log_every.max(1);
        (iteration / every * every * c.ppo.batch_size() as u64).min(step)
    };
    let earlier = Status::of_run(run.path())
        .map(|s| s.metrics_gap)
        .unwrap_or_default();
    if logged == 0 {
        run.record_metrics_gap(earlier);
        return Ok(());
    }
    let short: Vec<String> = crate::metrics::last_steps(run.path(), step, c.tensorboard)?
        .into_iter()
        .filter(|(_, last)| last.is_none_or(|l| l < logged))
        .map(|(path, last)| match last {
            None => format!("{} is missing (steps 1-{logged})", path.display()),
            Some(l) => format!(
                "{} ends at step {l} (steps {}-{logged} missing)",
                path.display(),
                l + 1
            ),
        })
        .collect();
    if short.is_empty() {
        run.record_metrics_gap(earlier);
        return Ok(());
    }
    let gap = short.join("; ");
    if !cfg.allow_metrics_gap {
        bail!(
            "--resume: the checkpoint is at step {step}, but {gap}: the file was cut or deleted \
             since, and the resumed run would leave that gap in its metrics. Restore the file, \
             or pass --allow-metrics-gap to resume with the gap recorded in status.json"
        );
    }
    tracing::warn!("--resume --allow-metrics-gap: {gap}");
    let kept = if earlier.is_empty() {
        gap
    } else {
        format!("{earlier}; {gap}")
    };
    run.record_metrics_gap(kept);
    Ok(())
}

/// The trainer of a run: its envs, agent, counters and generators.
type RunTrainer = Trainer<Box<dyn Agent>, Box<dyn Env>>;

/// Whether `metrics.csv` in `dir` holds any row (the run trained, so it had a checkpoint).
fn has_metric_rows(dir: &Path) -> bool {
    std::fs::read_to_string(dir.join(METRICS_CSV)).is_ok_and(|t| {
        t.lines()
            .any(|l| !l.starts_with(sa_run::metrics::CSV_HEADER) && !l.is_empty())
    })
}

/// Train `cfg` into `dir`; with `resume`, continue from `dir`'s checkpoint (falling back to
/// an older one if the latest is missing or corrupt). Takes `dir`'s lock for the whole run;
/// SIGINT, SIGTERM and SIGHUP end it cleanly with a checkpoint ([`Interrupted`]); any other error
/// leaves `status.json` `failed` with the message.
pub fn train(cfg: TrainConfig, dir: &Path, resume: bool) -> Result<()> {
    if !cfg.init_from.is_empty() && !resume {
        // Its networks must fit this run's before anything is created: loaded once into a
        // throwaway agent.
        let mut envs = VecNormalize::new(make_envs_of(&cfg, &cfg.env)?);
        let (obs_dim, space) = (envs.obs_dim(), envs.action_space().clone());
        init_from(&cfg, &mut *make_agent(&cfg, obs_dim, &space), &mut envs)?;
    }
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

/// The checkpoint to resume from, if any, after checking that `dir` may be trained into.
fn resume_point(cfg: &TrainConfig, run: &RunDir, resume: bool) -> Result<Option<Resumable>> {
    let dir = run.path();
    match if resume { run.resumable()? } else { None } {
        Some(r) => {
            let step = r.checkpoint.state.global_step;
            resume_config(&r.checkpoint.config, cfg, dir, step)?;
            check_metrics_reach(cfg, run, &r.checkpoint)?;
            Ok(Some(r))
        }
        None if resume && has_metric_rows(dir) => bail!(
            "--resume: {} has metrics but no checkpoint ({} and {} are missing); nothing to resume from. Retrain with another --out, or delete the directory",
            dir.display(),
            run.latest().display(),
            run.previous(1).display()
        ),
        None if !resume && (dir.join(METRICS_CSV).exists() || run.latest().exists()) => bail!(
            "{} already holds a run; pass --resume to continue it, or choose another --out",
            dir.display()
        ),
        None => Ok(None),
    }
}

/// The envs and the agent, fresh or as the checkpoint left them; the metric files are cut
/// back to the checkpoint's step.
fn start(cfg: &TrainConfig, dir: &Path, resumed: Option<Resumable>) -> Result<RunTrainer> {
    let at = resumed
        .as_ref()
        .map_or(0, |r| r.checkpoint.state.global_step);
    let task = if cfg.switched_at(at) {
        &cfg.then_env
    } else {
        &cfg.env
    };
    let mut envs = VecNormalize::new(make_envs_of(cfg, task)?);
    let (obs_dim, action_space) = (envs.obs_dim(), envs.action_space().clone());
    let mut agent = make_agent(cfg, obs_dim, &action_space);
    let Some(Resumable {
        checkpoint: ck,
        path,
        ..
    }) = resumed
    else {
        // A run that died before its first checkpoint starts over.
        truncate_after(dir, 0)?;
        if !cfg.init_from.is_empty() {
            init_from(cfg, &mut *agent, &mut envs)?;
        }
        return Ok(Trainer::new(agent, envs, cfg.seed));
    };
    if ck.obs_dim != obs_dim || ck.action_space != action_space {
        bail!(
            "checkpoint {} was written for other observation/action sizes",
            path.display()
        );
    }
    agent
        .load_state(&ck.agent)
        .map_err(|e| anyhow!("checkpoint {}: {e}", path.display()))?;
    if cfg.switched_at(at) || !cfg.init_from.is_empty() {
        agent.switch_task();
    }
    let st = ck.state;
    envs.normalizer = st.normalizer;
    let obs = if st.envs.is_null() {
        // The env cannot save its state: start fresh episodes (not bit-exact).
        tracing::warn!(
            "{} cannot restore its state; resuming with new episodes, so this run will not match an uninterrupted one exactly",
            cfg.env
        );
        (0..envs.num_envs()).for_each(|i| agent.episode_end(i));
        envs.reset(Some(cfg.seed.wrapping_add(st.global_step)))
    } else {
        envs.envs.load_state(&st.envs)?;
        st.obs
    };
    truncate_after(dir, st.global_step)?;
    tracing::info!(
        "resumed {} at step {} from {}",
        dir.display(),
        st.global_step,
        path.display()
    );
    let counters = (st.global_step, st.iteration, st.episodes);
    let rngs = (st.rng_policy, st.rng_update);
    Ok(Trainer::resume(agent, envs, obs, rngs, counters))
}

/// Write a checkpoint of `t`; every metric row its step covers is on disk before it is.
fn save(
    cfg: &TrainConfig,
    run: &RunDir,
    t: &RunTrainer,
    metrics: Option<&mut MetricsWriter>,
) -> Result<()> {
    if let Some(m) = metrics {
        m.sync()?;
    }
    let state = LoopState {
        global_step: t.global_step,
        iteration: t.iteration,
        episodes: t.episodes,
        rng_policy: t.rng_policy.clone(),
        rng_update: t.rng_update.clone(),
        obs: t.obs.clone(),
        normalizer: t.envs.normalizer.clone(),
        // An env without save_state gives a checkpoint that resumes with fresh episodes.
        envs: t.envs.envs.save_state().unwrap_or(serde_json::Value::Null),
    };
    let ck = Checkpoint {
        config: cfg.clone(),
        obs_dim: t.envs.obs_dim(),
        action_space: t.envs.action_space().clone(),
        state,
        agent: t.agent.state(),
    };
    run.save_checkpoint(&ck, cfg.keep_checkpoints)
}

/// An iteration's error, with where the run can be continued from.
fn failed(e: TrainError, t: &RunTrainer, run: &RunDir) -> anyhow::Error {
    match e {
        TrainError::Update(e) => anyhow!(
            "training stopped at iteration {}: {e}. The last good checkpoint is {} (it is kept).",
            t.iteration + 1,
            run.latest().display()
        ),
        TrainError::Env(e) => e.into(),
    }
}

impl Interrupted {
    /// The stop, written into `status.json` (`interrupted`, with the message), as an error.
    fn record(run: &RunDir, signal: i32, step: u64, total: u64) -> anyhow::Error {
        let dir = run.path().display().to_string();
        let stopped = Interrupted { signal, step, dir };
        match run.status(RunState::Interrupted, step, total, &stopped.to_string()) {
            Ok(()) => stopped.into(),
            Err(e) => e,
        }
    }
}

/// What the loop keeps for the progress line: the last 20 episode returns.
#[derive(Default)]
struct Recent(VecDeque<f64>);

impl Recent {
    fn push(&mut self, ret: f64) {
        if self.0.len() == 20 {
            self.0.pop_front();
        }
        self.0.push_back(ret);
    }

    fn mean(&self) -> Option<f64> {
        (!self.0.is_empty()).then(|| self.0.iter().sum::<f64>() / self.0.len() as f64)
    }
}

/// The rows of one iteration: its episodes at the steps they ended, then (every `log_every`
/// iterations and at the end) the update's metrics; flushed whole.
fn log_iteration(
    cfg: &TrainConfig,
    t: &RunTrainer,
    metrics: &mut MetricsWriter,
    episodes: Vec<(u64, f64, usize)>,
    m: &Metrics,
    recent: &mut Recent,
    task: Option<f64>,
) -> Result<()> {
    for (step, ret, length) in episodes {
        recent.push(ret);
        let mut row = vec![
            (EPISODIC_RETURN.into(), ret),
            (EPISODIC_LENGTH.into(), length as f64),
        ];
        row.extend(task.map(|k| (EPISODIC_TASK.into(), k)));
        metrics.write(step, &row)?;
    }
    if t.iteration % cfg.log_every == 0 || t.global_step >= cfg.total_steps {
        metrics.write(t.global_step, m)?;
    }
    metrics.flush()?;
    Ok(())
}

fn run_loop(cfg: TrainConfig, run: &RunDir, resume: bool, stop: &StopRequest) -> Result<()> {
    let dir = run.path();
    let resumed = resume_point(&cfg, run, resume)?;
    // From here on the run is this process's: any error marks it `failed`.
    let resumed_at = resumed
        .as_ref()
        .map_or(0, |r| r.checkpoint.state.global_step);
    run.status(RunState::Running, resumed_at, cfg.total_steps, "")?;
    let header = config_header(git_commit(), &format!("{:?}", cfg.backend));
    write_atomic(
        &dir.join(CONFIG_TOML),
        format!("{header}{}", cfg.to_toml()).as_bytes(),
    )?;
    let mut t = start(&cfg, dir, resumed)?;
    let iteration = cfg.ppo.batch_size() as u64;
    let end = cfg.total_steps.div_ceil(iteration) * iteration;
    if end > cfg.total_steps {
        tracing::info!(
            "a run trains whole iterations of {iteration} env steps: this one ends at step \
             {end}, {} past total_steps = {}",
            end - cfg.total_steps,
            cfg.total_steps
        );
    }
    if t.iteration == 0 {
        save(&cfg, run, &t, None)?; // the initial state is the first "last good" checkpoint
    }
    let mut metrics = MetricsWriter::open(dir, cfg.tensorboard)?;
    // TensorBoard's Text tab shows the run's settings, once: a resume past step 0 keeps the
    // text of the run's start (the event file's truncation keeps what came before the resume
    // step); config.toml holds what a resume changed.
    if t.global_step == 0 {
        let settings = format!("```toml\n{}```", cfg.to_toml());
        metrics.text(0, "config", &settings);
    }
    run.status(RunState::Running, t.global_step, cfg.total_steps, "")?;
    // Progress counts to the step the run ends at, never past 100 %.
    let mut progress = Progress::new(end, t.global_step);
    let mut recent = Recent::default();
    let mut switched = cfg.switched_at(t.global_step);
    while t.global_step < cfg.total_steps {
        let mut episodes = Vec::new();
        let m = t.iteration(|step, eps| {
            fault::point("step");
            episodes.extend(eps.iter().map(|ep| (step, ep.ret, ep.length)));
        });
        run.at(t.global_step, cfg.total_steps);
        let m = m.map_err(|e| failed(e, &t, run))?;
        // A two-task run also records which task each episode was (0 the first, 1 the second).
        let task = (!cfg.then_env.is_empty()).then_some(if switched { 1.0 } else { 0.0 });
        log_iteration(&cfg, &t, &mut metrics, episodes, &m, &mut recent, task)?;
        fault::point("metrics.flushed");
        if !cfg.then_env.is_empty() && !switched && t.global_step >= cfg.switch_at {
            switch_task(&cfg, &mut t)?;
            switched = true;
        }
        progress.update(t.global_step, t.steps_per_second(), recent.mean());
        let stopping = stop.signal();
        let last = t.global_step >= cfg.total_steps;
        if t.iteration % cfg.checkpoint_every == 0 || last || stopping.is_some() {
            if stopping.is_some() {
                fault::point("stopping");
            }
            save(&cfg, run, &t, Some(&mut metrics))?;
            run.status(RunState::Running, t.global_step, cfg.total_steps, "")?;
        }
        if let Some(signal) = stopping {
            progress.finish();
            return Err(Interrupted::record(
                run,
                signal,
                t.global_step,
                cfg.total_steps,
            ));
        }
    }
    progress.finish();
    run.status(RunState::Finished, t.global_step, cfg.total_steps, "")?;
    tracing::info!(
        "finished {}: {} steps, {} episodes, {:.0} SPS, checkpoint {}",
        dir.display(),
        t.global_step,
        t.episodes,
        t.steps_per_second(),
        run.latest().display()
    );
    Ok(())
}
