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
//!
//! For the tables, the rliable method (Agarwal et al., 2021): the interquartile mean (IQM,
//! `scipy.stats.trim_mean(x, 0.25)`) of the runs' final returns with a 95% percentile
//! confidence interval from a stratified bootstrap (runs resampled with replacement within
//! each task), and the first step at which a mean curve reaches a return.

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

/// Interquartile mean as `scipy.stats.trim_mean(x, 0.25)`: sort, drop `floor(n / 4)` values
/// from each end, average the rest. NaN for an empty sample.
pub fn iqm(sample: &[f64]) -> f64 {
    let mut sorted = sample.to_vec();
    sorted.sort_by(f64::total_cmp);
    let cut = sorted.len() / 4;
    let kept = &sorted[cut..sorted.len() - cut];
    if kept.is_empty() {
        return f64::NAN;
    }
    kept.iter().sum::<f64>() / kept.len() as f64
}

/// Bootstrap resamples for confidence intervals.
pub const BOOTSTRAP_REPS: usize = 10_000;

/// A point estimate with a confidence interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Interval {
    pub estimate: f64,
    pub low: f64,
    pub high: f64,
}

/// `statistic` over all runs of all tasks, with a 95% percentile interval from the stratified
/// bootstrap: each of `reps` resamples draws, for every task, as many runs as it has, with
/// replacement from that task's runs (rliable's `StratifiedBootstrap`). Deterministic for a
/// given `seed`.
pub fn stratified_bootstrap(
    tasks: &[Vec<f64>],
    statistic: fn(&[f64]) -> f64,
    reps: usize,
    seed: u64,
) -> Interval {
    let all: Vec<f64> = tasks.iter().flatten().copied().collect();
    let estimate = statistic(&all);
    if all.is_empty() || reps == 0 {
        return Interval {
            estimate,
            low: f64::NAN,
            high: f64::NAN,
        };
    }
    let mut rng = SplitMix64(seed);
    let mut resample = Vec::with_capacity(all.len());
    let mut values = Vec::with_capacity(reps);
    for _ in 0..reps {
        resample.clear();
        for task in tasks.iter().filter(|t| !t.is_empty()) {
            for _ in 0..task.len() {
                resample.push(task[rng.below(task.len())]);
            }
        }
        values.push(statistic(&resample));
    }
    values.sort_by(f64::total_cmp);
    Interval {
        estimate,
        low: percentile(&values, 2.5),
        high: percentile(&values, 97.5),
    }
}

/// The `q`-th percentile of sorted `values` with linear interpolation between closest ranks
/// (numpy's default method).
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let pos = q / 100.0 * (sorted.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    sorted[lo] + (pos - lo as f64) * (sorted[hi] - sorted[lo])
}

/// The first grid step at which `band`'s mean reaches `target` (None if it never does).
pub fn steps_to_reach(band: &Band, target: f64) -> Option<f64> {
    band.xs
        .iter()
        .zip(&band.mean)
        .find(|(_, m)| **m >= target)
        .map(|(x, _)| *x)
}

/// A small, fast, seedable generator (splitmix64): the bootstrap needs no more, and a fixed
/// algorithm keeps reports identical across platforms and crate versions.
struct SplitMix64(u64);

