//! The skill analysis of one SA run (paper §4.2-4.3, A.3): `sa analyze` writes the data
//! (`skills.json`), this module draws the four figures and lists the findings.
//!
//! - `durations.{png,svg}`: mean duration of each skill per update over training, from the
//!   run's `skill/duration_K` metrics (Figure 3a/7);
//! - `timelines.{png,svg}`: the skill chosen at each step of K episodes (Figure 3b/8);
//! - `w_s.{png,svg}`: heatmap of the skill context matrix `W_S` (Figure 4a/9);
//! - `perturbation_skillK.{png,svg}`: per action dimension, the decoded mean action against
//!   the offset added to each embedding dimension of skill K (Figure 4b/10/11).

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, anyhow, bail};
use plotters::coord::Shift;
use plotters::prelude::*;
use serde::Deserialize;

use crate::fsutil::{commit, tmp_sibling};
use crate::plot::{COLOURS, FONT, ensure_font};
use crate::runs;
use crate::stats;

/// Draws one figure as `DIR/NAME.png` and `DIR/NAME.svg` with the drawing function `$draw`
/// (generic over the backend, so a macro rather than a closure).
macro_rules! both {
    ($dir:expr, $name:expr, $size:expr, $draw:expr) => {{
        let png: PathBuf = $dir.join(format!("{}.png", $name));
        let svg: PathBuf = $dir.join(format!("{}.svg", $name));
        let (png_tmp, svg_tmp) = (tmp_sibling(&png), tmp_sibling(&svg));
        {
            let root = BitMapBackend::new(&png_tmp, $size).into_drawing_area();
            $draw(&root)?;
            root.present()
                .map_err(|e| anyhow!("cannot write {}: {e}", png_tmp.display()))?;
        }
        {
            let root = SVGBackend::new(&svg_tmp, $size).into_drawing_area();
            $draw(&root)?;
            root.present()
                .map_err(|e| anyhow!("cannot write {}: {e}", svg_tmp.display()))?;
        }
        commit(&png_tmp, &png)?;
        commit(&svg_tmp, &svg)?;
    }};
}

#[derive(Debug, Deserialize)]
pub struct Episode {
    pub seed: u64,
    #[serde(rename = "return")]
    pub ret: f64,
    pub skills: Vec<usize>,
}

#[derive(Debug, Deserialize)]
pub struct SkillPerturbation {
    pub skill: usize,
    pub states: usize,
    pub states_where_active: bool,
    pub actions: Vec<Vec<Vec<f32>>>,
    pub effect: Vec<f32>,
    pub top_dims: Vec<usize>,
}

/// `skills.json` as `sa analyze` writes it.
#[derive(Debug, Deserialize)]
pub struct SkillData {
    pub env: String,
    pub global_step: u64,
    pub num_skills: usize,
    pub embed_dim: usize,
    pub action_dim: usize,
    pub episodes: Vec<Episode>,
    pub mean_duration: Vec<Option<f64>>,
    pub usage: Vec<f64>,
    pub w_s: Vec<Vec<f32>>,
    pub offsets: Vec<f32>,
    pub perturbation: Vec<SkillPerturbation>,
}

/// The figures (caption, file name of the PNG) and findings of one analysis.
pub struct Drawn {
    pub figures: Vec<(String, String)>,
    pub notes: Vec<String>,
    /// The perturbation figure of the most used skill.
    pub main_perturbation: Option<String>,
}

/// Runs `sa analyze` on `checkpoint` into `out_dir`.
pub fn run_sa_analyze(
    sa_bin: &Path,
    checkpoint: &Path,
    out_dir: &Path,
    episodes: usize,
) -> Result<()> {
    let output = Command::new(sa_bin)
        .arg("analyze")
        .arg("--checkpoint")
        .arg(checkpoint)
        .arg("--out")
        .arg(out_dir)
        .args(["--episodes", &episodes.to_string()])
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .with_context(|| format!("cannot start {}", sa_bin.display()))?;
    if !output.status.success() {
        bail!(
            "`sa analyze --checkpoint {}` failed ({}): {}",
            checkpoint.display(),
            output.status,
            String::from_utf8_lossy(&output.stderr).trim()
        );
    }
    Ok(())
}

pub fn load(path: &Path) -> Result<SkillData> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let data: SkillData = serde_json::from_str(&text).with_context(|| {
        format!(
            "{} is not a skill analysis written by `sa analyze`",
            path.display()
        )
    })?;
    // The figures index these arrays by the declared sizes.
    let a = data.action_dim;
    let consistent = data.w_s.len() == data.num_skills
        && data.w_s.iter().all(|r| r.len() == data.embed_dim)
        && data
            .episodes
            .iter()
            .all(|e| e.skills.iter().all(|&k| k < data.num_skills))
        && data.perturbation.iter().all(|p| {
            p.actions.len() == data.embed_dim
                && p.actions
                    .iter()
                    .all(|d| d.len() == data.offsets.len() && d.iter().all(|v| v.len() == a))
        });
    if !consistent {
        bail!(
            "{} is inconsistent (its arrays do not match num_skills, embed_dim, action_dim); \
             write it again with `sa analyze`",
            path.display()
        );
    }
    Ok(data)
}

