"""`uwmanip train` keeps data safe: export writes only its own folder under agents/pretrained/, Ctrl-C saves a run
that --resume continues, run folders never collide, and the run stops where it says it will."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback

import agents.pretrained
from uwmanip import cli
from agents.model_file import load_algorithm
from agents.runs import load_replay_buffer, read_vec_normalize
from agents.train import (EXPORT_FILES, TRAIN_SEED_BASE, TrainingInterrupted, check_export, export_policy,
                          make_run_dir, plan_run, train)
from agents.vec_env import UWManipSB3VecEnv

ENV = "UWManip-Track-v0"


def _tiny_config(tmp_path: Path, algo: str, n_envs: int = 4) -> str:
    """A small config in rl-zoo3's layout: PPO rollouts of 4 x 32 = 128 steps; SAC with a buffer that holds
    every step of these runs."""
    extra = {"sac": "learning_starts: 50\n  batch_size: 32\n  buffer_size: 4000\n",
             "ppo": "n_steps: 32\n  batch_size: 64\n  n_epochs: 1\n"}[algo]
    path = tmp_path / f"{algo}_tiny.yml"
    path.write_text(f"{ENV}:\n  n_timesteps: 1024\n  n_envs: {n_envs}\n  normalize: true\n"
                    f"  policy_kwargs: \"dict(net_arch=[16, 16])\"\n  {extra}"
                    "  env_wrapper: agents.features.ErrorFeaturesWrapper\n")
    return str(path)


def _meta(run: Path) -> dict:
    return json.loads((run / "run.json").read_text())


def _train(tmp_path, algo="ppo", timesteps=128, **kw):
    kw.setdefault("hyperparams", _tiny_config(tmp_path, algo))
    kw.setdefault("runs_dir", tmp_path / "runs")
    return train(algo, ENV, timesteps=timesteps, seed=kw.pop("seed", 0), progress=False, eval_seeds=(900,),
                 command="test", **kw)


class _AfterSteps(BaseCallback):
    """Calls ``action`` once the model has at least ``steps`` steps (the test hook of an interruption)."""

    def __init__(self, steps: int, action):
        super().__init__()
        self.steps, self.action, self.done = steps, action, False

    def _on_step(self) -> bool:
        if not self.done and self.model.num_timesteps >= self.steps:
            self.done = True
            self.action()
        return True


def _sigint():
    os.kill(os.getpid(), signal.SIGINT)


def _raise_keyboard_interrupt():
    raise KeyboardInterrupt


@pytest.fixture
def pretrained_root(tmp_path, monkeypatch):
    """agents/pretrained/ redirected to a temporary folder: no test writes the shipped agents."""
    root = tmp_path / "pretrained"
    root.mkdir()
    monkeypatch.setattr(agents.pretrained, "PRETRAINED_DIR", root)
    return root


# ---- export -------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["/abs/dir", "../escape", "a/b", "", "Track_PPO", ".hidden", "x..y", "a b",
                                  "_lead", "ok/../../x"])
def test_export_refuses_paths_and_bad_names_before_training(tmp_path, pretrained_root, capsys, name):
    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "thesis.tex").write_text("years of work")
    if name == "/abs/dir":
        name = str(victim)
    runs = tmp_path / "runs"
    code = cli.main(["train", "--algo", "ppo", "--timesteps", "128", "--runs-dir", str(runs), "--no-progress",
                     "--export", name])
    assert code == 2
    assert "--export" in capsys.readouterr().err
    assert (victim / "thesis.tex").read_text() == "years of work"
    assert not runs.exists(), "nothing may be trained or created when the arguments are refused"
    assert list(pretrained_root.iterdir()) == []


def test_export_refuses_a_folder_it_did_not_write_even_with_overwrite(tmp_path, pretrained_root, capsys):
    foreign = pretrained_root / "track_ppo"
    foreign.mkdir()
    (foreign / "model.zip").write_bytes(b"not ours")
    (foreign / "notes.txt").write_text("keep me")
    for extra in ([], ["--overwrite"]):
        code = cli.main(["train", "--algo", "ppo", "--timesteps", "128", "--runs-dir", str(tmp_path / "runs"),
                         "--no-progress", "--export", "track_ppo", *extra])
        assert code == 2
        assert "is not an agent folder export wrote" in capsys.readouterr().err
    assert (foreign / "notes.txt").read_text() == "keep me" and (foreign / "model.zip").read_bytes() == b"not ours"
    assert not (tmp_path / "runs").exists()
    (pretrained_root / "plain_file").write_text("x")
    with pytest.raises(ValueError, match="is not an agent folder"):
        check_export("plain_file")


def _fake_export(folder: Path, env_id=ENV, name="ppo", with_rms=True) -> None:
    folder.mkdir()
    (folder / "model.zip").write_bytes(b"old model")
    (folder / "policy.json").write_text(json.dumps({"algo": "ppo", "residual": None, "clip_obs": 10.0,
                                                    "epsilon": 1e-8, "env_id": env_id, "name": name}))
    if with_rms:
        (folder / "obs_rms.npz").write_bytes(b"old stats")


def test_export_over_an_earlier_export_needs_overwrite(tmp_path, pretrained_root, capsys):
    _fake_export(pretrained_root / "track_mine", name="mine", with_rms=False)
    args = ["train", "--algo", "ppo", "--timesteps", "128", "--hyperparams", _tiny_config(tmp_path, "ppo"),
            "--runs-dir", str(tmp_path / "runs"), "--no-progress", "--name", "mine", "--export"]
    assert cli.main(args) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()
    assert cli.main(args + ["--overwrite"]) == 0
    dst = pretrained_root / "track_mine"
    assert sorted(p.name for p in dst.iterdir()) == sorted(EXPORT_FILES)
    assert (dst / "model.zip").read_bytes() != b"old model"
    meta = json.loads((dst / "policy.json").read_text())
    assert meta["env_id"] == ENV and meta["name"] == "mine" and meta["trained_timesteps"] == 128
    assert [p.name for p in pretrained_root.iterdir()] == ["track_mine"], "no temporary folder is left behind"


def test_export_to_a_new_name_and_stale_files(tmp_path, pretrained_root):
    src = tmp_path / "src"
    _fake_export(src, with_rms=False)
    dst = export_policy(src, "fresh_1", {"command": "test"})
    assert dst == pretrained_root / "fresh_1"
    assert sorted(p.name for p in dst.iterdir()) == ["model.zip", "policy.json"]
    assert json.loads((dst / "policy.json").read_text())["command"] == "test"
    old = pretrained_root / "old"
    _fake_export(old, name="other", with_rms=True)            # a normalised export, replaced by an unnormalised one
    export_policy(src, "old", {}, overwrite=True)
    assert not (old / "obs_rms.npz").exists(), "a stale obs_rms.npz would denormalise the new model"
    assert (old / "model.zip").read_bytes() == b"old model"    # src's


def test_export_refuses_to_shadow_an_agent_shipped_under_another_name(pretrained_root):
    _fake_export(pretrained_root / "track_ppo", env_id=ENV, name="ppo")
    with pytest.raises(ValueError, match="already ships the agent"):
        check_export("track_ppo_v2", key=(ENV, "ppo"))
    assert check_export("track_ppo_v2", key=(ENV, "sac")) == pretrained_root / "track_ppo_v2"
    assert check_export("track_ppo", overwrite=True, key=(ENV, "ppo")) == pretrained_root / "track_ppo"


# ---- Ctrl-C and --resume ------------------------------------------------------------------------------------
def _adam_steps(model) -> int:
    state = model.policy.optimizer.state_dict()["state"]
    return int(max(float(s["step"]) for s in state.values()))


def test_ctrl_c_saves_the_run_and_resume_completes_it_ppo(tmp_path):
    with pytest.raises(TrainingInterrupted) as exc:
        _train(tmp_path, "ppo", timesteps=1024, callback=_AfterSteps(300, _sigint))
    run = exc.value.run
    assert "--resume" in str(exc.value)
    meta = _meta(run)
    assert meta["status"] == "interrupted"
    # PPO stops at the next step, inside the 3rd rollout, and discards that unfinished rollout
    assert meta["timesteps"] == meta["checkpoint_timesteps"] == exc.value.timesteps == 256
    assert meta["segments"][0]["discarded_timesteps"] > 0
    for f in ("model.zip", "obs_rms.npz", "policy.json"):
        assert (run / "final" / f).is_file()
    assert (run / "checkpoint" / "model.zip").is_file() and (run / "checkpoint" / "vecnormalize.npz").is_file()
    before = load_algorithm(run / "checkpoint" / "model.zip", "ppo")
    assert before.num_timesteps == 256
    steps_before = _adam_steps(before)
    count_before = read_vec_normalize(run / "checkpoint" / "vecnormalize.npz")["obs"][2]
    history_before = meta["eval_history"]

    again = train(resume=run, progress=False, command="resume")
    assert again == run
    meta = _meta(run)
    assert meta["status"] == "completed" and meta["timesteps"] == 1024
    assert [s["status"] for s in meta["segments"]] == ["interrupted", "completed"]
    assert meta["segments"][1]["start_timesteps"] == 256 and meta["segments"][1]["command"] == "resume"
    assert meta["command"] == "test", "run.json keeps the original command"
    assert meta["eval_history"][:len(history_before)] == history_before
    steps = [h["timesteps"] for h in meta["eval_history"]]
    assert steps == sorted(set(steps)) and steps[-1] == 1024
    after = load_algorithm(run / "checkpoint" / "model.zip", "ppo")
    assert after.num_timesteps == 1024
    # the optimiser continued: 2 mini-batches per rollout, 8 rollouts in all (not 6 from a fresh Adam)
    assert steps_before == 4 and _adam_steps(after) == 16
    count_after = read_vec_normalize(run / "checkpoint" / "vecnormalize.npz")["obs"][2]
    assert count_after > count_before + (1024 - 256) - 1                       # statistics continued
    with pytest.raises(ValueError, match="already has 1024 steps"):
        train(resume=run, progress=False)


def test_keyboard_interrupt_and_resume_keep_the_sac_replay_buffer(tmp_path):
    with pytest.raises(TrainingInterrupted) as exc:
        _train(tmp_path, "sac", timesteps=400, callback=_AfterSteps(200, _raise_keyboard_interrupt))
    run = exc.value.run
    meta = _meta(run)
    assert meta["status"] == "interrupted" and meta["timesteps"] == 200
    before = SAC.load(run / "checkpoint" / "model.zip", device="cpu")       # (files this test wrote)
    load_replay_buffer(before.replay_buffer, run / "checkpoint" / "replay_buffer.npz")
    stored = before.replay_buffer.size() * 4
    assert stored >= 196                     # the step the interruption came in may be missing

    train(resume=run, progress=False, command="resume")
    meta = _meta(run)
    assert meta["status"] == "completed" and meta["timesteps"] == 400
    after = SAC.load(run / "checkpoint" / "model.zip", device="cpu")
    load_replay_buffer(after.replay_buffer, run / "checkpoint" / "replay_buffer.npz")
    assert after.replay_buffer.size() * 4 == stored + 200, "the replay buffer continued, it was not reset"
    np.testing.assert_array_equal(after.replay_buffer.observations[:stored // 4],
                                  before.replay_buffer.observations[:stored // 4])


def test_ctrl_c_in_the_command_exits_130_and_resume_continues(tmp_path):
    """A real SIGINT to `uwmanip train` in a subprocess, then `uwmanip train --resume`."""
    runs = tmp_path / "runs"
    cmd = [sys.executable, "-m", "uwmanip.cli", "train", "--algo", "ppo", "--timesteps", "1000000",
           "--hyperparams", _tiny_config(tmp_path, "ppo"), "--runs-dir", str(runs), "--no-progress",
           "--eval-every", "256"]
    log = tmp_path / "stderr.txt"
    with open(log, "w") as err_file:
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err_file, cwd=Path(__file__).parent.parent)
        try:
            deadline = time.monotonic() + 300
            while not list(runs.glob("*/best/policy.json")):   # training is under way: an evaluation is saved
                assert proc.poll() is None, log.read_text()
                assert time.monotonic() < deadline, "training did not start"
                time.sleep(0.2)
            proc.send_signal(signal.SIGINT)
            proc.wait(timeout=300)
        finally:
            if proc.poll() is None:
                proc.kill()
    err = log.read_text()
    assert proc.returncode == 130, err
    (run,) = runs.iterdir()
    assert "uwmanip train --resume" in err and str(run) in err
    meta = _meta(run)
    assert meta["status"] == "interrupted" and meta["timesteps"] >= 256 and meta["timesteps"] % 128 == 0
    assert (run / "final" / "model.zip").is_file()
    target = meta["timesteps"] + 256
    assert cli.main(["train", "--resume", str(run), "--timesteps", str(target), "--no-progress"]) == 0
    meta = _meta(run)
    assert meta["status"] == "completed" and meta["timesteps"] == target


def test_resume_refusals(tmp_path, capsys):
    run = _train(tmp_path, "ppo", timesteps=128)
    with pytest.raises(ValueError, match="does not match the run"):
        plan_run(algo="sac", resume=run)
    with pytest.raises(ValueError, match="keeps its own config.yml"):
        plan_run(hyperparams="x.yml", resume=run)
    with pytest.raises(ValueError, match="not a run folder"):
        plan_run(resume=tmp_path)
    assert plan_run(resume=run, timesteps=256).total == 256              # a completed run can be extended
    assert cli.main(["train", "--resume", str(run), "--no-progress"]) == 2
    assert "already has 128 steps" in capsys.readouterr().err
    assert cli.main(["train", "--resume", str(run), "--algo", "td3", "--no-progress"]) == 2
    assert cli.main(["train", "--no-progress"]) == 2
    assert "--algo is required" in capsys.readouterr().err
    # run.json says running: refused while that process lives, allowed once it is gone
    meta = _meta(run)
    meta["status"] = "running"
    meta["segments"][-1]["pid"] = os.getppid()
    (run / "run.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="still running"):
        plan_run(resume=run, timesteps=256)
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    meta["segments"][-1]["pid"] = gone.pid
    (run / "run.json").write_text(json.dumps(meta))
    assert plan_run(resume=run, timesteps=256).start == 128
    shutil.rmtree(run / "checkpoint")
    with pytest.raises(ValueError, match="no checkpoint/"):
        plan_run(resume=run, timesteps=256)


# ---- unique run folders -------------------------------------------------------------------------------------
def test_run_folders_from_many_threads_never_collide(tmp_path):
    made, errors = [], []

    def worker():
        try:
            for _ in range(40):
                made.append(make_run_dir(tmp_path, ENV, "ppo", 0))
        except Exception as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=worker) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert len(made) == len(set(made)) == 320
    assert all(p.is_dir() and p.name.startswith(f"{ENV}__ppo__0__") for p in made)


def test_two_runs_started_at_the_same_time_get_their_own_folders(tmp_path, monkeypatch):
    now, now_ns = time.time(), time.time_ns()
    monkeypatch.setattr(time, "time", lambda: now)          # a frozen clock: the same second, the same ms
    monkeypatch.setattr(time, "time_ns", lambda: now_ns)
    first = _train(tmp_path, "ppo", timesteps=128)
    second = _train(tmp_path, "ppo", timesteps=128)
    assert first != second
    assert _meta(first)["status"] == _meta(second)["status"] == "completed"


# ---- step counts and evaluations ----------------------------------------------------------------------------
def test_cli_timesteps_2000_stops_at_2000_with_few_evaluations(tmp_path, capsys):
    """The issue's case: default PPO config (16 envs x 256 steps per rollout), 2000 steps requested."""
    runs = tmp_path / "runs"
    assert cli.main(["train", "--algo", "ppo", "--timesteps", "2000", "--runs-dir", str(runs), "--no-progress"]) == 0
    out = capsys.readouterr().out
    (run,) = runs.iterdir()
    meta = _meta(run)
    assert meta["timesteps"] == 2000
    assert "n_steps reduced to 125" in out and meta["timesteps_note"] in out
    assert meta["hyperparams"]["n_steps"] == 125 and 2000 % meta["hyperparams"]["batch_size"] == 0
    assert len(meta["eval_history"]) == 1          # one rollout: only the trained policy is worth evaluating


