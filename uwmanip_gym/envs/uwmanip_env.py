"""The underwater manipulator environment (glue: spaces, reset/step, reward, info)."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from uwmanip_gym import _env_kernel as E
from uwmanip_gym import _kernels as K
from uwmanip_gym.disturbances import DisturbanceConfig, draw_episode, resolve_disturbance
from uwmanip_gym.model import ArmModel, coefficients
from uwmanip_gym.observation import ObsLayout
from uwmanip_gym.params import ArmParams
from uwmanip_gym.tasks import (PAPER_POSITIONING, PATH_READINGS, PathTask, SetpointTask, paper_path, random_path,
                               random_setpoint)

__all__ = ["UWManipEnv"]

TASK_NAMES = ("position", "track")
OBS_BOUND = 1e4           # bound of the observation box (the state is kept far inside it)


class UWManipEnv(gym.Env):
    """## Description

    The 3-DOF underwater manipulator of Venkatesan, Mohan and Kim (ICARCV 2014): a yaw joint on a 0.5 m column
    and two pitch links of 0.4 m and 0.3 m, uniform cylinders in sea water with added mass, buoyancy and
    Morison drag against a Gauss-Markov ocean current (docs/model.md). The plant of every episode is drawn
    around the nominal arm (``env.unwrapped.nominal_model``, all that a controller may use; the true plant is
    ``env.unwrapped.plant``); a payload is picked up during the episode; actuators and sensors are noisy.

    ## Action Space

    ``Box(-1, 1, (3,), float32)``: joint torques as fractions of ``params.torque_limits`` (20, 40, 10) N m.
    Out-of-range actions are clipped; NaN, inf or a wrong shape raise ValueError.

    ## Observation Space

    A flat float32 ``Box`` read through :class:`uwmanip_gym.ObsLayout` (``env.unwrapped.obs_layout``):

    | field     | size | meaning                                   | unit    |
    |-----------|------|-------------------------------------------|---------|
    | q         | 3    | measured joint angles (with sensor noise) | rad     |
    | qd        | 3    | measured joint rates (absent if encoder_only) | rad/s |
    | q_ref     | 3    | reference q_d(t)                          | rad     |
    | qd_ref    | 3    | reference rate                            | rad/s   |
    | qdd_ref   | 3    | reference acceleration                    | rad/s^2 |

    ## Rewards

    ``r = -(w_e |q_d - q|^2 + w_v |qd_d - qd|^2 + w_u |a|^2)`` on the true state and the clipped action, with
    ``reward_weights = (w_e, w_v, w_u) = (1, 0.01, 0.01)`` by default. The three terms are in ``info`` as
    ``reward_tracking``, ``reward_velocity`` and ``reward_effort`` (each <= 0; they sum to the reward).

    ## Starting State

    At rest: at q0 = (0.5, -0.8, 1.8) for positioning, on the path's start for tracking (random start and
    goal, or a random path, with ``randomize=True``).

    ## Episode End

    Terminated only on divergence (a non-finite state, |qd| > ``max_joint_speed`` or |q| > 1000 rad; the step
    is then not applied and ``info["diverged"]`` is True). Truncated by the registered ``max_episode_steps``
    (500 = 5 s for positioning, 700 = 7 s for tracking at the default dt; pass ``max_episode_steps`` to
    ``gym.make`` as well when you change ``dt``).

    ## Arguments

    ``gym.make("UWManip-Track-v0", **kwargs)`` with ``task`` ("position", "track", or a SetpointTask /
    PathTask), ``params`` (ArmParams, the nominal arm), ``disturbance`` ("none", "paper", "rough" or a
    DisturbanceConfig), ``dt`` (control period, 0.01 s), ``substeps`` (RK4 steps per period, 2), ``path``
    ("shoulder" or "literal", see docs/tasks.md), ``randomize`` (random tasks for training), ``encoder_only``,
    ``reward_weights``, ``max_joint_speed`` (50 rad/s), ``render_mode`` ("rgb_array" or "human").

    ## Info

    Ground truth at the returned time t: ``q``, ``qd`` (true state), ``q_ref``, ``qd_ref``, ``qdd_ref``, ``ee_pos``
    and ``ee_ref`` (tip and desired tip, m), ``current`` (water velocity, m/s) and ``payload_mass`` (kg) for the
    step that starts at t, ``tau`` (the commanded torque of the step that ended at t, N m), ``tau_dis`` (the true
    lumped disturbance torque relative to the nominal model, N m, sign of eq. 10, at the left limit of t: with
    the plant, current, torque and noise of the step that ended at t), ``t`` (s), ``diverged``, and the reward
    terms (docs/disturbances.md).

    ## Version History

    * v0: initial release.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 25}

    def __init__(self, task: str | SetpointTask | PathTask = "track", *, params: ArmParams | None = None,
                 disturbance: str | DisturbanceConfig = "paper", dt: float = 0.01, substeps: int = 2,
                 path: str = "shoulder", randomize: bool = False, encoder_only: bool = False,
                 reward_weights: tuple[float, float, float] = (1.0, 0.01, 0.01), max_joint_speed: float = 50.0,
                 render_mode: str | None = None):
        params = ArmParams() if params is None else params
        if not isinstance(params, ArmParams):
            raise ValueError(f"params must be an ArmParams, got {type(params).__name__}")
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a finite number > 0 [s], got {dt!r}")
        if not (isinstance(substeps, (int, np.integer)) and substeps >= 1):
            raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
        weights = np.asarray(reward_weights, dtype=float)
        if weights.shape != (3,) or not np.all(np.isfinite(weights)) or np.any(weights < 0):
            raise ValueError(f"reward_weights must be 3 finite numbers >= 0, got {reward_weights!r}")
        if not (math.isfinite(max_joint_speed) and max_joint_speed > 0):
            raise ValueError(f"max_joint_speed must be > 0 [rad/s], got {max_joint_speed!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, "
                             f"got {render_mode!r}")
        self.params = params
        self.nominal_model = ArmModel(params)
        self.disturbance = resolve_disturbance(disturbance)
        self.dt = float(dt)
        self.substeps = int(substeps)
        self.randomize = bool(randomize)
        self.render_mode = render_mode
        self.task = self._resolve_task(task, path)
        self.task_kind = "position" if isinstance(self.task, SetpointTask) else "track"
        self.obs_layout = ObsLayout(encoder_only=bool(encoder_only))
        self._obs_size = self.obs_layout.size
        self.torque_limits = np.array(params.torque_limits)

        self.action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        self.observation_space = spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(self.obs_layout.size,), dtype=np.float32)

        cfg = np.zeros(E.N_CFG)
        cfg[E.G_DT] = self.dt
        cfg[E.G_NSUB] = self.substeps
        cfg[E.G_TLIM:E.G_TLIM + 3] = self.torque_limits
        cfg[E.G_W:E.G_W + 3] = weights
        cfg[E.G_FULL_OBS] = 0.0 if encoder_only else 1.0
        cfg[E.G_QD_MAX] = float(max_joint_speed)
        self._block_template = self._make_block_template(cfg)
        self._fixed_task = (self.task.vector(self.nominal_model), self.task.initial_q(self.nominal_model))
        self._block: np.ndarray | None = None
        self._keys = np.zeros(E.N_KEYS, dtype=np.uint64)
        self._draw = None
        self._episode_task = self.task
        self._renderer = None
        self._trace: list[np.ndarray] = []

    # ---- construction helpers ---------------------------------------------------------------------------------
    def _resolve_task(self, task, path: str):
        if path not in PATH_READINGS:
            raise ValueError(f"path must be one of {PATH_READINGS}, got {path!r}")
        if isinstance(task, (SetpointTask, PathTask)):
            task.vector(self.nominal_model)              # validates it against the arm (reachability)
            return task
        if task == "position":
            return PAPER_POSITIONING
        if task == "track":
            return paper_path(path, d1=self.params.lengths[0])
        raise ValueError(f"task must be one of {TASK_NAMES} or a SetpointTask/PathTask, got {task!r}")

    def _new_episode(self, seq: np.random.SeedSequence):
        """Draw one episode from its seed sequence and pack it into a kernel block (the vector env calls this
        too, so both run identical episodes). Returns (block, stream keys, episode state, task)."""
        draw = draw_episode(self.params, self.disturbance, self.dt, seq)
        if self.randomize:
            task = (random_setpoint(draw.task_rng(), self.task.duration) if isinstance(self.task, SetpointTask)
                    else random_path(draw.task_rng(), self.nominal_model, self.task.duration))
            task_vector, q0 = task.vector(self.nominal_model), task.initial_q(self.nominal_model)
        else:
            task, (task_vector, q0) = self.task, self._fixed_task
        block = self._block_template.copy()
        block[E.B_PLANT0:E.B_PLANT0 + K.N_COEF] = coefficients(self.params, **draw.plant_changes)
        if draw.payload_after_event != draw.plant_changes["payload_mass"]:
            block[E.B_PLANT1:E.B_PLANT1 + K.N_COEF] = coefficients(
                self.params, **{**draw.plant_changes, "payload_mass": draw.payload_after_event})
        else:
            block[E.B_PLANT1:E.B_PLANT1 + K.N_COEF] = block[E.B_PLANT0:E.B_PLANT0 + K.N_COEF]
        block[E.B_TASK:E.B_TASK + K.N_TASK] = task_vector
        exo = block[E.B_EXO:E.B_EXO + E.N_EXO]
        exo[E.E_EVENT] = draw.event_step
        exo[E.E_MU:E.E_MU + 3] = draw.mean_current
        exo[E.E_PAYLOAD0] = draw.plant_changes["payload_mass"]
        exo[E.E_PAYLOAD1] = draw.payload_after_event
        block[E.B_STATE + E.S_X:E.B_STATE + E.S_X + 3] = q0
        return block, draw.keys.copy(), _EpisodeState(self.params, draw), task

    def _make_block_template(self, cfg: np.ndarray) -> np.ndarray:
        """The parts of a block that are the same in every episode: nominal model, noise laws, settings."""
        config = self.disturbance
        block = np.zeros(E.N_BLOCK)
        block[E.B_NOMINAL:E.B_NOMINAL + K.N_COEF] = self.nominal_model.coefficients
        exo = block[E.B_EXO:E.B_EXO + E.N_EXO]
        phi = math.exp(-self.dt / config.current_time_constant)
        stat = np.array([config.current_std, config.current_std, config.current_vertical_std])
        exo[E.E_PHI] = phi
        exo[E.E_SIG_STAT:E.E_SIG_STAT + 3] = stat
        exo[E.E_SIG_INNOV:E.E_SIG_INNOV + 3] = stat * math.sqrt(1.0 - phi * phi)
        exo[E.E_TAU_NOISE] = config.torque_noise_std
        exo[E.E_Q_NOISE] = config.q_noise_std
        exo[E.E_QD_NOISE] = config.qd_noise_std
        block[E.B_CFG:E.B_CFG + E.N_CFG] = cfg
        return block

    # ---- gymnasium API ----------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None:
            seq = np.random.SeedSequence(seed)
        else:
            seq = np.random.SeedSequence(int(self.np_random.integers(0, 2 ** 63)))
        self._block, self._keys, self._draw, self._episode_task = self._new_episode(seq)
        rec = np.empty(E.N_REC)
        obs = np.empty(self.obs_layout.size, dtype=np.float32)
        E.reset_one(self._block, self._keys, rec, obs)
        self._trace = [rec[E.R_EE:E.R_EE + 3].copy()]
        info = record_to_info(rec, False)
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action):
        a = action if type(action) is np.ndarray else np.asarray(action)
        if a.shape != (3,) or a.dtype not in FLOAT_DTYPES:
            a = _checked_action(a)
        if self._block is None:
            raise RuntimeError("call reset() before step()")
        rec = np.empty(E.N_REC)
        obs = np.empty(self._obs_size, dtype=np.float32)
        status = E.step_one(self._block, self._keys, a, rec, obs)
        if status == E.STATUS_BAD_ACTION:
            raise ValueError(f"action contains NaN or inf: {a}")
        diverged = status == E.STATUS_DIVERGED
        if self.render_mode is not None:
            self._trace.append(rec[E.R_EE:E.R_EE + 3].copy())
            if self.render_mode == "human":
                self.render()
        return obs, float(rec[E.R_REWARD]), diverged, False, record_to_info(rec, diverged)

    # ---- models -----------------------------------------------------------------------------------------------
    @property
    def plant(self) -> ArmModel:
        """The true plant in effect now (it changes when the payload does). Never for controllers."""
        if self._draw is None:
            raise RuntimeError("call reset() first: the plant is drawn per episode")
        return self._draw.plant(int(self._block[E.B_STATE + E.S_K]))

    @property
    def episode_task(self) -> SetpointTask | PathTask:
        """The task of the current episode (differs from ``task`` when ``randomize``)."""
        return self._episode_task

    # ---- rendering --------------------------------------------------------------------------------------------
    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if self._block is None:
            raise RuntimeError("call reset() before render()")
        from uwmanip_gym.rendering import ArmRenderer     # matplotlib is imported only when rendering

        if self._renderer is None:
            self._renderer = ArmRenderer(self.nominal_model, human=self.render_mode == "human",
                                         fps=self.metadata["render_fps"])
        q = self._block[E.B_STATE + E.S_X:E.B_STATE + E.S_X + 3]
        t = self._block[E.B_STATE + E.S_K] * self.dt
        return self._renderer.draw(q, np.array(self._trace), self._episode_task, t)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class _EpisodeState:
    """What an episode drew, kept for ``env.plant`` (whose models are built only when asked for)."""

    def __init__(self, params: ArmParams, draw):
        self.params = params
        self.draw = draw
        self._models: dict[bool, ArmModel] = {}

    def plant(self, step: int) -> ArmModel:
        after = step >= self.draw.event_step
        if after not in self._models:
            self._models[after] = ArmModel(self.draw.plant(self.params, after_event=after))
        return self._models[after]


