"""uwmanip sweep: the spec, the trials, the report, and Ray Tune locally, on a two-node cluster and resumed.

The Ray tests (marked ``ray``; deselect with ``-m "not ray"``) keep every Ray process on loopback and send no
usage statistics: the two variables below are set before Ray is imported, and no dashboard is started.
"""

import os

os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")   # before Ray loads: node address 127.0.0.1
os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")

import csv  # noqa: E402
import dataclasses  # noqa: E402
import importlib.util  # noqa: E402
import json  # noqa: E402
import signal  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import yaml  # noqa: E402

from agents.sweep import SpecError, SweepError, load_spec, run_sweep  # noqa: E402
from agents.sweep.report import write_report  # noqa: E402
from agents.sweep.runner import TrialOutcome  # noqa: E402
from agents.sweep.trial import execute_trial  # noqa: E402
from uwmanip_gym import PROFILES  # noqa: E402
from uwmanip_gym.evaluation import METRICS, evaluate  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TRACK = "UWManip-Track-v0"

# Two trials: a controller and a PPO agent of 256 steps (2 rollouts of 2 x 64), validated after each rollout.
TINY = {
    "name": "tiny",
    "env_ids": [TRACK],
    "disturbances": ["paper"],
    "policies": [
        {"controller": "TSMC+DOB"},
        {"algo": "ppo", "timesteps": 256, "eval_every": 128,
         "hyperparams": {"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 1}},
    ],
    "train_seeds": [0],
    "eval_seeds": [7000, 7001],
    "validation_seeds": [900],
    "cpus_per_trial": 1,
    "bootstrap": {"resamples": 200},
}


def _spec(**changes):
    spec = json.loads(json.dumps(TINY))
    spec.update(changes)
    return spec


def _read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


# ---- the spec -----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("change, match", [
    ({"seeds": [1]}, r"unknown keys \['seeds'\]"),
    ({"policies": [{"controller": "PID", "gains": 1}]}, r"policies\[0\]: unknown keys \['gains'\]"),
    ({"policies": [{"algo": "ppo", "hyperparams": {"n_env": 8}}]}, r"n_env"),
    ({"disturbances": [{"grid": "c", "field": "current_speed", "values": [0.1], "step": 1}]}, r"unknown keys"),
    ({"bootstrap": {"samples": 10}}, r"bootstrap: unknown keys \['samples'\]"),
])
def test_spec_with_an_unknown_key_is_refused(change, match):
    with pytest.raises(SpecError, match=match):
        load_spec(_spec(**change))


@pytest.mark.parametrize("change, match", [
    ({"policies": [{"controller": "LQR"}]}, "controller must be one of"),
    ({"policies": [{"pretrained": "sac"}]}, "no shipped agent 'sac'"),
    ({"disturbances": ["calm"]}, "disturbance profile"),
    ({"disturbances": [{"grid": "c", "field": "current_spead", "values": [0.1]}]}, "DisturbanceConfig field"),
    ({"disturbances": [{"grid": "c", "field": "current_speed", "values": [-1.0]}]}, "current_speed"),
    ({"disturbances": ["paper", "paper"]}, "more than once"),
    ({"eval_seeds": [900, 901]}, "also validation seeds"),
    ({"env_ids": ["UWManip-Swim-v0"]}, "env_ids"),
    ({"policies": [{"controller": "PID"}, {"controller": "PID"}]}, "used twice"),
    ({"cpus_per_trial": 0}, "cpus_per_trial"),
    ({"name": "../x"}, "name"),
])
def test_invalid_spec_is_refused_with_what_is_wrong(change, match):
    with pytest.raises(SpecError, match=match):
        load_spec(_spec(**change))


def test_agent_on_a_grid_needs_a_training_profile():
    grid = [{"grid": "current", "field": "current_speed", "values": [0.0, 0.5]}]
    with pytest.raises(SpecError, match="train_disturbance"):
        load_spec(_spec(disturbances=grid))
    policies = [TINY["policies"][0], {**TINY["policies"][1], "train_disturbance": "paper"}]
    spec = load_spec(_spec(disturbances=grid, policies=policies, train_seeds=[0, 1]))
    trials = spec.trials()
    # the controller: one trial per grid point; the agent: one per train seed, evaluated on every point
    assert [(t.kind, t.train_seed, len(t.disturbances)) for t in trials] == \
        [("controller", None, 1), ("controller", None, 1), ("agent", 0, 2), ("agent", 1, 2)]
    assert trials[2].agent["train_profile"] == "paper" and trials[2].disturbance == "train:paper"
    assert trials[0].disturbances[0].config.current_speed == 0.0
    assert trials[1].disturbances[0].config == dataclasses.replace(PROFILES["paper"], current_speed=0.5)


