"""Environments of uwmanip-gym: the paper arm's single env and native batched vector env, and those of any arm."""

from uwmanip_gym.envs.uwmanip_env import UWManipEnv
from uwmanip_gym.envs.vector_env import ArmVectorEnv, UWManipVectorEnv

__all__ = ["ArmEnv", "ArmVectorEnv", "UWManipEnv", "UWManipVectorEnv"]


def __getattr__(name: str):
    if name == "ArmEnv":             # imported on first use: it loads the chain kernel's env step
        from uwmanip_gym.envs.arm_env import ArmEnv

        return ArmEnv
    raise AttributeError(f"module 'uwmanip_gym.envs' has no attribute {name!r}")
