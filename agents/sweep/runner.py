"""The sweep on Ray Tune: one Tune trial per :class:`~agents.sweep.spec.TrialSpec`, locally or on a cluster.

Without an address Ray starts in this process on this machine (loopback only, no usage statistics); with one
(``auto``, ``ray://host:10001``, ``host:port``) the driver joins that cluster. Tune keeps its state in
``DIR/tune`` (or ``storage``), which is what ``resume=True`` restores: finished trials are never rerun.

A trial reports its validation evaluations to Tune as it trains (the learning curve) and its mean metrics at
the end, with its folder (:mod:`agents.sweep.trial`) as the checkpoint; the driver then copies each folder to
``DIR/trials/<key>/`` and writes the report (:mod:`agents.sweep.report`). A failed trial is reported with its
error; the others go on.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import shutil
import signal
import socket
import tempfile
import threading
import time
import uuid
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from agents.sweep.spec import SweepSpec, TrialSpec, load_spec
from agents.sweep.trial import TRIAL_FILE

__all__ = ["SweepError", "SweepResult", "TrialOutcome", "default_out", "describe", "run_sweep"]

STATE_DIR = "tune"
SWEEP_FILE = "sweep.json"
TRIALS_DIR = "trials"
# Unless the user set them: no usage statistics (set before Ray starts); and, while the local in-process Ray
# starts, loopback only (Ray then takes 127.0.0.1 as its node address rather than the machine's interface).
USAGE_VAR = "RAY_USAGE_STATS_ENABLED"
LOOPBACK_VAR = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"
# How long the driver waits for a cluster at --address to answer (Ray itself retries for minutes).
CONNECT_TIMEOUT = 10.0


class SweepError(RuntimeError):
    """The sweep cannot start or continue (bad --out, nothing to resume, spec changed, too few CPUs...)."""


@dataclass
class TrialOutcome:
    """What became of one trial: status "completed", "failed" (with error) or "unfinished"."""

    trial: TrialSpec
    status: str
    error: str | None = None
    info: dict[str, Any] = field(default_factory=dict)       # trial.json of a completed trial
    episodes: list[dict[str, Any]] = field(default_factory=list)
    folder: Path | None = None


@dataclass
class SweepResult:
    """The outcome of :func:`run_sweep`.

    Attributes:
        out: the output folder.
        trials: one outcome per trial, in the spec's order.
        summary: the rows of summary.csv.
        interrupted: some trials are unfinished (the sweep was stopped): continue with resume=True.
    """

    out: Path
    spec: SweepSpec
    trials: list[TrialOutcome]
    summary: list[dict[str, Any]]

    @property
    def interrupted(self) -> bool:
        return any(t.status == "unfinished" for t in self.trials)

    @property
    def failed(self) -> list[TrialOutcome]:
        return [t for t in self.trials if t.status == "failed"]


def default_out(spec: SweepSpec) -> Path:
    return Path("results") / "sweeps" / spec.name


# ---- Ray, imported only here and only when a sweep runs ---------------------------------------------------------
def _tune_api():
    """ray.tune's names for report, Checkpoint, RunConfig, FailureConfig, CheckpointConfig (in Ray releases
    before Tune had its own, they live in ray.train)."""
    from ray import tune

    if hasattr(tune, "Checkpoint") and hasattr(tune, "RunConfig"):
        return tune, tune.report, tune.Checkpoint, tune.RunConfig, tune.FailureConfig, tune.CheckpointConfig
    from ray import train

    return tune, train.report, train.Checkpoint, train.RunConfig, train.FailureConfig, train.CheckpointConfig


def _restored_checkpoint():
    """The checkpoint Tune restored the running trial from (None for a trial that starts afresh)."""
    from ray import tune

    if hasattr(tune, "Checkpoint") and hasattr(tune, "RunConfig"):      # the same API as _tune_api's
        return tune.get_checkpoint()
    from ray import train

    return train.get_checkpoint()


def _trainable(config: dict[str, Any], trials: dict[str, dict] | None = None) -> None:
    """The Tune function trainable: run the trial ``trials[config["trial"]]``, report the learning curve as it
    goes and the trial's folder at the end. (Tune's config holds only the trial's key, so its tables stay
    readable; the trials' configs reach the workers through ``tune.with_parameters``.)

    A trial restored with a checkpoint had finished: its only checkpoint is its folder, reported at the end. (A
    Ctrl-C between that report and Tune's record of the trial's end leaves it unfinished for Tune.) Its result is
    reported again rather than the trial run again, so that a resume keeps it as it was."""
    _, report, Checkpoint, *_ = _tune_api()
    done = _restored_checkpoint()
    if done is not None:
        with done.as_directory() as d:
            summary = json.loads((Path(d) / TRIAL_FILE).read_text())["summary"]
        report({"phase": "evaluation", **summary}, checkpoint=done)
        return
    import ray

    from agents.sweep.trial import execute_trial

    trial = TrialSpec.from_config(trials[config["trial"]])
    node_id = ray.get_runtime_context().get_node_id()
    node_ip = ray.util.get_node_ip_address()
    folder = Path(tempfile.mkdtemp(prefix=f"uwmanip-sweep-{trial.key[:40]}-"))
    try:
        def on_evaluation(row: dict) -> None:
            report({"phase": "train", **{k: float(v) for k, v in row.items()}})

        summary = execute_trial(trial, folder, node_id=node_id, node_ip=node_ip, on_evaluation=on_evaluation)
        report({"phase": "evaluation", **summary},
               checkpoint=Checkpoint.from_directory(str(folder)))
    finally:
        shutil.rmtree(folder, ignore_errors=True)       # Tune has copied it to the storage by now


def _trial_name(trial) -> str:
    return trial.config["trial"]


def _trial_dirname(trial) -> str:
    return f"{trial.config['trial'][:100]}_{trial.trial_id}"


@contextlib.contextmanager
def _loopback():
    """While the local Ray starts: node address 127.0.0.1, so that it listens on loopback only (unless the user
    set RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER). Ray reads the variable when it is imported, and the processes it
    starts read it from the environment; both are restored afterwards, so that a later connection of this
    process to a real cluster takes the machine's address again."""
    given = os.environ.get(LOOPBACK_VAR)
    if given is not None and given != "0":
        yield
        return
    os.environ[LOOPBACK_VAR] = "0"
    try:
        from ray._private import ray_constants      # where Ray keeps what it read at import (Ray 2.x)
    except ImportError:
        ray_constants = None
    previous = getattr(ray_constants, "ENABLE_RAY_CLUSTER", None)
    if previous is not None:
        ray_constants.ENABLE_RAY_CLUSTER = False
    try:
        yield
    finally:
        if previous is not None:
            ray_constants.ENABLE_RAY_CLUSTER = previous
        if given is None:
            os.environ.pop(LOOPBACK_VAR, None)


