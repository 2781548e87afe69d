"""compare's figures drawn by worker processes (uwmanip/figures.py): the same files as drawing them in the
command's process from the whole evaluation, errors that say what failed, and no figure lost when a worker
dies."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

import uwmanip_gym  # noqa: F401  (registers the envs)
from uwmanip.figures import FigureError, FigureWorkers, draw, figure_episodes
from baselines import CONTROLLERS
from uwmanip_gym.evaluation import evaluate

TRACK = "UWManip-Track-v0"
POS = "UWManip-Position-v0"
FIGURES = {TRACK: [("j.png", "plot_joint_errors", {}), ("t.png", "plot_torques", {"seed": 1}),
                   ("p.png", "plot_tip_paths", {"seed": 1})],
           POS: [("pj.png", "plot_joint_errors", {}), ("pt.png", "plot_torques", {"seed": 1})]}


@pytest.fixture(scope="module")
def episodes():
    policies = {name: CONTROLLERS[name].from_env for name in ("PID", "TSMC+DOB")}
    out = []
    for env_id in (POS, TRACK):
        out += evaluate(policies, env_id, [1, 2, 3], env_kwargs={"dt": 0.05}, progress=False,
                        keep_traces=[1, 2]).episodes
    return out


def _gone(pid: int) -> bool:
    """Whether process ``pid`` has ended (a zombie nobody reaped has ended too)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] in ("Z", "X")
    except FileNotFoundError:
        return True
    except OSError:                                       # no /proc: ask the kernel
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        return False


