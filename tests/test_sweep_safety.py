"""uwmanip sweep refuses what it must not do: foreign --out folders, other --storage on resume, unreachable
clusters, specs that are huge, nested, or whose values break the check (issue 19, items 3, 5, 6, 12-14).

None of these tests starts Ray: every refusal happens before it starts (``_fit`` is replaced by a stub that fails
the test if the sweep gets that far), or, for --address, before ray.init is called. Only loopback is used.
"""

import os

os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")   # as in test_sweep.py, should Ray load
os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")

import importlib.util  # noqa: E402
import json  # noqa: E402
import socket  # noqa: E402
import time  # noqa: E402
import types  # noqa: E402
from pathlib import Path  # noqa: E402

import pytest  # noqa: E402
import yaml  # noqa: E402

from agents.sweep import SpecError, SweepError, load_spec, run_sweep, runner  # noqa: E402
from uwmanip_gym import PROFILES  # noqa: E402

TRACK = "UWManip-Track-v0"
PID = {"name": "safe", "env_ids": [TRACK], "disturbances": ["paper"], "policies": [{"controller": "PID"}],
       "eval_seeds": [7000], "bootstrap": {"resamples": 200}}
PPO = {"algo": "ppo", "timesteps": 100, "hyperparams": {"n_envs": 2, "n_steps": 64, "batch_size": 64}}


def _spec(**changes):
    spec = json.loads(json.dumps(PID))
    spec.update(changes)
    return spec


@pytest.fixture
def no_ray(monkeypatch):
    """The sweep must be refused before Ray starts: reaching _fit fails the test."""
    def fit(*args, **kwargs):
        pytest.fail("the sweep got past its checks and would start Ray")

    monkeypatch.setattr(runner, "_fit", fit)


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


# ---- item 3: --out and the trial folders ---------------------------------------------------------------------
def test_a_new_sweep_refuses_a_folder_of_the_users_and_changes_nothing(tmp_path, monkeypatch, capsys, no_ray):
    from uwmanip.cli import main

    (tmp_path / "spec.yml").write_text("# my sweep, with comments\n" + yaml.safe_dump(_spec()))
    (tmp_path / "report.md").write_text("my report\n")
    (tmp_path / "summary.csv").write_text("mine\n")
    (tmp_path / "trials" / "PID__Track__paper").mkdir(parents=True)
    (tmp_path / "trials" / "PID__Track__paper" / "notes.txt").write_text("my notes\n")
    before = _tree(tmp_path)
    monkeypatch.chdir(tmp_path)
    assert main(["sweep", "spec.yml", "--out", "."]) == 2
    err = capsys.readouterr().err
    assert "not empty and holds no sweep" in err and "nothing was changed" in err
    assert _tree(tmp_path) == before
    # an empty folder is fine (the stub stops it once the checks passed)
    (tmp_path / "empty").mkdir()
    with pytest.raises(pytest.fail.Exception, match="got past its checks"):
        run_sweep(_spec(), out=tmp_path / "empty")


def _trial_folder(folder: Path, trial, started: float, files=("episodes.json",)) -> Path:
    folder.mkdir(parents=True)
    (folder / "trial.json").write_text(json.dumps({"config": trial.to_config(), "started": started}))
    for name in files:
        (folder / name).write_text("[]")
    return folder


def test_a_trial_folder_is_replaced_only_when_the_sweep_wrote_all_of_it(tmp_path):
    (trial,) = load_spec(_spec()).trials()
    src = _trial_folder(tmp_path / "new", trial, 2.0)
    # an earlier copy of this trial's folder: replaced
    dst = _trial_folder(tmp_path / "trials" / trial.key, trial, 1.0)
    runner._copy_folder(src, dst, trial)
    assert json.loads((dst / "trial.json").read_text())["started"] == 2.0
    # the same with a file of the user's in it: refused, nothing deleted
    (dst / "notes.txt").write_text("mine")
    with pytest.raises(SweepError, match=r"files the sweep did not write \(notes.txt\)"):
        runner._copy_folder(src, dst, trial)
    assert (dst / "notes.txt").read_text() == "mine"
    # a folder whose trial.json is not this trial's (the user's, or another sweep's): refused
    other = tmp_path / "trials" / "other"
    other.mkdir()
    (other / "trial.json").write_text('{"mine": true}')
    with pytest.raises(SweepError, match="did not write"):
        runner._copy_folder(src, other, trial)
    assert (other / "trial.json").read_text() == '{"mine": true}'