def _endpoint(address: str) -> tuple[str, int] | None:
    """The host and port that --address names: HOST:PORT, ray://HOST:PORT, or for "auto" the cluster Ray finds
    on this machine (None: Ray is to start one, as for "local")."""
    text = address
    if address in ("auto", "local"):
        from ray._private.services import canonicalize_bootstrap_address

        try:
            text = canonicalize_bootstrap_address(address)
        except ConnectionError:
            raise SweepError(f"--address {address}: no running Ray cluster found on this machine; start one "
                             "(ray start --head) or give its HOST:PORT") from None
        if text is None:
            return None
    host, sep, port = text.removeprefix("ray://").rpartition(":")
    host = host.strip("[]")                          # an IPv6 address: [::1]:6379
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise SweepError(f"--address must be auto, HOST:PORT or ray://HOST:PORT, got {address[:200]!r}")
    return host, int(port)


def _wait_for_cluster(address: str, timeout: float) -> None:
    """Wait at most timeout seconds for the cluster at address to accept a connection (ray.init would retry for
    minutes against an address where nothing listens)."""
    endpoint = _endpoint(address)
    if endpoint is None:
        return
    deadline = time.monotonic() + timeout
    while True:
        left = deadline - time.monotonic()
        try:
            with socket.create_connection(endpoint, timeout=max(0.1, min(2.0, left))):
                return
        except OSError as exc:
            error = exc.strerror or type(exc).__name__
        if time.monotonic() >= deadline:
            host, port = endpoint
            raise SweepError(f"--address {address}: no Ray cluster answers at {host}:{port} ({error}; waited "
                             f"{timeout:g} s); start it (ray start --head --port={port}) or check the address")
        time.sleep(min(0.25, max(0.0, deadline - time.monotonic())))