@pytest.mark.parametrize("algo, timesteps", [("ppo", 1280), ("sac", 400)])
def test_about_ten_evaluations_per_run_ending_with_the_final_policy(tmp_path, algo, timesteps):
    run = _train(tmp_path, algo, timesteps=timesteps)
    meta = _meta(run)
    steps = [h["timesteps"] for h in meta["eval_history"]]
    assert meta["timesteps"] == timesteps and meta["timesteps_note"] is None
    assert len(steps) == 10, steps
    assert steps == sorted(set(steps)) and steps[-1] == timesteps
    assert meta["final"] == meta["eval_history"][-1]
    if algo == "ppo":
        assert all(s % 128 == 0 for s in steps), "PPO is evaluated after updates, at rollout boundaries"


def test_on_evaluation_sees_every_validation_result(tmp_path):
    rows = []
    run = _train(tmp_path, "ppo", timesteps=384, on_evaluation=rows.append)
    assert rows == _meta(run)["eval_history"] and [r["timesteps"] for r in rows] == [128, 256, 384]


@pytest.mark.parametrize("algo, timesteps, total", [("ppo", 300, 384), ("sac", 401, 404)])
def test_rounding_up_is_said_and_recorded(tmp_path, capsys, algo, timesteps, total):
    run = _train(tmp_path, algo, timesteps=timesteps)
    meta = _meta(run)
    assert meta["timesteps"] == meta["timesteps_planned"] == total and meta["timesteps_requested"] == timesteps
    note = meta["timesteps_note"]
    assert f"up to {total} (+{total - timesteps})" in note
    assert note in capsys.readouterr().out