def test_resume_refuses_a_trial_folder_it_did_not_write_before_ray_starts(tmp_path, no_ray):
    spec = load_spec(_spec())
    runner._write_start(tmp_path, spec, None)
    (trial,) = spec.trials()
    (tmp_path / "trials" / trial.key).mkdir(parents=True)
    (tmp_path / "trials" / trial.key / "notes.txt").write_text("mine")
    with pytest.raises(SweepError, match="not a folder this sweep wrote"):
        run_sweep(_spec(), out=tmp_path, resume=True)
    assert (tmp_path / "trials" / trial.key / "notes.txt").read_text() == "mine"


# ---- item 14: --storage ---------------------------------------------------------------------------------------
def test_resume_with_another_storage_is_refused_and_the_sweep_file_kept(tmp_path, no_ray):
    out = tmp_path / "out"
    runner._write_start(out, load_spec(_spec()), None)
    before = _tree(out)
    with pytest.raises(SweepError, match="keeps its Tune state in"):
        run_sweep(_spec(), out=out, resume=True, storage=str(tmp_path / "other"))
    assert _tree(out) == before and not (tmp_path / "other").exists()
    # naming its own storage is fine
    with pytest.raises(pytest.fail.Exception, match="got past its checks"):
        run_sweep(_spec(), out=out, resume=True, storage=str(out))


def test_a_new_sweep_refuses_a_storage_that_holds_tune_state(tmp_path, no_ray):
    (tmp_path / "store" / "tune").mkdir(parents=True)
    with pytest.raises(SweepError, match="already holds Tune state"):
        run_sweep(_spec(), out=tmp_path / "out", storage=str(tmp_path / "store"))
    assert not (tmp_path / "out").exists()


def test_a_relative_storage_is_kept_as_an_absolute_path(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert runner._storage("other/") == str(tmp_path / "other")
    assert runner._storage("s3://bucket/sweeps/") == "s3://bucket/sweeps"


def test_resume_without_tune_state_does_not_start_finished_trials_over(tmp_path):
    tune = types.SimpleNamespace(Tuner=types.SimpleNamespace(can_restore=lambda path: False))
    assert runner._restore(tune, str(tmp_path / "tune"), tmp_path, resume=True) is False   # nothing finished
    (tmp_path / "trials" / "PID__Track__paper").mkdir(parents=True)
    with pytest.raises(SweepError, match="would run them again"):
        runner._restore(tune, str(tmp_path / "tune"), tmp_path, resume=True)
    held = types.SimpleNamespace(Tuner=types.SimpleNamespace(can_restore=lambda path: True))
    with pytest.raises(SweepError, match="already holds Tune state"):
        runner._restore(held, "s3://bucket/tune", tmp_path, resume=False)


# ---- item 6: --address ----------------------------------------------------------------------------------------
def _free_loopback_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]                  # closed again: nothing listens there


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="Ray is not installed")
def test_an_address_where_nothing_listens_gives_up_after_the_timeout(tmp_path, capsys):
    import ray

    from uwmanip.cli import main

    if ray.is_initialized():
        pytest.skip("a Ray session of another test is open")
    spec = tmp_path / "spec.yml"
    spec.write_text(yaml.safe_dump(_spec()))
    port = _free_loopback_port()
    t0 = time.monotonic()
    assert main(["sweep", str(spec), "--address", f"127.0.0.1:{port}", "--connect-timeout", "1",
                 "--out", str(tmp_path / "out")]) == 2
    assert time.monotonic() - t0 < 20                 # (Ray's import included); ray.init alone retried 150 s
    err = capsys.readouterr().err
    assert f"no Ray cluster answers at 127.0.0.1:{port}" in err and "waited 1 s" in err
    assert not (tmp_path / "out").exists() and not ray.is_initialized()
    with pytest.raises(SweepError, match="--address must be"):
        run_sweep(_spec(), out=tmp_path / "out", address="127.0.0.1")
    with pytest.raises(SweepError, match="connect_timeout"):
        run_sweep(_spec(), out=tmp_path / "out", address=f"127.0.0.1:{port}", connect_timeout=float("nan"))


