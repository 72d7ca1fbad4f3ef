//! The skill analysis of one SA run (paper §4.2-4.3, A.3): `sa analyze` writes the data
//! (`skills.json`), this module draws the four figures and lists the findings.
//!
//! - `durations.{png,svg}`: mean duration of each skill per update over training, from the
//!   run's `skill/duration_K` metrics (Figure 3a/7);
//! - `timelines.{png,svg}`: the skill chosen at each step of K episodes (Figure 3b/8);
//! - `w_s.{png,svg}`: heatmap of the skill context matrix `W_S` (Figure 4a/9);
//! - `perturbation_skillK.{png,svg}`: per action dimension, the decoded mean action against
//!   the offset added to each embedding dimension of skill K (Figure 4b/10/11).

mod draw;

use std::collections::BTreeSet;
use std::path::Path;

use anyhow::{Context, Result, anyhow};
use plotters::prelude::*;
use sa_run::metrics::parse_skill_duration;
use sa_run::{Algo, RunPaths, write_atomic};

use crate::plot::{draw_both, ensure_font};
use crate::report::SkillSection;
use crate::runs::{self, RunSpec, file_safe};
use draw::{draw_durations, draw_heatmap, draw_perturbation, draw_timelines};

/// The schema of `skills.json` (`sa-run`'s, which `sa analyze` writes).
pub use sa_run::skills::{Episode, SkillAnalysis, SkillPerturbation};

/// Draws one figure as `DIR/NAME.png` and `DIR/NAME.svg` with the drawing function `$draw`.
macro_rules! both {
    ($dir:expr, $name:expr, $size:expr, $draw:expr) => {{
        let png = $dir.join(format!("{}.png", $name));
        let svg = $dir.join(format!("{}.svg", $name));
        draw_both!(&png, &svg, $size, $draw);
    }};
}

/// The figures (caption, file name of the PNG) and findings of one analysis.
pub struct Drawn {
    pub figures: Vec<(String, String)>,
    pub notes: Vec<String>,
    /// The perturbation figure of the most used skill.
    pub main_perturbation: Option<String>,
}

/// Reads and checks `skills.json` ([`SkillAnalysis::read`]).
pub fn load(path: &Path) -> Result<SkillAnalysis> {
    Ok(SkillAnalysis::read(path)?)
}

/// Per skill, `(global_step, duration)` from a run's metrics (`skill/duration_K`).
pub fn durations_over_training(
    metrics_csv: &Path,
    num_skills: usize,
) -> Result<Vec<Vec<(f64, f64)>>> {
    let mut out = vec![Vec::new(); num_skills];
    for row in runs::read_metric_rows(metrics_csv)? {
        if let Some(k) = parse_skill_duration(&row.metric)
            && k < num_skills
            && row.value.is_finite()
        {
            out[k].push((row.global_step, row.value));
        }
    }
    Ok(out)
}

/// Draws every figure into `out_dir` and returns captions and findings. `metrics_csv` is the
/// run's metrics (for the durations over training), if there is one.
pub fn draw_all(data: &SkillAnalysis, metrics_csv: Option<&Path>, out_dir: &Path) -> Result<Drawn> {
    ensure_font()?;
    std::fs::create_dir_all(out_dir)
        .with_context(|| format!("cannot create {}", out_dir.display()))?;
    let mut figures = Vec::new();
    let mut notes = Vec::new();
    let m = data.num_skills;

    if let Some(csv) = metrics_csv {
        let series = durations_over_training(csv, m)?;
        if series.iter().any(|s| !s.is_empty()) {
            both!(out_dir, "durations", (960, 480), |root| draw_durations(
                root, data, &series
            ));
            figures.push((
                format!("{}: mean duration of each skill over training (per update, 10-update moving average)", data.env),
                "durations.png".to_owned(),
            ));
        }
    }
    let height = 120 + 60 * data.episodes.len() as u32;
    both!(out_dir, "timelines", (960, height), |root| draw_timelines(
        root, data
    ));
    figures.push((
        format!(
            "{}: skill chosen at each step of {} episodes of the trained agent (step {})",
            data.env,
            data.episodes.len(),
            data.global_step
        ),
        "timelines.png".to_owned(),
    ));
    both!(out_dir, "w_s", (960, 140 + 50 * m as u32), |root| {
        draw_heatmap(root, data)
    });
    figures.push((
        format!("{}: the skill context matrix W_S", data.env),
        "w_s.png".to_owned(),
    ));
    for p in &data.perturbation {
        let name = format!("perturbation_skill{}", p.skill);
        let rows = data.action_dim.div_ceil(3).max(1) as u32;
        both!(out_dir, &name, (1080, 80 + 280 * rows), |root| {
            draw_perturbation(root, data, p)
        });
        figures.push((
            format!(
                "{}: skill {}: decoded mean action per action dimension against the offset added to each embedding dimension (top {} dimensions coloured)",
                data.env,
                p.skill,
                p.top_dims.len()
            ),
            format!("{name}.png"),
        ));
    }

    let returns: Vec<String> = data
        .episodes
        .iter()
        .map(|e| format!("{:.1}", e.ret))
        .collect();
    notes.push(format!(
        "{} episodes of the agent at step {}: returns {}",
        data.episodes.len(),
        data.global_step,
        returns.join(", ")
    ));
    for k in 0..m {
        let dur = data.mean_duration.get(k).copied().flatten();
        let usage = data.usage.get(k).copied().unwrap_or(0.0);
        let dims = data
            .perturbation
            .get(k)
            .map(|p| {
                p.top_dims
                    .iter()
                    .map(|&d| format!("{d} ({:.3})", p.effect.get(d).copied().unwrap_or(f32::NAN)))
                    .collect::<Vec<_>>()
                    .join(", ")
            })
            .unwrap_or_default();
        let where_ = match data.perturbation.get(k) {
            Some(p) if !p.states_where_active => " (never chosen: decoded at all visited states)",
            _ => "",
        };
        notes.push(format!(
            "skill {k}: {:.1}% of steps, mean duration {} steps; the embedding dimensions that move its actions most \
             (sum over action dimensions of |a(+0.09) - a(-0.1)|): {dims}{where_}",
            100.0 * usage,
            dur.map_or("n/a".to_owned(), |d| format!("{d:.1}")),
        ));
    }
    let most_used = (0..m).max_by(|&a, &b| {
        let u = |k: usize| data.usage.get(k).copied().unwrap_or(0.0);
        u(a).total_cmp(&u(b))
    });
    Ok(Drawn {
        figures,
        notes,
        main_perturbation: most_used.map(|k| format!("perturbation_skill{k}.png")),
    })
}

