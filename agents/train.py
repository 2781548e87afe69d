"""Training of SB3 agents on the native batched env, with periodic evaluation on fixed seeds.

    uwmanip train --algo sac --env UWManip-Track-v0 --timesteps 200000 --seed 0 [--residual TSMC+DOB]

A run is named ``<env>__<algo>__<seed>__<unix time>`` under ``runs/``. It keeps ``best/`` (the best mean return
on the validation seeds) and ``final/``, each a self-contained :class:`~agents.policy.AgentPolicy` folder, and
``run.json`` (the command, the resolved hyperparameters, the evaluation history and the wall time).
"""

from __future__ import annotations

import json
import math
import shlex
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

from agents.config import HYPERPARAMS_DIR, load_config, to_yaml
from agents.features import ErrorFeatures
from agents.policy import ALGORITHMS, AgentPolicy
from agents.residual import ResidualVecEnv
from agents.vec_env import make_sb3_vec_env
from baselines import CONTROLLERS
from uwmanip_gym.evaluation import evaluate

__all__ = ["TRAIN_SEED_BASE", "VALIDATION_SEEDS", "algo_name", "train"]

# Training episodes are seeded from TRAIN_SEED_BASE + 1000 * seed (and then from the envs' own generators), so
# they never coincide with the evaluation seeds of `uwmanip compare` (0, 1, ...) or the validation seeds.
TRAIN_SEED_BASE = 1_000_000
VALIDATION_SEEDS = tuple(range(900, 905))


def algo_name(algo: str, residual: str | None) -> str:
    """The name of a trained agent: "sac", or "sac-residual-tsmc+dob" for a residual one."""
    return algo if residual is None else f"{algo}-residual-{residual.lower()}"


class _Progress(BaseCallback):
    """A tqdm progress bar over the training steps."""

    def __init__(self, total: int, enabled: bool):
        super().__init__()
        self.total = total
        self.enabled = enabled
        self.bar = None

    def _on_training_start(self) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=self.total, unit="step", desc="training", disable=not self.enabled)

    def _on_step(self) -> bool:
        self.bar.update(self.training_env.num_envs)
        return True

    def _on_training_end(self) -> None:
        self.bar.close()


class _EvalOnSeeds(BaseCallback):
    """Every ``every`` steps: evaluate the current policy on fixed seeds; keep the best by mean return."""

    def __init__(self, env_id: str, env_kwargs: dict, seeds, every: int, folder: Path, algo: str,
                 residual: tuple[str, float] | None, design, features: bool):
        super().__init__()
        self.env_id, self.env_kwargs, self.seeds, self.every = env_id, env_kwargs, list(seeds), every
        self.folder, self.algo, self.residual, self.design = folder, algo, residual, design
        self.features = features
        self.history: list[dict[str, float]] = []
        self.best = -math.inf
        self._next = every

    def policy(self) -> AgentPolicy:
        norm = self.model.get_vec_normalize_env()
        rms = (norm.obs_rms.mean.copy(), norm.obs_rms.var.copy()) if norm is not None else None
        clip = norm.clip_obs if norm is not None else 10.0
        eps = norm.epsilon if norm is not None else 1e-8
        return AgentPolicy(self.model, rms, clip, eps, self.residual, self.design, self.features)

    def evaluate_now(self) -> dict[str, float]:
        ev = evaluate({"agent": self.policy()}, self.env_id, self.seeds, env_kwargs=self.env_kwargs,
                      keep_traces=False, progress=False)
        row = ev.summary(["return", "joint_rmse", "task_rmse"])[0]
        result = {"timesteps": int(self.num_timesteps), "return": row["return"], "joint_rmse": row["joint_rmse"],
                  "task_rmse": row["task_rmse"]}
        self.history.append(result)
        for k in ("return", "joint_rmse", "task_rmse"):
            self.logger.record(f"eval/{k}", result[k])
        if result["return"] > self.best:
            self.best = result["return"]
            self.policy().save(self.folder / "best", self.algo, {"timesteps": result["timesteps"]})
        return result

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self._next += self.every
            self.evaluate_now()
        return True