def test_spec_file_overrides_reach_the_merged_hyperparameters(tmp_path):
    path = tmp_path / "s.yml"
    path.write_text(yaml.safe_dump(TINY))
    spec = load_spec(path)
    (trial,) = [t for t in spec.trials() if t.kind == "agent"]
    merged = yaml.safe_load(trial.agent["hyperparams_yaml"])[TRACK]
    assert (merged["n_envs"], merged["n_steps"], merged["n_epochs"]) == (2, 64, 1)
    assert merged["gamma"] == 0.98                                   # the rest from agents/hyperparams/ppo.yml
    assert [t.key for t in spec.trials()] == ["TSMC+DOB__Track__paper", "ppo__Track__paper__s0"]


def test_scale_grid_scales_only_the_chosen_fields():
    spec = load_spec(_spec(policies=[{"controller": "PID"}], disturbances=[
        {"grid": "sensor noise", "scale": [0, 2], "fields": ["q_noise_std", "qd_noise_std"]}]))
    zero, two = (t.disturbances[0] for t in spec.trials())
    paper = PROFILES["paper"]
    assert (zero.label, zero.value, zero.config.q_noise_std) == ("paper[sensor noise x0]", 0.0, 0.0)
    assert two.config.qd_noise_std == 2 * paper.qd_noise_std and two.config.current_speed == paper.current_speed


def test_sweep_command_refuses_a_bad_spec_before_starting(tmp_path, capsys):
    from uwmanip.cli import main

    bad = tmp_path / "bad.yml"
    bad.write_text(yaml.safe_dump(_spec(seeds=[1])))
    assert main(["sweep", str(bad), "--out", str(tmp_path / "out")]) == 2
    assert "unknown keys ['seeds']" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_importing_agents_does_not_import_ray():
    code = "import sys, agents, agents.sweep, uwmanip.cli; print('ray' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.fixture
def thread_settings_restored(monkeypatch):
    """execute_trial limits the threads of this process (env variables, numba): undo it after the test."""
    import numba

    from agents.sweep.trial import THREAD_VARS

    for var in THREAD_VARS + ("NUMBA_NUM_THREADS",):       # the trial sets them: monkeypatch restores them
        if var in os.environ:
            monkeypatch.setenv(var, os.environ[var])
        else:
            monkeypatch.delenv(var, raising=False)
    threads = numba.get_num_threads()
    yield
    numba.set_num_threads(threads)


@pytest.mark.parametrize("where, value, match", [
    ("top", {"disturbance": "none"}, "not env_kwargs"),
    ("top", {"randomise": True}, "env_kwargs on UWManip-Track-v0"),
    ("top", {"randomize": 1}, "randomize"),
    ("top", [1], "mapping"),
    ("agent", {"dt": float("nan")}, "train_env_kwargs"),
])
def test_env_kwargs_are_checked_by_the_env_before_ray_starts(where, value, match):
    if where == "top":
        spec = _spec(env_kwargs=value)
    else:
        spec = _spec(policies=[TINY["policies"][0], {**TINY["policies"][1], "train_env_kwargs": value}])
    with pytest.raises(SpecError, match=match):
        load_spec(spec)


