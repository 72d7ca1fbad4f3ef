//! The paper's learning-curve statistic.
//!
//! 1. Per run, a moving average of episode returns over a window of
//!    [`WINDOW`] episodes, placed at the step of the last episode in the
//!    window. Before `WINDOW` episodes exist, the mean of all episodes so far
//!    is used (a shorter window), so every episode yields a point.
//! 2. Each run's smoothed curve is linearly interpolated onto a common grid
//!    of steps, a multiple of [`grid_step`], from the first grid point at or
//!    after the latest first point of all runs (so every run has started) to
//!    the earliest final point of all runs (so no run is extrapolated).
//! 3. At each grid point: the mean over runs, and the standard error of the
//!    mean (sample standard deviation with `n - 1`, divided by `sqrt(n)`;
//!    0 for a single run).

use serde::Serialize;

/// Episodes in the moving average.
pub const WINDOW: usize = 20;

/// A curve: points `(xs[i], ys[i])` with non-decreasing `xs`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Curve {
    pub xs: Vec<f64>,
    pub ys: Vec<f64>,
}

/// Mean and standard error over runs on a common grid.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Band {
    pub n_runs: usize,
    pub xs: Vec<f64>,
    pub mean: Vec<f64>,
    pub stderr: Vec<f64>,
}

/// Trailing moving average: element `i` is the mean of
/// `values[i + 1 - window ..= i]`, or of `values[..= i]` while fewer than
/// `window` values exist.
pub fn moving_average(values: &[f64], window: usize) -> Vec<f64> {
    let window = window.max(1);
    let mut out = Vec::with_capacity(values.len());
    let mut sum = 0.0;
    for (i, &v) in values.iter().enumerate() {
        sum += v;
        if i >= window {
            sum -= values[i - window];
        }
        out.push(sum / (i + 1).min(window) as f64);
    }
    out
}

/// The smoothed learning curve of one run from its `(step, return)` episodes
/// (sorted by step).
pub fn smoothed_curve(episodes: &[(f64, f64)], window: usize) -> Curve {
    let returns: Vec<f64> = episodes.iter().map(|e| e.1).collect();
    Curve {
        xs: episodes.iter().map(|e| e.0).collect(),
        ys: moving_average(&returns, window),
    }
}

/// Linear interpolation of `curve` at `x`. Outside the curve's range the
/// nearest end value is used. Where several points share a step, the last
/// one (the latest average) is used. `None` for an empty curve.
pub fn interpolate(curve: &Curve, x: f64) -> Option<f64> {
    let (xs, ys) = (&curve.xs, &curve.ys);
    let n = xs.len().min(ys.len());
    if n == 0 {
        return None;
    }
    // First index with xs[i] > x.
    let hi = xs[..n].partition_point(|&v| v <= x);
    if hi == 0 {
        return Some(ys[0]);
    }
    if hi == n {
        return Some(ys[n - 1]);
    }
    let lo = hi - 1;
    let t = (x - xs[lo]) / (xs[hi] - xs[lo]);
    Some(ys[lo] + t * (ys[hi] - ys[lo]))
}

/// Mean and standard error of the mean (sample std with `n - 1` over
/// `sqrt(n)`; 0 when `n == 1`). `(NaN, NaN)` for an empty sample.
pub fn mean_stderr(sample: &[f64]) -> (f64, f64) {
    let n = sample.len();
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let mean = sample.iter().sum::<f64>() / n as f64;
    if n == 1 {
        return (mean, 0.0);
    }
    let var = sample.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    (mean, (var / n as f64).sqrt())
}

/// Grid spacing for runs of `steps` environment steps: `max(100, steps / 200)`.
pub fn grid_step(steps: u64) -> u64 {
    (steps / 200).max(100)
}

/// The common grid for `curves` (empty curves are ignored): multiples of
/// `step` from the first one `>=` the latest first x to the earliest last x.
/// If that range holds no multiple, the single point "earliest last x".
pub fn common_grid(curves: &[Curve], step: u64) -> Vec<f64> {
    let curves: Vec<&Curve> = curves.iter().filter(|c| !c.xs.is_empty()).collect();
    if curves.is_empty() {
        return Vec::new();
    }
    let start = curves.iter().map(|c| c.xs[0]).fold(f64::MIN, f64::max);
    let end = curves
        .iter()
        .map(|c| c.xs[c.xs.len() - 1])
        .fold(f64::MAX, f64::min);
    let step = step.max(1) as f64;
    let mut k = (start / step).ceil();
    let mut grid = Vec::new();
    while k * step <= end {
        grid.push(k * step);
        k += 1.0;
    }
    if grid.is_empty() {
        grid.push(end);
    }
    grid
}

