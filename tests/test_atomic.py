"""Atomic writes (uwmanip_gym.atomic) and the result files written through them: a failed write leaves the old
file intact and no temporary file; arguments of the writing commands are checked before the work starts."""

from __future__ import annotations

import importlib.util
import json
import os
import stat
from pathlib import Path

import numpy as np
import pytest

from uwmanip_gym.atomic import atomic_open, atomic_write_bytes, atomic_write_text
from uwmanip_gym.evaluation import METRICS, EpisodeResult, Evaluation

ROOT = Path(__file__).parent.parent


def _leftovers(folder: Path, keep: set[str]) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name not in keep)


def test_write_creates_and_replaces(tmp_path):
    p = tmp_path / "a.txt"
    atomic_write_text(p, "one")
    assert p.read_text() == "one"
    atomic_write_text(p, "two ± π")
    assert p.read_text(encoding="utf-8") == "two ± π"
    atomic_write_bytes(tmp_path / "b.bin", b"\x00\x01")
    assert (tmp_path / "b.bin").read_bytes() == b"\x00\x01"
    with atomic_open(tmp_path / "c.csv", "w", newline="") as f:
        f.write("x\r\n")
    assert (tmp_path / "c.csv").read_bytes() == b"x\r\n"
    assert _leftovers(tmp_path, {"a.txt", "b.bin", "c.csv"}) == []


@pytest.mark.parametrize("error", [RuntimeError, KeyboardInterrupt])
def test_failing_write_keeps_the_old_file_and_leaves_no_temp_file(tmp_path, error):
    p = tmp_path / "result.json"
    p.write_text("old")
    with pytest.raises(error):
        with atomic_open(p, "w") as f:
            f.write("partial new cont")
            f.flush()
            raise error()
    assert p.read_text() == "old"
    assert _leftovers(tmp_path, {"result.json"}) == []


def test_permissions_of_new_and_replaced_files(tmp_path):
    mask = os.umask(0o022)
    os.umask(mask)
    new = tmp_path / "new.txt"
    atomic_write_text(new, "x")
    assert stat.S_IMODE(new.stat().st_mode) == 0o666 & ~mask       # as open() would, not mkstemp's 0o600
    old = tmp_path / "old.txt"
    old.write_text("x")
    old.chmod(0o640)
    atomic_write_text(old, "y")
    assert stat.S_IMODE(old.stat().st_mode) == 0o640


def test_bad_mode_and_missing_folder(tmp_path):
    with pytest.raises(ValueError, match="mode"):
        with atomic_open(tmp_path / "x", "a"):
            pass
    with pytest.raises(FileNotFoundError):
        atomic_write_text(tmp_path / "no" / "x.txt", "x")
    assert _leftovers(tmp_path, set()) == []


# ---- the project's result files -----------------------------------------------------------------------------
def _evaluation(broken: bool = False) -> Evaluation:
    good = {m: 0.1 for m in METRICS}
    eps = [EpisodeResult("PID", "UWManip-Track-v0", s, dict(good)) for s in range(3)]
    if broken:                                 # a metric missing in the last row: the writer fails mid-file
        del eps[-1].metrics[next(iter(METRICS))]
    return Evaluation(eps)


def test_evaluation_to_csv_failure_keeps_the_old_file(tmp_path):
    p = tmp_path / "episodes.csv"
    _evaluation().to_csv(p)
    before = p.read_text()
    assert before.count("\n") == 4
    with pytest.raises(KeyError):
        _evaluation(broken=True).to_csv(p)
    assert p.read_text() == before
    assert _leftovers(tmp_path, {"episodes.csv"}) == []


def test_evaluation_to_json_failure_keeps_the_old_file(tmp_path, monkeypatch):
    p = tmp_path / "results.json"
    _evaluation().to_json(p, settings={"seeds": [0, 1, 2]})
    before = p.read_text()
    assert json.loads(before)["settings"]["seeds"] == [0, 1, 2]

    class Boom:                                # not serialisable: json.dumps fails
        pass

    with pytest.raises(TypeError):
        _evaluation().to_json(p, settings=Boom())
    assert p.read_text() == before
    assert _leftovers(tmp_path, {"results.json"}) == []


def test_figure_save_failure_keeps_the_old_figure(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from uwmanip_gym import plotting

    p = tmp_path / "fig.png"
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    plotting._finish(plt, fig, p, "a figure")
    before = p.read_bytes()
    assert before[:8] == b"\x89PNG\r\n\x1a\n"
    fig, ax = plt.subplots()

    def failing_savefig(f, **kwargs):
        f.write(b"half a png")
        raise OSError("disk full")

    fig.savefig = failing_savefig
    with pytest.raises(OSError, match="disk full"):
        plotting._finish(plt, fig, p, "again")
    assert p.read_bytes() == before
    assert _leftovers(tmp_path, {"fig.png"}) == []


# ---- baselines.tune and notebooks/build.py --------------------------------------------------------------------
def test_tune_checks_out_before_tuning(tmp_path, monkeypatch, capsys):
    from baselines import tune

    def no_tuning(name):
        raise AssertionError("the tuning started before --out was checked")

    monkeypatch.setattr(tune, "tune", no_tuning)
    for bad in (str(tmp_path), str(tmp_path / "missing" / "gains.json"), ""):
        with pytest.raises(SystemExit) as exc:
            tune.main(["pid", "--out", bad])
        assert exc.value.code == 2
        assert "must be a file in an existing, writable folder" in capsys.readouterr().err


def test_tune_writes_out_atomically(tmp_path, monkeypatch):
    from baselines import tune

    result = {"controller": "pid", "point": [1.0], "gains": {"kp": [1.0]}, "cost": 0.5, "grid_size": 1}
    monkeypatch.setattr(tune, "tune", lambda name, **kw: dict(result))
    out = tmp_path / "gains.json"
    out.write_text("old")
    tune.main(["pid", "--out", str(out)])
    assert json.loads(out.read_text()) == [result]
    assert _leftovers(tmp_path, {"gains.json"}) == []


def _build_module():
    spec = importlib.util.spec_from_file_location("notebooks_build", ROOT / "notebooks" / "build.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_notebook_build_failure_keeps_the_committed_notebook(tmp_path, monkeypatch):
    build = _build_module()
    monkeypatch.setattr(build, "HERE", tmp_path)
    name = "01_paper_reproduction.ipynb"
    (tmp_path / name).write_text("committed")
    build.build([name], execute=False)                   # writes into tmp_path only
    assert json.loads((tmp_path / name).read_text())["cells"]
    (tmp_path / name).write_text("committed")

    def failing_write(nb, f, **kwargs):
        f.write('{"cells": [')
        raise RuntimeError("kernel died")

    monkeypatch.setattr(build.nbformat, "write", failing_write)
    with pytest.raises(RuntimeError):
        build.build([name], execute=False)
    assert (tmp_path / name).read_text() == "committed"
    assert _leftovers(tmp_path, {name}) == []


def test_notebook_build_refuses_unknown_names_before_building(tmp_path, monkeypatch, capsys):
    build = _build_module()
    monkeypatch.setattr(build, "HERE", tmp_path)
    with pytest.raises(SystemExit) as exc:
        build.main(["01_paper_reproduction.ipynb", "../../etc/passwd"])
    assert exc.value.code == 2
    assert "unknown notebooks" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []                # not even the valid one was built


def test_numpy_floats_still_serialise(tmp_path):
    ev = _evaluation()
    ev.to_json(tmp_path / "r.json", settings={"wall": np.float64(1.5)})
    assert json.loads((tmp_path / "r.json").read_text())["settings"]["wall"] == 1.5
