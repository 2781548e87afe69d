"""Environments of uwmanip-gym: the single env and the native batched vector env."""

from uwmanip_gym.envs.uwmanip_env import UWManipEnv
from uwmanip_gym.envs.vector_env import UWManipVectorEnv

__all__ = ["UWManipEnv", "UWManipVectorEnv"]
