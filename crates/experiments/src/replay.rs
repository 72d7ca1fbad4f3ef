//! `sa env replay`: run one env on given actions from a given state and write what it returned,
//! so that any env here can be checked against any other implementation (Gymnasium's included).
//!
//! Inputs, JSON or CSV by file extension (`.csv`; anything else is JSON):
//! - the initial state: JSON `{"seed": 0, "qpos": [...], "qvel": [...]}` (every key optional:
//!   `seed` seeds `reset`, then `qpos`/`qvel` are set as Gymnasium's `set_state` does); CSV rows
//!   `seed,0`, `qpos,x,y,...`, `qvel,...`.
//! - the actions: JSON `[[a0, a1, ...], ...]` or `{"actions": [[...], ...]}`; CSV one action per
//!   row (a first row that is not numbers is a header and skipped).
//!
//! The output has the shape of `crates/envs/tests/python/gym_replay.py`'s: JSON `{"env", "qpos0",
//! "qvel0", "obs0", "steps": [{"obs", "reward", "terminated", "truncated", "info"}]}`; CSV one row
//! per step (row 0 is the initial observation) with columns `step, reward, terminated,
//! truncated, obs_0.., <info terms>`. The env is the registered one (time limit included) and is
//! never reset mid-replay: every action is applied, as a raw Gymnasium env would be stepped.
//! NaN or infinities in the inputs are refused, and a replay stops with an error at the first
//! step whose observation, reward or reward term is not finite (nothing is written then).

use crate::checkpoint::write_atomic;
use anyhow::{Context, Result, bail};
use sa_core::{Env, Step};
use serde_json::{Value, json};
use std::path::Path;

/// Where the replay starts.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct InitState {
    pub seed: u64,
    pub qpos: Option<Vec<f64>>,
    pub qvel: Option<Vec<f64>>,
}

/// What the env returned.
#[derive(Debug, Clone)]
pub struct Replay {
    pub env: String,
    pub qpos0: Option<Vec<f64>>,
    pub qvel0: Option<Vec<f64>>,
    pub obs0: Vec<f64>,
    pub steps: Vec<Step>,
}

fn is_csv(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("csv"))
}

fn read(path: &Path, what: &str) -> Result<String> {
    std::fs::read_to_string(path)
        .with_context(|| format!("cannot read the {what} file {}", path.display()))
}

fn numbers(json: &Value, what: &str) -> Result<Vec<f64>> {
    json.as_array()
        .with_context(|| format!("{what} must be an array of numbers"))?
        .iter()
        .enumerate()
        .map(|(i, v)| {
            v.as_f64()
                .with_context(|| format!("{what}[{i}] is {v}, not a number"))
        })
        .collect()
}

fn csv_numbers(fields: &[&str], what: &str) -> Result<Vec<f64>> {
    fields
        .iter()
        .enumerate()
        .map(|(i, f)| {
            f.trim()
                .parse::<f64>()
                .with_context(|| format!("{what}: field {} is `{f}`, not a number", i + 1))
        })
        .collect()
}