def _start_ray(address: str | None, cpus: int, quiet: bool, connect_timeout: float = CONNECT_TIMEOUT):
    """Connect to (or start) Ray; returns whether this call started it. quiet: no worker output here.
    connect_timeout: how long a cluster at address may take to answer."""
    os.environ.setdefault(USAGE_VAR, "0")
    import ray

    if ray.is_initialized():                         # a session the caller opened (a test, a notebook)
        started = False
    elif address is None:
        with _loopback():
            # "local": a Ray of this process's own; with no address ray.init joins the newest cluster on the
            # machine (RAY_ADDRESS, /tmp/ray/ray_current_cluster), whoever started it, and dies with it
            ray.init(address="local", include_dashboard=False, logging_level="WARNING", log_to_driver=not quiet)
        started = True
    else:
        _wait_for_cluster(address, connect_timeout)
        try:
            ray.init(address=address, logging_level="WARNING", log_to_driver=not quiet)
        except (OSError, RuntimeError, ValueError) as exc:       # ConnectionError, a version mismatch...
            text = str(exc).strip() or type(exc).__name__
            raise SweepError(f"--address {address}: cannot join the Ray cluster: {text[:500]}") from None
        started = True
    have = ray.cluster_resources().get("CPU", 0)
    if address is None and have < cpus:            # (a cluster may scale up when Tune asks for more)
        if started:
            ray.shutdown()
        raise SweepError(f"cpus_per_trial is {cpus}, but this machine's Ray has {have:g} CPUs: no trial could "
                         "start; lower cpus_per_trial or run on a cluster (--address)")
    return started


@contextlib.contextmanager
def _quiet_imports():
    """In a notebook, Ray's modules note when they load that ipywidgets is missing (INFO), and tqdm.auto, which
    Ray imports, warns about it: neither is about the sweep."""
    widgets = logging.getLogger("ray.widgets.util")
    level = widgets.level
    widgets.setLevel(logging.WARNING)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="IProgress not found")
            yield
    finally:
        widgets.setLevel(level)


@contextlib.contextmanager
def _signal_handlers_kept():
    """Tune installs its own SIGINT (Ctrl-C: stop and save) and SIGUSR1 handlers and leaves them installed after
    the run; put the caller's back, so that a later Ctrl-C in this process (e.g. ``uwmanip train``'s, or a
    notebook's interrupt) reaches its own handler."""
    names = [n for n in ("SIGINT", "SIGUSR1") if hasattr(signal, n)]
    main = threading.current_thread() is threading.main_thread()
    saved = {n: signal.getsignal(getattr(signal, n)) for n in names} if main else {}
    try:
        yield
    finally:
        for n, handler in saved.items():
            if handler is not None:
                signal.signal(getattr(signal, n), handler)


