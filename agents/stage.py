"""The agent's input pipeline, one stage at a time: what stands between the env's observation and the network
(task-scaled features, the observer's estimate, the previous low-pass action, normalisation, a frame stack) and
between the network's output and the arm (the low-pass filter, the residual controller).

A :class:`Stage` is one class that owns

* its **observation width**: :meth:`Stage.width` (and :meth:`Stage.space`), the network input's width after it;
* its **per-row state**: :meth:`Stage.observation` takes a batch of rows and clears the rows whose episode starts,
  :meth:`Stage.reset` forgets every row;
* its **serialisation**: :meth:`Stage.to_json` is its entry in policy.json's ``pipeline`` list,
  :meth:`Stage.from_json` builds it back (:meth:`Stage.check` validates an entry without building it), and a
  stage with arrays (the normalisation's statistics) names its file (:attr:`Stage.FILE`, :meth:`Stage.arrays`).

:class:`Pipeline` runs an ordered list of stages: the observation through each in turn, the network's action back
through them in reverse. The same list runs in training (agents.vec_wrappers.PipelineVecEnv over the batch), for
one env (:class:`StageWrapper`, rl-zoo3's ``env_wrapper``) and at inference (agents.policy.AgentPolicy), so an
agent sees when it acts exactly what it saw in training. The registry of stages is agents/pipeline.py's
``STAGES``. This module imports neither SB3 nor torch (acting runs in numpy).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

__all__ = ["Ended", "Pipeline", "Stage", "StageWrapper", "check_settings", "unbounded"]


def check_settings(where: str, spec: dict[str, Any], known: tuple[str, ...]) -> None:
    """ValueError if a stage's entry (or its wrapper's arguments) has settings besides "stage" and ``known``;
    ``where`` names it in the message (the stage, or the wrapper a hyperparameter file names)."""
    unknown = sorted(set(spec) - {"stage", *known}, key=str)
    if unknown:
        raise ValueError(f"{where}: unknown settings {unknown}; known: {sorted(known)}")


def unbounded(n: int) -> spaces.Box:
    """A Box of n float32 inputs without bounds."""
    low = np.full(n, -np.inf, dtype=np.float32)
    return spaces.Box(low, -low, dtype=np.float32)


@dataclass
class Ended:
    """The rows whose episode ended in this step (training only): ``obs`` is the batch of observations with those
    rows' last observation in place of the next episode's first, and ``x`` the network input built from it so far;
    each stage maps ``x`` as it would have for those rows continuing, without changing its state (SB3's
    ``terminal_observation``)."""

    obs: np.ndarray
    x: np.ndarray


class Stage:
    """One stage of the agent's input pipeline (see the module docstring). The defaults are those of a stage that
    passes the observation and the action through unchanged and keeps no state.

    Class attributes:
        key: the stage's name, ``"stage"`` in its policy.json entry.
        FILE: the npz file of its arrays in an agent folder, or None.
        wrapper_names: the rl-zoo3 ``env_wrapper`` names (in a hyperparameter file) the stage is configured by.
        excludes: {stage key: why}: stages it cannot run with.

    Attributes:
        training: set on the training wrapper's stages (the normalisation then updates its statistics).
    """

    training: bool = False
    key: ClassVar[str]
    FILE: ClassVar[str | None] = None
    wrapper_names: ClassVar[tuple[str, ...]] = ()
    excludes: ClassVar[dict[str, str]] = {}

    # ---- width ------------------------------------------------------------------------------------------------
    def width(self, n: int) -> int:
        """The network input's width after this stage, given n before it."""
        return n

    def input_width(self, n: int) -> int | None:
        """The width before this stage that gives n after it (None if none does)."""
        return n

    def space(self, space: spaces.Box) -> spaces.Box:
        """The observation space after this stage."""
        return space

    def check_input(self, n: int) -> None:
        """Called once the width before the stage is known: ValueError if the stage cannot take n inputs (e.g.
        statistics of another width)."""

    def describe(self) -> str:
        """How the stage changes the width, for messages ("+ 3 (the observer's estimate)")."""
        return ""

    # ---- state ------------------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the state of every row."""

    def observation(self, x: np.ndarray, obs: np.ndarray, starts: np.ndarray, ended: Ended | None = None
                    ) -> np.ndarray:
        """The network input after this stage, for rows x (n, width before) of the env's observations obs
        (n, obs size); rows of ``starts`` (n bools) begin an episode. ``ended`` (training): map ``ended.x`` too."""
        return x

    def action(self, action: np.ndarray) -> np.ndarray:
        """The action on its way from the network to the arm (rows x 3): the stages run it in reverse order."""
        return action

    def reward(self, rewards: np.ndarray, dones: np.ndarray) -> np.ndarray:
        """The training reward after this stage (training only)."""
        return rewards

    # ---- serialisation ----------------------------------------------------------------------------------------
    @classmethod
    def check(cls, spec: dict[str, Any]) -> dict[str, Any]:
        """A policy.json entry of this stage, each value checked (ValueError naming it), defaults filled in."""
        check_settings(cls.key, spec, ())
        return {"stage": cls.key}

    @classmethod
    def from_json(cls, spec: dict[str, Any], env=None, arrays: dict[str, np.ndarray] | None = None) -> "Stage":
        """The stage of a policy.json entry; ``env`` is the env (``env.unwrapped``) whose design data it uses,
        ``arrays`` the arrays of its FILE."""
        cls.check(spec)
        return cls()

    def to_json(self) -> dict[str, Any]:
        """The stage's entry in policy.json's ``pipeline``: {"stage": key, its settings}."""
        return {"stage": self.key}

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays saved in FILE."""
        return {}

    @property
    def saved(self) -> bool:
        """Whether the stage acts on the network's input or action at inference (and so is saved)."""
        return True

    @classmethod
    def from_config(cls, config) -> dict[str, Any] | None:
        """The stage's entry from a training config (agents.config.TrainConfig), or None when it has no part."""
        return None

    def __repr__(self) -> str:
        settings = ", ".join(f"{k}={v!r}" for k, v in self.to_json().items() if k != "stage")
        return f"{type(self).__name__}({settings})"


