"""The disturbance observer's estimate as an input of the network: the memory TSMC+DOB has and an MLP lacks.

TSMC+DOB cancels the lumped disturbance d = M qdd + n - tau with the estimate d_hat of its observer (eqs. 11-13,
baselines.tsmc_dob.DisturbanceObserver), a filter of the measured rates and the applied torque on the nominal
model. :class:`ObserverInput` runs the same observer (same alpha, same nominal model, the torque the arm was
given) beside a plain agent and hands the network ``d_hat / (scale torque_limits)`` after its features (3 numbers;
with TSMC+DOB on the paper's path |d_hat| / torque_limits is 0.01-0.07 at the median and up to 0.14, so the
default scale 0.05 puts them near [-1, 1]): a controller designer's information (the nominal model), never the
true plant.

Its state is per row: :meth:`observe` takes the measurement (a row that starts an episode restarts from
d_hat = 0), :meth:`applied` the action the arm executed. As a stage of the agent's pipeline (agents/stage.py,
``{"stage": "observer", "alpha": 2.0, "scale": 0.05}`` in policy.json, after the features) the same class runs in
the training wrapper (agents.vec_wrappers.PipelineVecEnv) and in :class:`agents.policy.AgentPolicy`, so an agent
sees at evaluation what it saw in training. It needs measured joint rates (not ``encoder_only``) and the executed
action (so not with a residual agent, whose executed action is the controller's plus its own).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from agents.features import OBSERVER_WRAPPER, FeatureMap, Features, check_positive
from agents.stage import Stage, StageWrapper, check_settings
from uwmanip_gym.policy import episode_starts

__all__ = ["OBSERVER_EXTRA", "ObserverInput", "TaskScaledObserverWrapper", "observer_space"]

OBSERVER_EXTRA = 3                              # inputs it adds
DEFAULTS = {"alpha": 2.0, "scale": 0.05}


def observer_space(features_space: spaces.Box) -> spaces.Box:
    """The network's input space: the features' and the observer's three numbers after them."""
    low = np.full(features_space.shape[0] + OBSERVER_EXTRA, -np.inf, dtype=np.float32)
    return spaces.Box(low, -low, dtype=np.float32)


class ObserverInput(Stage):
    """The observer's estimate of a batch of rows, scaled by the torque limits (a stage of the agent's pipeline:
    the network input gets the three numbers appended, and the action on its way to the arm is the one the
    observer is told was applied).

    Args:
        env: the env (``env.unwrapped``) or vector env whose design data it uses: ``nominal_model``, ``dt``,
            ``torque_limits``, ``obs_layout``.
        alpha: the observer's parameter (TSMC+DOB's default: 2.0).
        scale: the input is d_hat / (scale torque_limits).
    """

    key = "observer"
    wrapper_names = (OBSERVER_WRAPPER,)
    excludes = {"residual": "the observer input needs the executed action, which a residual agent does not choose "
                            "alone"}

    def __init__(self, env, alpha: float = 2.0, scale: float = 0.05):
        unwrapped = getattr(env, "unwrapped", env)
        if unwrapped is None or not hasattr(unwrapped, "nominal_model"):
            raise ValueError("the observer input needs the env's design data (env=env)")
        self.alpha = check_positive("observer alpha", alpha)
        self.scale = check_positive("observer scale", scale)
        self.layout = unwrapped.obs_layout
        if self.layout.encoder_only:
            raise ValueError("the observer input needs the measured joint rates: make the env with "
                             "encoder_only=False")
        self.model = unwrapped.nominal_model
        self.limits = np.asarray(unwrapped.torque_limits, dtype=float).reshape(3)
        self._divisor = self.scale * self.limits
        self.dt = float(unwrapped.dt)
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

    # ---- the pipeline's stage ---------------------------------------------------------------------------------
    def width(self, n: int) -> int:
        return n + OBSERVER_EXTRA

    def input_width(self, n: int) -> int | None:
        return n - OBSERVER_EXTRA

    def space(self, space: spaces.Box) -> spaces.Box:
        return observer_space(space)

    def describe(self) -> str:
        return f" + {OBSERVER_EXTRA} (the observer's estimate)"

    def observation(self, x, obs, starts, ended=None):
        if ended is not None:                 # the ending episodes' estimates, before their rows restart
            ended.x = np.concatenate([ended.x, self.peek(ended.obs).astype(np.float32)], axis=-1)
        return np.concatenate([x, self.observe(obs, starts).astype(np.float32)], axis=-1)

    def action(self, action):
        self.applied(np.asarray(action, dtype=np.float32))
        return action

    @classmethod
    def check(cls, spec):
        check_settings(cls.key, spec, tuple(DEFAULTS))
        return {"stage": cls.key, **{k: check_positive(f"observer {k}", spec.get(k, default))
                                     for k, default in DEFAULTS.items()}}

    @classmethod
    def from_json(cls, spec, env=None, arrays=None) -> "ObserverInput":
        spec = cls.check(spec)
        return cls(env, spec["alpha"], spec["scale"])

    def to_json(self):
        return {"stage": self.key, "alpha": self.alpha, "scale": self.scale}

    @classmethod
    def from_config(cls, config):
        wrappers = config.wrappers()
        if OBSERVER_WRAPPER not in wrappers:
            return None
        return cls.check({k: v for k, v in wrappers[OBSERVER_WRAPPER].items() if k in DEFAULTS})


class TaskScaledObserverWrapper(StageWrapper):
    """One env with the task-scaled features and the observer's estimate after them (rl-zoo3's ``env_wrapper``:
    ``{agents.observer_input.TaskScaledObserverWrapper: {alpha: 2.0, scale: 0.05}}``; further keyword arguments
    are the FeatureMap's scales). The same observations as the training wrapper gives each of its rows."""

    def __init__(self, env: gym.Env, alpha: float = 2.0, scale: float = 0.05, **scales):
        super().__init__(env, [Features(FeatureMap("task_scaled", **scales), env.unwrapped.obs_layout),
                               ObserverInput(env.unwrapped, alpha, scale)])