# ---- item 5: the spec's bounds --------------------------------------------------------------------------------
def _alias_bomb(levels: int, indent: str, as_list: bool = False) -> str:
    """YAML anchors a0..aN (list items, or keys a0..aN), each a list of nine aliases of the one before:
    9**(N+1) strings once expanded, in a few hundred bytes."""
    def entry(i: int, items: str) -> str:
        return f"{indent}{'- ' if as_list else f'a{i}: '}&a{i} [{items}]"

    lines = [entry(0, ", ".join(["lol"] * 9))]
    lines += [entry(i, ", ".join([f"*a{i - 1}"] * 9)) for i in range(1, levels + 1)]
    return "\n".join(lines) + "\n"


SPEC_HEAD = "name: bomb\ndisturbances: [paper]\neval_seeds: [7000]\n"
BOMBS = {       # 8 levels, as in the issue (351 MB of error message, 1.1 GB of memory)
    "env_ids": SPEC_HEAD + "policies: [{controller: PID}]\nenv_ids:\n" + _alias_bomb(8, "  ", as_list=True),
    "env_kwargs": SPEC_HEAD + "policies: [{controller: PID}]\nenv_ids: [UWManip-Track-v0]\nenv_kwargs:\n"
    + _alias_bomb(8, "  "),
    "hyperparams": SPEC_HEAD + "env_ids: [UWManip-Track-v0]\npolicies:\n- algo: ppo\n  hyperparams:\n"
    "    env_wrapper:\n" + _alias_bomb(8, "      "),
    "itself": SPEC_HEAD + "policies: [{controller: PID}]\nenv_ids: &x [UWManip-Track-v0, *x]\n",
}


@pytest.mark.parametrize("where", list(BOMBS))
def test_an_alias_bomb_is_refused_quickly_with_a_short_message(where, tmp_path, capsys):
    from uwmanip.cli import main

    spec = tmp_path / "bomb.yml"
    spec.write_text(BOMBS[where])
    assert spec.stat().st_size < 1000
    t0 = time.monotonic()
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 2
    assert time.monotonic() - t0 < 10
    err = capsys.readouterr().err
    assert len(err) < 400 and ("YAML aliases" in err or "nested more than" in err), err[:400]


def test_a_spec_mapping_with_shared_lists_is_bounded_too():
    bomb = ["x"] * 9
    for _ in range(9):
        bomb = [bomb] * 9                          # what YAML aliases build: shared, not copied
    with pytest.raises(SpecError, match="aliases"):
        load_spec(_spec(env_ids=bomb))


def test_a_large_or_binary_spec_file_is_refused(tmp_path):
    big = tmp_path / "big.yml"
    big.write_text(yaml.safe_dump(_spec()) + "#" * 1_100_000 + "\n")
    with pytest.raises(SpecError, match="larger than 1000000 bytes"):
        load_spec(big)
    binary = tmp_path / "bin.yml"
    binary.write_bytes(b"\xff\xfe\x00name")
    with pytest.raises(SpecError, match="not a UTF-8 text file"):
        load_spec(binary)


@pytest.mark.parametrize("change, match", [
    ({"eval_seeds": {"start": 0, "count": 1_000_000_000}}, r"eval_seeds.count must be at most 10000"),
    ({"eval_seeds": list(range(20_000))}, r"eval_seeds has 20000 seeds; at most 10000"),
    ({"validation_seeds": {"start": 0, "count": 10**12}}, r"validation_seeds.count must be at most"),
    ({"policies": [PPO], "train_seeds": {"start": 0, "count": 10**9}}, r"train_seeds.count must be at most"),
    ({"policies": [PPO], "train_seeds": [2**40]}, r"train_seeds\[0\] must be at most 2147483647"),
    ({"bootstrap": {"resamples": 10**12}}, r"bootstrap.resamples must be at most 100000"),
    ({"disturbances": [{"grid": "c", "field": "current_speed", "values": [0.001 * i for i in range(20_000)]}]},
     r"disturbances\[0\].values has 20000 entries"),
    ({"policies": [{"controller": "PID", "name": f"p{i}"} for i in range(200)],
      "disturbances": [{"grid": "c", "field": "current_speed", "values": [0.01 * i for i in range(100)]}]},
     r"20000 trials .*at most 10000"),
    ({"policies": [{"controller": "PID", "name": f"p{i}"} for i in range(200)],
      "eval_seeds": {"start": 0, "count": 10_000}}, r"2000000 evaluation episodes .*at most 1000000"),
])
def test_counts_are_bounded_before_anything_is_expanded(change, match):
    t0 = time.monotonic()
    with pytest.raises(SpecError, match=match):
        load_spec(_spec(**change))
    assert time.monotonic() - t0 < 10


