"""Observation history for a memoryless network: the input is the last k network inputs side by side.

rl-zoo3's ``frame_stack: k`` key stacks observations with SB3's VecFrameStack after VecNormalize: the newest last,
the slots before an episode's first step zero. :class:`FrameStack` is that state for a batch of rows and the last
stage of the agent's pipeline (agents/stage.py, ``{"stage": "frame_stack", "frames": k}`` in policy.json): the
training wrapper (agents.vec_wrappers.PipelineVecEnv) and :class:`agents.policy.AgentPolicy` run it alike, so
that an agent trained with ``frame_stack`` sees at evaluation exactly what it saw in training
(tests/test_frame_stack.py checks it against SB3's VecFrameStack).

A window of past measurements would let the network average the encoders' noise and see the recent trend of the
error, which a policy of the current observation alone cannot; in the tracking study (sweeps/rl_track_stack.yml,
docs/agents.md) four frames made PPO worse on both accuracy and smoothness at 1M steps.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gymnasium import spaces

from agents.stage import Stage, check_settings
from uwmanip_gym.policy import episode_starts

__all__ = ["FrameStack", "check_frames"]

MAX_FRAMES = 64


def check_frames(k: Any) -> int:
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 1 <= k <= MAX_FRAMES:
        raise ValueError(f"frame_stack must be an integer in [1, {MAX_FRAMES}] (the number of stacked "
                         f"observations), got {k!r}")
    return int(k)


class FrameStack(Stage):
    """The last ``k`` inputs of each of a batch of rows: ``push(x)`` returns (n, k * d), the newest last."""

    key = "frame_stack"

    def __init__(self, k: int):
        self.k = check_frames(k)
        self.stacked: np.ndarray | None = None

    def reset(self) -> None:
        self.stacked = None

    def push(self, x: np.ndarray, episode_start=None) -> np.ndarray:
        """The stacked input after x (n, d); rows whose episode starts (``episode_start``) forget their past."""
        x = np.atleast_2d(x)
        n, d = x.shape
        if self.stacked is None or self.stacked.shape != (n, self.k * d) or self.stacked.dtype != x.dtype:
            self.stacked = np.zeros((n, self.k * d), dtype=x.dtype)
        self.stacked = np.roll(self.stacked, -d, axis=-1)
        self.stacked[episode_starts(episode_start, n)] = 0
        self.stacked[:, -d:] = x
        return self.stacked.copy()

    # ---- the pipeline's stage ---------------------------------------------------------------------------------
    def width(self, n: int) -> int:
        return n * self.k

    def input_width(self, n: int) -> int | None:
        return n // self.k if n % self.k == 0 else None

    def space(self, space: spaces.Box) -> spaces.Box:
        # VecFrameStack's bounds (np.repeat: each bound k times in a row), so the model records the same space
        return spaces.Box(np.repeat(space.low, self.k, axis=-1), np.repeat(space.high, self.k, axis=-1),
                          dtype=space.dtype)

    def describe(self) -> str:
        return f", times {self.k} stacked frames"

    def observation(self, x, obs, starts, ended=None):
        x = np.asarray(x, dtype=np.float32)
        if ended is not None:                 # the ending episodes' last stack: their past and the last input
            d = x.shape[-1]
            past = self.stacked[:, d:] if self.stacked is not None else np.zeros((x.shape[0], (self.k - 1) * d),
                                                                                 np.float32)
            ended.x = np.concatenate([past, np.asarray(ended.x, dtype=np.float32)], axis=-1)
        return self.push(x, starts)

    @classmethod
    def check(cls, spec):
        check_settings(cls.key, spec, ("frames",))
        return {"stage": cls.key, "frames": check_frames(spec.get("frames"))}

    @classmethod
    def from_json(cls, spec, env=None, arrays=None) -> "FrameStack":
        return cls(cls.check(spec)["frames"])

    def to_json(self):
        return {"stage": self.key, "frames": self.k}

    @classmethod
    def from_config(cls, config):
        k = 1 if config.frame_stack is None else check_frames(config.frame_stack)
        return cls.check({"frames": k}) if k > 1 else None