def test_argument_errors_create_nothing(tmp_path):
    runs = tmp_path / "runs"
    cfg = _tiny_config(tmp_path, "ppo")
    for kwargs in ({"timesteps": 0}, {"timesteps": 1.5}, {"eval_every": 0}, {"seed": -1}, {"eval_seeds": []},
                   {"env_kwargs": {"params": object()}}, {"residual": "LQR"}):
        with pytest.raises(ValueError):
            train("ppo", ENV, hyperparams=cfg, runs_dir=runs, progress=False, **{"timesteps": 128, **kwargs})
    with pytest.raises(ValueError, match="algo"):
        train("a2c", ENV, runs_dir=runs)
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match="runs_dir"):
        train("ppo", ENV, timesteps=128, hyperparams=cfg, runs_dir=tmp_path / "file" / "runs", progress=False)
    assert not runs.exists()


@pytest.mark.parametrize("flags", [["--timesteps", "0"], ["--seed", "-1"], ["--eval-every", "0"],
                                   ["--hyperparams", "missing.yml"], ["--residual", "LQR"]])
def test_cli_argument_errors_exit_2_before_anything_is_created(tmp_path, capsys, flags):
    runs = tmp_path / "runs"
    assert cli.main(["train", "--algo", "ppo", "--runs-dir", str(runs), "--no-progress", *flags]) == 2
    err = capsys.readouterr().err
    assert err.startswith("uwmanip train: ") and "Traceback" not in err
    assert not runs.exists()