@contextlib.contextmanager
def _quiet_tune(quiet: bool):
    """With verbose 0, Tune's legacy console output, which prints nothing at that level (the newer one still
    prints its banner)."""
    previous = os.environ.get("RAY_AIR_NEW_OUTPUT")
    if quiet:
        os.environ["RAY_AIR_NEW_OUTPUT"] = "0"
    try:
        yield
    finally:
        if quiet:
            if previous is None:
                os.environ.pop("RAY_AIR_NEW_OUTPUT", None)
            else:
                os.environ["RAY_AIR_NEW_OUTPUT"] = previous


def _silent_reporter(tune):
    """A progress reporter that reports nothing (in a notebook, Tune's own shows an empty table even at
    verbose 0)."""

    class Silent(tune.ProgressReporter):
        def should_report(self, trials, done=False):
            return False

        def report(self, trials, done, *sys_info):
            pass

    return Silent()


# ---- the driver ---------------------------------------------------------------------------------------------
def _storage(storage: str | None) -> str | None:
    """--storage as sweep.json keeps it: a local path made absolute (a resume from another folder must find the
    same state), a URI as given without a trailing '/'."""
    if storage is None:
        return None
    if "://" in storage:
        return storage.rstrip("/")
    return str(Path(storage).expanduser().resolve())


def _local(storage: str) -> Path | None:
    """The folder of a local storage (a path or file:// URI), None for another file system (s3://, ...)."""
    if storage.startswith("file://"):
        return Path(storage[len("file://"):])
    return None if "://" in storage else Path(storage)


def _read_sweep_file(path: Path) -> dict[str, Any]:
    try:
        stored = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise SweepError(f"--resume: cannot read {path}: {str(exc)[:200]}") from None
    if not isinstance(stored, dict):
        raise SweepError(f"--resume: {path} is not a sweep's {SWEEP_FILE}")
    return stored


def _trial_info(folder: Path) -> dict[str, Any] | None:
    """A trial folder's trial.json, or None when it has none that reads as one."""
    try:
        info = json.loads((folder / TRIAL_FILE).read_text())
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    return info if isinstance(info, dict) else None


def _is_trial_folder(folder: Path, trial: TrialSpec) -> bool:
    """folder holds this trial's trial.json (written by the sweep: the config matches the trial's exactly)."""
    info = _trial_info(folder)
    return folder.is_dir() and not folder.is_symlink() and info is not None \
        and info.get("config") == json.loads(json.dumps(trial.to_config()))


def _check_trial_folders(out: Path, trials: list[TrialSpec]) -> None:
    """Refuse a resume whose DIR/trials/<key> folders are not the sweep's (it would replace them)."""
    for t in trials:
        folder = out / TRIALS_DIR / t.key
        if (folder.exists() or folder.is_symlink()) and not _is_trial_folder(folder, t):
            raise SweepError(f"--resume: {folder} is not a folder this sweep wrote for trial {t.key} (its "
                             f"{TRIAL_FILE} is missing or another's); move it away, the sweep never replaces "
                             "what it did not write")


