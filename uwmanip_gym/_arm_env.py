"""Compiled environment step of any arm (uwmanip_gym.envs.ArmEnv)."""
