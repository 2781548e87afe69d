"""What every scripted controller shares: construction from an env's public design data, SB3's ``predict``
over single and batched observations, and per-episode state reset on ``episode_start``."""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import numpy as np

from uwmanip_gym import ArmModel, ObsLayout
from uwmanip_gym import portable as pm
from uwmanip_gym.arms import MAX_JOINTS, SerialArmModel
from uwmanip_gym.policy import episode_starts, require_finite  # noqa: F401  (re-exported: their old home)

__all__ = ["Controller", "episode_starts", "require_finite", "sig", "validate_gains"]


def sig(x: np.ndarray, beta: float) -> np.ndarray:
    """Signed power sig(x)^beta = |x|^beta sign(x) (finite at 0 for beta > 0), the same bits on every CPU
    (:mod:`uwmanip_gym.portable`: numpy's power loop differs by CPU)."""
    return np.sign(x) * pm.power_array(np.abs(x), beta)


def _per_joint(name: str, value, n: int | None = None) -> np.ndarray:
    """A gain as an array: a scalar, or one value per joint (n of them when n is given)."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim > 1 or (arr.ndim == 1 and not 1 <= arr.size <= MAX_JOINTS) or not np.all(np.isfinite(arr)) \
            or np.any(arr < 0):
        raise ValueError(f"gain {name} must be finite and >= 0 (a scalar or one per joint), got {value!r}")
    if n is not None and arr.ndim == 1 and arr.size != n:
        raise ValueError(f"gain {name} has {arr.size} values, but the arm has {n} joints: {value!r}")
    return arr


class Controller:
    """Base of the paper's controllers as policies with Stable-Baselines3's ``predict`` signature.

    A controller knows only what a designer would: the nominal model, the control period, the actuators'
    torque limits and the observation layout. It keeps its own state (integrators, observers) per row of a
    batch and clears a row when ``episode_start`` says that row's episode begins (or on :meth:`reset`).

    Args:
        model: the nominal arm model (``env.unwrapped.nominal_model``): the paper arm's ArmModel or any arm's
            :class:`~uwmanip_gym.arms.SerialArmModel`.
        dt: control period [s].
        torque_limits: torque of a full action per joint [N m].
        obs_layout: layout of the observation.
        gains: the controller's gains dataclass (default: the frozen tuned gains of the arm: ``default_gains``
            for the paper's, ``gains_by_arm[spec.name]`` for another; ValueError for an arm without them).
    """

    batched: ClassVar[bool] = True        # predict takes (N, obs) batches with per-row state (for evaluation)
    gains_type: ClassVar[type]
    default_gains: ClassVar[Any]
    gains_by_arm: ClassVar[dict[str, Any]] = {}      # the tuned gains of other arms, by ArmSpec.name
    name: ClassVar[str]

    def __init__(self, model: ArmModel, dt: float, torque_limits, obs_layout: ObsLayout, gains=None):
        if not isinstance(model, (ArmModel, SerialArmModel)):
            raise TypeError(f"model must be an ArmModel or a SerialArmModel, got {type(model).__name__}")
        if not dt > 0:
            raise ValueError(f"dt must be > 0, got {dt}")
        self.model = model
        self.n_joints = n = getattr(model, "n_joints", 3)
        self.dt = float(dt)
        self.torque_limits = np.asarray(torque_limits, dtype=float).reshape(n)
        self.layout = obs_layout
        self.gains = self.gains_for(model) if gains is None else gains
        if not isinstance(self.gains, self.gains_type):
            raise TypeError(f"gains must be a {self.gains_type.__name__}, got {type(self.gains).__name__}")
        for f in dataclasses.fields(self.gains):
            v = getattr(self.gains, f.name)
            if not isinstance(v, (bool, str)):
                _per_joint(f.name, v, n)
        self._n = 0                       # batch size of the current state
        self._q_prev: np.ndarray | None = None

    @classmethod
    def gains_for(cls, model):
        """The frozen tuned gains of the model's arm."""
        if isinstance(model, ArmModel):
            return cls.default_gains
        name = model.spec.name
        per_joint = any(isinstance(getattr(cls.default_gains, f.name), tuple)
                        for f in dataclasses.fields(cls.default_gains))
        if name not in cls.gains_by_arm and not per_joint:
            return cls.default_gains                 # gains of no joint in particular (NMPC's weights) fit any arm
        if name not in cls.gains_by_arm:
            raise ValueError(f"{cls.name} has no tuned gains for the arm {name!r} (tuned: paper_arm, "
                             f"{', '.join(sorted(cls.gains_by_arm))}); pass gains")
        return cls.gains_by_arm[name]

    @classmethod
    def from_env(cls, env, gains=None) -> "Controller":
        """Build from an env's public design data only (nominal model, dt, torque limits, observation layout).

        It never reads the true plant or ``info``."""
        u = env.unwrapped
        return cls(u.nominal_model, u.dt, u.torque_limits, u.obs_layout, gains)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.gains})"

    # ---- state ------------------------------------------------------------------------------------------------
    def reset(self, n: int | None = None) -> None:
        """Clear the state of every row (for a batch of n observations; default: the current size)."""
        self._n = self._n if n is None else int(n)
        self._q_prev = None
        self._reset_rows(np.ones(self._n, dtype=bool))

    def _reset_rows(self, rows: np.ndarray) -> None:
        """Clear the controller's own state in the given rows (subclasses extend)."""

    # ---- policy -----------------------------------------------------------------------------------------------
    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """Action(s) for observation(s), SB3-style: returns ``(action, state)``; ``state`` is passed through.

        Args:
            observation: shape (obs_size,) or (N, obs_size).
            state: unused (the controller keeps its own state), returned unchanged.
            episode_start: bools, one per row: that row starts a new episode (its state is cleared first).
            deterministic: unused (the controllers are deterministic).
        """
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        parts = self.layout.unpack(obs)          # raises ValueError on a wrong shape
        parts = {k: np.atleast_2d(v) for k, v in parts.items()}
        require_finite(parts)
        n = parts["q"].shape[0]
        if n != self._n:
            self.reset(n)
        starts = episode_starts(episode_start, n)
        if starts.any():
            self._reset_rows(starts)
            if self._q_prev is not None:
                self._q_prev[starts] = np.nan
        parts["qd"] = self._joint_rates(parts)
        tau = self.torque(parts)
        action = np.clip(tau / self.torque_limits, -1.0, 1.0)
        self._applied(action * self.torque_limits)
        action = action.astype(np.float32)
        return (action[0] if single else action), state

    def _joint_rates(self, parts: dict[str, np.ndarray]) -> np.ndarray:
        """Measured qd, or in encoder-only mode a backward difference of q (0 at the start, from rest)."""
        if "qd" in parts:
            return parts["qd"]
        q = parts["q"]
        if self._q_prev is None:
            self._q_prev = np.full_like(q, np.nan)
        qd = np.where(np.isnan(self._q_prev), 0.0, (q - self._q_prev) / self.dt)
        self._q_prev = q.copy()
        return qd

    def torque(self, parts: dict[str, np.ndarray]) -> np.ndarray:
        """Joint torques [N m], shape (N, n), from the unpacked (N, n) observation fields."""
        raise NotImplementedError

    def _applied(self, tau: np.ndarray) -> None:
        """Told the torque actually applied (after saturation); observers use it."""


def validate_gains(gains) -> None:
    """Check every numeric field of a gains dataclass: finite, >= 0, a scalar or one value per joint (the same
    number of joints in every field)."""
    sizes = {}
    for f in dataclasses.fields(gains):
        v = getattr(gains, f.name)
        if not isinstance(v, (bool, str)):
            arr = _per_joint(f.name, v)
            if arr.ndim == 1:
                sizes[f.name] = arr.size
    if len(set(sizes.values())) > 1:
        raise ValueError(f"the gains give different numbers of joints: {sizes}")
