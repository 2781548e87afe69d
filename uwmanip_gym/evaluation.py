"""Evaluation of any policies on identical episodes, with metrics computed from the ground truth in ``info``.

A policy is anything with SB3's ``predict(observation, state, episode_start, deterministic)``; a factory
``env -> policy`` is accepted too (the controllers are built from the env they control). Every policy runs on
the same list of seeds, so each meets the same plants, currents, noise and payload events (the exogenous
realisation depends only on the seed). Metrics come from ``info``, never from the observation.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

import gymnasium as gym
import numpy as np

from uwmanip_gym.rollout import TRACE_KEYS, is_batched, run_batch, run_episode

__all__ = ["DEFAULT_BATCH_SIZE", "METRICS", "TRACE_KEYS", "EpisodeResult", "Evaluation", "confidence_interval",
           "episode_metrics", "evaluate", "run_episode"]

SETTLE_BAND = 0.02        # [rad]: settled once max_j |e_j| stays below this until the end
DEFAULT_BATCH_SIZE = 256  # episodes run together in one vector env (bounds the memory of the traces in flight)

# name: (unit, description)
METRICS: dict[str, tuple[str, str]] = {
    "joint_rmse": ("rad", "RMS joint error, over time and joints"),
    "task_rmse": ("m", "RMS tip position error"),
    "iae": ("rad s", "integral of the absolute joint error (summed over joints)"),
    "itae": ("rad s^2", "time-weighted integral of the absolute joint error"),
    "max_error": ("rad", "largest joint error after the first 0.5 s"),
    "settling_time": ("s", f"time after which every joint error stays below {SETTLE_BAND} rad (duration if never)"),
    "overshoot": ("%", "set-point tasks: largest excursion past the goal, relative to the initial error"),
    "steady_state_error": ("rad", "mean norm of the joint error over the last 10% of the episode"),
    "torque_rms": ("N m", "RMS commanded torque"),
    "torque_fluctuation": ("N m", "mean |tau_k - tau_(k-1)| per joint and step"),
    "saturation_ratio": ("-", "fraction of joint-steps at the torque limit"),
    "observer_error": ("N m", "RMS error of the policy's disturbance estimate against info['tau_dis']"),
    "solver_failures": ("-", "steps whose action was the fallback after the policy's solver failed (NMPC)"),
    "return": ("-", "sum of rewards"),
    "diverged": ("-", "1 if the episode terminated on divergence"),
}


# ---- running ----------------------------------------------------------------------------------------------------
def _as_policy(policy, env):
    if hasattr(policy, "predict"):
        return policy
    if callable(policy):
        return policy(env)
    raise TypeError(f"a policy needs a predict() method or must be a factory env -> policy, got {policy!r}")


def episode_metrics(trace: Mapping[str, np.ndarray]) -> dict[str, float]:
    """The METRICS of one episode's trace."""
    t = trace["t"]
    dt = float(t[1] - t[0])
    e = trace["q_ref"] - trace["q"]
    abs_e = np.abs(e)
    norm1 = abs_e.sum(axis=1)
    tau = trace["tau"][1:]                              # torque commanded in each step
    ee_err = np.linalg.norm(trace["ee_pos"] - trace["ee_ref"], axis=1)
    inf_norm = abs_e.max(axis=1)
    outside = np.nonzero(inf_norm >= SETTLE_BAND)[0]
    settling = 0.0 if len(outside) == 0 else (float(t[outside[-1] + 1]) if outside[-1] + 1 < len(t)
                                              else float(t[-1]))
    tail = max(1, len(t) // 10)
    m = {
        "joint_rmse": float(np.sqrt(np.mean(e ** 2))),
        "task_rmse": float(np.sqrt(np.mean(ee_err ** 2))),
        "iae": float(np.sum(norm1[1:]) * dt),
        "itae": float(np.sum(t[1:] * norm1[1:]) * dt),
        "max_error": float(inf_norm[t >= 0.5].max()) if np.any(t >= 0.5) else float(inf_norm.max()),
        "settling_time": settling,
        "overshoot": math.nan,
        "steady_state_error": float(np.mean(np.linalg.norm(e[-tail:], axis=1))),
        "torque_rms": float(np.sqrt(np.mean(tau ** 2))),
        "torque_fluctuation": float(np.mean(np.abs(np.diff(tau, axis=0)))) if len(tau) > 1 else 0.0,
        "saturation_ratio": float(np.mean(np.abs(tau) >= 0.999 * trace["torque_limits"])),
        "observer_error": math.nan,
        "solver_failures": float(np.sum(trace["solver_failed"])) if "solver_failed" in trace else math.nan,
        "return": float(np.sum(trace["reward"])),
        "diverged": float(trace["diverged"]),
    }
    if bool(trace["setpoint"]):
        e0 = e[0]
        past = -e * np.sign(e0)                         # > 0 once a joint has gone past its goal
        rel = np.where(np.abs(e0) > 1e-6, past.max(axis=0) / np.maximum(np.abs(e0), 1e-12), 0.0)
        m["overshoot"] = float(100.0 * max(0.0, rel.max()))
    if "estimate" in trace:
        err = trace["estimate"] - trace["tau_dis"][:-1]
        m["observer_error"] = float(np.sqrt(np.mean(err ** 2)))
    return m


# ---- statistics -------------------------------------------------------------------------------------------------
_T975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262, 10: 2.228,
         11: 2.201, 12: 2.179, 13: 2.160, 14: 2.145, 15: 2.131, 16: 2.120, 17: 2.110, 18: 2.101, 19: 2.093,
         20: 2.086, 21: 2.080, 22: 2.074, 23: 2.069, 24: 2.064, 25: 2.060, 26: 2.056, 27: 2.052, 28: 2.048,
         29: 2.045, 30: 2.042, 40: 2.021, 60: 2.000, 120: 1.980}


