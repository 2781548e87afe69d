"""`uwmanip compare` as functions (uwmanip/compare.py): the same episodes and files as the command."""

from __future__ import annotations

import filecmp
import json

import numpy as np
import pytest

import uwmanip_gym  # noqa: F401  (registers the envs)
from uwmanip import cli
from uwmanip.compare import (DEFAULT_CONTROLLERS, PAIRED_METRICS, TASK_IDS, comparison_policies, paired_differences,
                            run_comparison, write_comparison)
from agents.pretrained import PRETRAINED, display_name
from baselines import CONTROLLERS
from uwmanip_gym.evaluation import evaluate

TRACK, POS = TASK_IDS["track"], TASK_IDS["position"]


def test_the_default_policies_are_the_controllers_and_each_agent_on_its_own_task():
    per_env = comparison_policies([POS, TRACK])
    for env_id in (POS, TRACK):
        agents = {display_name(algo) for (e, algo) in PRETRAINED if e == env_id}
        assert list(per_env[env_id])[:len(DEFAULT_CONTROLLERS)] == list(DEFAULT_CONTROLLERS)
        assert set(per_env[env_id]) == set(DEFAULT_CONTROLLERS) | agents
    assert set(comparison_policies([TRACK], with_agents=False)[TRACK]) == set(DEFAULT_CONTROLLERS)
    assert set(comparison_policies([POS, TRACK], ["SMC", "PPO-smooth"])[TRACK]) == {"SMC", "PPO-smooth"}


def test_bad_policies_and_tasks_are_clear_errors():
    with pytest.raises(ValueError, match=r"unknown policies \['LQR'\]"):
        comparison_policies([TRACK], ["PID", "LQR"])
    with pytest.raises(ValueError, match="none of the policies .* runs on .*Position"):
        comparison_policies([POS], ["PPO-smooth"])              # the smooth agent is a tracking agent
    with pytest.raises(ValueError, match="tasks must be some of"):
        run_comparison(["swim"], ["PID"], range(1), progress=False)
    with pytest.raises(ValueError, match="tasks must be some of"):
        run_comparison([], ["PID"], range(1), progress=False)


def test_run_comparison_is_evaluate_on_identical_episodes():
    ev = run_comparison(["track"], ["PID", "TSMC+DOB"], range(3), progress=False)
    direct = evaluate({n: CONTROLLERS[n].from_env for n in ("PID", "TSMC+DOB")}, TRACK, range(3),
                      env_kwargs={"disturbance": "paper"}, progress=False)
    assert [(e.policy, e.seed) for e in ev.episodes] == [(e.policy, e.seed) for e in direct.episodes]
    for a, b in zip(ev.episodes, direct.episodes):
        np.testing.assert_equal(a.metrics, b.metrics)                 # bitwise (NaN where a metric does not apply)
    rows = paired_differences(ev)
    assert {r["b"] for r in rows} == {"PID"} and len(rows) == len(PAIRED_METRICS)


def test_the_api_writes_what_the_command_writes(tmp_path):
    args = ["--tasks", "position", "track", "--policies", "PID", "TSMC+DOB", "PPO", "--seeds", "2"]
    assert cli.main(["compare", *args, "--no-figures", "--no-progress", "--out", str(tmp_path / "cli")]) == 0
    ev = run_comparison(["position", "track"], ["PID", "TSMC+DOB", "PPO"], range(2), progress=False)
    claims = write_comparison(ev, tmp_path / "api", "paper")
    for name in ("episodes.csv", "summary.csv", "paired.csv", "report.md"):
        assert filecmp.cmp(tmp_path / "cli" / name, tmp_path / "api" / name, shallow=False), name
    cli_json = json.loads((tmp_path / "cli" / "results.json").read_text())
    api_json = json.loads((tmp_path / "api" / "results.json").read_text())
    assert cli_json["settings"]["wall_time_s"] > 0 and api_json["settings"]["wall_time_s"] is None
    for key in ("disturbance", "seeds", "tasks", "policies"):
        assert cli_json["settings"][key] == api_json["settings"][key], key
    assert cli_json["claims"] == api_json["claims"] == claims
    assert api_json["settings"]["tasks"] == [POS, TRACK] and api_json["settings"]["policies"] == ["PID", "TSMC+DOB",
                                                                                                    "PPO"]


def test_a_task_or_policy_named_twice_runs_once(tmp_path):
    """`--tasks track track` ran every episode twice: summary.csv said 4 episodes where report.md said 2, and
    the confidence intervals shrank by sqrt(2) (issue 19, item 9). Now it is the run of `--tasks track`, as
    `--policies PID PID` is the run of `--policies PID`."""
    once = run_comparison(["track"], ["PID"], range(2), progress=False)
    twice = run_comparison(["track", "track"], ["PID", "PID"], range(2), progress=False)
    assert [(e.policy, e.env_id, e.seed) for e in twice.episodes] == [(e.policy, e.env_id, e.seed)
                                                                      for e in once.episodes]
    assert twice.summary() == once.summary() and twice.summary()[0]["episodes"] == 2
    args = ["compare", "--policies", "PID", "--seeds", "2", "--no-figures", "--no-progress", "--out"]
    assert cli.main(args[:1] + ["--tasks", "track", "track"] + args[1:] + [str(tmp_path / "twice")]) == 0
    assert cli.main(args[:1] + ["--tasks", "track"] + args[1:] + [str(tmp_path / "once")]) == 0
    for name in ("episodes.csv", "summary.csv", "paired.csv", "report.md"):
        assert filecmp.cmp(tmp_path / "once" / name, tmp_path / "twice" / name, shallow=False), name