def _wait_until_gone(pid: int, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while not _gone(pid):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


def _within(seconds: float, fn):
    """fn() in a daemon thread: its result, or a test failure if it has not returned after ``seconds`` (a hang
    then fails the test instead of blocking the session)."""
    out: dict = {}

    def run():
        try:
            out["value"] = fn()
        except BaseException as exc:  # noqa: BLE001  (re-raised in the test's thread)
            out["error"] = exc
    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    thread.join(seconds)
    if thread.is_alive():
        pytest.fail(f"still blocked after {seconds} s")
    if "error" in out:
        raise out["error"]
    return out["value"]


def _whole_evaluation_figure(episodes, env_id, figure) -> bytes:
    """The figure as compare drew it before the workers: from the whole evaluation, in this process."""
    import matplotlib

    matplotlib.use("Agg")
    import uwmanip_gym.plotting as plots
    from uwmanip_gym.evaluation import Evaluation

    name, function, kwargs = figure
    return plots.to_png(getattr(plots, function)(Evaluation(list(episodes)), env_id, None, **kwargs))


def test_figure_episodes_keep_every_episode_and_only_the_traces_a_figure_reads(episodes):
    ev = figure_episodes(episodes, TRACK, "plot_torques", seed=1)
    assert [(e.policy, e.env_id, e.seed) for e in ev.episodes] == [(e.policy, e.env_id, e.seed) for e in episodes]
    assert [e.metrics for e in ev.episodes] == [e.metrics for e in episodes]
    traced = [e for e in ev.episodes if e.trace is not None]
    assert {(e.env_id, e.seed) for e in traced} == {(TRACK, 1)}
    assert all(set(e.trace) == {"t", "tau"} for e in traced)
    assert all(e.trace is not None for e in episodes if e.seed in (1, 2)), "the originals are not touched"
    ev = figure_episodes(episodes, POS, "plot_joint_errors")
    assert {(e.env_id, e.seed) for e in ev.episodes if e.trace is not None} == {(POS, 1), (POS, 2)}


@pytest.mark.parametrize("workers", [2, 0], ids=["forked", "in-process"])
def test_the_workers_draw_the_files_compare_drew_before(episodes, workers):
    """Byte for byte the PNG of each figure drawn from the whole evaluation (so cutting the episodes down to
    what a figure reads changes nothing), whether forked or drawn in this process."""
    with FigureWorkers(workers) as pool:
        assert pool.forked == (workers if os.name == "posix" and os.uname().sysname == "Linux" else 0)
        for env_id, figures in FIGURES.items():
            for figure in figures:
                pool.submit(figure_episodes(episodes, env_id, figure[1], figure[2].get("seed")), env_id, figure)
        pngs = pool.results()
    assert sorted(pngs) == sorted(f[0] for figures in FIGURES.values() for f in figures)
    for env_id, figures in FIGURES.items():
        for figure in figures:
            assert pngs[figure[0]][:8] == b"\x89PNG\r\n\x1a\n"
            assert pngs[figure[0]] == _whole_evaluation_figure(episodes, env_id, figure), figure[0]


def test_a_failing_figure_is_an_error_with_its_traceback_and_the_others_still_come(episodes):
    with FigureWorkers(1) as pool:
        pool.submit(figure_episodes(episodes, TRACK, "plot_torques", 1), TRACK, ("ok.png", "plot_torques",
                                                                                 {"seed": 1}))
        pool.submit(figure_episodes(episodes, TRACK, "plot_torques", 1), TRACK, ("bad.png", "plot_torques",
                                                                                 {"seed": 1, "colour": "red"}))
        with pytest.raises(FigureError, match="(?s)could not be drawn.*Traceback.*colour"):
            pool.results()
    with pytest.raises(FigureError, match="colour"):
        with FigureWorkers(0) as pool:
            pool.submit(figure_episodes(episodes, TRACK, "plot_torques", 1), TRACK,
                        ("bad.png", "plot_torques", {"seed": 1, "colour": "red"}))
            pool.results()


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL")
@pytest.mark.parametrize("when", ["before", "after"])
def test_no_figure_is_lost_when_the_workers_die(episodes, when):
    """Killed before the jobs are submitted, or right after: results() still returns every figure (drawn in
    this process) instead of waiting forever or dropping one."""
    figure = FIGURES[TRACK][1]
    expected = draw(figure_episodes(episodes, TRACK, figure[1], 1), TRACK, figure)
    with FigureWorkers(2) as pool:
        if not pool.forked:
            pytest.skip("no fork on this platform")

        def kill():
            for pid in pool.pids:
                os.kill(pid, signal.SIGKILL)
            for pid in pool.pids:
                _wait_until_gone(pid)
        if when == "before":
            kill()
        pool.submit(figure_episodes(episodes, TRACK, figure[1], 1), TRACK, figure)
        if when == "after":
            kill()
        t = time.perf_counter()
        assert pool.results() == expected
        assert time.perf_counter() - t < 60


@pytest.mark.skipif(not hasattr(signal, "SIGSTOP"), reason="needs SIGSTOP")
def test_stalled_workers_are_given_up(episodes, monkeypatch):
    """Workers that live but never answer (stopped here): after STALL_S the figures are drawn in this process,
    and leaving the pool does not hang on them."""
    import uwmanip.figures as figures_module

    monkeypatch.setattr(figures_module, "STALL_S", 1.0)
    figure = FIGURES[POS][1]
    expected = draw(figure_episodes(episodes, POS, figure[1], 1), POS, figure)
    t = time.perf_counter()
    with FigureWorkers(2) as pool:
        if not pool.forked:
            pytest.skip("no fork on this platform")
        for pid in pool.pids:
            os.kill(pid, signal.SIGSTOP)
        pool.submit(figure_episodes(episodes, POS, figure[1], 1), POS, figure)
        assert pool.results() == expected
    assert time.perf_counter() - t < 60


def _pid_of(path: Path, timeout: float = 60.0) -> int:
    """The process id a worker wrote into ``path`` (waiting for the file)."""
    deadline = time.monotonic() + timeout
    while not (path.exists() and path.read_text().strip()):
        assert time.monotonic() < deadline, f"no worker wrote {path}"
        time.sleep(0.05)
    return int(path.read_text())


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL")
def test_a_worker_killed_after_drawing_a_big_figure_does_not_block_the_command(episodes, tmp_path, monkeypatch):
    """The figure (over 200 KB: more than a pipe holds) is drawn, the worker is killed while it hands the
    figure over and the command is not reading yet: results() still returns the same bytes (drawn again)
    instead of blocking for good in the middle of a read (issue 19, item 4)."""
    import uwmanip.figures as figures_module

    figure = FIGURES[TRACK][1]
    ev = figure_episodes(episodes, TRACK, figure[1], 1)
    expected = draw(ev, TRACK, figure)
    assert len(expected[figure[0]]) > 100_000
    drawn = tmp_path / "drawn"

    def draw_and_tell(*job):                              # runs in the worker (forked after the patch)
        out = draw(*job)
        drawn.write_text(str(os.getpid()))
        return out
    monkeypatch.setattr(figures_module, "draw", draw_and_tell)
    with FigureWorkers(1) as pool:
        if not pool.forked:
            pytest.skip("no fork on this platform")
        pool.submit(ev, TRACK, figure)
        pid = _pid_of(drawn)
        time.sleep(1.0)                                   # handing the figure over (or done with it)
        os.kill(pid, signal.SIGKILL)
        assert _within(60, pool.results) == expected


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL")
def test_a_worker_killed_mid_write_of_its_answer_costs_nothing_but_time(episodes, tmp_path, monkeypatch):
    """A worker killed halfway through writing a big figure's answer: the half-written file is never read, the
    other worker draws the figure again, the bytes are the same."""
    import uwmanip.figures as figures_module

    real_write = figures_module._write_atomic
    marker = tmp_path / "killed"

    def write_half_then_die(path, data):                  # in the workers: the first answer written dies halfway
        try:
            fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            return real_write(path, data)
        os.write(fd, str(os.getpid()).encode())
        os.close(fd)
        with open(path.with_name(f".{path.name}.{os.getpid()}"), "wb") as f:
            f.write(data[:len(data) // 2])
            f.flush()
            os.kill(os.getpid(), signal.SIGKILL)
    monkeypatch.setattr(figures_module, "_write_atomic", write_half_then_die)
    jobs = [(env_id, figure) for env_id, figures in FIGURES.items() for figure in figures]
    with FigureWorkers(2) as pool:
        if not pool.forked:
            pytest.skip("no fork on this platform")
        for env_id, figure in jobs:
            pool.submit(figure_episodes(episodes, env_id, figure[1], figure[2].get("seed")), env_id, figure)
        pngs = _within(120, pool.results)
        assert marker.exists() and _gone(int(marker.read_text()))
        assert pool.forked == 1                           # the other one drew the rest
    for env_id, figure in jobs:
        assert pngs[figure[0]] == _whole_evaluation_figure(episodes, env_id, figure), figure[0]


_ORPHAN_SCRIPT = textwrap.dedent("""
    import sys, time
    from uwmanip.figures import FigureWorkers

    pool = FigureWorkers(2)
    print(" ".join(str(p) for p in pool.pids), pool._folder, flush=True)
    time.sleep(float(sys.argv[1]))
""")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the workers are forked on Linux only")
@pytest.mark.parametrize("how", ["SIGKILL", "SIGTERM"])
def test_the_workers_end_with_the_command(how):
    """A command killed (SIGKILL: no clean-up runs) leaves no worker behind."""
    proc = subprocess.Popen([sys.executable, "-c", _ORPHAN_SCRIPT, "300"], stdout=subprocess.PIPE, text=True,
                            cwd=Path(__file__).resolve().parents[1])
    folder = None
    try:
        *pids, folder = proc.stdout.readline().split()
        assert len(pids) == 2
        time.sleep(0.5)                                   # the workers are set up (matplotlib's import)
        proc.send_signal(getattr(signal, how))
        proc.wait(timeout=30)
        assert all(_wait_until_gone(int(pid)) for pid in pids), "a worker outlived the command"
    finally:
        proc.kill()
        proc.wait()
        if folder is not None:                            # the pool's folder: a killed command cannot remove it
            shutil.rmtree(folder, ignore_errors=True)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the workers are forked on Linux only")
def test_compare_finishes_with_the_same_figures_when_a_worker_dies_mid_write(tmp_path, monkeypatch):
    """`uwmanip compare` whose first figure worker is killed halfway through writing a figure: the command
    finishes, and its figures are byte for byte those it draws without workers."""
    import uwmanip.figures as figures_module
    from uwmanip import cli

    real_write = figures_module._write_atomic
    marker = tmp_path / "killed"

    def write_half_then_die(path, data):
        try:
            os.close(os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            return real_write(path, data)
        with open(path.with_name(f".{path.name}.{os.getpid()}"), "wb") as f:
            f.write(data[:len(data) // 2])
            f.flush()
            os.kill(os.getpid(), signal.SIGKILL)
    argv = ["compare", "--seeds", "1", "--tasks", "track", "--policies", "PID", "TSMC+DOB", "--no-progress"]
    monkeypatch.setattr(figures_module, "_write_atomic", write_half_then_die)
    monkeypatch.setattr(figures_module, "_default_workers", lambda: 2)
    assert _within(300, lambda: cli.main(argv + ["--out", str(tmp_path / "killed_run")])) == 0
    assert marker.exists()
    monkeypatch.setattr(figures_module, "_default_workers", lambda: 0)
    assert cli.main(argv + ["--out", str(tmp_path / "here")]) == 0
    names = sorted(p.name for p in (tmp_path / "here").glob("fig_*.png"))
    assert names == sorted(p.name for p in (tmp_path / "killed_run").glob("fig_*.png")) and len(names) == 3
    for name in names:
        assert (tmp_path / "killed_run" / name).read_bytes() == (tmp_path / "here" / name).read_bytes(), name
