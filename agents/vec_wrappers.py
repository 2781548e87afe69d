"""The agent's input pipeline over an SB3 VecEnv: the training side of agents/stage.py.

:class:`PipelineVecEnv` runs a :class:`agents.stage.Pipeline` (the same list of stages
:class:`agents.policy.AgentPolicy` runs when the agent acts) over a batch of arms: each observation through the
stages in turn, each action back through them in reverse, and for the rows whose episode ends their
``terminal_observation`` as the stages would have seen it continue. With a normalisation stage the wrapper is a
:class:`NormalizingPipelineVecEnv`, which SB3's algorithms take for their ``VecNormalize``
(``model.get_vec_normalize_env()``; SAC and TD3 keep the unnormalised observations and rewards in their replay
buffer and normalise a sample with the current statistics), its statistics and maps those of the stage
(agents/normalization.py): one implementation, in training and at inference.

The stages import neither SB3 nor torch; this module does (it is the training side).
"""

from __future__ import annotations

from copy import deepcopy

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper, VecNormalize

from agents.features import FeatureMap, Features
from agents.stage import Ended, Pipeline

__all__ = ["ErrorFeatures", "LowPassActionVecEnv", "NormalizingPipelineVecEnv", "PipelineVecEnv", "ResidualVecEnv",
           "pipeline_vec_env"]


class PipelineVecEnv(VecEnvWrapper):
    """Runs the stages of ``pipeline`` over the rows of ``venv`` (see the module docstring); its observation
    space is the network's."""

    def __init__(self, venv, pipeline: Pipeline):
        self.pipeline = pipeline
        for stage in pipeline:
            stage.training = True
        VecEnvWrapper.__init__(self, venv, observation_space=pipeline.space(venv.observation_space))
        self._last_x: np.ndarray | None = None

    def reset(self):
        obs = self.venv.reset()
        self.pipeline.reset()
        self._last_x = self.pipeline.observation(obs, np.ones(self.num_envs, dtype=bool))
        return self._last_x

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(self.pipeline.action(actions))

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        starts = np.asarray(dones, dtype=bool)
        rows = [i for i in np.nonzero(starts)[0] if "terminal_observation" in infos[i]]
        ended = None
        if rows:                                   # the ending episodes' last observations, continued
            last = np.array(obs, copy=True)
            last[rows] = [infos[i]["terminal_observation"] for i in rows]
            ended = Ended(obs=last, x=last)
        self._last_x = self.pipeline.observation(obs, starts, ended)
        for i in rows:
            infos[i]["terminal_observation"] = ended.x[i]
        return self._last_x, self.pipeline.reward(rewards, starts), dones, infos


class NormalizingPipelineVecEnv(PipelineVecEnv, VecNormalize):
    """A :class:`PipelineVecEnv` with a normalisation stage, seen by SB3 as its ``VecNormalize``: the attributes
    and maps SB3 and agents/runs.py (the checkpoint's vecnormalize.npz) use are the stage's."""

    def __init__(self, venv, pipeline: Pipeline):
        self.normalizer = pipeline.get("normalize")
        if self.normalizer is None:
            raise ValueError("NormalizingPipelineVecEnv needs a pipeline with a normalize stage")
        PipelineVecEnv.__init__(self, venv, pipeline)

    # VecNormalize's settings and statistics
    norm_obs = property(lambda self: self.normalizer.norm_obs)
    norm_reward = property(lambda self: self.normalizer.norm_reward)
    clip_obs = property(lambda self: self.normalizer.clip_obs)
    clip_reward = property(lambda self: self.normalizer.clip_reward)
    gamma = property(lambda self: self.normalizer.gamma)
    epsilon = property(lambda self: self.normalizer.epsilon)
    obs_rms = property(lambda self: self.normalizer.obs_rms)
    ret_rms = property(lambda self: self.normalizer.ret_rms)
    returns = property(lambda self: self.normalizer.returns)
    norm_obs_keys = None

    @property
    def training(self) -> bool:
        return self.normalizer.training

    @training.setter
    def training(self, value: bool) -> None:
        self.normalizer.training = bool(value)

    # VecNormalize's maps, the stage's
    def normalize_obs(self, obs):
        return self.normalizer.normalize(deepcopy(obs)) if self.norm_obs else deepcopy(obs)

    def unnormalize_obs(self, obs):
        return self.normalizer.unnormalize(deepcopy(obs))

    def normalize_reward(self, reward: np.ndarray) -> np.ndarray:
        return self.normalizer.normalize_reward(reward)

    def unnormalize_reward(self, reward: np.ndarray) -> np.ndarray:
        return self.normalizer.unnormalize_reward(reward)

    def get_original_obs(self):
        """The last observations before normalisation (what SAC and TD3 keep in their replay buffer; with a frame
        stack after the normalisation they are a frame's, as SB3's VecNormalize under a VecFrameStack gives, which
        is why agents.train refuses that combination for SAC and TD3)."""
        if not self.norm_obs:
            return deepcopy(self._last_x)
        return deepcopy(self.normalizer.last_input)

    def get_original_reward(self) -> np.ndarray:
        return self.normalizer.last_reward.copy()

    def save(self, save_path: str) -> None:
        raise NotImplementedError("the statistics are saved as arrays (agents.runs.save_vec_normalize), never "
                                  "pickled")


def pipeline_vec_env(venv, pipeline: Pipeline) -> PipelineVecEnv:
    """The training wrapper of ``pipeline`` over ``venv``: a NormalizingPipelineVecEnv when it normalises."""
    cls = NormalizingPipelineVecEnv if pipeline.get("normalize") is not None else PipelineVecEnv
    return cls(venv, pipeline)


# ---- one stage each, as the wrappers were before the pipeline ------------------------------------------------
class ErrorFeatures(PipelineVecEnv):
    """A feature map (default: the error features) over a VecEnv; with ``observer`` (an
    agents.observer_input.ObserverInput) the observer's estimate follows the features."""

    def __init__(self, venv, layout, features: FeatureMap | None = None, observer=None):
        stages = [Features(features or FeatureMap(), layout)] + ([observer] if observer is not None else [])
        super().__init__(venv, Pipeline(stages))


class LowPassActionVecEnv(PipelineVecEnv):
    """The low-pass action over a VecEnv (rows of finished episodes restart from zero)."""

    def __init__(self, venv, alpha: float = 0.3):
        from agents.action_filter import LowPass

        super().__init__(venv, Pipeline([LowPass(alpha)]))


class ResidualVecEnv(PipelineVecEnv):
    """The residual controller over a VecEnv of uwmanip arms (the controller acts on the whole batch); ``env`` is
    the env or vector env whose design data builds the controller."""

    def __init__(self, venv, env, controller: str = "TSMC+DOB", scale: float = 0.2):
        from agents.residual import Residual

        super().__init__(venv, Pipeline([Residual(env, controller, scale)]))