/// Per skill, `(global_step, duration)` from a run's metrics (`skill/duration_K`).
pub fn durations_over_training(
    metrics_csv: &Path,
    num_skills: usize,
) -> Result<Vec<Vec<(f64, f64)>>> {
    let mut out = vec![Vec::new(); num_skills];
    for row in runs::read_metric_rows(metrics_csv)? {
        if let Some(k) = row
            .metric
            .strip_prefix("skill/duration_")
            .and_then(|k| k.parse::<usize>().ok())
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
pub fn draw_all(data: &SkillData, metrics_csv: Option<&Path>, out_dir: &Path) -> Result<Drawn> {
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

fn skill_colour(k: usize) -> RGBColor {
    COLOURS[k % COLOURS.len()]
}

fn draw_durations<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    data: &SkillData,
    series: &[Vec<(f64, f64)>],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("drawing the skill durations: {e}");
    root.fill(&WHITE).map_err(err)?;
    let smoothed: Vec<Vec<(f64, f64)>> = series
        .iter()
        .map(|s| {
            let ys: Vec<f64> = s.iter().map(|p| p.1).collect();
            let ma = stats::moving_average(&ys, 10);
            s.iter().map(|p| p.0).zip(ma).collect()
        })
        .collect();
    let x_max = smoothed.iter().flatten().map(|p| p.0).fold(1.0, f64::max);
    let y_max = smoothed.iter().flatten().map(|p| p.1).fold(1.0, f64::max) * 1.05;
    let mut chart = ChartBuilder::on(root)
        .caption(
            format!("{}: skill durations during training", data.env),
            (FONT, 22),
        )
        .margin(14)
        .margin_right(30)
        .x_label_area_size(44)
        .y_label_area_size(64)
        .build_cartesian_2d(0.0..x_max, 0.0..y_max)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("environment steps")
        .y_desc("mean duration (steps)")
        .x_label_formatter(&|v| crate::plot::steps_label(*v))
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 15))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(err)?;
    for (k, s) in smoothed.iter().enumerate() {
        if s.is_empty() {
            continue;
        }
        let c = skill_colour(k);
        chart
            .draw_series(LineSeries::new(s.iter().copied(), c.stroke_width(2)))
            .map_err(err)?
            .label(format!("skill {k}"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .label_font((FONT, 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .draw()
        .map_err(err)?;
    Ok(())
}

fn draw_timelines<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, data: &SkillData) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("drawing the skill timelines: {e}");
    root.fill(&WHITE).map_err(err)?;
    let k = data.episodes.len().max(1);
    let t_max = data
        .episodes
        .iter()
        .map(|e| e.skills.len())
        .max()
        .unwrap_or(1)
        .max(1);
    let mut chart = ChartBuilder::on(root)
        .caption(
            format!("{}: skill activation sequences", data.env),
            (FONT, 22),
        )
        .margin(14)
        .margin_right(120)
        .x_label_area_size(40)
        .y_label_area_size(160)
        .build_cartesian_2d(0.0..t_max as f64, (0..k as i32 - 1).into_segmented())
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("step of the episode")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_labels(k)
        .y_label_formatter(&|v| match v {
            SegmentValue::CenterOf(i) => {
                data.episodes.get(*i as usize).map_or(String::new(), |e| {
                    format!("seed {} (R {:.0})", e.seed, e.ret)
                })
            }
            _ => String::new(),
        })
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 15))
        .draw()
        .map_err(err)?;
    for (row, ep) in data.episodes.iter().enumerate() {
        let row = row as i32;
        let mut t = 0;
        while t < ep.skills.len() {
            let s = ep.skills[t];
            let mut u = t;
            while u < ep.skills.len() && ep.skills[u] == s {
                u += 1;
            }
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [
                        (t as f64, SegmentValue::Exact(row)),
                        (u as f64, SegmentValue::Exact(row + 1)),
                    ],
                    skill_colour(s).filled(),
                )))
                .map_err(err)?;
            t = u;
        }
    }
    // Legend: one swatch per skill to the right of the plot.
    let (w, _) = root.dim_in_pixel();
    for s in 0..data.num_skills {
        let y = 40 + 26 * s as i32;
        let x = w as i32 - 105;
        root.draw(&Rectangle::new(
            [(x, y), (x + 18, y + 18)],
            skill_colour(s).filled(),
        ))
        .map_err(err)?;
        root.draw(&Text::new(
            format!("skill {s}"),
            (x + 24, y + 2),
            (FONT, 14),
        ))
        .map_err(err)?;
    }
    Ok(())
}

/// Blue (negative) - white (0) - red (positive), `t` in -1..1.
fn diverging(t: f64) -> RGBColor {
    let t = t.clamp(-1.0, 1.0);
    let mix = |a: u8, b: u8, f: f64| (a as f64 + (b as f64 - a as f64) * f).round() as u8;
    if t < 0.0 {
        let f = -t;
        RGBColor(mix(255, 33, f), mix(255, 102, f), mix(255, 172, f))
    } else {
        RGBColor(mix(255, 178, t), mix(255, 24, t), mix(255, 43, t))
    }
}

