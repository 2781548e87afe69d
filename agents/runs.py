"""Run folders of ``uwmanip train``: claiming a new one, and saving into it so that an interruption at any point
leaves the previous complete version (a temporary folder swapped in, files written atomically).

The checkpoint ``--resume`` continues from holds no pickle that uwmanip reads: ``model.zip`` is read through
agents/model_file.py (its JSON record and weights; the pickles SB3 writes into it are never loaded), the
VecNormalize statistics are ``vecnormalize.npz`` and the replay buffer ``replay_buffer.npz`` (arrays, read with
``allow_pickle=False``). Checkpoints of older versions (``vecnormalize.pkl``, ``replay_buffer.pkl``) are refused
with a message, never unpickled.
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
import time
import uuid
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from uwmanip_gym.atomic import atomic_write_json

__all__ = ["CHECKPOINT", "REPLAY_BUFFER_FILE", "RUN_FILE", "VECNORMALIZE_FILE", "CheckpointError", "best_evaluation",
           "check_checkpoint", "load_replay_buffer", "make_run_dir", "read_vec_normalize",
           "save_checkpoint", "save_policy_dir", "swap_dir", "write_meta"]

RUN_FILE = "run.json"
CHECKPOINT = "checkpoint"
VECNORMALIZE_FILE = "vecnormalize.npz"
REPLAY_BUFFER_FILE = "replay_buffer.npz"
# the pickles older versions wrote in their place, which are never loaded
LEGACY_FILES = {"vecnormalize.pkl": VECNORMALIZE_FILE, "replay_buffer.pkl": REPLAY_BUFFER_FILE}
FORMAT = 1


class CheckpointError(ValueError):
    """A run's checkpoint/ cannot be resumed from: a file is missing, damaged, of an older format or another
    run's. The message names the file and says what to do."""


def make_run_dir(runs_dir: str | Path, env_id: str, name: str, seed: int) -> Path:
    """Create and return a new run folder ``<env>__<name>__<seed>__<unix time in ms>[-k]`` (never an existing one).

    ``mkdir`` without ``exist_ok`` is atomic: of two processes or threads that pick the same name, one gets
    FileExistsError and takes the next suffix.
    """
    runs_dir = Path(runs_dir)
    runs_dir.mkdir(parents=True, exist_ok=True)
    stem = f"{env_id}__{name}__{seed}__{time.time_ns() // 1_000_000}"
    for k in range(100_000):
        run = runs_dir / (stem if k == 0 else f"{stem}-{k}")
        try:
            run.mkdir()
        except FileExistsError:
            continue
        return run
    raise FileExistsError(f"no free run folder name {stem}-k in {runs_dir}")


def swap_dir(new: Path, dst: Path) -> None:
    """Move the complete folder ``new`` to ``dst``; an old ``dst`` (a folder of this run) goes only afterwards."""
    old = None
    if dst.exists():
        old = dst.with_name(f".{dst.name}.old-{uuid.uuid4().hex[:8]}")
        os.rename(dst, old)
    os.rename(new, dst)
    if old is not None:
        shutil.rmtree(old)


def save_policy_dir(policy, folder: Path, algo: str, extra: dict[str, Any]) -> None:
    """policy.save into a temporary folder, then swapped in: an interrupted save leaves the previous one."""
    tmp = Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}.tmp-"))
    try:
        policy.save(tmp, algo, extra)
        swap_dir(tmp, folder)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)


def save_checkpoint(model, run: Path) -> None:
    """The full SB3 model (optimiser state included), the VecNormalize statistics and the replay buffer (both as
    arrays: nothing --resume reads is a pickle)."""
    tmp = Path(tempfile.mkdtemp(dir=run, prefix=f".{CHECKPOINT}.tmp-"))
    try:
        model.save(tmp / "model.zip")
        norm = model.get_vec_normalize_env()
        if norm is not None:
            save_vec_normalize(norm, tmp / VECNORMALIZE_FILE)
        if getattr(model, "replay_buffer", None) is not None:
            save_replay_buffer(model.replay_buffer, tmp / REPLAY_BUFFER_FILE)
        swap_dir(tmp, run / CHECKPOINT)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)