def test_env_kwargs_reach_training_and_evaluation_and_train_env_kwargs_only_training(tmp_path, monkeypatch,
                                                                                      thread_settings_restored):
    """A spec-wide env_kwargs applies to every trial's evaluation (and an agent's training); an agent's
    train_env_kwargs to its training and validation only: an agent trained on random paths is tested on the
    paper's path."""
    import agents.train
    from agents.sweep import trial as trial_module

    policies = [{"controller": "PID"}, {**TINY["policies"][1], "train_env_kwargs": {"randomize": True}}]
    spec = load_spec(_spec(policies=policies, env_kwargs={"dt": 0.02}))
    pid, agent = spec.trials()
    assert pid.env_kwargs == {"dt": 0.02} and agent.agent["train_env_kwargs"] == {"randomize": True}
    assert agent.to_config()["env_kwargs"] == {"dt": 0.02}
    assert type(agent).from_config(json.loads(json.dumps(agent.to_config()))) == agent
    seen = {}

    def fake_train(*args, env_kwargs=None, runs_dir=None, **kwargs):
        seen["train"] = env_kwargs
        raise RuntimeError("stop after the arguments")

    monkeypatch.setattr(agents.train, "train", fake_train)
    with pytest.raises(RuntimeError, match="stop after"):
        trial_module._train(agent, tmp_path / "w", tmp_path / "f", None)
    assert seen["train"] == {"dt": 0.02, "randomize": True, "disturbance": "paper"}
    calls = []
    real = trial_module.__dict__.get("evaluate")

    def spy(*args, env_kwargs=None, **kwargs):
        calls.append(env_kwargs)
        return evaluate(*args, env_kwargs=env_kwargs, **kwargs)

    import uwmanip_gym.evaluation

    monkeypatch.setattr(uwmanip_gym.evaluation, "evaluate", spy)
    execute_trial(pid, tmp_path / "pid")
    assert real is None and calls and calls[0]["dt"] == 0.02 and "randomize" not in calls[0]
    steps = json.loads((tmp_path / "pid" / "episodes.json").read_text())
    assert len(steps) == 2


# ---- one trial, without Ray -----------------------------------------------------------------------------------
def test_controller_trial_equals_the_evaluation_it_runs(tmp_path, thread_settings_restored):
    spec = load_spec(_spec(policies=[{"controller": "SMC"}]))
    (trial,) = spec.trials()
    summary = execute_trial(trial, tmp_path / "t", node_id="n1")
    episodes = json.loads((tmp_path / "t" / "episodes.json").read_text())
    info = json.loads((tmp_path / "t" / "trial.json").read_text())
    from baselines import CONTROLLERS

    ev = evaluate({"SMC": CONTROLLERS["SMC"].from_env}, TRACK, [7000, 7001], env_kwargs={"disturbance": "paper"},
                  keep_traces=False, progress=False)
    assert [e["joint_rmse"] for e in episodes] == [e.metrics["joint_rmse"] for e in ev.episodes]
    assert summary["joint_rmse"] == pytest.approx(np.mean([e.metrics["joint_rmse"] for e in ev.episodes]))
    assert info["node_id"] == "n1" and info["status"] == "completed"


# ---- the report ---------------------------------------------------------------------------------------------
def _episode(seed, rmse, diverged=0.0):
    ep = {"disturbance": "paper", "grid": None, "grid_value": None, "eval_seed": seed}
    ep.update({m: 0.5 for m in METRICS})
    ep.update(joint_rmse=rmse, overshoot=None, diverged=diverged)      # overshoot: NaN on tracking (None in JSON)
    return ep


def test_report_counts_diverged_episodes_and_lists_failed_trials(tmp_path):
    spec = load_spec(_spec(policies=[{"controller": "PID"}, {"controller": "SMC"}]))
    pid, smc = spec.trials()
    outcomes = [
        TrialOutcome(pid, "completed", info={"node_id": "a", "host": "h", "started": 1.0, "wall_time_s": 1.0},
                     episodes=[_episode(7000, 0.01), _episode(7001, 3.0, diverged=1.0)]),
        TrialOutcome(smc, "failed", error="Traceback ...\nValueError: the gains are negative"),
    ]
    summary = write_report(tmp_path, spec, outcomes, figures=True)
    (row,) = summary
    assert (row["policy"], row["diverged"], row["n"], row["diverged_share"]) == ("PID", 1, 2, 0.5)
    assert 0.01 <= row["joint_rmse_iqm_low"] <= row["joint_rmse_iqm_high"] <= 3.0
    assert np.isnan(row["overshoot_mean"])
    report = (tmp_path / "report.md").read_text()
    assert "ValueError: the gains are negative" in report and "1 failed" in report and "1/2" in report
    status = {r["trial"]: r for r in _read_csv(tmp_path / "status.csv")}
    assert status[smc.key]["status"] == "failed" and "negative" in status[smc.key]["error"]
    rows = _read_csv(tmp_path / "trials.csv")
    assert [(r["trial"], r["eval_seed"], r["node_id"]) for r in rows] == [(pid.key, "7000", "a"),
                                                                          (pid.key, "7001", "a")]
    assert (tmp_path / "fig_final_track.png").is_file()