/// Mean curve and standard-error band over runs (empty curves are ignored).
pub fn aggregate(curves: &[Curve], step: u64) -> Band {
    let curves: Vec<Curve> = curves
        .iter()
        .filter(|c| !c.xs.is_empty())
        .cloned()
        .collect();
    let xs = common_grid(&curves, step);
    let mut mean = Vec::with_capacity(xs.len());
    let mut stderr = Vec::with_capacity(xs.len());
    for &x in &xs {
        let at_x: Vec<f64> = curves.iter().filter_map(|c| interpolate(c, x)).collect();
        let (m, s) = mean_stderr(&at_x);
        mean.push(m);
        stderr.push(s);
    }
    Band {
        n_runs: curves.len(),
        xs,
        mean,
        stderr,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    #[test]
    fn moving_average_window_3() {
        // [1], [1,2], [1,2,3], [2,3,4], [3,4,5]
        let ma = moving_average(&[1.0, 2.0, 3.0, 4.0, 5.0], 3);
        assert_eq!(ma, vec![1.0, 1.5, 2.0, 3.0, 4.0]);
        // Non-monotone series: [4], [4,0], [4,0,8], [0,8,2], [8,2,2]
        let ma = moving_average(&[4.0, 0.0, 8.0, 2.0, 2.0], 3);
        assert_eq!(ma, vec![4.0, 2.0, 4.0, 10.0 / 3.0, 4.0]);
        assert!(moving_average(&[], 3).is_empty());
    }

    #[test]
    fn interpolation_at_and_between_points() {
        let c = Curve {
            xs: vec![0.0, 10.0, 20.0],
            ys: vec![0.0, 10.0, 40.0],
        };
        assert_eq!(interpolate(&c, 0.0), Some(0.0));
        assert_eq!(interpolate(&c, 10.0), Some(10.0));
        assert_eq!(interpolate(&c, 20.0), Some(40.0));
        assert_eq!(interpolate(&c, 5.0), Some(5.0));
        assert_eq!(interpolate(&c, 15.0), Some(25.0));
        assert_eq!(interpolate(&c, 17.5), Some(32.5));
        // Clamped outside the range.
        assert_eq!(interpolate(&c, -5.0), Some(0.0));
        assert_eq!(interpolate(&c, 30.0), Some(40.0));
        assert_eq!(interpolate(&Curve::default(), 1.0), None);
        // Duplicate steps: the later point wins at that step.
        let d = Curve {
            xs: vec![0.0, 10.0, 10.0, 20.0],
            ys: vec![0.0, 1.0, 3.0, 5.0],
        };
        assert_eq!(interpolate(&d, 10.0), Some(3.0));
        assert_eq!(interpolate(&d, 15.0), Some(4.0));
    }

    #[test]
    fn stderr_of_known_samples() {
        // mean 2, sample variance 1, s.e. = 1/sqrt(3)
        let (m, s) = mean_stderr(&[1.0, 2.0, 3.0]);
        assert!(close(m, 2.0));
        assert!(close(s, 1.0 / 3f64.sqrt()));
        // mean 5, sum of squared deviations 32, var 32/7, s.e. sqrt(32/7/8) = sqrt(4/7)
        let (m, s) = mean_stderr(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]);
        assert!(close(m, 5.0));
        assert!(close(s, (4.0f64 / 7.0).sqrt()));
        assert_eq!(mean_stderr(&[7.0]), (7.0, 0.0));
        assert!(mean_stderr(&[]).0.is_nan());
    }

    #[test]
    fn grid_and_aggregate() {
        assert_eq!(grid_step(20480), 102);
        assert_eq!(grid_step(1000), 100);
        assert_eq!(grid_step(2_000_000), 10_000);
        let a = Curve {
            xs: vec![50.0, 150.0, 350.0],
            ys: vec![0.0, 10.0, 30.0],
        };
        let b = Curve {
            xs: vec![120.0, 320.0],
            ys: vec![20.0, 40.0],
        };
        // start: ceil(120/100)*100 = 200, end: min(350, 320) = 320
        assert_eq!(
            common_grid(&[a.clone(), b.clone()], 100),
            vec![200.0, 300.0]
        );
        let band = aggregate(&[a, b, Curve::default()], 100);
        assert_eq!(band.n_runs, 2);
        // x=200: a = 15, b = 28 -> mean 21.5, s.e. = |15-28|/2 = 6.5
        // x=300: a = 25, b = 38 -> mean 31.5, s.e. 6.5
        assert!(close(band.mean[0], 21.5) && close(band.stderr[0], 6.5));
        assert!(close(band.mean[1], 31.5) && close(band.stderr[1], 6.5));
        // No grid multiple in range: the single point at the earliest end.
        let c = Curve {
            xs: vec![110.0, 150.0],
            ys: vec![1.0, 2.0],
        };
        assert_eq!(common_grid(&[c], 100), vec![150.0]);
    }
}
