"""Fixtures for the report statistics (crates/report/src/stats.rs), computed independently in Python.

Writes crates/report/fixtures/stats.json. The Rust tests (`stats::tests::*_match_the_python_fixtures`)
read it. Regenerate (only needed if the fixtures' inputs change):

    python3 -m venv /tmp/rl && /tmp/rl/bin/pip install rliable==1.2.0 pandas==2.2.3 scipy numpy
    /tmp/rl/bin/python crates/report/python/stats_fixtures.py

Independent implementations: the moving average by pandas' rolling window, interpolation by
numpy.interp, the standard error by numpy's std(ddof=1), the IQM by scipy.stats.trim_mean, and
the confidence intervals by rliable's own StratifiedBootstrap (50,000 resamples, percentile).
"""

import json
import os

import numpy as np
import pandas as pd
import scipy.stats
from rliable import library as rly
from rliable import metrics

WINDOW = 20
GRID = 100
rng = np.random.default_rng(20211129)


def curve_inputs():
    """Three runs of irregularly spaced episodes with noisy, rising returns."""
    runs = []
    for r in range(3):
        n = int(rng.integers(40, 70))
        steps = np.cumsum(rng.integers(30, 120, size=n)) + int(rng.integers(0, 200))
        returns = np.cumsum(rng.normal(1.0, 5.0, size=n)) - 100.0 + 10 * r
        runs.append((steps.astype(float), returns))
    return runs


def main():
    runs = curve_inputs()
    smoothed = []
    for steps, returns in runs:
        ma = pd.Series(returns).rolling(WINDOW, min_periods=1).mean().to_numpy()
        smoothed.append((steps, ma))
    start = max(s[0] for s, _ in smoothed)
    end = min(s[-1] for s, _ in smoothed)
    grid = np.arange(np.ceil(start / GRID) * GRID, end + 1e-9, GRID)
    at_grid = np.array([np.interp(grid, s, m) for s, m in smoothed])
    mean = at_grid.mean(axis=0)
    stderr = at_grid.std(axis=0, ddof=1) / np.sqrt(at_grid.shape[0])

    iqm_samples = [rng.normal(0, 1, size=n).round(6).tolist() for n in (1, 3, 4, 5, 10, 11)]
    iqm_values = [float(scipy.stats.trim_mean(x, 0.25)) for x in iqm_samples]

    # rliable: scores[run, task]; 5 runs x 3 tasks, and one task of 10 runs.
    boot = []
    for shape in ((5, 3), (10, 1), (3, 4)):
        scores = rng.normal(0.5, 0.2, size=shape).round(6)
        point, ci = rly.get_interval_estimates(
            {"x": scores},
            lambda s: np.array([metrics.aggregate_iqm(s)]),
            reps=50000,
        )
        boot.append(
            {
                "tasks": scores.T.tolist(),
                "iqm": float(point["x"][0]),
                "low": float(ci["x"][0][0]),
                "high": float(ci["x"][1][0]),
            }
        )

    out = {
        "window": WINDOW,
        "grid_step": GRID,
        "runs": [
            {"steps": s.tolist(), "returns": r.tolist(), "moving_average": m.tolist()}
            for (s, r), (_, m) in zip(runs, smoothed)
        ],
        "grid": grid.tolist(),
        "mean": mean.tolist(),
        "stderr": stderr.tolist(),
        "iqm": [{"sample": x, "iqm": v} for x, v in zip(iqm_samples, iqm_values)],
        "bootstrap": boot,
    }
    path = os.path.join(os.path.dirname(__file__), "..", "fixtures", "stats.json")
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w") as f:
        json.dump(out, f, indent=1)
    print("wrote", os.path.normpath(path))


if __name__ == "__main__":
    main()
