"""Aggregate statistics of benchmark scores with percentile-bootstrap confidence intervals.

The estimators of Agarwal et al., "Deep reinforcement learning at the edge of the statistical precipice"
(NeurIPS 2021; the rliable library): the mean, the interquartile mean (IQM, the mean of the middle 50% of the
scores: robust to a few outlying runs, more efficient than the median) and the median, each with a percentile
bootstrap confidence interval.

Scores come as a matrix ``scores[run, episode]``: one row per training seed (a controller, which is not trained,
has a single row) and one column per evaluation seed. Every run is evaluated on the same episodes (the same
seeds meet the same disturbances), so the design is crossed and both factors are random samples: the default
bootstrap resamples rows and columns independently (``resample="both"``, the two-way "pigeonhole" bootstrap of
Owen 2007), which accounts for the spread over training seeds and over episodes alike. ``resample="runs"`` is
rliable's stratified bootstrap (runs resampled within each episode, the episodes held fixed), ``"episodes"``
resamples only the evaluation seeds.

Everything is seeded: the same scores and seed give the same interval. numpy only.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

__all__ = ["ESTIMATORS", "RESAMPLING", "bootstrap_ci", "interquartile_mean", "summarize", "trim_count"]

RESAMPLING = ("both", "runs", "episodes")
DEFAULT_RESAMPLES = 2000


def trim_count(n: int) -> int:
    """Scores dropped from each end by the interquartile mean of n scores: floor(n / 4) (as
    ``scipy.stats.trim_mean(x, 0.25)``, which rliable uses)."""
    return n // 4


def _iqm_rows(x: np.ndarray) -> np.ndarray:
    """IQM of each row of a 2-D array."""
    k = trim_count(x.shape[1])
    s = np.sort(x, axis=1)
    return s[:, k:x.shape[1] - k].mean(axis=1)


def interquartile_mean(scores) -> float:
    """The mean of the scores left after dropping the lowest and highest floor(n/4) (all scores pooled).

    Raises:
        ValueError: no scores, or a score that is not finite.
    """
    x = _matrix(scores, "scores").ravel()
    return float(_iqm_rows(x[None, :])[0])


def _median_rows(x: np.ndarray) -> np.ndarray:
    return np.median(x, axis=1)


def _mean_rows(x: np.ndarray) -> np.ndarray:
    return x.mean(axis=1)


# name -> (statistic of each row of a (replicates, n) array)
ESTIMATORS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "mean": _mean_rows,
    "iqm": _iqm_rows,
    "median": _median_rows,
}


def _matrix(scores, name: str) -> np.ndarray:
    """scores as a finite 2-D float array (a 1-D array is one run)."""
    try:
        x = np.array(scores, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numbers (a 1-D array of episodes or a 2-D array runs x episodes), "
                         f"got {scores!r}") from None
    if x.ndim == 1:
        x = x[None, :]
    if x.ndim != 2:
        raise ValueError(f"{name} must be 1-D (episodes) or 2-D (runs x episodes), got shape {x.shape}")
    if x.size == 0:
        raise ValueError(f"{name} must not be empty, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        bad = int(np.sum(~np.isfinite(x)))
        raise ValueError(f"{name} must be finite; {bad} of {x.size} are NaN or infinite (drop those episodes "
                         "or report them separately)")
    return x


def _check_confidence(confidence) -> float:
    if isinstance(confidence, bool) or not isinstance(confidence, (int, float, np.floating)) or \
            not 0.0 < float(confidence) < 1.0:
        raise ValueError(f"confidence must be a number strictly between 0 and 1, got {confidence!r}")
    return float(confidence)


def _check_resamples(n_resamples) -> int:
    if isinstance(n_resamples, bool) or not isinstance(n_resamples, (int, np.integer)) or n_resamples < 1:
        raise ValueError(f"n_resamples must be an integer >= 1, got {n_resamples!r}")
    return int(n_resamples)


def _replicates(x: np.ndarray, stat: Callable[[np.ndarray], np.ndarray], n_resamples: int, resample: str,
                rng: np.random.Generator, chunk: int = 256) -> np.ndarray:
    """The statistic of n_resamples bootstrap resamples of the matrix x (computed in chunks to bound memory)."""
    n_runs, n_eps = x.shape
    out = np.empty(n_resamples)
    for lo in range(0, n_resamples, chunk):
        r = min(chunk, n_resamples - lo)
        if resample == "both":
            rows = rng.integers(0, n_runs, size=(r, n_runs))
            cols = rng.integers(0, n_eps, size=(r, n_eps))
            sample = x[rows[:, :, None], cols[:, None, :]]
        elif resample == "runs":                       # within each episode (stratum), the runs
            rows = rng.integers(0, n_runs, size=(r, n_runs, n_eps))
            sample = x[rows, np.arange(n_eps)[None, None, :]]
        else:                                          # "episodes": the same resampled columns for every run
            cols = rng.integers(0, n_eps, size=(r, n_eps))
            sample = x[:, cols].transpose(1, 0, 2)
        out[lo:lo + r] = stat(sample.reshape(r, n_runs * n_eps))
    return out


def bootstrap_ci(scores, estimator: str = "iqm", confidence: float = 0.95, n_resamples: int = DEFAULT_RESAMPLES,
                 seed: int = 0, resample: str = "both") -> tuple[float, float, float]:
    """A point estimate and its percentile-bootstrap confidence interval.

    Args:
        scores: a matrix runs x episodes (training seeds x evaluation seeds), or a 1-D array of episodes.
        estimator: "mean", "iqm" or "median" (of all scores pooled).
        confidence: the coverage of the interval (0.95: the 2.5% and 97.5% percentiles of the replicates).
        n_resamples: bootstrap replicates.
        seed: seeds the generator (numpy's default_rng): the same scores and seed give the same interval.
        resample: "both" (runs and episodes, independently), "runs" (rliable's stratified bootstrap: runs within
            each episode) or "episodes" (see the module docstring).

    Returns:
        (estimate, low, high). The interval lies within the range of the scores, so a positive metric gets a
        positive interval.

    Raises:
        ValueError: bad arguments, empty or non-finite scores.
    """
    if estimator not in ESTIMATORS:
        raise ValueError(f"estimator must be one of {list(ESTIMATORS)}, got {estimator!r}")
    if resample not in RESAMPLING:
        raise ValueError(f"resample must be one of {list(RESAMPLING)}, got {resample!r}")
    confidence = _check_confidence(confidence)
    n_resamples = _check_resamples(n_resamples)
    x = _matrix(scores, "scores")
    stat = ESTIMATORS[estimator]
    point = float(stat(x.reshape(1, -1))[0])
    reps = _replicates(x, stat, n_resamples, resample, np.random.default_rng(seed))
    alpha = 100.0 * (1.0 - confidence) / 2.0
    low, high = np.percentile(reps, [alpha, 100.0 - alpha])
    return point, float(low), float(high)


def summarize(scores, confidence: float = 0.95, n_resamples: int = DEFAULT_RESAMPLES, seed: int = 0,
              resample: str = "both", estimators=("mean", "iqm", "median")) -> dict[str, float]:
    """Every estimator with its interval: ``{name: estimate, name_low: ..., name_high: ...}`` and the counts
    ``runs``, ``episodes`` (per run) and ``n``.

    All-NaN scores (a metric that does not apply, e.g. overshoot on a tracking task) give NaN estimates with
    the counts; scores with some NaN are refused (ValueError), never averaged over silently.
    """
    x = np.array(scores, dtype=float)
    x = x[None, :] if x.ndim == 1 else x
    out: dict[str, float] = {}
    if x.ndim == 2 and x.size and np.all(np.isnan(x)):
        for name in estimators:
            out.update({name: math.nan, f"{name}_low": math.nan, f"{name}_high": math.nan})
    else:
        for name in estimators:
            if name not in ESTIMATORS:
                raise ValueError(f"estimators must be among {list(ESTIMATORS)}, got {name!r}")
            # one stream per estimator, so choosing other estimators does not change this one's interval
            stream = seed + 7919 * list(ESTIMATORS).index(name)
            point, low, high = bootstrap_ci(x, name, confidence, n_resamples, stream, resample)
            out.update({name: point, f"{name}_low": low, f"{name}_high": high})
    out.update(runs=int(x.shape[0]), episodes=int(x.shape[1]), n=int(x.size))
    return out
