"""The disturbance observer's estimate as an input of the network: the memory TSMC+DOB has and an MLP lacks.

TSMC+DOB cancels the lumped disturbance d = M qdd + n - tau with the estimate d_hat of its observer (eqs. 11-13,
baselines.tsmc_dob.DisturbanceObserver), a filter of the measured rates and the applied torque on the nominal
model. :class:`ObserverInput` runs the same observer (same alpha, same nominal model, the torque the arm was
given) beside a plain agent and hands the network ``d_hat / (scale torque_limits)`` after its features (3 numbers;
with TSMC+DOB on the paper's path |d_hat| / torque_limits is 0.01-0.07 at the median and up to 0.14, so the
default scale 0.05 puts them near [-1, 1]): a controller designer's information (the nominal model), never the
true plant.

Its state is per row: :meth:`observe` takes the measurement (a row that starts an episode restarts from
d_hat = 0), :meth:`applied` the action the arm executed. The training wrapper (agents.vec_wrappers.ErrorFeatures
with ``observer``) and :class:`agents.policy.AgentPolicy` call them in the same order, so an agent sees at
evaluation what it saw in training. It needs measured joint rates (not ``encoder_only``) and the executed action
(so not with a residual agent, whose executed action is the controller's plus its own).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from agents.features import check_positive
from baselines.controller import episode_starts

__all__ = ["OBSERVER_EXTRA", "ObserverInput", "TaskScaledObserverWrapper", "observer_space"]

OBSERVER_EXTRA = 3                              # inputs it adds


def observer_space(features_space: spaces.Box) -> spaces.Box:
    """The network's input space: the features' and the observer's three numbers after them."""
    low = np.full(features_space.shape[0] + OBSERVER_EXTRA, -np.inf, dtype=np.float32)
    return spaces.Box(low, -low, dtype=np.float32)


class ObserverInput:
    """The observer's estimate of a batch of rows, scaled by the torque limits.

    Args:
        design: the env (``env.unwrapped``) or vector env whose design data it uses: ``nominal_model``, ``dt``,
            ``torque_limits``, ``obs_layout``.
        alpha: the observer's parameter (TSMC+DOB's default: 2.0).
        scale: the input is d_hat / (scale torque_limits).
    """

    def __init__(self, design, alpha: float = 2.0, scale: float = 0.05):
        design = getattr(design, "unwrapped", design)
        self.alpha = check_positive("observer alpha", alpha)
        self.scale = check_positive("observer scale", scale)
        self.layout = design.obs_layout
        if self.layout.encoder_only:
            raise ValueError("the observer input needs the measured joint rates: make the env with "
                             "encoder_only=False")
        self.model = design.nominal_model
        self.limits = np.asarray(design.torque_limits, dtype=float).reshape(3)
        self._divisor = self.scale * self.limits
        self.dt = float(design.dt)
        self.dob = self._make()
        self.n: int | None = None

    def _make(self):
        from baselines.tsmc_dob import DisturbanceObserver

        return DisturbanceObserver(self.alpha, self.dt)

    def reset(self) -> None:
        self.dob = self._make()
        self.n = None

    def _advance(self, dob, obs: np.ndarray) -> np.ndarray:
        parts = self.layout.unpack(np.atleast_2d(np.asarray(obs, dtype=np.float64)))
        q, qd = np.atleast_2d(parts["q"]), np.atleast_2d(parts["qd"])
        M = self.model.mass_matrix(q).reshape(-1, 3, 3)
        return dob.update(M, self.model.bias_torque(q, qd), qd) / self._divisor

    def observe(self, obs: np.ndarray, episode_start=None) -> np.ndarray:
        """d_hat / (scale torque_limits) after the measurement obs, (n, 3); rows of ``episode_start`` restart."""
        rows = np.atleast_2d(obs)
        n = rows.shape[0]
        if self.n != n:                                 # a new batch: every row starts
            self.dob, self.n = self._make(), n
            starts = np.ones(n, dtype=bool)
        else:
            starts = episode_starts(episode_start, n)
        self.dob.reset_rows(n, starts)
        return self._advance(self.dob, rows)

    def peek(self, obs: np.ndarray) -> np.ndarray:
        """What :meth:`observe` would give for obs (all rows continuing their episodes), without changing the
        state (for the terminal observation of an episode that ends)."""
        import copy

        return self._advance(copy.deepcopy(self.dob), np.atleast_2d(obs))

    def applied(self, action: np.ndarray) -> None:
        """The actions the arm executed in this period (fractions of the torque limits, clipped like the env)."""
        a = np.clip(np.atleast_2d(np.asarray(action, dtype=np.float64)), -1.0, 1.0)
        self.dob.applied(a * self.limits)


class TaskScaledObserverWrapper(gym.Wrapper):
    """One env with the task-scaled features and the observer's estimate after them (rl-zoo3's ``env_wrapper``:
    ``{agents.observer_input.TaskScaledObserverWrapper: {alpha: 2.0, scale: 0.05}}``; further keyword arguments
    are the FeatureMap's scales). The same observations as the training wrapper (agents.vec_wrappers.ErrorFeatures with
    ``observer``) gives each of its rows."""

    def __init__(self, env: gym.Env, alpha: float = 2.0, scale: float = 0.05, **scales):
        from agents.features import FeatureMap

        super().__init__(env)
        self.features = FeatureMap("task_scaled", **scales)
        self.layout = env.unwrapped.obs_layout
        self.observer = ObserverInput(env.unwrapped, alpha, scale)
        self.observation_space = observer_space(self.features.space(self.layout))

    def _map(self, obs, start: bool):
        d = self.observer.observe(obs, np.array([start]))[0]
        return np.concatenate([self.features(obs, self.layout), d.astype(np.float32)])

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.observer.reset()
        return self._map(obs, True), info

    def step(self, action):
        self.observer.applied(action)
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._map(obs, False), reward, terminated, truncated, info