/// Parse an initial-state file (see the module docs).
pub fn read_init_state(path: &Path) -> Result<InitState> {
    let text = read(path, "initial-state")?;
    let at = |e: anyhow::Error| e.context(format!("in the initial-state file {}", path.display()));
    let mut s = InitState::default();
    if is_csv(path) {
        for (n, line) in text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty())
        {
            let fields: Vec<&str> = line.split(',').collect();
            let what = format!("line {}", n + 1);
            match fields[0].trim() {
                "seed" => {
                    s.seed = fields
                        .get(1)
                        .and_then(|f| f.trim().parse().ok())
                        .with_context(|| format!("{what}: `seed,N` needs a whole number N"))
                        .map_err(at)?
                }
                "qpos" => s.qpos = Some(csv_numbers(&fields[1..], &what).map_err(at)?),
                "qvel" => s.qvel = Some(csv_numbers(&fields[1..], &what).map_err(at)?),
                other => bail!(
                    "{what} of {} starts with `{other}`: expected `seed`, `qpos` or `qvel`",
                    path.display()
                ),
            }
        }
    } else {
        let v: Value = serde_json::from_str(&text).with_context(|| {
            format!(
                "the initial-state file {} is not valid JSON",
                path.display()
            )
        })?;
        let obj = v.as_object().with_context(|| {
            format!(
                "the initial-state file {} must hold a JSON object with `seed`, `qpos` and `qvel`",
                path.display()
            )
        })?;
        for key in obj.keys() {
            if !["seed", "qpos", "qvel"].contains(&key.as_str()) {
                bail!(
                    "the initial-state file {} has the unknown key `{key}` (known: seed, qpos, qvel)",
                    path.display()
                );
            }
        }
        if let Some(seed) = obj.get("seed") {
            s.seed = seed
                .as_u64()
                .with_context(|| format!("`seed` is {seed}, not a whole number"))
                .map_err(at)?;
        }
        if let Some(q) = obj.get("qpos") {
            s.qpos = Some(numbers(q, "qpos").map_err(at)?);
        }
        if let Some(q) = obj.get("qvel") {
            s.qvel = Some(numbers(q, "qvel").map_err(at)?);
        }
    }
    if s.qpos.is_some() != s.qvel.is_some() {
        bail!(
            "the initial-state file {} gives only one of qpos and qvel: give both (Gymnasium's set_state takes both)",
            path.display()
        );
    }
    Ok(s)
}

/// Parse an actions file (see the module docs).
pub fn read_actions(path: &Path) -> Result<Vec<Vec<f64>>> {
    let text = read(path, "actions")?;
    let at = |e: anyhow::Error| e.context(format!("in the actions file {}", path.display()));
    if is_csv(path) {
        let mut rows = Vec::new();
        for (n, line) in text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty())
        {
            let fields: Vec<&str> = line.split(',').collect();
            match csv_numbers(&fields, &format!("line {}", n + 1)) {
                Ok(r) => rows.push(r),
                Err(_) if n == 0 => {} // a header
                Err(e) => return Err(at(e)),
            }
        }
        return Ok(rows);
    }
    let v: Value = serde_json::from_str(&text)
        .with_context(|| format!("the actions file {} is not valid JSON", path.display()))?;
    let list = v.get("actions").unwrap_or(&v);
    list.as_array()
        .with_context(|| {
            format!(
                "the actions file {} must hold an array of actions (or {{\"actions\": [...]}})",
                path.display()
            )
        })?
        .iter()
        .enumerate()
        .map(|(t, a)| numbers(a, &format!("action {t}")).map_err(at))
        .collect()
}

/// The first entry of `xs` that is not finite, as `(index, value)`.
fn first_non_finite(xs: &[f64]) -> Option<(usize, f64)> {
    xs.iter().copied().enumerate().find(|(_, x)| !x.is_finite())
}

/// Refuse NaN and infinities in the initial state and the actions, before anything is stepped.
fn check_inputs(init: &InitState, actions: &[Vec<f64>]) -> Result<()> {
    for (name, values) in [("qpos", &init.qpos), ("qvel", &init.qvel)] {
        if let Some((i, x)) = values.as_deref().and_then(first_non_finite) {
            bail!(
                "the initial state's {name}[{i}] is not finite ({x}): give finite positions and velocities"
            );
        }
    }
    for (t, a) in actions.iter().enumerate() {
        if let Some((i, x)) = first_non_finite(a) {
            bail!(
                "action {t} (0-based, applied at step {}) has a non-finite value at index {i} ({x}): actions must be finite numbers",
                t + 1
            );
        }
    }
    Ok(())
}

const OUT_OF_RANGE: &str = "the state or actions drive the simulation out of range";

/// Stop at the first step (1-based) whose observation, reward or reward term is not finite.
fn check_step(step: usize, s: &Step) -> Result<()> {
    let what = if let Some((i, x)) = first_non_finite(&s.obs) {
        format!("observation[{i}] is not finite ({x})")
    } else if !s.reward.is_finite() {
        format!("the reward is not finite ({})", s.reward)
    } else if let Some((k, x)) = s.info.iter().find(|(_, x)| !x.is_finite()) {
        format!("the reward term `{k}` is not finite ({x})")
    } else {
        return Ok(());
    };
    bail!("step {step}: {what}; {OUT_OF_RANGE}")
}