fn draw_heatmap<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, data: &SkillData) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("drawing the W_S heatmap: {e}");
    root.fill(&WHITE).map_err(err)?;
    let (m, e) = (data.w_s.len().max(1), data.embed_dim.max(1));
    let scale = data
        .w_s
        .iter()
        .flatten()
        .map(|v| v.abs() as f64)
        .fold(0.0, f64::max)
        .max(1e-12);
    let mut chart = ChartBuilder::on(root)
        .caption(
            format!(
                "{}: skill context matrix W_S (colour scale ±{scale:.3})",
                data.env
            ),
            (FONT, 20),
        )
        .margin(14)
        .margin_right(30)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..e as f64, (0..m as i32 - 1).into_segmented())
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("embedding dimension")
        .x_labels(e.min(20))
        .x_label_formatter(&|v| format!("{}", v.floor() as usize))
        .y_labels(m)
        .y_label_formatter(&|v| match v {
            SegmentValue::CenterOf(k) => format!("skill {k}"),
            _ => String::new(),
        })
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 15))
        .draw()
        .map_err(err)?;
    for (k, row) in data.w_s.iter().enumerate() {
        let k = k as i32;
        chart
            .draw_series(row.iter().enumerate().map(|(d, &v)| {
                Rectangle::new(
                    [
                        (d as f64, SegmentValue::Exact(k)),
                        (d as f64 + 1.0, SegmentValue::Exact(k + 1)),
                    ],
                    diverging(v as f64 / scale).filled(),
                )
            }))
            .map_err(err)?;
    }
    Ok(())
}

fn draw_perturbation<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    data: &SkillData,
    p: &SkillPerturbation,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let err =
        |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("drawing the perturbation analysis: {e}");
    root.fill(&WHITE).map_err(err)?;
    let a = data.action_dim.max(1);
    let cols = a.min(3);
    let rows = a.div_ceil(cols);
    let title = format!(
        "{}: skill {} perturbed, mean over {} states{}",
        data.env,
        p.skill,
        p.states,
        if p.states_where_active {
            " where it was chosen"
        } else {
            ""
        }
    );
    let body = root.titled(&title, (FONT, 20)).map_err(err)?;
    let panels = body.split_evenly((rows, cols));
    let (x_lo, x_hi) = (
        data.offsets.first().copied().unwrap_or(-0.1) as f64,
        data.offsets.last().copied().unwrap_or(0.09) as f64,
    );
    for (j, panel) in panels.iter().enumerate().take(a) {
        let values = p
            .actions
            .iter()
            .flat_map(|per_off| per_off.iter().map(move |v| v[j] as f64));
        let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
            (l.min(v), h.max(v))
        });
        let pad = ((hi - lo) * 0.08).max(1e-4);
        let mut chart = ChartBuilder::on(panel)
            .caption(format!("action dimension {j}"), (FONT, 15))
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(56)
            .build_cartesian_2d(x_lo..x_hi, (lo - pad)..(hi + pad))
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("offset")
            .x_labels(5)
            .y_labels(5)
            .x_label_formatter(&|v| format!("{v:.2}"))
            .y_label_formatter(&|v| format!("{v:.3}"))
            .label_style((FONT, 11))
            .axis_desc_style((FONT, 12))
            .light_line_style(RGBColor(240, 240, 240))
            .draw()
            .map_err(err)?;
        // Unimportant dimensions first, in grey, then the top ones in colour on top.
        for (d, per_off) in p.actions.iter().enumerate() {
            if p.top_dims.contains(&d) {
                continue;
            }
            let pts = data
                .offsets
                .iter()
                .zip(per_off)
                .map(|(&o, v)| (o as f64, v[j] as f64));
            chart
                .draw_series(LineSeries::new(
                    pts,
                    RGBColor(200, 200, 200).stroke_width(1),
                ))
                .map_err(err)?;
        }
        for (rank, &d) in p.top_dims.iter().enumerate() {
            let Some(per_off) = p.actions.get(d) else {
                continue;
            };
            let c = COLOURS[rank % COLOURS.len()];
            let pts = data
                .offsets
                .iter()
                .zip(per_off)
                .map(|(&o, v)| (o as f64, v[j] as f64));
            let series = chart
                .draw_series(LineSeries::new(pts, c.stroke_width(2)))
                .map_err(err)?;
            if j == 0 {
                series.label(format!("dim {d}")).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2))
                });
            }
        }
        if j == 0 {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperLeft)
                .label_font((FONT, 11))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK.mix(0.4))
                .draw()
                .map_err(err)?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn diverging_colours() {
        assert_eq!(diverging(0.0), RGBColor(255, 255, 255));
        assert_eq!(diverging(1.0), RGBColor(178, 24, 43));
        assert_eq!(diverging(-1.0), RGBColor(33, 102, 172));
        assert_eq!(diverging(-5.0), diverging(-1.0));
    }
}