impl SplitMix64 {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `0..n` (Lemire's multiply-shift; the bias is below 2^-32 for small `n`).
    fn below(&mut self, n: usize) -> usize {
        (((self.next() >> 32) * n as u64) >> 32) as usize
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

    /// `crates/report/fixtures/stats.json`, written by `crates/report/python/stats_fixtures.py` with pandas,
    /// numpy, scipy and rliable.
    fn fixtures() -> serde_json::Value {
        serde_json::from_str(include_str!("../fixtures/stats.json")).unwrap()
    }

    fn floats(v: &serde_json::Value) -> Vec<f64> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    }

    fn assert_close(ours: &[f64], theirs: &[f64], tol: f64, what: &str) {
        assert_eq!(ours.len(), theirs.len(), "{what}: lengths differ");
        for (i, (a, b)) in ours.iter().zip(theirs).enumerate() {
            assert!(
                (a - b).abs() <= tol * (1.0 + b.abs()),
                "{what}[{i}]: ours {a}, fixture {b}"
            );
        }
    }

    #[test]
    fn curve_statistics_match_the_python_fixtures() {
        let f = fixtures();
        let window = f["window"].as_u64().unwrap() as usize;
        let mut curves = Vec::new();
        for run in f["runs"].as_array().unwrap() {
            let (steps, returns) = (floats(&run["steps"]), floats(&run["returns"]));
            let episodes: Vec<(f64, f64)> = steps.iter().copied().zip(returns).collect();
            let curve = smoothed_curve(&episodes, window);
            assert_close(
                &curve.ys,
                &floats(&run["moving_average"]),
                1e-9,
                "moving average",
            );
            curves.push(curve);
        }
        let band = aggregate(&curves, f["grid_step"].as_u64().unwrap());
        assert_close(&band.xs, &floats(&f["grid"]), 0.0, "grid");
        assert_close(&band.mean, &floats(&f["mean"]), 1e-9, "mean");
        assert_close(&band.stderr, &floats(&f["stderr"]), 1e-9, "standard error");
    }

    #[test]
    fn iqm_matches_scipy_trim_mean() {
        for case in fixtures()["iqm"].as_array().unwrap() {
            let sample = floats(&case["sample"]);
            let expected = case["iqm"].as_f64().unwrap();
            assert!(
                (iqm(&sample) - expected).abs() < 1e-12,
                "n = {}: ours {}, scipy {expected}",
                sample.len(),
                iqm(&sample)
            );
        }
        assert!(iqm(&[]).is_nan());
    }

    #[test]
    fn stratified_bootstrap_matches_rliable() {
        for (i, case) in fixtures()["bootstrap"]
            .as_array()
            .unwrap()
            .iter()
            .enumerate()
        {
            let tasks: Vec<Vec<f64>> = case["tasks"]
                .as_array()
                .unwrap()
                .iter()
                .map(floats)
                .collect();
            let ours = stratified_bootstrap(&tasks, iqm, BOOTSTRAP_REPS, 7);
            let (iqm_r, lo, hi) = (
                case["iqm"].as_f64().unwrap(),
                case["low"].as_f64().unwrap(),
                case["high"].as_f64().unwrap(),
            );
            assert!((ours.estimate - iqm_r).abs() < 1e-12, "case {i}: IQM");
            // Both are Monte Carlo estimates (10,000 and 50,000 resamples): the interval ends
            // agree to a few percent of the interval's width.
            let tol = 0.05 * (hi - lo);
            assert!(
                (ours.low - lo).abs() < tol && (ours.high - hi).abs() < tol,
                "case {i}: ours [{}, {}], rliable [{lo}, {hi}]",
                ours.low,
                ours.high
            );
        }
    }

    #[test]
    fn bootstrap_is_deterministic_and_brackets_the_estimate() {
        let spread = |n: usize, k: f64| (0..n).map(|i| (i as f64 * k).sin() * 10.0).collect();
        let tasks: Vec<Vec<f64>> = vec![spread(9, 1.3), spread(7, 2.1)];
        let a = stratified_bootstrap(&tasks, iqm, 2000, 1);
        assert_eq!(a, stratified_bootstrap(&tasks, iqm, 2000, 1));
        assert_ne!(a, stratified_bootstrap(&tasks, iqm, 2000, 2));
        assert!(a.low <= a.estimate && a.estimate <= a.high);
        // One run: every resample is that run.
        let one = stratified_bootstrap(&[vec![4.0]], iqm, 100, 1);
        assert_eq!((one.low, one.estimate, one.high), (4.0, 4.0, 4.0));
    }

    #[test]
    fn percentiles_and_steps_to_reach() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(percentile(&v, 0.0), 1.0);
        assert_eq!(percentile(&v, 50.0), 3.0);
        assert_eq!(percentile(&v, 2.5), 1.1);
        assert_eq!(percentile(&v, 100.0), 5.0);
        let band = Band {
            n_runs: 1,
            xs: vec![100.0, 200.0, 300.0],
            mean: vec![-5.0, 1.0, 0.5],
            stderr: vec![0.0; 3],
        };
        assert_eq!(steps_to_reach(&band, 0.5), Some(200.0));
        assert_eq!(steps_to_reach(&band, -10.0), Some(100.0));
        assert_eq!(steps_to_reach(&band, 2.0), None);
    }
}