def test_training_episodes_are_seeded_away_from_the_evaluation_seeds(tmp_path, monkeypatch):
    """SB3 re-seeds the envs with the algorithm's seed (1, 2, ...: compare's seeds); the run seeds them back."""
    seen = []
    reset = UWManipSB3VecEnv.reset

    def recording_reset(self):
        seen.append(list(self._seeds))
        return reset(self)

    monkeypatch.setattr(UWManipSB3VecEnv, "reset", recording_reset)
    _train(tmp_path, "ppo", timesteps=128, seed=1)
    assert seen[0] == [TRAIN_SEED_BASE + 1000 + i for i in range(4)]


def test_name_and_randomize_reach_the_run_and_the_export(tmp_path, pretrained_root, capsys):
    """--name sets the key an agent ships under ((env_id, "ppo-smooth"): a second plain agent beside "ppo");
    --randomize trains and validates on random tasks."""
    runs = tmp_path / "runs"
    args = ["train", "--algo", "ppo", "--timesteps", "128", "--hyperparams", _tiny_config(tmp_path, "ppo"),
            "--runs-dir", str(runs), "--no-progress"]
    assert cli.main(args + ["--name", "PPO smooth"]) == 2
    assert "name must be" in capsys.readouterr().err and not runs.exists()
    assert cli.main(args + ["--name", "ppo-smooth", "--randomize", "--export", "mine"]) == 2
    assert "ships as agents/pretrained/track_ppo_smooth" in capsys.readouterr().err and not runs.exists()
    assert cli.main(args + ["--name", "ppo-smooth", "--randomize", "--export"]) == 0
    (run,) = runs.iterdir()
    assert run.name.startswith(f"{ENV}__ppo-smooth__0__")
    meta = _meta(run)
    assert meta["name"] == "ppo-smooth" and meta["env_kwargs"] == {"randomize": True}
    shipped = json.loads((pretrained_root / "track_ppo_smooth" / "policy.json").read_text())
    assert (shipped["env_id"], shipped["name"]) == (ENV, "ppo-smooth")
    with pytest.raises(ValueError, match="keeps its name"):
        train(resume=run, name="other")