def _checked_action(a: np.ndarray) -> np.ndarray:
    """The slow path of step(): a clear error for a wrong shape or type, else a float64 copy."""
    if a.shape != (3,):
        raise ValueError(f"action must have shape (3,) (one normalised torque per joint), got {a.shape}")
    if a.dtype.kind not in "biuf":
        raise ValueError(f"action must be numeric, got dtype {a.dtype}")
    return a.astype(np.float64)


FLOAT_DTYPES = (np.dtype(np.float32), np.dtype(np.float64))
INFO_VECTORS = ("q", "qd", "q_ref", "qd_ref", "qdd_ref", "ee_pos", "ee_ref", "current", "tau_dis", "tau")


def record_to_info(rec: np.ndarray, diverged: bool) -> dict[str, Any]:
    """The info dict of a step record (views into rec, which is fresh every step; one literal for speed, in
    the order of INFO_VECTORS and the record layout of _env_kernel)."""
    cost_track, cost_vel, cost_effort, _, t, payload = rec[E.R_COST_TRACK:].tolist()
    return {"q": rec[0:3], "qd": rec[3:6], "q_ref": rec[6:9], "qd_ref": rec[9:12], "qdd_ref": rec[12:15],
            "ee_pos": rec[15:18], "ee_ref": rec[18:21], "current": rec[21:24], "tau_dis": rec[24:27],
            "tau": rec[27:30], "t": t, "payload_mass": payload, "reward_tracking": -cost_track,
            "reward_velocity": -cost_vel, "reward_effort": -cost_effort, "diverged": diverged}
