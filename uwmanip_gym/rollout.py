"""Running episodes for evaluation: one at a time in the single env, or many at once in the native vector env.

Both paths return the same trace per episode (the ground truth from ``info``, one row per time, the reset
included), so the metrics do not depend on the path: a batched run of seeds ``[s0, s1, ...]`` gives, for each seed,
bit for bit the trace of :func:`run_episode` with that seed, as long as the policy computes each row of a batch
as it computes a single observation (the controllers do; see tests/test_rollout.py).

A policy is run batched when it says it can (a class attribute ``batched = True``: the controllers and the
shipped agents' :class:`~agents.policy.AgentPolicy`) or is a Stable-Baselines3 model or policy. Such a policy
receives the whole batch ``(N, obs_size)`` once per step, with ``episode_start`` true for every row on the first
step, and must keep any state per row. Any other policy is run episode by episode.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

__all__ = ["TRACE_KEYS", "is_batched", "run_batch", "run_episode"]

TRACE_KEYS = ("q", "qd", "q_ref", "qd_ref", "ee_pos", "ee_ref", "tau", "tau_dis", "current")


def is_batched(policy: Any) -> bool:
    """Whether ``policy.predict`` takes a batch of observations and keeps its state per row."""
    flag = getattr(policy, "batched", None)
    if flag is not None:
        return bool(flag)
    # an SB3 model or policy takes batches: recognised by its base classes, without importing SB3
    return any(cls.__module__.startswith("stable_baselines3.") and cls.__name__ in ("BaseAlgorithm", "BasePolicy")
               for cls in type(policy).__mro__)


def _finish(trace: dict[str, np.ndarray], env, diverged: bool) -> dict[str, np.ndarray]:
    trace["diverged"] = np.array(diverged)
    u = env.unwrapped
    trace["torque_limits"] = np.asarray(u.torque_limits, dtype=float)
    trace["setpoint"] = np.array(getattr(u, "task_kind", "track") == "position")
    return trace


def run_episode(env: gym.Env, policy, seed: int) -> dict[str, np.ndarray]:
    """Run one episode in a single env; return its trace (one row per time, reset included).

    The trace has the :data:`TRACE_KEYS` of ``info``, ``t``, ``reward`` (one per step), ``diverged``,
    ``torque_limits``, ``setpoint`` and, for a policy with a ``disturbance_estimate``, ``estimate`` (the estimate
    at time k, to compare with ``tau_dis`` at time k), for one with a solver (``last_failed``, e.g. NMPC),
    ``solver_failed`` (whether step k's action was the solver's fallback).
    """
    obs, info = env.reset(seed=seed)
    if hasattr(policy, "reset"):
        policy.reset()
    rows = {k: [info[k]] for k in TRACE_KEYS}
    t = [info["t"]]
    rewards, estimates, failures = [], [], []
    has_estimate = hasattr(policy, "disturbance_estimate")
    has_solver = hasattr(policy, "last_failed")
    state, start = None, np.ones(1, dtype=bool)
    diverged = False
    while True:
        action, state = policy.predict(obs, state=state, episode_start=start, deterministic=True)
        start = np.zeros(1, dtype=bool)
        if has_estimate:
            estimates.append(np.asarray(policy.disturbance_estimate).reshape(-1))
        if has_solver:
            failures.append(bool(np.asarray(policy.last_failed).reshape(-1)[0]))
        obs, reward, terminated, truncated, info = env.step(action)
        rewards.append(reward)
        for k in TRACE_KEYS:
            rows[k].append(info[k])
        t.append(info["t"])
        if terminated or truncated:
            diverged = bool(info.get("diverged", False))
            break
    trace = {k: np.array(v) for k, v in rows.items()}
    trace["t"] = np.array(t)
    trace["reward"] = np.array(rewards)
    if has_estimate:
        trace["estimate"] = np.array(estimates)
    if has_solver:
        trace["solver_failed"] = np.array(failures, dtype=bool)
    return _finish(trace, env, diverged)


def run_batch(venv, policy, seeds: list[int], on_step=None) -> list[dict[str, np.ndarray]]:
    """Run one episode per seed together in a native vector env with ``num_envs == len(seeds)``.

    Every sub-env is reset with its own seed; the policy is called once per step on the whole batch. A sub-env
    whose episode ends (divergence, or truncation) is left out from then on; the run stops when all have ended.

    Args:
        venv: a :class:`~uwmanip_gym.envs.UWManipVectorEnv` (next-step autoreset).
        policy: a batched policy (:func:`is_batched`).
        seeds: one seed per sub-env.
        on_step: called with the number of sub-envs still running after each step (for progress bars).

    Returns:
        One trace per seed, as :func:`run_episode` returns it.
    """
    n = len(seeds)
    if venv.num_envs != n:
        raise ValueError(f"the vector env has {venv.num_envs} sub-envs for {n} seeds")
    obs, info = venv.reset(seed=[int(s) for s in seeds])
    if hasattr(policy, "reset"):
        policy.reset()
    has_estimate = hasattr(policy, "disturbance_estimate")
    has_solver = hasattr(policy, "last_failed")
    rows: dict[str, list[np.ndarray]] = {k: [info[k]] for k in TRACE_KEYS}
    times, rewards, estimates, failures = [info["t"]], [], [], []
    running = np.ones(n, dtype=bool)
    length = np.zeros(n, dtype=np.int64)              # steps taken by each episode
    diverged = np.zeros(n, dtype=bool)
    state, start = None, np.ones(n, dtype=bool)
    while running.any():
        action, state = policy.predict(obs, state=state, episode_start=start, deterministic=True)
        if start.any():
            start = np.zeros(n, dtype=bool)
            action = np.asarray(action)
            joints = venv.single_action_space.shape[0]
            if action.shape != (n, joints):
                raise ValueError(f"a batched policy must return actions of shape ({n}, {joints}) for {n} "
                                 f"observations, got {action.shape}; set `batched = False` on it to run it episode "
                                 f"by episode")
        if has_estimate:
            estimates.append(np.asarray(policy.disturbance_estimate).reshape(n, -1))
        if has_solver:
            failures.append(np.asarray(policy.last_failed, dtype=bool).reshape(n).copy())
        obs, reward, terminated, truncated, info = venv.step(action)
        rewards.append(reward)
        for k in TRACE_KEYS:
            rows[k].append(info[k])
        times.append(info["t"])
        length += running
        ended = running & (terminated | truncated)
        diverged |= ended & np.asarray(info["diverged"], dtype=bool)
        running &= ~ended
        if on_step is not None:
            on_step(int(running.sum()))
    stacked = {k: np.stack(v, axis=1) for k, v in rows.items()}     # (n, steps + 1, 3): each row contiguous
    t_all = np.stack(times, axis=1)
    r_all = np.stack(rewards, axis=1)
    est_all = np.stack(estimates, axis=1) if has_estimate else None
    fail_all = np.stack(failures, axis=1) if has_solver else None
    traces = []
    for i in range(n):
        steps = int(length[i])
        trace = {k: stacked[k][i, :steps + 1].copy() for k in TRACE_KEYS}
        trace["t"] = t_all[i, :steps + 1].copy()
        trace["reward"] = r_all[i, :steps].copy()
        if est_all is not None:
            trace["estimate"] = est_all[i, :steps].copy()
        if fail_all is not None:
            trace["solver_failed"] = fail_all[i, :steps].copy()
        traces.append(_finish(trace, venv, bool(diverged[i])))
    return traces