# ---- the checkpoint's arrays ----------------------------------------------------------------------------------
def _load_npz(path: Path, what: str) -> dict[str, np.ndarray]:
    """Every array of an npz file, read without pickles; CheckpointError naming the file if it is unreadable."""
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise CheckpointError(f"{path} is missing") from None
    except (OSError, EOFError, ValueError, zipfile.BadZipFile) as err:
        raise CheckpointError(f"{path} is not a readable {what} file ({type(err).__name__}: {err}); the file is "
                              "damaged") from None
    if "format" not in arrays or arrays["format"].shape != () or int(arrays["format"]) != FORMAT:
        raise CheckpointError(f"{path} is not a {what} file of format {FORMAT}")
    return arrays


def _get(arrays: dict, path: Path, name: str, shape: tuple | None = None) -> np.ndarray:
    if name not in arrays:
        raise CheckpointError(f"{path} lacks the array {name!r}: the file is damaged")
    a = arrays[name]
    if (shape is not None and a.shape != shape) or not (np.issubdtype(a.dtype, np.number) or a.dtype == bool):
        raise CheckpointError(f"{path}: {name} must be a numeric array{f' of shape {shape}' if shape else ''}, got "
                              f"{a.dtype} of shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise CheckpointError(f"{path}: {name} holds NaN or inf")
    return a


def save_vec_normalize(norm, path: Path) -> None:
    """VecNormalize's settings and running statistics as arrays (what VecNormalize.save pickles)."""
    if norm.norm_obs and not hasattr(norm.obs_rms, "mean"):
        raise ValueError("the checkpoint saves the statistics of flat (Box) observations only")
    arrays: dict[str, Any] = {"format": FORMAT, "norm_obs": bool(norm.norm_obs), "norm_reward": bool(norm.norm_reward),
                              "clip_obs": float(norm.clip_obs), "clip_reward": float(norm.clip_reward),
                              "gamma": float(norm.gamma), "epsilon": float(norm.epsilon),
                              "ret_mean": norm.ret_rms.mean, "ret_var": norm.ret_rms.var,
                              "ret_count": float(norm.ret_rms.count)}
    if norm.norm_obs:
        arrays.update(obs_mean=norm.obs_rms.mean, obs_var=norm.obs_rms.var, obs_count=float(norm.obs_rms.count))
    np.savez(path, **arrays)


def read_vec_normalize(path: Path) -> dict[str, Any]:
    """vecnormalize.npz as {settings, statistics}, each checked (CheckpointError naming the file otherwise)."""
    z = _load_npz(path, "VecNormalize statistics")
    out: dict[str, Any] = {}
    for name in ("norm_obs", "norm_reward"):
        if name not in z or z[name].shape != () or z[name].dtype != bool:
            raise CheckpointError(f"{path}: {name} must be a boolean")
        out[name] = bool(z[name])
    for name, low, high in (("clip_obs", 0.0, math.inf), ("clip_reward", 0.0, math.inf), ("gamma", 0.0, 1.0),
                            ("epsilon", 0.0, math.inf)):
        value = float(_get(z, path, name, ()))
        if not (low < value <= high):
            raise CheckpointError(f"{path}: {name} must be in ({low}, {high}], got {value}")
        out[name] = value
    stats = [("ret", ())] + ([("obs", None)] if out["norm_obs"] else [])
    for prefix, shape in stats:
        mean = _get(z, path, f"{prefix}_mean", shape).astype(np.float64)
        var = _get(z, path, f"{prefix}_var", mean.shape).astype(np.float64)
        count = float(_get(z, path, f"{prefix}_count", ()))
        if prefix == "obs" and mean.ndim != 1:
            raise CheckpointError(f"{path}: obs_mean must be 1-D, got shape {mean.shape}")
        if np.any(var < 0) or count <= 0:
            raise CheckpointError(f"{path}: {prefix}_var must be >= 0 and {prefix}_count > 0")
        out[prefix] = (mean, var, count)
    return out


def save_replay_buffer(buffer, path: Path) -> None:
    """The filled part of an SB3 ReplayBuffer as arrays, with its position."""
    from stable_baselines3.common.buffers import ReplayBuffer

    if type(buffer) is not ReplayBuffer:
        raise ValueError(f"the checkpoint saves SB3's ReplayBuffer only, got {type(buffer).__name__}")
    n = buffer.buffer_size if buffer.full else buffer.pos
    arrays = {"format": FORMAT, "pos": buffer.pos, "full": bool(buffer.full), "buffer_size": buffer.buffer_size,
              "n_envs": buffer.n_envs, **{k: getattr(buffer, k)[:n] for k in _buffer_arrays(buffer)}}
    np.savez(path, **arrays)


def _buffer_arrays(buffer) -> tuple[str, ...]:
    names = ("observations", "actions", "rewards", "dones", "timeouts")
    return names if buffer.optimize_memory_usage else names + ("next_observations",)


def load_replay_buffer(buffer, path: Path) -> None:
    """Fill a new ReplayBuffer (of the run's config) from replay_buffer.npz: the same size, envs and shapes."""
    z = _load_npz(path, "replay buffer")
    for name in ("buffer_size", "n_envs"):
        value = int(_get(z, path, name, ()))
        if value != getattr(buffer, name):
            raise CheckpointError(f"{path}: its {name} is {value}, the run's config gives {getattr(buffer, name)}: "
                                  "the buffer is another run's (or config.yml was edited)")
    pos = int(_get(z, path, "pos", ()))
    full = bool(_get(z, path, "full", ()))
    if not 0 <= pos < buffer.buffer_size:
        raise CheckpointError(f"{path}: pos {pos} is outside the buffer of {buffer.buffer_size}")
    n = buffer.buffer_size if full else pos
    arrays = {}
    for name in _buffer_arrays(buffer):
        ours = getattr(buffer, name)
        arrays[name] = _get(z, path, name, (n, *ours.shape[1:]))
    for name, a in arrays.items():
        getattr(buffer, name)[:n] = a
    buffer.pos, buffer.full = pos, full


def check_checkpoint(folder: Path, algo: str, normalized: bool) -> None:
    """Everything ``--resume`` will read from checkpoint/ is there and readable, without building a model:
    model.zip is an SB3 model of ``algo`` with readable weights, and the statistics and replay buffer are
    readable arrays. CheckpointError (saying which file and what to do) otherwise."""
    from agents.model_file import read_model

    for old, new in LEGACY_FILES.items():
        if (folder / old).exists() and not (folder / new).exists():
            raise CheckpointError(f"{folder / old} is a pickle written by an older uwmanip version; --resume "
                                  f"no longer unpickles checkpoints (a pickle can run any code), so this run "
                                  f"cannot be resumed: start a new run (its best/ and final/ agents still load and "
                                  f"act), or resume it with the version that wrote it if you trust the file")
    try:
        record = read_model(folder / "model.zip")
        record.check_algo(algo)
        record.weights()
    except (OSError, ValueError) as err:
        raise CheckpointError(str(err)) from None
    if (folder / VECNORMALIZE_FILE).exists():
        read_vec_normalize(folder / VECNORMALIZE_FILE)
    elif normalized:
        raise CheckpointError(f"{folder} lacks {VECNORMALIZE_FILE}, which the run's config (normalize) needs")
    if algo in ("sac", "td3"):
        if not (folder / REPLAY_BUFFER_FILE).exists():
            raise CheckpointError(f"{folder} lacks {REPLAY_BUFFER_FILE}, the replay buffer of this "
                                  f"{algo.upper()} run")
        _check_archive(folder / REPLAY_BUFFER_FILE, "replay buffer")


def _check_archive(path: Path, what: str) -> None:
    """An npz file opens and every member reads back intact (its CRCs), without holding its arrays: a replay
    buffer can be large, and resume reads it later."""
    try:
        with zipfile.ZipFile(path) as archive:
            bad = archive.testzip()
    except (OSError, EOFError, ValueError, zipfile.BadZipFile, zlib.error) as err:
        raise CheckpointError(f"{path} is not a readable {what} file ({type(err).__name__}: {err}); the file is "
                              "damaged") from None
    if bad is not None:
        raise CheckpointError(f"{path} is not a readable {what} file: its member {bad} is damaged")


def write_meta(run: Path, meta: dict[str, Any]) -> None:
    """run.json, strict JSON (a best return of -inf, before any evaluation, is null)."""
    atomic_write_json(run / RUN_FILE, meta)




def best_evaluation(history: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The evaluation that ``best/`` holds: the first with the highest training return (the env's return for a
    run without a training reward, whose rows have none), or None before any evaluation."""
    return max(history, key=lambda h: h.get("train_return", h["return"]), default=None)