/// Run `env` from `init` on `actions`. Non-finite inputs are refused before stepping, and the
/// replay stops with an error at the first step that returns a non-finite number.
pub fn replay(env: &mut dyn Env, init: &InitState, actions: &[Vec<f64>]) -> Result<Replay> {
    check_inputs(init, actions)?;
    let mut obs0 = env.reset(Some(init.seed));
    if let (Some(qpos), Some(qvel)) = (&init.qpos, &init.qvel) {
        obs0 = env.set_physical_state(qpos, qvel)?;
    }
    if let Some((i, x)) = first_non_finite(&obs0) {
        bail!("the initial observation[{i}] is not finite ({x}); {OUT_OF_RANGE}");
    }
    let (qpos0, qvel0) = env.physical_state().unzip();
    let mut steps = Vec::with_capacity(actions.len());
    for (t, a) in actions.iter().enumerate() {
        let s = env
            .step(a)
            .with_context(|| format!("action {t} (0-based) of the replay"))?;
        check_step(t + 1, &s)?;
        steps.push(s);
    }
    Ok(Replay {
        env: env.id().to_string(),
        qpos0,
        qvel0,
        obs0,
        steps,
    })
}

/// The replay as JSON (the shape of `gym_replay.py`'s output).
pub fn to_json(r: &Replay) -> Value {
    let steps: Vec<Value> = r
        .steps
        .iter()
        .map(|s| {
            let info: serde_json::Map<String, Value> = s
                .info
                .iter()
                .map(|(k, v)| (k.to_string(), json!(v)))
                .collect();
            json!({
                "obs": s.obs, "reward": s.reward, "terminated": s.terminated,
                "truncated": s.truncated, "info": info,
            })
        })
        .collect();
    json!({
        "env": r.env, "qpos0": r.qpos0, "qvel0": r.qvel0, "obs0": r.obs0, "steps": steps,
    })
}

/// The replay as CSV: row 0 is the initial observation, then one row per step.
pub fn to_csv(r: &Replay) -> String {
    let n_obs = r.obs0.len();
    let info_keys: Vec<&str> = r
        .steps
        .first()
        .map(|s| s.info.iter().map(|(k, _)| *k).collect())
        .unwrap_or_default();
    let mut out = String::from("step,reward,terminated,truncated");
    for i in 0..n_obs {
        out.push_str(&format!(",obs_{i}"));
    }
    for k in &info_keys {
        out.push_str(&format!(",{k}"));
    }
    out.push('\n');
    let row = |out: &mut String, head: String, obs: &[f64], info: &[(&str, f64)]| {
        out.push_str(&head);
        for x in obs {
            out.push_str(&format!(",{x}"));
        }
        for k in &info_keys {
            match info.iter().find(|(name, _)| name == k) {
                Some((_, v)) => out.push_str(&format!(",{v}")),
                None => out.push(','),
            }
        }
        out.push('\n');
    };
    row(&mut out, "0,,,".into(), &r.obs0, &[]);
    for (t, s) in r.steps.iter().enumerate() {
        let head = format!("{},{},{},{}", t + 1, s.reward, s.terminated, s.truncated);
        row(&mut out, head, &s.obs, &s.info);
    }
    out
}

/// `sa env replay`: read the inputs, replay on the registered env `id`, write `out` atomically.
pub fn run(id: &str, init_state: Option<&Path>, actions: &Path, out: &Path) -> Result<Replay> {
    let init = match init_state {
        Some(p) => read_init_state(p)?,
        None => InitState::default(),
    };
    let actions = read_actions(actions)?;
    let mut env = sa_envs::make(id)?;
    let r = replay(&mut env, &init, &actions)?;
    let text = if is_csv(out) {
        to_csv(&r)
    } else {
        serde_json::to_string_pretty(&to_json(&r))? + "\n"
    };
    write_atomic(out, text.as_bytes())
        .with_context(|| format!("cannot write the replay to {}", out.display()))?;
    Ok(r)
}