def _t975(df: int) -> float:
    if df in _T975:
        return _T975[df]
    keys = sorted(_T975)
    if df > keys[-1]:
        return 1.960
    hi = next(k for k in keys if k > df)
    lo = max(k for k in keys if k < df)
    w = (1.0 / df - 1.0 / hi) / (1.0 / lo - 1.0 / hi)  # interpolate in 1/df
    return _T975[hi] + w * (_T975[lo] - _T975[hi])


def confidence_interval(values) -> tuple[float, float]:
    """Mean and half-width of the 95% Student-t confidence interval (NaNs ignored; half-width nan if n < 2)."""
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if len(x) == 0:
        return math.nan, math.nan
    if len(x) < 2:
        return float(x[0]), math.nan
    return float(x.mean()), float(_t975(len(x) - 1) * x.std(ddof=1) / math.sqrt(len(x)))


# ---- results ----------------------------------------------------------------------------------------------------
@dataclass
class EpisodeResult:
    policy: str
    env_id: str
    seed: int
    metrics: dict[str, float]
    trace: dict[str, np.ndarray] | None = field(default=None, repr=False)


@dataclass
class Evaluation:
    """Episodes of several policies on the same seeds, with summaries and paired comparisons."""

    episodes: list[EpisodeResult]

    def __post_init__(self):
        # an episode held twice would count twice: the summary's episode count doubles and its confidence
        # intervals narrow by sqrt(2) for nothing
        seen: set[tuple[str, str, int]] = set()
        for e in self.episodes:
            key = (e.policy, e.env_id, e.seed)
            if key in seen:
                raise ValueError(f"episode {key} (policy, env id, seed) is there twice: it would count twice in "
                                 "the summary")
            seen.add(key)

    @property
    def policies(self) -> list[str]:
        return list(dict.fromkeys(e.policy for e in self.episodes))

    @property
    def env_ids(self) -> list[str]:
        return list(dict.fromkeys(e.env_id for e in self.episodes))

    def select(self, policy: str | None = None, env_id: str | None = None) -> list[EpisodeResult]:
        return [e for e in self.episodes
                if (policy is None or e.policy == policy) and (env_id is None or e.env_id == env_id)]

    def values(self, metric: str, policy: str, env_id: str) -> dict[int, float]:
        """Metric per seed."""
        return {e.seed: e.metrics[metric] for e in self.select(policy, env_id)}

    def summary(self, metrics: Iterable[str] | None = None) -> list[dict[str, Any]]:
        """One row per (env_id, policy): mean and 95% CI half-width of every metric."""
        metrics = list(metrics or METRICS)
        rows = []
        for env_id in self.env_ids:
            for policy in self.policies:
                eps = self.select(policy, env_id)
                if not eps:
                    continue
                row: dict[str, Any] = {"env_id": env_id, "policy": policy, "episodes": len(eps)}
                for m in metrics:
                    mean, half = confidence_interval([e.metrics[m] for e in eps])
                    row[m] = mean
                    row[m + "_ci95"] = half
                rows.append(row)
        return rows

    def paired(self, metric: str, a: str, b: str, env_id: str) -> dict[str, float]:
        """Paired difference a - b of a metric over the seeds both ran: mean, 95% CI, share of seeds a < b."""
        va, vb = self.values(metric, a, env_id), self.values(metric, b, env_id)
        seeds = sorted(set(va) & set(vb))
        d = np.array([va[s] - vb[s] for s in seeds])
        mean, half = confidence_interval(d)
        return {"metric": metric, "a": a, "b": b, "env_id": env_id, "n": len(seeds), "mean_diff": mean,
                "ci95": half, "a_better_share": float(np.mean(d < 0)) if len(d) else math.nan}

    def table(self, metrics: Iterable[str] = ("joint_rmse", "task_rmse", "settling_time", "overshoot",
                                               "steady_state_error", "torque_fluctuation", "saturation_ratio"),
              ) -> str:
        """A Markdown table of means with 95% confidence intervals."""
        metrics = list(metrics)
        head = ["env", "policy"] + [f"{m} [{METRICS[m][0]}]" for m in metrics]
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for row in self.summary(metrics):
            cells = [row["env_id"], row["policy"]]
            for m in metrics:
                mean, half = row[m], row[m + "_ci95"]
                cells.append("n/a" if not math.isfinite(mean) else
                             f"{_fmt(mean)}" + (f" ± {_fmt(half)}" if math.isfinite(half) else ""))
            lines.append("| " + " | ".join(cells) + " |")
        return "\n".join(lines)

    def to_csv(self, path: str | Path) -> None:
        """Per-episode metrics, one row per episode (written atomically: an error leaves the old file)."""
        from uwmanip_gym.atomic import atomic_open

        with atomic_open(path, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["env_id", "policy", "seed"] + list(METRICS))
            for e in self.episodes:
                w.writerow([e.env_id, e.policy, e.seed] + [e.metrics[m] for m in METRICS])

    def to_json(self, path: str | Path, **extra) -> None:
        """Summary, per-episode metrics and any extra entries (e.g. the settings of the run)."""
        data = {"metrics": {k: {"unit": u, "description": d} for k, (u, d) in METRICS.items()},
                "summary": self.summary(),
                "episodes": [{"env_id": e.env_id, "policy": e.policy, "seed": e.seed, **e.metrics}
                             for e in self.episodes], **extra}
        from uwmanip_gym.atomic import atomic_write_json

        atomic_write_json(path, data)