def _check_out(out: Path, resume: bool, spec: SweepSpec, storage: str | None = None) -> dict[str, Any] | None:
    """Refuse an --out that is a file, holds another sweep (without resume), is not empty (without resume: a
    new sweep writes only into a new or empty folder), or holds none or another spec's (with resume), and a
    --storage that holds another sweep's state or is not the one the resumed sweep keeps its state in; returns
    the stored sweep.json when resuming. Nothing is created."""
    if out.exists() and not out.is_dir():
        raise SweepError(f"--out {str(out)!r} exists and is not a folder")
    probe = out
    while not probe.exists():                      # the folder it would be created in
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise SweepError(f"--out {str(out)!r}: cannot create or write files in {probe}")
    sweep_file = out / SWEEP_FILE
    if resume:
        if not sweep_file.is_file():
            raise SweepError(f"--resume: {out} holds no sweep to resume (no {SWEEP_FILE}); run it without "
                             "--resume first")
        stored = _read_sweep_file(sweep_file)
        if stored.get("fingerprint") != spec.fingerprint():
            raise SweepError(f"--resume: the spec differs from the one the sweep in {out} was started with "
                             f"({out / 'spec.yml'}); resume with that spec, or start the new one in another --out")
        kept = stored.get("storage")
        if storage is not None and _storage(storage) != _storage(kept if kept is not None else str(out)):
            raise SweepError(f"--resume: the sweep in {out} keeps its Tune state in "
                             f"{kept if kept is not None else out}, not in {storage}; leave out --storage (the "
                             "sweep's own is used)")
        _check_trial_folders(out, spec.trials())
        return stored
    if sweep_file.exists() or (out / STATE_DIR).exists():
        raise SweepError(f"{out} already holds a sweep; pass --resume to continue it, or choose another --out "
                         "(nothing was changed)")
    if out.is_dir() and any(out.iterdir()):
        raise SweepError(f"--out {out} is not empty and holds no sweep; a new sweep starts in a new or empty "
                         "folder (nothing was changed): choose another --out")
    local = _local(storage) if storage is not None else None
    if local is not None and (local / STATE_DIR).exists():
        raise SweepError(f"--storage {storage} already holds Tune state ({local / STATE_DIR}), another "
                         "sweep's; choose another --storage (nothing was changed)")
    return None


def _write_start(out: Path, spec: SweepSpec, storage: str | None) -> None:
    import yaml

    from uwmanip_gym.atomic import atomic_write_text

    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "spec.yml", yaml.safe_dump(spec.source, sort_keys=False))
    atomic_write_text(out / SWEEP_FILE, json.dumps({"name": spec.name, "started": time.time(), "storage": storage,
                                                    "trials": [t.key for t in spec.trials()],
                                                    "fingerprint": spec.fingerprint()}, indent=1))


def _foreign(dst: Path, src: Path, trial: TrialSpec) -> list[str]:
    """What in the trial folder dst the sweep did not write ([]: dst is an earlier copy of this trial's folder:
    its trial.json is this trial's, and the new copy src has every file and folder it has)."""
    if not _is_trial_folder(dst, trial):
        return [TRIAL_FILE if dst.is_dir() else dst.name]
    extra = []
    for root, dirs, files in os.walk(dst):
        for name in dirs + files:
            path = Path(root) / name
            rel = path.relative_to(dst)
            twin = src / rel
            if path.is_symlink() or not twin.exists() or path.is_dir() != twin.is_dir():
                extra.append(str(rel))
    return sorted(extra)


def _copy_folder(src: Path, dst: Path, trial: TrialSpec) -> None:
    """Copy a trial's folder into DIR/trials/<key>, replacing an older copy of it, which the sweep wrote, but
    never a folder that holds anything else."""
    from agents.runs import swap_dir

    if dst.exists() or dst.is_symlink():
        extra = _foreign(dst, src, trial)
        if extra:
            raise SweepError(f"{dst} holds files the sweep did not write ({', '.join(extra[:3])}"
                             f"{', ...' if len(extra) > 3 else ''}), so it is not replaced; move them away and run "
                             "again with --resume (the finished trials are kept in Tune's state)")
    tmp = dst.with_name(f".{dst.name}.tmp-{uuid.uuid4().hex[:8]}")
    shutil.copytree(src, tmp)
    swap_dir(tmp, dst)


def _error_text(error: Any) -> str:
    text = str(error).strip()
    return text or type(error).__name__


def _result_key(result) -> str | None:
    """The trial key of a Tune result: from its config, or (a trial that failed before a resume comes back
    without its config) from the params.json in its folder."""
    key = (result.config or {}).get("trial")
    if key is None and result.path:
        try:
            with result.filesystem.open_input_stream(f"{result.path}/params.json") as f:
                key = json.loads(f.read().decode()).get("trial")
        except (OSError, ValueError):
            return None
    return key


