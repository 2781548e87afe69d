"""Stable-Baselines3 adapter of the native batched env: SB3 trains on all arms in one compiled call."""

from __future__ import annotations

from typing import Any, Iterable

import gymnasium as gym
import numpy as np
from gymnasium.envs.registration import load_env_creator
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from uwmanip_gym.envs import UWManipVectorEnv

__all__ = ["TRUTH_KEYS", "UWManipSB3VecEnv", "make_sb3_vec_env"]

TRUTH_KEYS = ("q", "qd", "q_ref", "qd_ref")


class UWManipSB3VecEnv(VecEnv):
    """An SB3 ``VecEnv`` over :class:`UWManipVectorEnv` (same-step autoreset, as SB3 expects).

    Each done sub-env's ``info`` carries ``terminal_observation`` and ``TimeLimit.truncated``; ``info_keys``
    selects which per-step ground-truth entries (e.g. ``("tau_dis",)``) are copied into the info dicts too.
    ``step_truth`` holds the last step's ground truth as arrays (``TRUTH_KEYS``, shape (num_envs, 3)); the rows
    of finished episodes hold their last step (not the first observation of the next), as a training reward
    needs (agents/rewards.py).
    """

    def __init__(self, venv: UWManipVectorEnv, info_keys: Iterable[str] = ()):
        if venv.autoreset_mode != gym.vector.AutoresetMode.SAME_STEP:
            raise ValueError("UWManipSB3VecEnv needs a vector env with autoreset_mode='same_step'")
        self.venv = venv
        self.info_keys = tuple(info_keys)
        self.render_mode = None
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions: np.ndarray | None = None
        self.step_truth: dict[str, np.ndarray] = {}

    def reset(self):
        seeds = self._seeds if any(s is not None for s in self._seeds) else None
        obs, infos = self.venv.reset(seed=seeds)
        self.reset_infos = [{k: infos[k][i] for k in self.info_keys} for i in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        obs, rewards, terminated, truncated, infos = self.venv.step(self._actions)
        dones = terminated | truncated
        truth = {k: infos[k] for k in TRUTH_KEYS}
        if dones.any():
            final = infos["final_info"]
            truth = {k: np.where(dones[:, None], final[k], v) for k, v in truth.items()}
        self.step_truth = truth
        out: list[dict[str, Any]] = [{k: infos[k][i] for k in self.info_keys} for i in range(self.num_envs)]
        for i in np.nonzero(dones)[0]:                      # a finished episode reports its last step
            out[i] = {k: infos["final_info"][k][i] for k in self.info_keys}
            out[i]["terminal_observation"] = infos["final_obs"][i]
            out[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, rewards.astype(np.float32), dones, out

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self.venv, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        method = getattr(self.venv, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self):
        raise NotImplementedError("the batched env does not render")


def make_sb3_vec_env(env_id: str, num_envs: int, seed: int | None = None, info_keys: Iterable[str] = (),
                     **env_kwargs) -> UWManipSB3VecEnv:
    """An SB3 VecEnv of ``num_envs`` arms of a registered uwmanip id (its max_episode_steps applies)."""
    spec = gym.spec(env_id)
    kwargs = {**spec.kwargs, **env_kwargs}
    vector_env = load_env_creator(spec.vector_entry_point)      # the id's native vector env (UWManipVectorEnv, ...)
    venv = vector_env(num_envs, max_episode_steps=kwargs.pop("max_episode_steps", spec.max_episode_steps),
                      autoreset_mode="same_step", **kwargs)
    env = UWManipSB3VecEnv(venv, info_keys)
    if seed is not None:
        env.seed(seed)
    return env