def test_a_report_without_figures_removes_the_figures_an_earlier_report_drew(tmp_path):
    """A resume without figures leaves no figure of the earlier report beside the new one; a figure edited since
    is not ours any more and stays."""
    spec = load_spec(_spec(policies=[{"controller": "PID"}, {"controller": "SMC"}]))
    outcomes = [TrialOutcome(t, "completed", episodes=[_episode(7000, 0.01), _episode(7001, 0.02)])
                for t in spec.trials()]
    write_report(tmp_path, spec, outcomes, figures=True)
    drawn = sorted(p.name for p in tmp_path.glob("*.png"))
    assert drawn and json.loads((tmp_path / "figures.json").read_text())["figures"].keys() == set(drawn)
    (tmp_path / drawn[0]).write_bytes(b"edited by the user")
    write_report(tmp_path, spec, outcomes, figures=False)
    assert sorted(p.name for p in tmp_path.glob("*.png")) == drawn[:1]
    assert (tmp_path / drawn[0]).read_bytes() == b"edited by the user"
    assert "fig_" not in (tmp_path / "report.md").read_text()


def test_existing_sweep_is_not_overwritten_and_resume_needs_one(tmp_path):
    (tmp_path / "sweep.json").write_text("{}")
    with pytest.raises(SweepError, match="already holds a sweep"):
        run_sweep(_spec(policies=[{"controller": "PID"}]), out=tmp_path)
    with pytest.raises(SweepError, match="no sweep to resume"):
        run_sweep(_spec(policies=[{"controller": "PID"}]), out=tmp_path / "new", resume=True)
    assert not (tmp_path / "new").exists()
    with pytest.raises(SweepError, match="max_concurrent cannot change"):
        run_sweep(_spec(policies=[{"controller": "PID"}]), out=tmp_path, resume=True, max_concurrent=1)


# ---- Ray ----------------------------------------------------------------------------------------------------
HAVE_RAY = importlib.util.find_spec("ray") is not None
needs_ray = pytest.mark.skipif(not HAVE_RAY, reason="Ray is not installed (pip install 'uwmanip-gym[sweep]')")


@needs_ray
def test_local_ray_starts_on_loopback_and_the_setting_is_restored(monkeypatch):
    """Ray reads RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER when imported; the local start sets it (and what Ray read)
    only while Ray starts, so that a later cluster connection of the same process gets the machine's address."""
    from ray._private import ray_constants

    from agents.sweep.runner import _loopback

    monkeypatch.delenv("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", raising=False)
    monkeypatch.setattr(ray_constants, "ENABLE_RAY_CLUSTER", True)      # as on Linux without the variable
    with _loopback():
        assert os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] == "0" and ray_constants.ENABLE_RAY_CLUSTER is False
        from ray._private.services import get_node_ip_address

        assert get_node_ip_address() == "127.0.0.1"
    assert "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER" not in os.environ and ray_constants.ENABLE_RAY_CLUSTER is True

NUMBERS = ["trial", "eval_seed"] + [m for m in METRICS]


def _numbers(out):
    return sorted(tuple(r[c] for c in NUMBERS) for r in _read_csv(out / "trials.csv"))


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "local"
    before = signal.getsignal(signal.SIGINT)
    result = run_sweep(TINY, out=out, verbose=0)
    result.sigint_handlers = (before, signal.getsignal(signal.SIGINT))
    return result


@needs_ray
def test_a_trial_that_failed_before_a_resume_is_still_reported_failed(tmp_path):
    """Tune restores an errored trial's result without its config: the trial is found by its params.json."""
    import types

    import pyarrow.fs

    from agents.sweep.runner import _collect

    spec = load_spec(_spec(policies=[{"controller": "PID"}]))
    (trial,) = spec.trials()
    folder = tmp_path / "tune" / f"{trial.key}_abc_00000"
    folder.mkdir(parents=True)
    (folder / "params.json").write_text(json.dumps({"trial": trial.key}))
    restored = types.SimpleNamespace(config=None, path=str(folder), filesystem=pyarrow.fs.LocalFileSystem(),
                                     error=ValueError("the gains are negative"), checkpoint=None)
    (outcome,) = _collect([restored], [trial], tmp_path)
    assert (outcome.status, outcome.error) == ("failed", "the gains are negative")


