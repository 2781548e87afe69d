"""compare's figures drawn by worker processes (agents/figures.py): the same files as drawing them in the
command's process from the whole evaluation, errors that say what failed, and no figure lost when a worker
dies."""

from __future__ import annotations

import os
import signal
import time

import pytest

import uwmanip_gym  # noqa: F401  (registers the envs)
from agents.figures import FigureError, FigureWorkers, draw, figure_episodes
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
            for proc in pool._procs:
                os.kill(proc.pid, signal.SIGKILL)
            for proc in pool._procs:
                proc.join(timeout=10)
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
    import agents.figures as figures_module

    monkeypatch.setattr(figures_module, "STALL_S", 1.0)
    figure = FIGURES[POS][1]
    expected = draw(figure_episodes(episodes, POS, figure[1], 1), POS, figure)
    t = time.perf_counter()
    with FigureWorkers(2) as pool:
        if not pool.forked:
            pytest.skip("no fork on this platform")
        for proc in pool._procs:
            os.kill(proc.pid, signal.SIGSTOP)
        pool.submit(figure_episodes(episodes, POS, figure[1], 1), POS, figure)
        assert pool.results() == expected
    assert time.perf_counter() - t < 60