def _collect(results, trials: list[TrialSpec], out: Path) -> list[TrialOutcome]:
    from agents.sweep.trial import EPISODES_FILE

    by_key: dict[str, Any] = {}
    for r in results:
        key = _result_key(r)
        if key is not None:
            by_key[key] = r
    outcomes = []
    for t in trials:
        r = by_key.get(t.key)
        if r is None:
            outcomes.append(TrialOutcome(t, "unfinished"))
        elif r.error is not None:
            outcomes.append(TrialOutcome(t, "failed", _error_text(r.error)))
        elif r.checkpoint is None:
            outcomes.append(TrialOutcome(t, "unfinished"))
        else:
            dst = out / TRIALS_DIR / t.key
            with r.checkpoint.as_directory() as d:
                info = json.loads((Path(d) / TRIAL_FILE).read_text())
                current = _trial_info(dst)
                if current is None or current.get("started") != info["started"]:
                    _copy_folder(Path(d), dst, t)
            episodes = json.loads((dst / EPISODES_FILE).read_text())
            outcomes.append(TrialOutcome(t, "completed", None, info, episodes, dst))
    return outcomes


def run_sweep(spec: str | Path | dict | SweepSpec, out: str | Path | None = None, address: str | None = None,
              resume: bool = False, max_concurrent: int | None = None, retry_failed: bool = False,
              storage: str | None = None, verbose: int = 1, figures: bool = True,
              connect_timeout: float = CONNECT_TIMEOUT) -> SweepResult:
    """Run (or resume) a sweep and write its results; see the module docstring and docs/sweeps.md.

    Args:
        spec: a spec file, its parsed mapping, or a SweepSpec.
        out: the output folder (default results/sweeps/<name>).
        address: a Ray cluster to run on (None: start Ray here, in-process).
        resume: continue the sweep in ``out`` (started with the same spec): unfinished trials run, finished
            ones are kept.
        max_concurrent: at most this many trials at once (default: as many as the CPUs allow).
        retry_failed: with resume, run the failed trials again too.
        storage: where Tune keeps its state and the trials' folders (default ``out``); on a cluster without a
            shared file system, a URI every node can write (e.g. ``s3://bucket/sweeps``). A resume keeps the
            sweep's own (another is refused).
        verbose: Tune's verbosity (0 silent, 1 status, 2 trial results).
        figures: draw the figures.
        connect_timeout: with address, how many seconds the cluster may take to answer before the sweep gives
            up.

    Raises:
        SpecError: the spec is invalid (before Ray starts).
        SweepError: the sweep cannot start or continue.
    """
    spec = spec if isinstance(spec, SweepSpec) else load_spec(spec)
    if max_concurrent is not None and (isinstance(max_concurrent, bool) or not isinstance(max_concurrent, int)
                                       or max_concurrent < 1):
        raise SweepError(f"max_concurrent must be an integer >= 1, got {max_concurrent!r}")
    if retry_failed and not resume:
        raise SweepError("retry_failed goes with resume (a new sweep runs every trial anyway)")
    if resume and max_concurrent is not None:
        raise SweepError("max_concurrent cannot change when resuming (Tune keeps the sweep's own setting)")
    if isinstance(connect_timeout, bool) or not isinstance(connect_timeout, (int, float)) \
            or not math.isfinite(connect_timeout) or connect_timeout <= 0:
        raise SweepError(f"connect_timeout must be a number of seconds > 0, got {connect_timeout!r}")
    out = Path(out if out is not None else default_out(spec)).resolve()
    stored = _check_out(out, resume, spec, storage)
    trials = spec.trials()
    storage = stored.get("storage") if stored else _storage(storage)
    with _quiet_imports():
        outcomes = _fit(spec, trials, out, address, resume, max_concurrent, retry_failed, storage, verbose,
                        connect_timeout)
    from agents.sweep.report import write_report

    summary = write_report(out, spec, outcomes, figures=figures)
    return SweepResult(out, spec, outcomes, summary)