class Pipeline:
    """An ordered list of stages, run over batches of rows.

    Args:
        stages: the stages, in the order the observation passes them.
    """

    def __init__(self, stages=()):
        self.stages: list[Stage] = list(stages)
        keys = [s.key for s in self.stages]
        repeated = sorted({k for k in keys if keys.count(k) > 1})
        if repeated:
            raise ValueError(f"the pipeline has the stage(s) {repeated} more than once")
        for stage in self.stages:
            for other, why in stage.excludes.items():
                if other in keys:
                    raise ValueError(why)

    def __iter__(self):
        return iter(self.stages)

    def __len__(self) -> int:
        return len(self.stages)

    def __repr__(self) -> str:
        return f"Pipeline({self.stages})"

    def get(self, key: str) -> Stage | None:
        """The stage of that key, or None."""
        return next((s for s in self.stages if s.key == key), None)

    def after(self, key: str) -> list[Stage]:
        """The stages after the stage of that key."""
        keys = [s.key for s in self.stages]
        return self.stages[keys.index(key) + 1:] if key in keys else []

    # ---- width ------------------------------------------------------------------------------------------------
    def width(self, n: int) -> int:
        for stage in self.stages:
            n = stage.width(n)
        return n

    def input_width(self, n: int) -> int | None:
        """The observation width that gives a network input of n, or None if none does."""
        for stage in reversed(self.stages):
            n = stage.input_width(n)
            if n is None or n < 1:
                return None
        return n

    def bind(self, n: int) -> int:
        """Check each stage against the width it takes, from observations of n values; the network's width."""
        for stage in self.stages:
            stage.check_input(n)
            n = stage.width(n)
        return n

    def space(self, space: spaces.Box) -> spaces.Box:
        """The network's observation space from the env's (each stage checked against its input width)."""
        for stage in self.stages:
            stage.check_input(space.shape[0])
            space = stage.space(space)
        return space

    # ---- acting -----------------------------------------------------------------------------------------------
    def reset(self) -> None:
        for stage in self.stages:
            stage.reset()

    def observation(self, obs: np.ndarray, starts: np.ndarray, ended: Ended | None = None) -> np.ndarray:
        """The network inputs (n, width) for env observations obs (n, obs size); rows of ``starts`` begin an
        episode."""
        x = obs
        for stage in self.stages:
            x = stage.observation(x, obs, starts, ended)
        return x

    def action(self, action: np.ndarray) -> np.ndarray:
        """The arm's action for the network's action (rows x 3), through the stages in reverse order."""
        for stage in reversed(self.stages):
            action = stage.action(action)
        return action

    def reward(self, rewards: np.ndarray, dones: np.ndarray) -> np.ndarray:
        for stage in self.stages:
            rewards = stage.reward(rewards, dones)
        return rewards

    # ---- serialisation ----------------------------------------------------------------------------------------
    def to_json(self) -> list[dict[str, Any]]:
        """policy.json's ``pipeline``: the entries of the stages that act at inference."""
        return [s.to_json() for s in self.stages if s.saved]

    def files(self) -> dict[str, dict[str, np.ndarray]]:
        """{file name: arrays} of the saved stages that have arrays."""
        return {s.FILE: s.arrays() for s in self.stages if s.saved and s.FILE is not None}


class StageWrapper(gym.Wrapper):
    """One env with a list of stages (rl-zoo3's ``env_wrapper``; the stage modules name a subclass per stage,
    e.g. agents.action_filter.LowPassActionWrapper). Its observations and actions are those the training wrapper
    gives each of its rows (tests/agent_checks.py checks them against each other)."""

    def __init__(self, env: gym.Env, stages):
        super().__init__(env)
        self.pipeline = Pipeline(stages)
        self.observation_space = self.pipeline.space(env.observation_space)

    def _observe(self, obs, start: bool):
        rows = np.asarray(obs)[None]
        return self.pipeline.observation(rows, np.array([start]))[0]

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.pipeline.reset()
        return self._observe(obs, True), info

    def step(self, action):
        a = self.pipeline.action(np.asarray(action)[None])[0]
        obs, reward, terminated, truncated, info = self.env.step(a)
        return self._observe(obs, False), reward, terminated, truncated, info

