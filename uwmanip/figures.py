"""The figures of ``uwmanip compare``, drawn in worker processes while the evaluation goes on.

Drawing the five figures takes about as long as evaluating every policy (matplotlib's import, layout and PNG
encoding: about 1.5 s of CPU), so the command hands each task's figures to workers as soon as the task is
evaluated; they draw while the next task runs, and the last task's figures are shared between two of them. The
workers are forked at the start (they import matplotlib while the command evaluates; the command itself never
imports it); the command writes the figures into its output folder with the other results, atomically, only
once everything succeeded. Where ``fork`` is not available (Windows, macOS' default), or no worker is left, the
figures are drawn in the command's own process: the files are the same.

Nothing the command reads from a worker can block it: a job and its answer (the PNG bytes, or the traceback)
travel as files in a private temporary folder, each written whole before a fixed-size message of a few bytes
names it on the worker's own pipe; a message that small is written by the kernel in one piece (below
PIPE_BUF), and the command reads it only once :func:`multiprocessing.connection.wait` says it is there, from a
non-blocking pipe. A worker that dies (killed, out of memory; mid-write included) or holds a job for STALL_S
seconds is given up and its job drawn by another worker, or here. The workers die with the command (Linux's
parent-death signal), so a command killed with SIGKILL leaves none behind.

A figure is ``(file name, plotting function, keyword arguments)``; the functions are those of
:mod:`uwmanip_gym.plotting`, called as ``function(evaluation, env_id, None, **kwargs)`` on the episodes the
figure needs (:func:`figure_episodes`: only the trace keys it reads, only its seed's traces).
"""

from __future__ import annotations

import collections
import dataclasses
import itertools
import multiprocessing
import os
import pickle
import shutil
import signal
import struct
import sys
import tempfile
import time
import traceback
from collections.abc import Sequence
from multiprocessing.connection import Connection, wait
from pathlib import Path

from uwmanip_gym.evaluation import EpisodeResult, Evaluation

__all__ = ["Figure", "FigureError", "FigureWorkers", "draw", "figure_episodes"]

STALL_S = 120.0                          # a worker that holds a job this long without answering is given up
_MESSAGE = struct.Struct("!q")           # a job's number: the only thing that goes through a pipe
_PR_SET_PDEATHSIG = 1                    # linux/prctl.h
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


def _die_with_parent(parent: int) -> None:
    """Have the kernel kill this worker when the command's process ends, even by SIGKILL (Linux: prctl's
    PR_SET_PDEATHSIG); a command that ended before that took effect ends the worker here."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):     # no libc to call: the job pipe's end-of-file still ends the worker
            pass
    if os.getppid() != parent:
        os._exit(0)


def _write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` whole or not at all (a worker killed mid-write leaves only a partial file under
    another name, which nobody reads)."""
    partial = path.with_name(f".{path.name}.{os.getpid()}")
    with open(partial, "wb") as f:
        f.write(data)
    os.replace(partial, path)


def _serve(jobs: Connection, answers: Connection, folder: Path, parent: int, inherited: list[Connection]) -> None:
    """A worker: warm up matplotlib, then draw each job named on ``jobs`` until its end-of-file, writing the
    answer into ``folder`` before naming it on ``answers``. It runs at a lower priority than the command, whose
    evaluation is the longer path.

    Args:
        jobs, answers: this worker's ends of its two pipes.
        folder: the pool's private folder, where ``<n>.job`` holds job n and ``<n>.answer`` its answer.
        parent: the command's process id.
        inherited: the command's ends of the pipes (this worker's and the workers forked before it): closed
            here, so that the end-of-file of a job pipe reaches its worker when the command closes or dies.
    """
    _die_with_parent(parent)
    for conn in inherited:
        conn.close()
    try:
        os.nice(5)
    except OSError:
        pass
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot  # noqa: F401  (the import is most of the start-up)

        import uwmanip_gym.plotting  # noqa: F401
        while True:
            try:
                (key,) = _MESSAGE.unpack(jobs.recv_bytes(_MESSAGE.size))
            except EOFError:                      # the pool closed (or the command went away)
                break
            path = folder / f"{key}.job"
            with open(path, "rb") as f:
                job = pickle.load(f)
            path.unlink()
            try:
                answer = ("ok", draw(*job))
            except Exception:                     # report and go on: the command decides
                answer = ("error", traceback.format_exc())
            _write_atomic(folder / f"{key}.answer", pickle.dumps(answer, pickle.HIGHEST_PROTOCOL))
            answers.send_bytes(_MESSAGE.pack(key))
    except (OSError, EOFError, KeyboardInterrupt):
        pass                                      # the command went away or was interrupted: it redraws the job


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


