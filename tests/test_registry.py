"""The one table of robots and tasks (uwmanip_gym/registry.py): what it registers, and that every consumer (the
comparison, the claims, the figures, the tuner, training, sweeps, the command line) reads its lists from it."""

from __future__ import annotations

import importlib
import re
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

import uwmanip_gym
from uwmanip_gym import registry
from uwmanip_gym.arms.tasks import ArmPath, ArmSetpoint
from uwmanip_gym.tasks import PathTask, SetpointTask


def test_every_entry_is_a_registered_gymnasium_id_that_runs_its_task():
    assert uwmanip_gym.ENV_IDS == registry.env_ids()
    # the paper's two tasks stay registered, with their lengths (Tables III and IV)
    assert (registry.task("UWManip-Position-v0").duration, registry.task("UWManip-Track-v0").duration) == (5.0, 7.0)
    for entry in registry.TASKS:
        spec = gym.spec(entry.env_id)
        robot = registry.robot(entry.robot)
        assert (spec.entry_point, spec.vector_entry_point) == (robot.entry_point, robot.vector_entry_point)
        env = gym.make(entry.env_id)
        task = env.unwrapped.task
        assert task == entry.build(robot.params(), "shoulder")
        assert isinstance(task, (SetpointTask, ArmSetpoint) if entry.kind == "setpoint" else (PathTask, ArmPath))
        assert env.spec.max_episode_steps == round(entry.duration / env.unwrapped.dt)
        assert env.unwrapped.task_kind == {"setpoint": "position", "path": "track"}[entry.kind]
        env.close()


def test_lookups_and_their_errors():
    assert registry.task("UWManip-Track-v0").name == "track"
    assert registry.by_name("position").env_id == "UWManip-Position-v0"
    assert registry.short_name("UWManip-Track-v0") == "Track"
    assert registry.short_name("UWManip-Alpha5-Track-v0") == "Alpha5-Track"
    with pytest.raises(ValueError, match="unknown env id 'UWManip-Nope-v0'; registered: .*UWManip-Track-v0"):
        registry.task("UWManip-Nope-v0")
    with pytest.raises(ValueError, match=re.escape(f"unknown task 'swim' of robot 'paper-arm'; known: "
                                                   f"{list(registry.task_names())}")):
        registry.by_name("swim")
    with pytest.raises(ValueError, match="unknown robot 'octopus'"):
        registry.robot("octopus")


def test_a_claim_must_say_what_it_compares():
    with pytest.raises(ValueError, match="exactly one of worse"):
        registry.Claim("x", "joint_rmse", "PID")
    with pytest.raises(ValueError, match="exactly one of worse"):
        registry.Claim("x", "joint_rmse", "PID", "SMC", limit=1.0)
    with pytest.raises(ValueError, match="agents must be"):
        registry.Claim("{agent} wins", "joint_rmse", registry.AGENT, "PID")          # an agent claim without kind
    with pytest.raises(ValueError, match="agents must be"):
        registry.Claim("PID wins", "joint_rmse", "PID", "SMC", agents="plain")        # a kind without an agent


def test_the_table_is_checked_when_it_is_read(monkeypatch):
    entry = registry.TASKS[0]
    monkeypatch.setattr(registry, "TASKS", registry.TASKS + (entry,))
    with pytest.raises(ValueError, match="env ids must be unique"):
        registry._check_table()
    monkeypatch.setattr(registry, "TASKS", (registry.TaskEntry("X-v0", "octopus", "swim", "path", "", entry.build,
                                                               ""),))
    with pytest.raises(ValueError, match="names robot 'octopus'"):
        registry._check_table()


def test_every_consumer_reads_the_registry():
    from baselines import tune
    from uwmanip import cli
    from uwmanip.compare import TASK_IDS
    from uwmanip_gym.envs.uwmanip_env import TASK_NAMES

    assert {k: v for k, v in TASK_IDS.items() if "-" not in k} == {t.name: t.env_id for t in registry.TASKS
                                                                    if t.robot == "paper-arm"}
    assert TASK_IDS["alpha5-track"] == "UWManip-Alpha5-Track-v0"
    assert {t.figures[0].file for t in registry.TASKS} and len({f.file for t in registry.TASKS for f in t.figures}) \
        == sum(len(t.figures) for t in registry.TASKS), "two tasks would overwrite each other's figures"
    assert TASK_NAMES == registry.task_names()
    assert tune.TASKS == tuple(t.env_id for t in registry.TASKS if t.tune and t.robot == "paper-arm")
    assert tune.tasks_of("alpha5") == registry.env_ids("alpha5")
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices
    tasks = next(a for a in sub["compare"]._actions if a.dest == "tasks")
    envs = next(a for a in sub["train"]._actions if a.dest == "env")
    assert list(tasks.choices) == list(TASK_IDS) and list(envs.choices) == list(registry.env_ids())
    for entry in registry.TASKS:
        assert cli._figures(entry.env_id, 7) == [(f.file, f.function, {"seed": 7} if f.seeded else {})
                                                 for f in entry.figures]
        assert entry.title in tasks.help


