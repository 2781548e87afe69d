"""uwmanip_gym.statistics: interquartile mean and percentile-bootstrap intervals."""

import math

import numpy as np
import pytest

from uwmanip_gym.statistics import bootstrap_ci, interquartile_mean, summarize, trim_count


def test_iqm_of_known_data():
    # 8 scores: drop 2 from each end -> mean of 3, 4, 5, 6
    assert interquartile_mean([8, 1, 7, 2, 6, 3, 5, 4]) == pytest.approx(4.5)
    # an outlier does not move it: 1..7 and 1000 -> mean of 3, 4, 5, 6 again
    assert interquartile_mean([1, 2, 3, 4, 5, 6, 7, 1000]) == pytest.approx(4.5)
    # fewer than 4 scores: nothing is trimmed
    assert trim_count(3) == 0 and interquartile_mean([1.0, 2.0, 6.0]) == pytest.approx(3.0)
    # pooled over a runs x episodes matrix: 12 scores, drop 3 from each end
    x = np.arange(12.0).reshape(3, 4)
    assert interquartile_mean(x) == pytest.approx(np.mean(np.arange(3.0, 9.0)))


@pytest.mark.parametrize("n", [4, 5, 7, 10, 33])
def test_iqm_trims_floor_n_over_4_from_each_end_like_scipy_trim_mean(n):
    x = np.random.default_rng(n).lognormal(size=n)
    k = n // 4
    assert interquartile_mean(x) == pytest.approx(np.sort(x)[k:n - k].mean())


@pytest.mark.parametrize("resample", ["both", "runs", "episodes"])
def test_bootstrap_interval_contains_estimate_and_is_reproducible(resample):
    rng = np.random.default_rng(0)
    x = rng.normal(1.0, 0.2, size=(5, 20))
    est, lo, hi = bootstrap_ci(x, "mean", seed=3, resample=resample)
    assert est == pytest.approx(x.mean())
    assert lo < est < hi
    assert bootstrap_ci(x, "mean", seed=3, resample=resample) == (est, lo, hi)      # same seed, same interval
    assert bootstrap_ci(x, "mean", seed=4, resample=resample) != (est, lo, hi)


def test_bootstrap_interval_covers_the_true_mean_about_95_percent():
    rng = np.random.default_rng(42)
    hits = 0
    trials = 200
    for k in range(trials):
        x = rng.exponential(2.0, size=40)                      # true mean 2
        _, lo, hi = bootstrap_ci(x, "mean", n_resamples=1000, seed=k)
        hits += lo <= 2.0 <= hi
    assert 0.88 <= hits / trials <= 0.99


def test_interval_of_a_positive_metric_stays_positive():
    """The t-interval of these scores goes below 0; the percentile interval never leaves their range."""
    x = np.array([0.1, 0.11, 0.09, 0.12, 0.1, 5.0])           # one diverged episode
    mean, half = x.mean(), 2.571 * x.std(ddof=1) / math.sqrt(len(x))
    assert mean - half < 0
    for est in ("mean", "iqm", "median"):
        _, lo, hi = bootstrap_ci(x, est, seed=0)
        assert x.min() <= lo <= hi <= x.max()


def test_two_way_resampling_is_wider_than_episodes_only_when_runs_differ():
    """Training seeds that differ add spread that a bootstrap over episodes alone does not see."""
    rng = np.random.default_rng(5)
    x = rng.normal(0, 0.1, size=(6, 30)) + rng.normal(0, 1.0, size=(6, 1))     # strong run effect
    _, lo_b, hi_b = bootstrap_ci(x, "mean", resample="both", seed=0)
    _, lo_e, hi_e = bootstrap_ci(x, "mean", resample="episodes", seed=0)
    assert hi_b - lo_b > 3 * (hi_e - lo_e)


def test_summarize_counts_and_nan_handling():
    s = summarize(np.ones((2, 3)), n_resamples=200)
    assert (s["runs"], s["episodes"], s["n"]) == (2, 3, 6)
    assert s["mean"] == s["mean_low"] == s["mean_high"] == 1.0
    nan = summarize(np.full((1, 3), np.nan), n_resamples=200)     # a metric that does not apply
    assert math.isnan(nan["iqm"]) and nan["n"] == 3
    with pytest.raises(ValueError, match="finite"):
        summarize([1.0, np.nan, 2.0])
    # the interval of one estimator does not depend on which others are asked for
    x = np.random.default_rng(2).normal(size=(2, 10))
    assert summarize(x, estimators=("iqm",))["iqm_low"] == summarize(x)["iqm_low"]


@pytest.mark.parametrize("kwargs, match", [
    ({"estimator": "trimmed"}, "estimator"), ({"confidence": 1.0}, "confidence"), ({"resample": "rows"}, "resample"),
    ({"n_resamples": 0}, "n_resamples"),
])
def test_bad_arguments_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        bootstrap_ci([1.0, 2.0, 3.0], **kwargs)


def test_bad_scores_are_refused():
    for bad, match in (([], "empty"), (np.zeros((2, 2, 2)), "1-D"), (["a"], "numbers"), ([1.0, math.inf], "finite")):
        with pytest.raises(ValueError, match=match):
            interquartile_mean(bad)
