"""Observation history for a memoryless network: the input is the last k network inputs side by side.

rl-zoo3's ``frame_stack: k`` key stacks observations with SB3's VecFrameStack after VecNormalize: the newest last,
the slots before an episode's first step zero. :class:`FrameStack` is that state for a batch of rows, kept by
:class:`agents.policy.AgentPolicy` when it acts, so that an agent trained with ``frame_stack`` sees at evaluation
exactly what it saw in training (tests/test_frame_stack.py checks it against VecFrameStack).

A window of past measurements would let the network average the encoders' noise and see the recent trend of the
error, which a policy of the current observation alone cannot; in the tracking study (sweeps/rl_track_stack.yml,
docs/agents.md) four frames made PPO worse on both accuracy and smoothness at 1M steps.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from baselines.controller import episode_starts

__all__ = ["FrameStack", "check_frames"]

MAX_FRAMES = 64


def check_frames(k: Any) -> int:
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 1 <= k <= MAX_FRAMES:
        raise ValueError(f"frame_stack must be an integer in [1, {MAX_FRAMES}] (the number of stacked "
                         f"observations), got {k!r}")
    return int(k)


class FrameStack:
    """The last ``k`` inputs of each of a batch of rows: ``push(x)`` returns (n, k * d), the newest last."""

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