def test_an_error_quotes_a_long_value_shortened():
    with pytest.raises(SpecError) as err:
        load_spec(_spec(env_ids=["UWManip-Swim-v0"] * 5000))
    assert "env_ids must be" in str(err.value) and len(str(err.value)) < 400


# ---- item 13: grids, names, types ---------------------------------------------------------------------------
def test_a_scale_grid_with_fields_scales_only_those_fields():
    """x100 puts paper's current_speed out of range, but the grid does not scale it."""
    spec = load_spec(_spec(disturbances=[{"grid": "sensor noise", "base": "paper", "scale": [1, 10, 100],
                                          "fields": ["q_noise_std", "qd_noise_std"]}]))
    points = [t.disturbances[0] for t in spec.trials()]
    paper = PROFILES["paper"]
    assert [p.value for p in points] == [1.0, 10.0, 100.0]
    assert points[2].config.q_noise_std == pytest.approx(100 * paper.q_noise_std)
    assert points[2].config.qd_noise_std == pytest.approx(100 * paper.qd_noise_std)
    assert points[2].config.current_speed == paper.current_speed
    # a listed field scaled out of its range is an error that names the point
    with pytest.raises(SpecError, match=r"disturbances\[0\].scale\[1\]: .*current_speed"):
        load_spec(_spec(disturbances=[{"grid": "c", "scale": [1, 100], "fields": ["current_speed"]}]))


@pytest.mark.parametrize("policy, match", [
    ({"controller": ["PID"]}, r"policies\[0\].controller must be one of"),
    ({"pretrained": ["ppo"]}, r"policies\[0\].pretrained: no shipped agent"),
    ({"algo": ["ppo"]}, r"policies\[0\].algo must be one of"),
    ({**PPO, "residual": ["PID"]}, r"policies\[0\].residual must be null or one of"),
    ({**PPO, "model": ["best"]}, r"policies\[0\].model must be one of"),
    ({**PPO, "hyperparams": {1: 2}}, r"policies\[0\].hyperparams: the keys must be hyperparameter names"),
    ({"controller": "PID", "name": "x" * 300}, r"policies\[0\].name has 300 characters; at most 64"),
    ({"controller": "PID", "name": "two\nlines"}, r"policies\[0\].name must be printable"),
])
def test_a_policy_entry_of_the_wrong_type_or_too_long_a_name_is_a_spec_error(policy, match):
    with pytest.raises(SpecError, match=match):
        load_spec(_spec(policies=[policy]))


@pytest.mark.parametrize("change, match", [
    ({"disturbances": [{"grid": "g" * 300, "field": "current_speed", "values": [0.1]}]},
     r"disturbances\[0\].grid has 300 characters"),
    ({"disturbances": [{"grid": "c", "field": ["current_speed"], "values": [0.1]}]},
     r"disturbances\[0\].field must be a DisturbanceConfig field"),
    ({"disturbances": [{"grid": "c", "scale": [1], "fields": [["q_noise_std"]]}]},
     r"disturbances\[0\].fields must be"),
    ({"name": "n" * 300}, r"name must be .*at most 100 characters"),
])
def test_names_that_become_file_names_are_bounded(change, match):
    with pytest.raises(SpecError, match=match):
        load_spec(_spec(**change))


# ---- item 12 (the sweep's half): hyperparameters that make no run ---------------------------------------------
def test_a_negative_n_envs_is_refused_by_the_pre_flight_check():
    agent = {**PPO, "hyperparams": {**PPO["hyperparams"], "n_envs": -1}}
    with pytest.raises(SpecError, match=r"policies\[0\] \(ppo\) on UWManip-Track-v0: .*n_envs"):
        load_spec(_spec(policies=[agent]))


def test_an_out_that_cannot_be_created_is_refused_before_ray_starts(tmp_path, no_ray):
    (tmp_path / "file").write_text("mine")
    with pytest.raises(SweepError, match="cannot create or write files in"):
        run_sweep(_spec(), out=tmp_path / "file" / "sub")
    assert (tmp_path / "file").read_text() == "mine"