def _restore(tune, state: str, out: Path, resume: bool) -> bool:
    """Whether to restore Tune's state: with resume, when it can be restored; refuses a resume without it once
    trials have finished (it would run them again), and a new sweep in a storage holding Tune state."""
    if resume:
        if tune.Tuner.can_restore(state):
            return True
        done = out / TRIALS_DIR
        if done.is_dir() and any(done.iterdir()):
            raise SweepError(f"--resume: Tune's state ({state}) cannot be restored, but trials of the sweep in "
                             f"{out} have finished ({done}); starting over would run them again. Restore that "
                             "state, or start the sweep anew in another --out")
        return False              # it stopped before Tune saved any state (and before any trial finished)
    try:
        held = tune.Tuner.can_restore(state)
    except (OSError, ValueError):  # a storage that cannot be read: Tune reports it when it writes
        held = False
    if held:
        raise SweepError(f"--storage: {state} already holds Tune state, another sweep's; choose another --storage "
                         "(nothing was changed)")
    return False


def _fit(spec: SweepSpec, trials: list[TrialSpec], out: Path, address: str | None, resume: bool,
         max_concurrent: int | None, retry_failed: bool, storage: str | None, verbose: int,
         connect_timeout: float = CONNECT_TIMEOUT) -> list[TrialOutcome]:
    """Start (or join) Ray, run or restore the Tune experiment, collect the trials (run_sweep's arguments)."""
    storage_path = storage if storage is not None else str(out)
    state = f"{storage_path.rstrip('/')}/{STATE_DIR}"
    started = _start_ray(address, spec.cpus_per_trial, quiet=verbose == 0, connect_timeout=connect_timeout)
    try:
        tune, _, _, RunConfig, FailureConfig, CheckpointConfig = _tune_api()
        configs = {t.key: t.to_config() for t in trials}
        trainable = tune.with_resources(tune.with_parameters(_trainable, trials=configs), {"cpu": spec.cpus_per_trial})
        if _restore(tune, state, out, resume):
            tuner = tune.Tuner.restore(state, trainable, resume_unfinished=True, resume_errored=False,
                                       restart_errored=retry_failed)
        else:                     # a new sweep, or one that stopped before Tune saved any state: start it
            _write_start(out, spec, storage)
            tuner = tune.Tuner(
                trainable, param_space={"trial": tune.grid_search([t.key for t in trials])},
                tune_config=tune.TuneConfig(max_concurrent_trials=max_concurrent, reuse_actors=True,
                                            trial_name_creator=_trial_name, trial_dirname_creator=_trial_dirname),
                run_config=RunConfig(name=STATE_DIR, storage_path=storage_path, verbose=verbose,
                                     failure_config=FailureConfig(max_failures=0, fail_fast=False),
                                     checkpoint_config=CheckpointConfig(num_to_keep=None),
                                     progress_reporter=_silent_reporter(tune) if verbose == 0 else None))
        with _quiet_tune(verbose == 0), _signal_handlers_kept():
            results = tuner.fit()
        return _collect(results, trials, out)
    finally:
        if started:
            import ray

            ray.shutdown()


def describe(result: SweepResult) -> str:
    """What the command prints at the end: trials done, failures, how to resume."""
    done = sum(t.status == "completed" for t in result.trials)
    lines = [f"{done} of {len(result.trials)} trials completed; results in {result.out}/ (report.md, "
             "summary.csv, trials.csv, curves.csv, figures, trials/)"]
    for t in result.failed:
        lines.append(f"  failed: {t.trial.key}: {t.error.splitlines()[-1] if t.error else ''}")
    if result.interrupted:
        lines.append(f"interrupted: continue with  uwmanip sweep {result.out / 'spec.yml'} --out {result.out} --resume")
    return "\n".join(lines)