def _fmt(x: float) -> str:
    if x == 0:
        return "0"
    if abs(x) >= 100:
        return f"{x:.0f}"
    if abs(x) >= 0.01:
        return f"{x:.3g}" if abs(x) < 1 else f"{x:.3g}"
    return f"{x:.2e}"


def evaluate(policies: Mapping[str, Any], env_ids: str | Iterable[str], seeds: Iterable[int],
             env_kwargs: Mapping[str, Any] | None = None, keep_traces: bool | Iterable[int] = True,
             progress: bool = True, make_env: Callable[..., gym.Env] | None = None,
             batch_size: int | None = DEFAULT_BATCH_SIZE, batched: bool | None = None) -> Evaluation:
    """Run every policy on every env id and seed.

    Episodes run in the native vector env, ``batch_size`` seeds at a time, with one call of the policy per step
    on the whole batch, when the policy can take a batch (:func:`uwmanip_gym.rollout.is_batched`: the
    controllers, the shipped agents, SB3 models); any other policy, and every policy when ``make_env`` is given
    or ``batched=False``, runs episode by episode in the single env. Both paths give the same metrics (bit for
    bit for the controllers: tests/test_rollout.py).

    Args:
        policies: name -> policy (with ``predict``) or factory ``env -> policy`` (called with a single env of
            the env id, whose design data it may read).
        env_ids: one or several registered ids, each once.
        seeds: the episodes' seeds, each once; every policy meets exactly these episodes.
        env_kwargs: keyword arguments for ``gym.make`` (e.g. ``disturbance="rough"``).
        keep_traces: keep the time series (for figures): True for every episode, False for none, or the seeds
            whose episodes keep them (memory then stays flat in the number of seeds).
        progress: show a progress bar (over env-steps, per policy and env id).
        make_env: replaces ``gym.make`` (same signature); its envs run episode by episode.
        batch_size: at most this many episodes at once (None: all seeds in one batch).
        batched: None to decide per policy, False to run every episode in the single env (the reference path).
    """
    env_ids = [env_ids] if isinstance(env_ids, str) else list(env_ids)
    if len(set(env_ids)) != len(env_ids):           # each would run (and count) twice
        raise ValueError(f"env ids must be distinct, got {env_ids}")
    seeds = [_seed(s) for s in seeds]
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must be distinct, got {seeds}")
    if batch_size is not None and not (isinstance(batch_size, (int, np.integer)) and not isinstance(batch_size, bool)
                                       and batch_size >= 1):
        raise ValueError(f"batch_size must be None or an integer >= 1, got {batch_size!r}")
    if batched not in (None, False, True):
        raise ValueError(f"batched must be None, True or False, got {batched!r}")
    if isinstance(keep_traces, bool):
        keep = set(seeds) if keep_traces else set()
    else:
        keep = {_seed(s) for s in keep_traces}
    make = make_env or gym.make
    kwargs = dict(env_kwargs or {})
    chunk = len(seeds) if batch_size is None else int(batch_size)
    episodes: list[EpisodeResult] = []
    bar = _progress(progress)
    for env_id in env_ids:
        for name, spec in policies.items():
            design = make(env_id, **kwargs)
            policy = _as_policy(spec, design)
            steps = _episode_steps(design)
            bar.reset(total=len(seeds) * steps)
            bar.set_description(f"{env_id} {name}")
            use_batch = (batched is not False and make_env is None and is_batched(policy)) or batched is True
            if use_batch and make_env is not None:
                raise ValueError("batched=True needs the registered vector env: make_env runs episode by episode")
            if use_batch:
                for lo in range(0, len(seeds), chunk):
                    part = seeds[lo:lo + chunk]
                    venv = gym.make_vec(env_id, num_envs=len(part), vectorization_mode="vector_entry_point",
                                        **kwargs)
                    counter = _StepCounter(bar, len(part), steps)
                    traces = run_batch(venv, policy, part, on_step=counter)
                    counter.finish()
                    venv.close()
                    for seed, trace in zip(part, traces):
                        episodes.append(EpisodeResult(name, env_id, seed, episode_metrics(trace),
                                                      trace if seed in keep else None))
            else:
                for seed in seeds:
                    trace = run_episode(design, policy, seed)
                    episodes.append(EpisodeResult(name, env_id, seed, episode_metrics(trace),
                                                  trace if seed in keep else None))
                    bar.update(steps)
            design.close()
    bar.close()
    return Evaluation(episodes)