def train(algo: str, env_id: str, timesteps: int | None = None, seed: int = 0, residual: str | None = None,
          hyperparams: str | Path | None = None, runs_dir: str | Path = "runs", tensorboard: bool = False,
          eval_every: int | None = None, eval_seeds=VALIDATION_SEEDS, progress: bool = True,
          env_kwargs: dict[str, Any] | None = None, command: str | None = None) -> Path:
    """Train one agent; returns the run folder (see the module docstring).

    Args:
        algo: "sac", "td3" or "ppo".
        env_id: a registered uwmanip id.
        timesteps: overrides the config's n_timesteps.
        seed: seeds the algorithm, the networks and the training episodes.
        residual: a controller name (e.g. "TSMC+DOB") to train a residual agent on top of; the hyperparameters
            then come from ``<algo>_residual.yml`` unless ``hyperparams`` is given.
        hyperparams: a YAML file in rl-zoo3's layout (default ``agents/hyperparams/<algo>[_residual].yml``).
        runs_dir: where the run folder goes.
        tensorboard: write TensorBoard logs into the run folder.
        eval_every: evaluate every this many steps (default: 10 times per run).
        eval_seeds: the validation seeds.
        env_kwargs: extra keyword arguments of the env (training and evaluation alike).
    """
    if algo not in ALGORITHMS:
        raise ValueError(f"algo must be one of {sorted(ALGORITHMS)}, got {algo!r}")
    if residual is not None and residual not in CONTROLLERS:
        raise ValueError(f"residual must be one of {list(CONTROLLERS)}, got {residual!r}")
    default_file = HYPERPARAMS_DIR / f"{algo}{'_residual' if residual else ''}.yml"
    cfg = load_config(algo, env_id, hyperparams or default_file)
    total = int(timesteps if timesteps is not None else cfg.n_timesteps)
    if total < 1:
        raise ValueError(f"timesteps must be >= 1, got {total}")
    spec = cfg.residual()
    if residual is not None:
        res = (residual, float((spec or {}).get("scale", 0.2)))
    elif spec is not None:
        res = (spec.get("controller", "TSMC+DOB"), float(spec.get("scale", 0.2)))
    else:
        res = None
    name = algo_name(algo, res[0] if res else None)
    run = Path(runs_dir) / f"{env_id}__{name}__{seed}__{int(time.time())}"
    run.mkdir(parents=True, exist_ok=False)
    env_kwargs = dict(env_kwargs or {})

    sb3_env = make_sb3_vec_env(env_id, cfg.n_envs, seed=TRAIN_SEED_BASE + 1000 * seed, **env_kwargs)
    design = sb3_env.venv
    venv = sb3_env if res is None else ResidualVecEnv(sb3_env, design, res[0], res[1])
    if cfg.error_features():
        venv = ErrorFeatures(venv, design.obs_layout)
    venv = VecMonitor(venv)
    norm_kwargs = cfg.normalize_kwargs()
    if norm_kwargs is not None:
        venv = VecNormalize(venv, gamma=getattr(cfg, "gamma", 0.99), **norm_kwargs)
    kwargs = cfg.algo_kwargs()
    if algo == "td3" and cfg.noise_type == "normal":
        kwargs["action_noise"] = NormalActionNoise(np.zeros(3), cfg.noise_std * np.ones(3))
    model = ALGORITHMS[algo](cfg.policy, venv, seed=seed, device="cpu", verbose=0,
                             policy_kwargs=cfg.parsed_policy_kwargs(),
                             tensorboard_log=str(run / "tb") if tensorboard else None, **kwargs)
    every = eval_every or max(cfg.n_envs, total // 10)
    evaluator = _EvalOnSeeds(env_id, env_kwargs, eval_seeds, every, run, algo, res, design, cfg.error_features())
    (run / "config.yml").write_text(to_yaml(cfg, env_id))
    t0 = time.perf_counter()
    model.learn(total, callback=[_Progress(total, progress), evaluator], tb_log_name="tb" if tensorboard else "run")
    wall = time.perf_counter() - t0
    final = evaluator.evaluate_now() if not evaluator.history or evaluator.history[-1]["timesteps"] != \
        model.num_timesteps else evaluator.history[-1]
    evaluator.policy().save(run / "final", algo, {"timesteps": int(model.num_timesteps)})
    if model.get_vec_normalize_env() is not None:            # the full statistics, to resume training
        model.get_vec_normalize_env().save(str(run / "vecnormalize.pkl"))
    meta = {"env_id": env_id, "algo": algo, "name": name, "seed": seed, "timesteps": int(model.num_timesteps),
            "residual": list(res) if res else None, "wall_time_s": wall,
            "command": command or " ".join(shlex.quote(a) for a in sys.argv),
            "hyperparams": asdict(cfg), "env_kwargs": env_kwargs, "validation_seeds": list(eval_seeds),
            "eval_history": evaluator.history, "best_return": evaluator.best, "final": final}
    (run / "run.json").write_text(json.dumps(meta, indent=1, default=float))
    venv.close()
    return run


def copy_policy(src: Path, dst: Path, meta: dict) -> None:
    """Copy a policy folder and add the run's metadata (used to ship agents)."""
    import shutil

    if dst.exists():
        shutil.rmtree(dst)
    shutil.copytree(src, dst)
    policy_meta = json.loads((dst / "policy.json").read_text())
    policy_meta.update(meta)
    (dst / "policy.json").write_text(json.dumps(policy_meta, indent=1, default=float))
