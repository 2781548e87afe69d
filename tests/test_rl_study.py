"""scripts/rl_study.py on a tiny sweep: per-seed results, statistics over seeds, the further conditions, the
figures, time to result, and the median seed it would ship."""

import csv
import importlib.util
import json
import os
from pathlib import Path

import numpy as np
import pytest

from agents.sweep import load_spec
from agents.sweep.trial import execute_trial

ROOT = Path(__file__).resolve().parents[1]
TRACK = "UWManip-Track-v0"


def _study_module():
    spec = importlib.util.spec_from_file_location("rl_study", ROOT / "scripts" / "rl_study.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture
def tiny_sweep(tmp_path, monkeypatch):
    """A sweep folder as `uwmanip sweep` leaves it: PID and a 256-step PPO over two training seeds."""
    import numba

    from agents.sweep.trial import THREAD_VARS

    for var in THREAD_VARS + ("NUMBA_NUM_THREADS",):           # execute_trial sets them
        monkeypatch.setenv(var, os.environ[var]) if var in os.environ else monkeypatch.delenv(var, raising=False)
    threads = numba.get_num_threads()
    spec = load_spec({
        "name": "tiny_track", "env_ids": [TRACK], "disturbances": ["paper"],
        "policies": [{"controller": "PID"},
                     {"algo": "ppo", "timesteps": 256, "eval_every": 128, "train_env_kwargs": {"randomize": True},
                      "hyperparams": {"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 1}}],
        "train_seeds": [0, 1], "eval_seeds": [7000, 7001], "validation_seeds": [900], "cpus_per_trial": 1})
    sweep = tmp_path / "tiny_track"
    try:
        for trial in spec.trials():
            execute_trial(trial, sweep / "trials" / trial.key)
    finally:
        numba.set_num_threads(threads)
    return sweep


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_the_study_of_a_sweep(tiny_sweep, tmp_path):
    study = _study_module()
    out = tmp_path / "out"
    assert study.main(["--track", str(tiny_sweep), "--position", str(tmp_path / "none"),
                       "--speed", str(tmp_path / "none"), "--out", str(out), "--resamples", "200"]) == 0
    per_seed = _rows(out / "per_seed.csv")
    # PID once, the agent per seed, each under the three conditions
    assert sorted((r["policy"], r["train_seed"], r["condition"]) for r in per_seed) == sorted(
        [("PID", "", c) for c in study.CONDITIONS | {study.PAPER: None}]
        + [("ppo", s, c) for s in ("0", "1") for c in study.CONDITIONS | {study.PAPER: None}])
    # the paper-path row is the mean of the sweep's own episodes
    episodes = json.loads((tiny_sweep / "trials" / "ppo__Track__paper__s1" / "episodes.json").read_text())
    row = next(r for r in per_seed if r["policy"] == "ppo" and r["train_seed"] == "1" and r["condition"] == study.PAPER)
    assert float(row["joint_rmse"]) == pytest.approx(np.mean([e["joint_rmse"] for e in episodes]))
    # the random-path condition is another set of episodes, and the noise-free one has less torque fluctuation
    pid = {r["condition"]: r for r in per_seed if r["policy"] == "PID"}
    assert pid[study.RANDOM]["joint_rmse"] != pid[study.PAPER]["joint_rmse"]
    assert float(pid[study.NOISELESS]["torque_fluctuation"]) < float(pid[study.PAPER]["torque_fluctuation"])
    summary = _rows(out / "summary.csv")
    agent = next(r for r in summary if r["policy"] == "ppo" and r["condition"] == study.PAPER)
    assert (agent["runs"], agent["episodes"]) == ("2", "2")
    low, mean, high = (float(agent[f"joint_rmse_mean{k}"]) for k in ("_low", "", "_high"))
    assert low <= mean <= high
    assert "### tracking, paper path" in (out / "summary.md").read_text()
    ttr = _rows(out / "time_to_result.csv")
    assert [r["policy"] for r in ttr] == ["ppo", "ppo"] and "beats_PID_s" in ttr[0]
    for name in ("fig_accuracy_smoothness.png", "fig_time_to_result_tracking.png"):
        assert (out / name).stat().st_size > 10_000
    trials = study.read_trials(tiny_sweep)
    ranked = sorted((t for t in trials if t["config"]["kind"] == "agent"),
                    key=lambda t: np.mean([e["joint_rmse"] for e in t["episodes"]]))
    assert study.median_seed(trials, "ppo") is ranked[0]      # of two seeds the lower median; of three, the middle
    # pooled sweeps: the controllers come from the first one only (a later sweep may evaluate one again)
    again = tmp_path / "again"
    assert study.main(["--track", str(tiny_sweep), str(tiny_sweep), "--position", str(tmp_path / "none"),
                       "--speed", str(tmp_path / "none"), "--out", str(again), "--resamples", "50"]) == 0
    pooled = _rows(again / "per_seed.csv")
    assert sum(r["policy"] == "PID" for r in pooled) == 3 and sum(r["policy"] == "ppo" for r in pooled) == 12