def _episode_steps(env) -> int:
    """Steps of a full episode (for the progress bar): the TimeLimit's, else the env's own, else 1."""
    for owner in (getattr(env, "spec", None), env.unwrapped):
        steps = getattr(owner, "max_episode_steps", None)
        if isinstance(steps, (int, np.integer)) and steps > 0:
            return int(steps)
    return 1


def _seed(s) -> int:
    """A seed as an int: a non-negative integer (numpy integers included); anything else is refused."""
    if isinstance(s, (bool, np.bool_)) or not isinstance(s, (int, np.integer)) or s < 0:
        raise ValueError(f"seeds must be non-negative integers, got {s!r}")
    return int(s)


class _StepCounter:
    """Advances a progress bar by the env-steps of a batch as they happen (a row that ends early counts in full
    at the end, so the bar's total is exact)."""

    def __init__(self, bar, n: int, steps: int):
        self.bar, self.total, self.running, self.counted = bar, n * steps, n, 0

    def __call__(self, running: int) -> None:
        self.bar.update(self.running)
        self.counted += self.running
        self.running = running

    def finish(self) -> None:
        if self.total > self.counted:
            self.bar.update(self.total - self.counted)


def _progress(enabled: bool):
    from tqdm import tqdm

    return tqdm(total=0, unit="step", unit_scale=True, disable=not enabled)