@dataclasses.dataclass
class _Worker:
    """A worker process, the command's ends of its pipes and the job it holds."""

    proc: multiprocessing.process.BaseProcess
    jobs: Connection                      # the command sends job numbers
    answers: Connection                   # the worker names its answers (non-blocking on this side)
    key: int | None = None                # the job it holds
    since: float = 0.0                    # when it got that job (time.monotonic)


class FigureWorkers:
    """Draws figures in forked worker processes (or, where that is unavailable, in this process when the
    results are asked for). ``submit`` does not wait for a worker; ``results`` waits for every figure and
    returns the PNG bytes by file name, raising :class:`FigureError` with the traceback if one failed. A worker
    that dies or holds a job for STALL_S seconds is given up: its job goes to another worker, or is drawn in
    this process when none is left. No read of this process waits on a worker: see the module docstring.

    Args:
        workers: how many processes (default: 2 when this process may use two or more CPUs, else 0); 0 draws
            everything in this process.

    Use as a context manager: leaving it stops the workers and removes their folder.
    """

    def __init__(self, workers: int | None = None):
        self._workers: list[_Worker] = []
        self._jobs: dict[int, tuple] = {}         # number -> job submitted to the workers, not yet answered
        self._pending: collections.deque[int] = collections.deque()   # of those, the ones no worker holds
        self._answers: list[tuple[str, object]] = []
        self._local: list[tuple] = []
        self._ids = itertools.count()
        self._folder: Path | None = None
        n = _default_workers() if workers is None else int(workers)
        if n > 0 and sys.platform.startswith("linux"):
            try:
                ctx = multiprocessing.get_context("fork")
                self._folder = Path(tempfile.mkdtemp(prefix="uwmanip-figures-"))   # mode 0o700: ours only
                for i in range(n):
                    self._workers.append(self._start(ctx, i))
            except (OSError, ValueError):         # no fork here, or no resources for a process: draw here
                self.close()

    def _start(self, ctx, i: int) -> _Worker:
        jobs_r, jobs_w = ctx.Pipe(duplex=False)
        answers_r, answers_w = ctx.Pipe(duplex=False)
        ours = [jobs_w, answers_r] + [c for w in self._workers for c in (w.jobs, w.answers)]
        proc = ctx.Process(target=_serve, args=(jobs_r, answers_w, self._folder, os.getpid(), ours), daemon=True,
                           name=f"uwmanip-figures-{i}")
        try:
            proc.start()
        except BaseException:
            jobs_w.close()
            answers_r.close()
            raise
        finally:
            jobs_r.close()                        # the worker's ends: only the worker holds them
            answers_w.close()
        os.set_blocking(answers_r.fileno(), False)
        os.set_blocking(jobs_w.fileno(), False)   # a full pipe (a stopped worker) is an error, not a wait
        return _Worker(proc, jobs_w, answers_r)

    @property
    def forked(self) -> int:
        """How many worker processes run."""
        return len(self._workers)

    @property
    def pids(self) -> list[int]:
        """The worker processes' ids."""
        return [w.proc.pid for w in self._workers]

    def submit(self, ev: Evaluation, env_id: str, figure: Figure) -> None:
        job = (ev, env_id, figure)
        if not self._workers:
            self._local.append(job)
            return
        key = next(self._ids)
        self._jobs[key] = job
        self._pending.append(key)
        self._pump(0.0)                           # hand it to an idle worker (and take the answers there are)

    # ---- the workers' side ------------------------------------------------------------------------------------
    def _dispatch(self) -> None:
        """Give each idle worker a pending job: its file first, then its number on the worker's pipe."""
        for w in list(self._workers):
            if w.key is not None or not self._pending:
                continue
            key = self._pending.popleft()
            try:
                with open(self._folder / f"{key}.job", "wb") as f:
                    pickle.dump(self._jobs[key], f, pickle.HIGHEST_PROTOCOL)
                w.jobs.send_bytes(_MESSAGE.pack(key))
            except (OSError, pickle.PicklingError):   # the worker died (a broken pipe), or the disk is full
                self._pending.appendleft(key)
                self._give_up(w)
                continue
            w.key, w.since = key, time.monotonic()

    def _take(self, w: _Worker) -> None:
        """Take the answer ``w`` named (its pipe is readable: :func:`wait` said so). The message is a few bytes
        the worker wrote in one piece, so it is there whole; an end-of-file, a short or a wrong message and an
        unreadable answer all mean the worker is gone or broken: it is given up."""
        try:
            (key,) = _MESSAGE.unpack(w.answers.recv_bytes(_MESSAGE.size))
            if key != w.key:
                raise ValueError(f"answer {key} from the worker that holds job {w.key}")
            path = self._folder / f"{key}.answer"
            with open(path, "rb") as f:
                status, payload = pickle.load(f)
            path.unlink()
        except Exception:                         # EOFError, BlockingIOError, struct.error, pickle's, ...
            self._give_up(w)
            return
        self._answers.append((status, payload))
        del self._jobs[key]
        w.key = None

    def _give_up(self, w: _Worker) -> None:
        """Stop ``w`` (dead, stalled or broken) and put its job back first in line."""
        if w.proc.is_alive():
            w.proc.kill()                         # SIGKILL: ends a stopped process too
        w.proc.join(timeout=5.0)
        w.jobs.close()
        w.answers.close()
        self._workers.remove(w)
        if w.key is not None:
            self._pending.appendleft(w.key)

    def _pump(self, timeout: float) -> None:
        """Hand out pending jobs, wait up to ``timeout`` s for answers and take those that came; give up the
        workers that died or stalled; with no worker left, every unanswered job is drawn in this process."""
        self._dispatch()
        busy = [w for w in self._workers if w.key is not None]
        if busy:
            ready = wait([w.answers for w in busy] + [w.proc.sentinel for w in busy], timeout)
            for w in busy:
                if w.answers in ready:
                    self._take(w)
        now = time.monotonic()
        for w in list(self._workers):
            if not w.proc.is_alive() or (w.key is not None and now - w.since > STALL_S):
                self._give_up(w)
        if not self._workers:
            self._local += [self._jobs[key] for key in sorted(self._jobs)]
            self._jobs.clear()
            self._pending.clear()
        self._dispatch()

    def results(self) -> dict[str, bytes]:
        while self._jobs:                         # each round waits at most 0.5 s: nothing here can hang
            self._pump(0.5)
        out: dict[str, bytes] = {}
        errors = []
        for status, payload in self._answers:
            if status == "ok":
                out.update(payload)
            else:
                errors.append(payload)
        self._answers = []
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
        for w in self._workers:
            w.jobs.close()                        # the end-of-file ends the worker
        deadline = time.monotonic() + 5.0
        for w in self._workers:
            w.proc.join(timeout=max(0.0, deadline - time.monotonic()))
            if w.proc.is_alive():                 # busy, stopped or stuck
                w.proc.kill()
                w.proc.join()
            w.answers.close()
        self._workers = []
        if self._folder is not None:              # made by this pool, holding only the jobs and answers
            shutil.rmtree(self._folder, ignore_errors=True)
            self._folder = None

    def __enter__(self) -> "FigureWorkers":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
