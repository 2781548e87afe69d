"""MuJoCo's Gymnasium env of an ArmSpec (the speed benchmark's peer of uwmanip_gym.envs.ArmEnv; needs ``mujoco``).

    env = MujocoArmEnv(alpha5())              # the MJCF of uwmanip_gym.arms.mjcf.to_mjcf, MuJoCo's ellipsoid fluid
    gym.vector.SyncVectorEnv([lambda: MujocoArmEnv(alpha5())] * 64)

The same arm (frames, inertials, joint friction, torque limits), the same control period and integrator as the
arm env's defaults (dt = 0.01 s of two RK4 steps: ``timestep`` 0.005 s, ``frame_skip`` 2), the same action
(torques as fractions of each joint's effort) and the observation of ``ArmEnv`` without its reference and noise
(q, qd). The reward is the negative squared distance of q from a fixed goal; the episode is truncated after
``max_steps``. It has none of the arm env's disturbances: the benchmark measures the simulators, and MuJoCo's
side would only grow with them (docs/arms.md section 5 says how the two water models differ).
"""

from __future__ import annotations

import os
import tempfile

import numpy as np
from gymnasium import spaces
from gymnasium.envs.mujoco import MujocoEnv

from uwmanip_gym.arms import ArmSpec
from uwmanip_gym.arms.mjcf import to_mjcf

__all__ = ["MujocoArmEnv"]


class MujocoArmEnv(MujocoEnv):
    """An ArmSpec in MuJoCo, through Gymnasium's MujocoEnv (see the module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(self, spec: ArmSpec, *, dt: float = 0.01, substeps: int = 2, fluid: bool = True,
                 max_steps: int = 700, render_mode: str | None = None):
        fd, path = tempfile.mkstemp(suffix=".xml", prefix="uwmanip_mjcf_")
        with os.fdopen(fd, "w") as f:
            f.write(to_mjcf(spec, fluid=fluid, timestep=dt / substeps, integrator="RK4"))
        n = spec.n_joints
        try:
            super().__init__(path, substeps, spaces.Box(-np.inf, np.inf, (2 * n,), np.float64),
                             render_mode=render_mode)
        finally:
            os.remove(path)                     # this module's own file
        self.goal = np.array([0.5 * (j.lower + j.upper) for j in spec.joints])
        self.init_qpos = self.goal.copy()          # mid-range: the Alpha 5's joint ranges start at 0
        self.max_steps = max_steps
        self._steps = 0

    def _obs(self) -> np.ndarray:
        return np.concatenate([self.data.qpos, self.data.qvel])

    def step(self, action):
        self.do_simulation(np.clip(action, -1.0, 1.0), self.frame_skip)
        self._steps += 1
        q = self.data.qpos
        reward = -float(np.sum((q - self.goal) ** 2))
        return self._obs(), reward, False, self._steps >= self.max_steps, {}

    def reset_model(self) -> np.ndarray:
        self._steps = 0
        self.set_state(self.init_qpos, self.init_qvel)
        return self._obs()