def test_a_trial_restored_from_its_checkpoint_is_reported_again_not_run_again(tmp_path, monkeypatch):
    """A Ctrl-C just after a trial's final report leaves it unfinished for Tune, with its folder as checkpoint:
    the resumed trial reports that folder again (the same start time) instead of running again."""
    import contextlib
    import types

    from agents.sweep import runner
    from agents.sweep import trial as trial_module

    (trial,) = load_spec(_spec(policies=[{"controller": "PID"}])).trials()
    (tmp_path / "trial.json").write_text(json.dumps({"summary": {"joint_rmse": 0.5}, "started": 1.0}))
    checkpoint = types.SimpleNamespace(as_directory=lambda: contextlib.nullcontext(str(tmp_path)))
    reports = []
    monkeypatch.setattr(runner, "_restored_checkpoint", lambda: checkpoint)
    monkeypatch.setattr(runner, "_tune_api", lambda: (None, lambda m, checkpoint=None: reports.append((m, checkpoint)),
                                                      None, None, None, None))
    monkeypatch.setattr(trial_module, "execute_trial", lambda *a, **k: pytest.fail("the trial ran again"))
    runner._trainable({"trial": trial.key}, trials={trial.key: trial.to_config()})
    assert reports == [({"phase": "evaluation", "joint_rmse": 0.5}, checkpoint)]


@pytest.mark.ray
@needs_ray
def test_tiny_local_sweep_end_to_end(local_sweep):
    out = local_sweep.out
    assert [t.status for t in local_sweep.trials] == ["completed", "completed"]
    rows = _read_csv(out / "trials.csv")
    assert len(rows) == 2 * 2 and all(r["node_id"] for r in rows)
    assert {r["policy"] for r in rows} == {"TSMC+DOB", "ppo"}
    summary = _read_csv(out / "summary.csv")
    assert [(r["policy"], r["runs"], r["episodes"]) for r in summary] == [("TSMC+DOB", "1", "2"), ("ppo", "1", "2")]
    for r in summary:
        assert float(r["joint_rmse_iqm_low"]) <= float(r["joint_rmse_iqm"]) <= float(r["joint_rmse_iqm_high"])
    # the trained model is kept, and the learning curve reached Tune as training went (before the final report)
    agent = out / "trials" / "ppo__Track__paper__s0"
    # each trial used its one CPU's worth of threads (numba's parallel loops, torch)
    info = json.loads((agent / "trial.json").read_text())
    assert info["threads"] == {"numba": 1, "torch": 1}
    assert info["node_ip"] == "127.0.0.1"                            # the local Ray stays on loopback
    assert (agent / "model" / "best" / "policy.json").is_file() and (agent / "model" / "hyperparams.yml").is_file()
    curve = _read_csv(out / "curves.csv")
    assert [int(r["timesteps"]) for r in curve] == [128, 256]
    (result_file,) = (out / "tune").glob("ppo__Track__paper__s0_*/result.json")
    phases = [json.loads(line)["phase"] for line in result_file.read_text().splitlines()]
    assert phases == ["train", "train", "evaluation"]
    report = (out / "report.md").read_text()
    assert "2 of 2 trials completed" in report and "fig_curves_track.png" in report
    # Tune's Ctrl-C handler does not outlive the sweep (a later Ctrl-C in the process reaches its own handler)
    before, after = local_sweep.sigint_handlers
    assert after is before
    assert (out / "fig_curves_track.png").is_file() and (out / "fig_final_track.png").is_file()


@pytest.mark.ray
@needs_ray
def test_two_node_cluster_runs_trials_on_both_nodes_with_the_local_numbers(local_sweep, tmp_path):
    from ray.cluster_utils import Cluster

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
    try:
        cluster.add_node(num_cpus=1)
        assert cluster.address.startswith("127.0.0.1:")
        result = run_sweep(TINY, out=tmp_path / "cluster", address=cluster.address, verbose=0)
        # without --address a sweep starts a Ray of its own, even while another cluster runs on the machine
        import ray
        from agents.sweep.runner import _start_ray

        assert not ray.is_initialized() and _start_ray(None, 1, quiet=True)
        assert ray.get_runtime_context().gcs_address != cluster.address
        ray.shutdown()
    finally:
        import ray

        ray.shutdown()
        cluster.shutdown()
    assert [t.status for t in result.trials] == ["completed", "completed"]
    nodes = {r["node_id"] for r in _read_csv(result.out / "trials.csv")}
    assert len(nodes) == 2                                            # one trial on each node
    assert {t.info["node_ip"] for t in result.trials} == {"127.0.0.1"}
    assert _numbers(result.out) == _numbers(local_sweep.out)         # and the same numbers as on one node


RESUMABLE = _spec(policies=[{"controller": "PID"}, {"controller": "SMC"},
                            {"algo": "ppo", "name": "broken", "timesteps": 128,
                             # passes every check (SB3 checks the policy's arguments), fails when the model is built
                             "hyperparams": {"n_envs": 2, "n_steps": 64,
                                             "policy_kwargs": "dict(no_such_argument=1)"}},
                            {"controller": "TSMC+DOB"}])


