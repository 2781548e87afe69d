"""Observation (and, in training, reward) normalisation as a stage of the agent's pipeline: SB3's VecNormalize,
one implementation for training and acting.

SB3 runs one ``VecNormalize`` object in training and at inference. Its obs normalisation is
``clip((x - mean) / sqrt(var + epsilon), -clip_obs, clip_obs)`` with the running mean and variance of the inputs
seen in training; its reward normalisation divides by the running standard deviation of the discounted return.
:class:`Normalize` is that stage, in numpy (importing SB3 imports torch, which acting never does): the training
wrapper (agents.vec_wrappers.NormalizingPipelineVecEnv, which SB3's algorithms see as their VecNormalize) updates
and applies its statistics, and :class:`agents.policy.AgentPolicy` applies the same class with the statistics
frozen. :class:`RunningMeanStd` and the operations on it are SB3's one for one, so a run trains bit for bit as it
did with SB3's own VecNormalize.

policy.json: ``{"stage": "normalize", "clip_obs": 10.0, "epsilon": 1e-08}``, the statistics (mean, var) in
``obs_rms.npz`` (read with ``allow_pickle=False``). A run that normalises only its rewards has the stage in
training only (``norm_obs`` false): its agent acts on the unnormalised input and saves no stage.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from agents.features import check_positive
from agents.stage import Stage, check_settings

__all__ = ["Normalize", "RunningMeanStd", "check_statistics"]

TRAINING_KEYS = {"norm_obs": True, "norm_reward": True, "clip_reward": 10.0, "gamma": 0.99}


class RunningMeanStd:
    """The running mean and variance of a stream of arrays (Chan et al.'s parallel update), computed as SB3's
    ``RunningMeanStd`` computes them (the same operations in the same order, so the same bits).

    Attributes:
        mean, var: float64 arrays of ``shape``; count: the number of samples (starting at ``epsilon``).
    """

    def __init__(self, shape: tuple[int, ...] = (), epsilon: float = 1e-4):
        self.mean = np.zeros(shape, np.float64)
        self.var = np.ones(shape, np.float64)
        self.count = epsilon

    def update(self, arr: np.ndarray) -> None:
        batch_mean = np.mean(arr, axis=0)
        batch_var = np.var(arr, axis=0)
        self.update_from_moments(batch_mean, batch_var, arr.shape[0])

    def update_from_moments(self, batch_mean, batch_var, batch_count: float) -> None:
        delta = batch_mean - self.mean
        tot_count = self.count + batch_count
        new_mean = self.mean + delta * batch_count / tot_count
        m_a = self.var * self.count
        m_b = batch_var * batch_count
        m_2 = m_a + m_b + np.square(delta) * self.count * batch_count / (self.count + batch_count)
        self.mean = new_mean
        self.var = m_2 / (self.count + batch_count)
        self.count = batch_count + self.count


def check_statistics(mean: Any, var: Any) -> tuple[np.ndarray, np.ndarray]:
    """(mean, var) of observation statistics: 1-D float arrays of one shape, finite, var >= 0 (a negative
    variance would turn every normalised input into NaN); ValueError saying what is wrong."""
    mean, var = np.asarray(mean), np.asarray(var)
    for name, a in (("mean", mean), ("var", var)):
        if a.ndim != 1 or not np.issubdtype(a.dtype, np.floating) or not np.all(np.isfinite(a)):
            raise ValueError(f"the observation statistics' {name} must be a 1-D array of finite floats, got "
                             f"{a.dtype} of shape {a.shape}")
    if mean.shape != var.shape:
        raise ValueError(f"the observation statistics' mean {mean.shape} and var {var.shape} differ in shape")
    if np.any(var < 0):
        raise ValueError("the observation statistics' var must be >= 0 (a variance)")
    return mean, var


def _flag(name: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise ValueError(f"normalize: {name} must be true or false, got {value!r}")
    return value


class Normalize(Stage):
    """VecNormalize's normalisation (see the module docstring).

    Args:
        mean, var: the observation statistics (None: none yet, in training they start at 0 and 1).
        clip_obs, epsilon: VecNormalize's clipping and epsilon.
        norm_obs: normalise the observations (False: the stage normalises only the training reward).
        norm_reward, clip_reward, gamma: the training reward's normalisation (training only).
        training: update the statistics with every input and return (the training wrapper's stage).
    """

    key = "normalize"
    FILE = "obs_rms.npz"

    def __init__(self, mean: np.ndarray | None = None, var: np.ndarray | None = None, clip_obs: float = 10.0,
                 epsilon: float = 1e-8, *, norm_obs: bool = True, norm_reward: bool = False,
                 clip_reward: float = 10.0, gamma: float = 0.99, training: bool = False):
        self.clip_obs = check_positive("clip_obs", clip_obs)
        self.epsilon = check_positive("epsilon", epsilon)
        self.norm_obs, self.norm_reward = bool(norm_obs), bool(norm_reward)
        self.clip_reward = check_positive("clip_reward", clip_reward)
        self.gamma = float(gamma)
        self.training = training
        self.obs_rms: RunningMeanStd | None = None
        if mean is not None or var is not None:
            self.set_statistics(mean, var)
        self.ret_rms = RunningMeanStd(shape=())
        self.returns: np.ndarray | None = None              # the discounted return of each row (training)
        self.last_input: np.ndarray | None = None            # VecNormalize's old_obs and old_reward
        self.last_reward: np.ndarray | None = None

    def set_statistics(self, mean, var, count: float | None = None) -> None:
        """Take observation statistics (kept as given: the normalisation computes with their dtype)."""
        mean, var = check_statistics(mean, var)
        self.obs_rms = RunningMeanStd(shape=mean.shape)
        self.obs_rms.mean, self.obs_rms.var = mean, var
        if count is not None:
            self.obs_rms.count = count

    @property
    def saved(self) -> bool:
        return self.norm_obs

    # ---- the maps -----------------------------------------------------------------------------------------------
    def normalize(self, x: np.ndarray) -> np.ndarray:
        """The normalised inputs (float32), as VecNormalize.normalize_obs gives them; x itself without norm_obs."""
        if not self.norm_obs:
            return x
        rms = self.obs_rms
        return np.clip((x - rms.mean) / np.sqrt(rms.var + self.epsilon), -self.clip_obs, self.clip_obs) \
            .astype(np.float32)

    def unnormalize(self, x: np.ndarray) -> np.ndarray:
        if not self.norm_obs:
            return x
        return (x * np.sqrt(self.obs_rms.var + self.epsilon)) + self.obs_rms.mean

    def normalize_reward(self, reward: np.ndarray) -> np.ndarray:
        if self.norm_reward:
            reward = np.clip(reward / np.sqrt(self.ret_rms.var + self.epsilon), -self.clip_reward, self.clip_reward)
        return reward.astype(np.float32)

    def unnormalize_reward(self, reward: np.ndarray) -> np.ndarray:
        return reward * np.sqrt(self.ret_rms.var + self.epsilon) if self.norm_reward else reward

    # ---- the pipeline's stage -----------------------------------------------------------------------------------
    def check_input(self, n: int) -> None:
        if not self.norm_obs:
            return
        if self.obs_rms is None:
            if not self.training:
                raise ValueError("the normalisation has no observation statistics (obs_rms)")
            self.obs_rms = RunningMeanStd(shape=(n,))
        elif np.shape(self.obs_rms.mean) != (n,):
            raise ValueError(f"the observation statistics (obs_rms) are of shape {np.shape(self.obs_rms.mean)}, "
                             f"but the normalisation's input is ({n},): they are another agent's")

    def reset(self) -> None:
        self.returns = None

    def observation(self, x, obs, starts, ended=None):
        if self.training:
            self.last_input = x
            if self.norm_obs:
                self.obs_rms.update(x)
        if ended is not None:                 # with the statistics of this step, as VecNormalize does
            ended.x = self.normalize(ended.x)
        return self.normalize(x)

    def reward(self, rewards, dones):
        self.last_reward = rewards
        if self.returns is None or self.returns.shape != np.shape(rewards):
            self.returns = np.zeros(np.shape(rewards))
        if self.training:
            self.returns = self.returns * self.gamma + rewards
            self.ret_rms.update(self.returns)
        out = self.normalize_reward(rewards)
        self.returns[np.asarray(dones, dtype=bool)] = 0
        return out

    # ---- serialisation ------------------------------------------------------------------------------------------
    @classmethod
    def check(cls, spec: dict[str, Any]) -> dict[str, Any]:
        check_settings(cls.key, spec, ("clip_obs", "epsilon", *TRAINING_KEYS))
        out = {"stage": cls.key, "clip_obs": check_positive("clip_obs", spec.get("clip_obs", 10.0)),
               "epsilon": check_positive("epsilon", spec.get("epsilon", 1e-8))}
        for name, default in TRAINING_KEYS.items():
            if name in spec:
                value = spec[name]
                if isinstance(default, bool):
                    out[name] = _flag(name, value)
                elif name == "gamma":
                    if isinstance(value, bool) or not isinstance(value, (int, float)) \
                            or not (math.isfinite(value) and 0 < value <= 1):
                        raise ValueError(f"normalize: gamma must be a number in (0, 1], got {value!r}")
                    out[name] = float(value)
                else:
                    out[name] = check_positive(name, value)
        return out

    @classmethod
    def from_json(cls, spec, env=None, arrays=None) -> "Normalize":
        """The stage of a policy.json entry (or a training config's, with the training keys); ``arrays``: the
        statistics {mean, var} (required when it normalises observations and is not training)."""
        spec = cls.check(spec)
        settings = {k: spec[k] for k in TRAINING_KEYS if k in spec}
        stage = cls(clip_obs=spec["clip_obs"], epsilon=spec["epsilon"], **settings)
        if arrays is not None and stage.norm_obs:
            if "mean" not in arrays or "var" not in arrays:
                raise ValueError("the statistics need the arrays mean and var")
            stage.set_statistics(arrays["mean"], arrays["var"])
        return stage

    def to_json(self) -> dict[str, Any]:
        return {"stage": self.key, "clip_obs": self.clip_obs, "epsilon": self.epsilon}

    def arrays(self) -> dict[str, np.ndarray]:
        return {"mean": self.obs_rms.mean, "var": self.obs_rms.var}

    @classmethod
    def from_config(cls, config) -> dict[str, Any] | None:
        kwargs = config.normalize_kwargs()
        if kwargs is None:
            return None
        return cls.check({"norm_obs": True, "norm_reward": True, "gamma": getattr(config, "gamma", 0.99),
                          **kwargs})

    @classmethod
    def from_checkpoint(cls, saved: dict[str, Any]) -> "Normalize":
        """The training stage with the settings and statistics of a checkpoint's vecnormalize.npz (as
        agents.runs.read_vec_normalize reads it)."""
        stage = cls(clip_obs=saved["clip_obs"], epsilon=saved["epsilon"], norm_obs=saved["norm_obs"],
                    norm_reward=saved["norm_reward"], clip_reward=saved["clip_reward"], gamma=saved["gamma"],
                    training=True)
        if saved["norm_obs"]:
            mean, var, count = saved["obs"]
            stage.set_statistics(mean.copy(), var.copy(), count)
        mean, var, count = saved["ret"]
        stage.ret_rms.mean, stage.ret_rms.var, stage.ret_rms.count = mean.copy(), var.copy(), count
        return stage
