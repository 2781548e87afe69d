"""A native batched vector env: all sub-envs advance in one compiled, multi-threaded call.

It runs the same kernel (``_env_kernel.step_one``) as :class:`UWManipEnv`, on a 2-D array of per-env EPISODE buffers,
so each sub-env's episode equals the single env's for the same seed, bit for bit.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.error import ResetNeeded
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from uwmanip_gym import _env_kernel as E
from uwmanip_gym.envs.uwmanip_env import MAX_EPISODE_STEPS, UWManipEnv, info_columns
from uwmanip_gym.layouts import new_buffer
from uwmanip_gym.validation import check_int, check_no_options, check_seed

__all__ = ["ArmVectorEnv", "UWManipVectorEnv"]

PARALLEL_MIN_ENVS = 32      # below this many sub-envs one thread is faster (measured: benchmarks/bench_speed.py)
MAX_NUM_ENVS = 2 ** 20      # about 2.8 GB of per-env episodes, step records and observations
SEED_SEQUENCES = (list, tuple, range, np.ndarray)
AUTORESET_MODES = {"next_step": AutoresetMode.NEXT_STEP, "same_step": AutoresetMode.SAME_STEP}


class UWManipVectorEnv(VectorEnv):
    """``num_envs`` arms stepped together, for ``gym.make_vec(id, num_envs, vectorization_mode="vector_entry_point")``.

    Args:
        num_envs: number of sub-environments (1 to 2^20).
        max_episode_steps: truncation length, at most the task's ``round(duration / dt)`` steps (None: that, as
            in the single env; an episode never outlasts its task).
        autoreset_mode: ``"next_step"`` (Gymnasium's default: the step after a sub-env ends resets it, returns its
            first observation with reward 0 and ignores its action) or ``"same_step"`` (the ending step already
            returns the first observation of the next episode; the last one is in ``infos["final_obs"]`` and
            ``infos["final_info"]``, as SB3 expects).
        **env_kwargs: the keyword arguments of :class:`UWManipEnv` (rendering is not supported here).

    Seeding: ``reset(seed=s)`` seeds sub-env i with ``s + i``; ``reset(seed=[s0, s1, ...])`` seeds each one
    (each None or an integer >= 0, checked as the single env checks its seed). ``reset`` takes no options.
    The infos are dicts of arrays with Gymnasium's ``"_key"`` masks; their keys are the single env's.
    """

    def __init__(self, num_envs: int, max_episode_steps: int | None = None,
                 autoreset_mode: str | AutoresetMode = "next_step", **env_kwargs):
        num_envs = check_int("num_envs", num_envs, 1, MAX_NUM_ENVS)
        if env_kwargs.get("render_mode") is not None:
            raise ValueError("the vector env does not render; make a single env with render_mode instead")
        if isinstance(autoreset_mode, str):
            if autoreset_mode not in AUTORESET_MODES:
                raise ValueError(f"autoreset_mode must be one of {list(AUTORESET_MODES)}, got {autoreset_mode!r}")
            autoreset_mode = AUTORESET_MODES[autoreset_mode]
        if not isinstance(autoreset_mode, AutoresetMode):
            raise TypeError(f"autoreset_mode must be one of {list(AUTORESET_MODES)} or an AutoresetMode, got "
                            f"{autoreset_mode!r} ({type(autoreset_mode).__name__})")
        if autoreset_mode not in AUTORESET_MODES.values():
            raise ValueError(f"autoreset_mode {autoreset_mode} is not supported")
        self._proto = self._env_class(**env_kwargs)    # validates the kwargs; its episode_spec is shared
        proto = self._proto
        task_steps = self._proto.max_episode_steps
        if max_episode_steps is not None:
            max_episode_steps = check_int("max_episode_steps", max_episode_steps, 1, MAX_EPISODE_STEPS)
            if max_episode_steps > task_steps:
                raise ValueError(f"max_episode_steps={max_episode_steps} is longer than the task, which lasts "
                                 f"{task_steps} steps ({self._proto.task.duration:g} s at dt = {self._proto.dt:g} s); "
                                 f"an episode ends with its task: pass a task with a longer duration")
        self.num_envs = num_envs
        self.max_episode_steps = task_steps if max_episode_steps is None else max_episode_steps
        self.autoreset_mode = autoreset_mode
        self.metadata = {"autoreset_mode": autoreset_mode, "render_modes": []}
        self.render_mode = None
        self.single_observation_space = self._proto.observation_space
        self.single_action_space = self._proto.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.nominal_model = self._proto.nominal_model
        self.obs_layout = self._proto.obs_layout
        self.torque_limits = self._proto.torque_limits
        self.dt = self._proto.dt
        self.task_kind = self._proto.task_kind

        self.episode_spec = self._proto.episode_spec
        n = self.num_envs
        self._kernel = proto._kernel
        self._record_words = proto._record_words
        self._reward_index = proto._reward_index
        vectors, scalars = info_columns(proto._record_dtype, proto.n_joints)
        self._info_columns = tuple(vectors) + tuple(scalars)
        self._episodes = new_buffer(proto._episode_dtype, n)     # one episode buffer per row
        self._steps_taken = self._episodes.view(proto._episode_dtype)[:, 0]["state"]["k"]   # a view: each step index
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._tasks: list[Any] = [None] * n
        self._needs_reset = np.zeros(n, dtype=bool)
        self._all = np.ones(n, dtype=bool)
        self._started = False

    _env_class = UWManipEnv          # the single env whose kernel, episodes and checks this batches
    _spec = None
    spec = UWManipEnv.spec           # make_vec sets the registered spec: the episode length is filled in the same way

    # ---- episodes ---------------------------------------------------------------------------------------------
    def _start_episode(self, i: int, seed: int | None, rec: np.ndarray, obs: np.ndarray) -> None:
        """Exactly what UWManipEnv.reset does, for sub-env i."""
        if seed is not None:
            self._rngs[i], _ = seeding.np_random(seed)
            seq = np.random.SeedSequence(seed)
        else:
            if self._rngs[i] is None:
                self._rngs[i], _ = seeding.np_random()
            seq = np.random.SeedSequence(int(self._rngs[i].integers(0, 2 ** 63)))
        self._tasks[i] = self._proto._new_episode(seq, self._episodes[i]).task
        if self._kernel.reset_one(self._episodes[i], rec, obs) == E.STATUS_BAD_REFERENCE:
            raise RuntimeError(f"sub-env {i}: the task's reference could not be solved at t = 0: {self._tasks[i]}")

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        check_no_options(options)
        if isinstance(seed, SEED_SEQUENCES):
            if isinstance(seed, np.ndarray) and seed.ndim != 1:
                raise ValueError(f"reset(seed=array) needs a 1-D array of {self.num_envs} seeds, got shape "
                                 f"{seed.shape}")
            if len(seed) != self.num_envs:
                raise ValueError(f"reset(seed=[...]) needs {self.num_envs} seeds, got {len(seed)}")
            seeds = [check_seed(s, f"seed[{i}]") for i, s in enumerate(seed)]
        else:
            first = check_seed(seed)                    # the single env's check and message
            seeds = [None] * self.num_envs if first is None else [first + i for i in range(self.num_envs)]
        recs = np.empty((self.num_envs, self._record_words))
        obs = np.empty((self.num_envs, self._proto.obs_layout.size), dtype=np.float32)
        for i, s in enumerate(seeds):
            self._start_episode(i, s, recs[i], obs[i])
        self._needs_reset[:] = False
        self._started = True
        return obs, self._infos(recs, np.zeros(self.num_envs, dtype=bool))

    def step(self, actions):
        if not self._started:
            raise ResetNeeded("call reset() before step()")
        a = np.asarray(actions)
        if a.shape != (self.num_envs, self._proto.n_joints):
            raise ValueError(f"actions must have shape ({self.num_envs}, {self._proto.n_joints}), got {a.shape}")
        if a.dtype != np.float32 and a.dtype != np.float64:
            if a.dtype.kind not in "biuf":
                raise ValueError(f"actions must be numeric, got dtype {a.dtype}")
            a = a.astype(np.float64)
        if not np.all(np.isfinite(a)):
            rows = np.nonzero(~np.all(np.isfinite(a), axis=1))[0]
            raise ValueError(f"actions contain NaN or inf (sub-envs {rows.tolist()})")
        n = self.num_envs
        recs = np.empty((n, self._record_words))
        obs = np.empty((n, self._proto.obs_layout.size), dtype=np.float32)
        status = np.zeros(n, dtype=np.int64)
        restarting = self._needs_reset.copy()
        active = ~restarting
        kernel = self._kernel.step_batch if n >= PARALLEL_MIN_ENVS else self._kernel.step_batch_serial
        kernel(self._episodes, a, active, recs, obs, status)
        if (status == E.STATUS_BAD_REFERENCE).any():
            rows = np.nonzero(status == E.STATUS_BAD_REFERENCE)[0].tolist()
            raise RuntimeError(f"sub-envs {rows}: the task's reference could not be solved")
        for i in np.nonzero(restarting)[0]:             # NEXT_STEP autoreset: this step starts a new episode
            self._start_episode(i, None, recs[i], obs[i])
        terminated = (status == E.STATUS_DIVERGED) & active
        # as the single env (and an outer TimeLimit): may coincide with termination
        truncated = (self._steps_taken >= self.max_episode_steps) & active
        rewards = np.where(active, recs[:, self._reward_index], 0.0)
        done = terminated | truncated
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            self._needs_reset = done
            return obs, rewards, terminated, truncated, self._infos(recs, terminated)
        if not done.any():
            return obs, rewards, terminated, truncated, self._infos(recs, terminated)
        # SAME_STEP: the done rows start their next episode now; their last step goes to final_obs/final_info
        final_obs = np.full(n, None, dtype=object)
        for i in np.nonzero(done)[0]:
            final_obs[i] = obs[i].copy()
        final_info = self._infos(recs.copy(), terminated, mask=done)
        for i in np.nonzero(done)[0]:
            self._start_episode(i, None, recs[i], obs[i])
        infos = self._infos(recs, terminated & ~done)
        infos["final_obs"], infos["_final_obs"] = final_obs, done.copy()
        infos["final_info"], infos["_final_info"] = final_info, done.copy()
        return obs, rewards, terminated, truncated, infos

    def _infos(self, recs: np.ndarray, diverged: np.ndarray, mask: np.ndarray | None = None) -> dict:
        """Gymnasium's dict-of-arrays infos of a batch of step records, with "_key" masks (default: all)."""
        infos: dict[str, np.ndarray] = {name: recs[:, col] for name, col in self._info_columns}
        infos["diverged"] = diverged
        mask = self._all if mask is None else mask
        for name in list(infos):
            infos["_" + name] = mask
        return infos

    @property
    def episode_tasks(self) -> list:
        """The task of each sub-env's current episode."""
        return list(self._tasks)

    def close_extras(self, **kwargs) -> None:
        self._proto.close()


class ArmVectorEnv(UWManipVectorEnv):
    """:class:`UWManipVectorEnv` of :class:`~uwmanip_gym.envs.ArmEnv`: ``num_envs`` arms of an ArmSpec stepped
    together in one compiled call (``gym.make_vec("UWManip-Alpha5-Track-v0", num_envs,
    vectorization_mode="vector_entry_point")``); ``**env_kwargs`` are ArmEnv's."""

    @property
    def _env_class(self):
        from uwmanip_gym.envs.arm_env import ArmEnv

        return ArmEnv
