"""One trial of a sweep, without Ray: limit the threads, train (an agent), evaluate, write the trial's folder.

:func:`execute_trial` is what the Ray trainable runs (agents/sweep/runner.py); it is independent of Ray so that
a trial's numbers depend only on its :class:`~agents.sweep.spec.TrialSpec`: its coordinates and seeds, and the
thread count, which is the spec's ``cpus_per_trial`` on every node.

The folder it fills (what Tune stores as the trial's checkpoint):

* ``trial.json``: the trial's config, status, node, host, start and end times, the learning curve;
* ``episodes.json``: one entry per disturbance and evaluation seed, with every metric;
* ``model/`` (agents): the run folder of :func:`agents.train.train` without its resumable ``checkpoint/``
  (``best/``, ``final/``, ``run.json``, ``config.yml``), and ``hyperparams.yml``, the merged hyperparameters.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

from agents.sweep.spec import TrialSpec

__all__ = ["MODEL_FILES", "execute_trial", "limit_threads"]

TRIAL_FILE = "trial.json"
EPISODES_FILE = "episodes.json"
MODEL_DIR = "model"
# what a trained agent's folder keeps of its run (the resumable checkpoint/ with optimiser state and replay
# buffer stays out: it is large and a finished trial is never resumed)
MODEL_FILES = ("best", "final", "run.json", "config.yml")
THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


def limit_threads(n: int, torch: bool) -> dict[str, int]:
    """Use n threads in numba's parallel loops, in torch and in the BLAS libraries (set before they load);
    returns the thread counts now in force."""
    for var in THREAD_VARS:
        os.environ[var] = str(n)
    if "numba" not in sys.modules:                  # the pool's size is fixed when numba starts
        os.environ["NUMBA_NUM_THREADS"] = str(n)
    import numba

    numba.set_num_threads(max(1, min(n, numba.config.NUMBA_NUM_THREADS)))
    counts = {"numba": numba.get_num_threads()}
    if torch:
        import torch as _torch

        _torch.set_num_threads(n)
        counts["torch"] = _torch.get_num_threads()
    return counts


def _write_json(path: Path, data: Any) -> None:
    from uwmanip_gym.atomic import atomic_write_json

    atomic_write_json(path, data)


def _policy_factory(trial: TrialSpec, model: Path | None):
    if trial.kind == "controller":
        from baselines import CONTROLLERS

        return CONTROLLERS[trial.source].from_env
    if trial.kind == "pretrained":
        from agents.pretrained import load_pretrained

        env_id, algo = trial.env_id, trial.source
        return lambda env: load_pretrained(env_id, algo, env=env)
    from agents.policy import AgentPolicy

    return lambda env: AgentPolicy.load(model, env=env)


def robot_disturbance(trial: TrialSpec, config):
    """A sweep's disturbance (a DisturbanceConfig in the paper arm's magnitudes: a named profile, or a grid point
    of one) for the trial's env: for another robot's env id scaled to its arm, as the env scales a profile it is
    given by name (uwmanip_gym.arm_episode.arm_disturbance); the paper arm's env takes it as it is."""
    from uwmanip_gym import registry

    entry = registry.task(trial.env_id)
    if entry.robot == "paper-arm":
        return config
    from uwmanip_gym.arm_episode import arm_disturbance

    arm = trial.env_kwargs.get("arm") or registry.robot(entry.robot).params()
    return arm_disturbance(config, arm)


def _train(trial: TrialSpec, work: Path, folder: Path, on_evaluation) -> tuple[Path, list[dict]]:
    """Train the trial's agent in work/; copy its run (without checkpoint/) to folder/model."""
    from agents.train import train

    agent = trial.agent
    hyper = folder / MODEL_DIR / "hyperparams.yml"
    hyper.parent.mkdir(parents=True)
    hyper.write_text(agent["hyperparams_yaml"])
    env_kwargs = {**trial.env_kwargs, **agent.get("train_env_kwargs", {}), "disturbance": agent["train_profile"]}
    run = train(agent["algo"], trial.env_id, timesteps=agent["timesteps"], seed=trial.train_seed,
                residual=agent["residual"], hyperparams=hyper, runs_dir=work / "runs", progress=False,
                env_kwargs=env_kwargs, eval_every=agent["eval_every"], eval_seeds=agent["validation_seeds"],
                command=f"uwmanip sweep (trial {trial.key})", on_evaluation=on_evaluation)
    for name in MODEL_FILES:
        src = run / name
        if src.is_dir():
            shutil.copytree(src, folder / MODEL_DIR / name)
        elif src.is_file():
            shutil.copy2(src, folder / MODEL_DIR / name)
    meta = json.loads((run / "run.json").read_text())
    return folder / MODEL_DIR / agent["model"], list(meta.get("eval_history", []))


def execute_trial(trial: TrialSpec, folder: str | Path, node_id: str = "local", node_ip: str = "",
                  on_evaluation: Callable[[dict], None] | None = None) -> dict[str, Any]:
    """Run one trial and fill ``folder`` (see the module docstring); returns its summary (mean metrics).

    Args:
        trial: the trial.
        folder: an empty or new folder for the results.
        node_id, node_ip: the Ray node it runs on and its address (recorded).
        on_evaluation: called with each validation row while an agent trains ({timesteps, return, joint_rmse,
            task_rmse}).
    """
    from uwmanip_gym.evaluation import METRICS, evaluate

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    started = time.time()
    t0 = time.perf_counter()
    threads = limit_threads(trial.cpus, torch=trial.kind != "controller")
    work = Path(tempfile.mkdtemp(prefix="uwmanip-trial-"))
    curve: list[dict] = []
    try:
        model = None
        if trial.kind == "agent":
            model, curve = _train(trial, work, folder, on_evaluation)
        factory = _policy_factory(trial, model)
        episodes = []
        for point in trial.disturbances:
            ev = evaluate({trial.policy: factory}, trial.env_id, trial.eval_seeds,
                          env_kwargs={**trial.env_kwargs, "disturbance": robot_disturbance(trial, point.config)},
                          keep_traces=False, progress=False)
            for e in ev.episodes:
                episodes.append({"disturbance": point.label, "grid": point.grid, "grid_value": point.value,
                                 "eval_seed": e.seed, **{m: e.metrics[m] for m in METRICS}})
    finally:
        shutil.rmtree(work, ignore_errors=True)      # this trial's own scratch folder
    _write_json(folder / EPISODES_FILE, episodes)
    summary = {m: float(sum(ep[m] for ep in episodes) / len(episodes)) for m in METRICS}
    _write_json(folder / TRIAL_FILE, {
        "config": trial.to_config(), "status": "completed", "node_id": node_id, "node_ip": node_ip,
        "host": socket.gethostname(),
        "pid": os.getpid(), "started": started, "finished": time.time(), "wall_time_s": time.perf_counter() - t0,
        "threads": threads, "curve": curve, "summary": summary})
    return summary
