"""Environments of uwmanip-gym."""

from uwmanip_gym.envs.uwmanip_env import UWManipEnv

__all__ = ["UWManipEnv"]
