//! Learning-curve figures: one per environment, as PNG and SVG, and what every figure shares
//! (the embedded font, the colours, drawing one figure into both formats).

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

use crate::stats::Band;

const SIZE: (u32, u32) = (1180, 600);
/// Room right of the plot for the legend.
const LEGEND_WIDTH: u32 = 250;
pub const FONT: &str = "sans-serif";
pub const X_LABEL: &str = "environment steps";
pub const Y_LABEL: &str = "episode return (20-episode moving average)";

/// Line colours, one per algorithm (the colour-blind friendly "Okabe-Ito" set), then more for
/// a grid's variants (Paul Tol's "muted" set and a few others).
pub const COLOURS: [RGBColor; 20] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(0, 0, 0),
    RGBColor(51, 34, 136),
    RGBColor(136, 204, 238),
    RGBColor(68, 170, 153),
    RGBColor(17, 119, 51),
    RGBColor(153, 153, 51),
    RGBColor(221, 204, 119),
    RGBColor(204, 102, 119),
    RGBColor(136, 34, 85),
    RGBColor(170, 68, 153),
    RGBColor(102, 102, 102),
    RGBColor(166, 86, 40),
    RGBColor(127, 201, 127),
    RGBColor(190, 174, 212),
];

/// One algorithm's curve in a figure.
pub struct Series<'a> {
    pub label: &'a str,
    pub band: &'a Band,
    /// Index into the colour set (an algorithm keeps its colour across figures).
    pub colour: usize,
    /// Published reference curves are drawn dashed, with a fainter band.
    pub dashed: bool,
}

/// The embedded DejaVu Sans font, registered once as "sans-serif": without a
/// registered font, text drawing fails at run time with the `ab_glyph` feature.
pub fn ensure_font() -> Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        register_font(
            FONT,
            FontStyle::Normal,
            include_bytes!("../assets/DejaVuSans.ttf"),
        )
        .is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(anyhow!(
            "the embedded font crates/report/assets/DejaVuSans.ttf is not a valid font"
        ))
    }
}

/// `DIR/NAME.tmp.EXT` for `DIR/NAME.EXT`: a temporary sibling that keeps the extension (the
/// figure backends pick the format from it).
pub fn tmp_sibling(path: &Path) -> PathBuf {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let name = match path.extension() {
        Some(ext) => format!("{stem}.tmp.{}", ext.to_string_lossy()),
        None => format!("{stem}.tmp"),
    };
    path.with_file_name(name)
}

/// Renames a finished temporary file onto its final path.
pub fn commit(tmp: &Path, path: &Path) -> Result<()> {
    std::fs::rename(tmp, path)
        .map_err(|e| anyhow!("cannot rename {} to {}: {e}", tmp.display(), path.display()))
}

/// Draws one figure into the files `$png` and `$svg` with the drawing function `$draw` (generic
/// over the backend, so a macro rather than a closure): each into a temporary sibling first,
/// renamed when complete.
macro_rules! draw_both {
    ($png:expr, $svg:expr, $size:expr, $draw:expr) => {{
        let (png, svg): (&std::path::Path, &std::path::Path) = ($png, $svg);
        let (png_tmp, svg_tmp) = (
            $crate::plot::tmp_sibling(png),
            $crate::plot::tmp_sibling(svg),
        );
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
        $crate::plot::commit(&png_tmp, png)?;
        $crate::plot::commit(&svg_tmp, svg)?;
    }};
}
pub(crate) use draw_both;

/// Draws the figure for `env` into `png` and `svg`.
pub fn plot_env(env: &str, series: &[Series], png: &Path, svg: &Path) -> Result<()> {
    plot_marked(env, series, &[], png, svg)
}

/// [`plot_env`] with a dotted vertical line and its label at each `(step, label)` of `markers`
/// (a transfer run's switch of task).
pub fn plot_marked(
    title: &str,
    series: &[Series],
    markers: &[(f64, String)],
    png: &Path,
    svg: &Path,
) -> Result<()> {
    ensure_font()?;
    draw_both!(png, svg, SIZE, |root| draw(root, title, series, markers));
    Ok(())
}

/// Axis ranges covering every curve and band, with a little vertical margin.
fn ranges(series: &[Series]) -> (std::ops::Range<f64>, std::ops::Range<f64>) {
    let (mut x_max, mut y_min, mut y_max) = (0.0f64, f64::INFINITY, f64::NEG_INFINITY);
    for s in series {
        let b = s.band;
        for i in 0..b.xs.len() {
            let (m, e) = (b.mean[i], b.stderr[i]);
            if !m.is_finite() {
                continue;
            }
            let e = if e.is_finite() { e } else { 0.0 };
            x_max = x_max.max(b.xs[i]);
            y_min = y_min.min(m - e);
            y_max = y_max.max(m + e);
        }
    }
    if !y_min.is_finite() || !y_max.is_finite() {
        (y_min, y_max) = (0.0, 1.0);
    }
    let pad = if y_max > y_min {
        0.05 * (y_max - y_min)
    } else {
        y_min.abs().max(1.0) * 0.05
    };
    if x_max <= 0.0 {
        x_max = 1.0;
    }
    (0.0..x_max, (y_min - pad)..(y_max + pad))
}