/// Where the report keeps the skill analysis of `env`, relative to the report: `skills/ENV`.
pub fn analysis_dir(env: &str) -> String {
    format!("skills/{}", file_safe(env))
}

/// The task `run` ended on, whose name its skill analysis is filed under: a transfer's second
/// task (its last checkpoint, which `sa analyze` runs, is on it), else its env.
pub fn analysed_env(runs_dir: &Path, run: &RunSpec) -> String {
    let config = RunPaths::new(runs_dir.join(run.name())).config();
    let text = std::fs::read_to_string(config).unwrap_or_default();
    sa_run::config::task_switch(&text).map_or_else(|| run.env.clone(), |(then, _)| then)
}

/// The SA runs to analyse: per env, the finished SA run with the lowest seed.
pub fn runs_to_analyse(finished: &[RunSpec]) -> Vec<&RunSpec> {
    let mut chosen: Vec<&RunSpec> = Vec::new();
    for run in finished.iter().filter(|r| r.algo == Algo::Sa.name()) {
        match chosen.iter_mut().find(|c| c.env == run.env) {
            Some(c) if run.seed < c.seed => *c = run,
            Some(_) => {}
            None => chosen.push(run),
        }
    }
    chosen
}

/// The analyses already under `OUT/skills/<env>/` (from an earlier reproduce-paper), redrawn.
pub fn existing_skills(runs_dir: &Path, specs: &[RunSpec], out: &Path) -> Vec<SkillSection> {
    let mut sections = Vec::new();
    let mut seen = BTreeSet::new();
    for run in specs.iter().filter(|r| r.algo == Algo::Sa.name()) {
        let env = analysed_env(runs_dir, run);
        let rel = analysis_dir(&env);
        let dir = out.join(&rel);
        if !seen.insert(rel.clone()) || !dir.join(sa_run::paths::SKILLS_JSON).is_file() {
            continue;
        }
        let metrics = RunPaths::new(runs_dir.join(run.name())).metrics_csv();
        match draw_analysis(&dir, metrics.is_file().then_some(metrics.as_path())) {
            Ok(drawn) => sections.push(section(run, &env, &rel, drawn)),
            Err(e) => eprintln!("warning: cannot redraw {}: {e:#}", dir.display()),
        }
    }
    sections
}

/// The report shows the durations, timelines, W_S and the perturbation figure of the most
/// used skill; `analysis.md` beside them has every figure.
pub fn section(run: &RunSpec, env: &str, rel: &str, drawn: Drawn) -> SkillSection {
    let mut notes = drawn.notes;
    notes.push(format!(
        "every figure, the perturbation of each skill included: [`{rel}/analysis.md`]({rel}/analysis.md)"
    ));
    SkillSection {
        env: env.to_owned(),
        run: run.name(),
        figures: drawn
            .figures
            .into_iter()
            .filter(|(_, file)| {
                !file.starts_with("perturbation_") || Some(file) == drawn.main_perturbation.as_ref()
            })
            .map(|(caption, file)| (caption, format!("{rel}/{file}")))
            .collect(),
        notes,
    }
}

/// Draws the figures of `dir/skills.json` and writes `dir/analysis.md`.
pub fn draw_analysis(dir: &Path, metrics: Option<&Path>) -> Result<Drawn> {
    let data = load(&dir.join(sa_run::paths::SKILLS_JSON))?;
    let drawn = draw_all(&data, metrics, dir)?;
    let mut md = format!(
        "# Skill analysis: {} at step {}\n\n",
        data.env, data.global_step
    );
    for note in &drawn.notes {
        md.push_str(&format!("- {note}\n"));
    }
    md.push('\n');
    for (caption, file) in &drawn.figures {
        md.push_str(&format!("![{caption}]({file})\n\n*{caption}*\n\n"));
    }
    write_atomic(&dir.join("analysis.md"), md.as_bytes())?;
    Ok(drawn)
}