def test_sweeps_take_exactly_the_registered_ids():
    from agents.sweep.spec import SpecError, load_spec

    base = {"name": "x", "policies": [{"controller": "PID"}], "eval_seeds": {"start": 0, "count": 1},
            "disturbances": ["paper"]}
    for env_id in registry.env_ids():
        assert load_spec({**base, "env_ids": [env_id]}).env_ids == (env_id,)
    with pytest.raises(SpecError, match="env_ids must be a non-empty list of distinct ids from"):
        load_spec({**base, "env_ids": ["UWManip-Nope-v0"]})


def test_the_claims_come_from_the_registry(monkeypatch):
    """A claim added to a task's entry is checked by the comparison; nothing else has to change."""
    from uwmanip.claims import paper_claims
    from uwmanip.compare import run_comparison

    ev = run_comparison(tasks=["position"], policies=["PID", "TSMC+DOB"], seeds=range(3), progress=False)
    before = paper_claims(ev)
    entry = registry.by_name("position")
    extra = registry.Claim("positioning: TSMC+DOB has a smaller joint RMSE than PID", "joint_rmse", "TSMC+DOB",
                           "PID")
    patched = tuple(registry.TaskEntry(**{**e.__dict__, "claims": e.claims + (extra,)}) if e is entry else e
                    for e in registry.TASKS)
    monkeypatch.setattr(registry, "TASKS", patched)
    after = paper_claims(ev)
    assert after[:len(before)] == before and len(after) == len(before) + 1
    assert after[-1]["claim"] == extra.text and after[-1]["verdict"] in ("holds", "does not hold", "inconclusive")
    assert np.isfinite(float(after[-1]["evidence"].split("paired diff ")[1].split()[0]))


@pytest.mark.parametrize("old, new", [("agents.compare", "uwmanip.compare"), ("agents.cli", "uwmanip.cli")])
def test_the_old_homes_still_import_with_a_deprecation_warning(old, new, monkeypatch):
    monkeypatch.delitem(sys.modules, old, raising=False)
    with pytest.warns(DeprecationWarning, match=f"{old} moved to {new}"):
        module = importlib.import_module(old)
    current = importlib.import_module(new)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert module.main is current.main if old == "agents.cli" else module.run_comparison is current.run_comparison


def test_a_task_can_borrow_another_tasks_hyperparameters(monkeypatch):
    pytest.importorskip("yaml")
    from agents.config import load_config

    base = registry.by_name("position")
    fast = registry.TaskEntry(**{**base.__dict__, "env_id": "UWManip-PositionFast-v0", "name": "position-fast",
                                 "hyperparams": base.env_id})
    alone = registry.TaskEntry(**{**fast.__dict__, "env_id": "UWManip-PositionAlone-v0", "name": "alone",
                                  "hyperparams": None})
    monkeypatch.setattr(registry, "TASKS", registry.TASKS + (fast, alone))
    monkeypatch.setattr(registry, "_BY_ID", {t.env_id: t for t in registry.TASKS})
    assert load_config("ppo", fast.env_id) == load_config("ppo", base.env_id)
    with pytest.raises(ValueError, match="has no hyperparameters for 'UWManip-PositionAlone-v0'; it has"):
        load_config("ppo", alone.env_id)


def test_a_sweep_agent_borrows_the_same_section(monkeypatch):
    pytest.importorskip("yaml")
    import yaml

    from agents.sweep.spec import SpecError, _merged_yaml

    base = registry.by_name("position")
    fast = registry.TaskEntry(**{**base.__dict__, "env_id": "UWManip-PositionFast-v0", "name": "position-fast",
                                 "hyperparams": base.env_id})
    monkeypatch.setattr(registry, "TASKS", registry.TASKS + (fast,))
    monkeypatch.setattr(registry, "_BY_ID", {t.env_id: t for t in registry.TASKS})
    borrowed = yaml.safe_load(_merged_yaml("p", "ppo", None, fast.env_id, {"n_timesteps": 64}))
    own = yaml.safe_load(_merged_yaml("p", "ppo", None, base.env_id, {"n_timesteps": 64}))
    assert borrowed == {fast.env_id: own[base.env_id]}
    with pytest.raises(SpecError, match="has no hyperparameters for 'UWManip-Nope-v0'"):
        _merged_yaml("p", "ppo", None, "UWManip-Nope-v0", {})