/// Step counts as `0`, `500`, `20k`, `1.5M`.
pub fn steps_label(v: f64) -> String {
    let a = v.abs();
    let (scaled, suffix) = if a >= 1e6 {
        (v / 1e6, "M")
    } else if a >= 1e3 {
        (v / 1e3, "k")
    } else {
        (v, "")
    };
    let text = format!("{scaled:.2}");
    let text = text.trim_end_matches('0').trim_end_matches('.');
    format!("{text}{suffix}")
}

/// Returns with as many decimals as the axis span needs.
fn return_label(v: f64, span: f64) -> String {
    let decimals = if span >= 20.0 {
        0
    } else if span >= 2.0 {
        1
    } else {
        3
    };
    format!("{v:.decimals$}")
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    env: &str,
    series: &[Series],
    markers: &[(f64, String)],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("drawing the figure for {env}: {e}");
    root.fill(&WHITE).map_err(err)?;
    let (x_range, y_range) = ranges(series);
    let y_span = y_range.end - y_range.start;
    let mut chart = ChartBuilder::on(root)
        .caption(env, (FONT, 26))
        .margin(16)
        .margin_right(LEGEND_WIDTH + 20)
        .x_label_area_size(48)
        .y_label_area_size(72)
        .build_cartesian_2d(x_range, y_range.clone())
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(X_LABEL)
        .y_desc(Y_LABEL)
        .x_label_formatter(&|v| steps_label(*v))
        .y_label_formatter(&|v| return_label(*v, y_span))
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 16))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(err)?;

    for s in series {
        let colour = COLOURS[s.colour % COLOURS.len()];
        let b = s.band;
        let points: Vec<(f64, f64, f64)> = (0..b.xs.len())
            .filter(|&j| b.mean[j].is_finite())
            .map(|j| {
                let e = if b.stderr[j].is_finite() {
                    b.stderr[j]
                } else {
                    0.0
                };
                (b.xs[j], b.mean[j], e)
            })
            .collect();
        // Standard-error band: upper edge left to right, lower edge back.
        let mut outline: Vec<(f64, f64)> = points.iter().map(|&(x, m, e)| (x, m + e)).collect();
        outline.extend(points.iter().rev().map(|&(x, m, e)| (x, m - e)));
        if points.len() >= 2 {
            chart
                .draw_series(std::iter::once(Polygon::new(
                    outline,
                    colour.mix(if s.dashed { 0.08 } else { 0.2 }).filled(),
                )))
                .map_err(err)?;
        }
        let line = points.iter().map(|&(x, m, _)| (x, m));
        let style = colour.stroke_width(2);
        if points.len() == 1 {
            chart
                .draw_series(line.map(|p| Circle::new(p, 3, style.filled())))
                .map_err(err)?;
        } else if s.dashed {
            chart
                .draw_series(DashedLineSeries::new(line, 8, 5, style))
                .map_err(err)?;
        } else {
            chart
                .draw_series(LineSeries::new(line, style))
                .map_err(err)?;
        }
    }

    for (x, label) in markers {
        let (y0, y1) = (y_range.start, y_range.end);
        let grey = RGBColor(90, 90, 90);
        chart
            .draw_series(DashedLineSeries::new(
                [(*x, y0), (*x, y1)],
                3,
                4,
                grey.stroke_width(1),
            ))
            .map_err(err)?;
        chart
            .draw_series(std::iter::once(Text::new(
                label.clone(),
                (*x, y1),
                (FONT, 13).into_font().color(&grey),
            )))
            .map_err(err)?;
    }

    // The legend, right of the plot (the plotting area clips what is drawn outside it).
    let (w, _) = root.dim_in_pixel();
    let x0 = w as i32 - LEGEND_WIDTH as i32;
    for (i, s) in series.iter().enumerate() {
        let colour = COLOURS[s.colour % COLOURS.len()];
        let y = 70 + 24 * i as i32;
        let style = colour.stroke_width(2);
        if s.dashed {
            for k in 0..3 {
                let x = x0 + 10 * k;
                root.draw(&PathElement::new(vec![(x, y), (x + 6, y)], style))
                    .map_err(err)?;
            }
        } else {
            root.draw(&PathElement::new(vec![(x0, y), (x0 + 26, y)], style))
                .map_err(err)?;
        }
        let label = format!("{} (n={})", s.label, s.band.n_runs);
        root.draw(&Text::new(label, (x0 + 34, y - 8), (FONT, 14)))
            .map_err(err)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_cover_band() {
        let band = Band {
            n_runs: 2,
            xs: vec![100.0, 200.0],
            mean: vec![-10.0, 10.0],
            stderr: vec![1.0, 2.0],
        };
        let (x, y) = ranges(&[Series {
            label: "a",
            band: &band,
            colour: 0,
            dashed: false,
        }]);
        assert_eq!(x, 0.0..200.0);
        assert!(y.start < -11.0 && y.end > 12.0);
    }

    #[test]
    fn labels() {
        assert_eq!(steps_label(0.0), "0");
        assert_eq!(steps_label(500.0), "500");
        assert_eq!(steps_label(20000.0), "20k");
        assert_eq!(steps_label(2500.0), "2.5k");
        assert_eq!(steps_label(1_500_000.0), "1.5M");
        assert_eq!(return_label(-200.0, 1000.0), "-200");
    }
}
