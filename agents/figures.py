"""The figures of ``uwmanip compare``, drawn in worker processes while the evaluation goes on.

Drawing the five figures takes about as long as evaluating every policy (matplotlib's import, layout and PNG
encoding: about 1.5 s of CPU), so the command hands each task's figures to workers as soon as the task is
evaluated; they draw while the next task runs, and the last task's figures are shared between two of them. The
workers are forked at the start (they import matplotlib while the command evaluates; the command itself never
imports it) and return each figure as PNG bytes; the command writes them into its output folder with the other
results, atomically, only once everything succeeded. Where ``fork`` is not available (Windows, macOS' default),
a worker cannot start or dies, the figures are drawn in the command's own process: the files are the same.

A figure is ``(file name, plotting function, keyword arguments)``; the functions are those of
:mod:`uwmanip_gym.plotting`, called as ``function(evaluation, env_id, None, **kwargs)`` on the episodes the
figure needs (:func:`figure_episodes`: only the trace keys it reads, only its seed's traces).
"""

from __future__ import annotations

import dataclasses
import itertools
import multiprocessing
import os
import queue
import sys
import time
import traceback
from collections.abc import Sequence

from uwmanip_gym.evaluation import EpisodeResult, Evaluation

__all__ = ["Figure", "FigureError", "FigureWorkers", "draw", "figure_episodes"]

STALL_S = 120.0                          # no answer from the workers for this long: draw the rest here
Figure = tuple[str, str, dict]           # (file name, uwmanip_gym.plotting function, its keyword arguments)


class FigureError(RuntimeError):
    """A figure could not be drawn (the message holds the traceback)."""


def figure_episodes(episodes: Sequence[EpisodeResult], env_id: str, function: str,
                    seed: int | None = None) -> Evaluation:
    """What the plotting ``function`` needs of ``episodes`` for ``env_id``: every episode (so that the policies
    keep their order and colours), with the traces of that env (and of ``seed``, if given) only, cut to the keys
    the function reads."""
    from uwmanip_gym.plotting import TRACE_KEYS_READ

    keys = TRACE_KEYS_READ[function]

    def trimmed(e: EpisodeResult) -> EpisodeResult:
        if e.trace is None or e.env_id != env_id or (seed is not None and e.seed != seed):
            return dataclasses.replace(e, trace=None)
        return dataclasses.replace(e, trace={k: e.trace[k] for k in keys if k in e.trace})

    return Evaluation([trimmed(e) for e in episodes])


def draw(ev: Evaluation, env_id: str, figure: Figure) -> dict[str, bytes]:
    """One figure as {file name: PNG bytes}, drawn in this process."""
    import matplotlib

    matplotlib.use("Agg")                          # files only, no window
    import uwmanip_gym.plotting as plots

    name, function, kwargs = figure
    return {name: plots.to_png(getattr(plots, function)(ev, env_id, None, **kwargs))}


def _serve(jobs, results) -> None:
    """A worker: warm up matplotlib, then draw each (id, job) received until None. It runs at a lower
    priority than the command, whose evaluation is the longer path."""
    try:
        os.nice(5)
    except OSError:
        pass
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot  # noqa: F401  (the import is most of the start-up)

        import uwmanip_gym.plotting  # noqa: F401
        while (item := jobs.get()) is not None:
            key, job = item
            try:
                results.put((key, "ok", draw(*job)))
            except Exception:                     # report and go on: the command decides
                results.put((key, "error", traceback.format_exc()))
    except (EOFError, KeyboardInterrupt, BrokenPipeError):
        pass                                      # the command went away or was interrupted
    finally:
        results.close()
        results.join_thread()                     # what was put reaches the command before the process ends


def _available_cpus() -> int:
    """The CPUs this process may run on (its affinity, e.g. under taskset or a container's cpuset)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def _default_workers() -> int:
    """Two workers when there is a second CPU for them; none on one CPU (drawing in the command's own process
    is then as fast, without the copies)."""
    return 2 if _available_cpus() >= 2 else 0


class FigureWorkers:
    """Draws figures in forked worker processes (or, where that is unavailable, in this process when the
    results are asked for). ``submit`` returns at once (a background thread sends the data); ``results``
    waits for every figure and returns the PNG bytes by file name, raising :class:`FigureError` with the
    traceback if one failed. If a worker dies, the figures not yet answered are drawn in this process.

    Args:
        workers: how many processes (default: 2 when this process may use two or more CPUs, else 0); 0 draws
            everything in this process.

    Use as a context manager: leaving it stops the workers.
    """

    def __init__(self, workers: int | None = None):
        self._procs: list = []
        self._sent: dict[int, tuple] = {}         # id -> job sent to the workers, not yet answered
        self._local: list[tuple] = []
        self._ids = itertools.count()
        n = _default_workers() if workers is None else int(workers)
        if n > 0 and sys.platform.startswith("linux"):
            try:
                ctx = multiprocessing.get_context("fork")
                self._jobs, self._results = ctx.Queue(), ctx.Queue()
                for i in range(n):
                    proc = ctx.Process(target=_serve, args=(self._jobs, self._results), daemon=True,
                                       name=f"uwmanip-figures-{i}")
                    proc.start()
                    self._procs.append(proc)
            except (OSError, ValueError):         # no fork here, or no resources for a process: draw here
                self.close()

    @property
    def forked(self) -> int:
        """How many worker processes run."""
        return len(self._procs)

    def submit(self, ev: Evaluation, env_id: str, figure: Figure) -> None:
        job = (ev, env_id, figure)
        if any(p.is_alive() for p in self._procs):
            key = next(self._ids)
            self._jobs.put((key, job))
            self._sent[key] = job
        else:
            self._local.append(job)

    def _answers(self) -> list[tuple[str, object]]:
        """The workers' answers. If a worker died (killed, out of memory), the pool is given up: the job it held
        is lost and a queue a process died in may be broken, so every unanswered job moves to the local list;
        so it does if no answer came for STALL_S seconds (a figure takes about a second)."""
        answers = []
        last = time.monotonic()
        while self._sent:
            try:
                key, status, payload = self._results.get(timeout=0.5)
            except queue.Empty:
                if not all(p.is_alive() for p in self._procs) or time.monotonic() - last > STALL_S:
                    self._local += list(self._sent.values())
                    self._sent.clear()
                continue
            last = time.monotonic()
            if self._sent.pop(key, None) is not None:
                answers.append((status, payload))
        return answers

    def results(self) -> dict[str, bytes]:
        out: dict[str, bytes] = {}
        errors = []
        for status, payload in self._answers():
            if status == "ok":
                out.update(payload)
            else:
                errors.append(payload)
        for job in self._local:
            try:
                out.update(draw(*job))
            except Exception:
                errors.append(traceback.format_exc())
        self._local = []
        if errors:
            raise FigureError("a figure could not be drawn:\n" + "\n".join(errors))
        return out

    def close(self) -> None:
        if not self._procs:
            return
        for proc in self._procs:
            if proc.is_alive():
                self._jobs.put(None)
        deadline = time.monotonic() + 5.0
        for proc in self._procs:
            proc.join(timeout=max(0.0, deadline - time.monotonic()))
            if proc.is_alive():                   # stuck (on a queue a killed worker left locked, or stopped)
                proc.kill()
                proc.join()
        self._jobs.close()
        self._jobs.cancel_join_thread()
        self._results.close()
        self._procs = []

    def __enter__(self) -> "FigureWorkers":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
