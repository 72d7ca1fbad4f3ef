//! The four skill figures, each generic over the plotters backend.

use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;

use super::{SkillAnalysis, SkillPerturbation};
use crate::plot::{COLOURS, FONT};
use crate::stats;

fn skill_colour(k: usize) -> RGBColor {
    COLOURS[k % COLOURS.len()]
}

pub(super) fn draw_durations<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    data: &SkillAnalysis,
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

pub(super) fn draw_timelines<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    data: &SkillAnalysis,
) -> Result<()>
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

pub(super) fn draw_heatmap<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    data: &SkillAnalysis,
) -> Result<()>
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

pub(super) fn draw_perturbation<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    data: &SkillAnalysis,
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