@pytest.mark.ray
@needs_ray
def test_interrupted_sweep_resumes_without_rerunning_and_reports_a_failed_trial(tmp_path):
    spec_file = tmp_path / "spec.yml"
    spec_file.write_text(yaml.safe_dump(RESUMABLE))
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "uwmanip.cli", "sweep", str(spec_file), "--out", str(out),
                             "--max-concurrent", "1", "--verbose", "0"], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.time() + 120
        # the first trial is complete for Tune once the next one has started (one trial at a time): its
        # checkpoint alone may be written before Tune has processed the trial's end
        while not (list((out / "tune").glob("PID__*/checkpoint_*/trial.json"))
                   and [p for p in (out / "tune").glob("*__*") if p.is_dir() and not p.name.startswith("PID__")]):
            assert proc.poll() is None, proc.stdout.read()
            assert time.time() < deadline, "the first trial did not finish in time"
            time.sleep(0.1)
        interrupted_at = time.time()
        proc.send_signal(signal.SIGINT)                  # Ctrl-C: Tune saves its state and stops
        output, _ = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, output
    assert "--resume" in output
    first = {r["trial"]: r for r in _read_csv(out / "status.csv")}
    assert first["PID__Track__paper"]["status"] == "completed"
    assert any(r["status"] == "unfinished" for r in first.values())

    result = run_sweep(spec_file, out=out, resume=True, verbose=0)
    status = {t.trial.key: t for t in result.trials}
    assert [t.status for t in result.trials] == ["completed", "completed", "failed", "completed"]
    # the trial finished before the interrupt was not run again
    assert status["PID__Track__paper"].info["started"] == float(first["PID__Track__paper"]["started"])
    assert status["PID__Track__paper"].info["started"] < interrupted_at
    for key in ("SMC__Track__paper", "TSMC+DOB__Track__paper"):
        if first[key]["status"] == "completed":
            assert status[key].info["started"] == float(first[key]["started"])
    # the failure is reported with its error, and the trial after it ran
    assert "no_such_argument" in status["broken__Track__paper__s0"].error
    assert "no_such_argument" in (out / "report.md").read_text()
    assert len(_read_csv(out / "trials.csv")) == 3 * 2

    # --retry-failed runs the failed trial again (it fails again, reported with its error); the finished trials
    # are kept as they are, their folders untouched
    folders = {k: (out / "trials" / k / "trial.json").read_bytes() for k in status if status[k].status == "completed"}
    again = run_sweep(spec_file, out=out, resume=True, retry_failed=True, verbose=0)
    assert [t.status for t in again.trials] == ["completed", "completed", "failed", "completed"]
    assert "no_such_argument" in {t.trial.key: t for t in again.trials}["broken__Track__paper__s0"].error
    assert {k: (out / "trials" / k / "trial.json").read_bytes() for k in folders} == folders


def test_a_sweeps_disturbances_are_scaled_to_another_robots_arm():
    """A sweep's disturbance points are in the paper arm's magnitudes (the named profiles and grids of them): an
    Alpha 5 trial evaluates them scaled to its arm, as its env scales a profile given by name (and as its agents
    train), the paper arm's trial as they are."""
    from agents.sweep.spec import load_spec
    from agents.sweep.trial import robot_disturbance
    from uwmanip_gym import PROFILES
    from uwmanip_gym.arm_episode import arm_disturbance
    from uwmanip_gym.arms import alpha5

    spec = load_spec({"name": "scaled", "env_ids": ["UWManip-Track-v0", "UWManip-Alpha5-Track-v0"],
                      "disturbances": ["paper"], "policies": [{"controller": "PID"}],
                      "eval_seeds": [0, 1]})
    trials = {t.env_id: t for t in spec.trials()}
    paper = trials["UWManip-Track-v0"]
    arm = trials["UWManip-Alpha5-Track-v0"]
    assert robot_disturbance(paper, paper.disturbances[0].config) == PROFILES["paper"]
    scaled = robot_disturbance(arm, arm.disturbances[0].config)
    assert scaled == arm_disturbance(PROFILES["paper"], alpha5()) != PROFILES["paper"]
    import gymnasium as gym

    assert gym.make("UWManip-Alpha5-Track-v0", disturbance="paper").unwrapped.disturbance == scaled
