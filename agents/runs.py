"""Run folders of ``uwmanip train``: claiming a new one, and saving into it so that an interruption at any point
leaves the previous complete version (a temporary folder swapped in, files written atomically)."""

from __future__ import annotations

import os
import shutil
import tempfile
import time
import uuid
from pathlib import Path
from typing import Any

from uwmanip_gym.atomic import atomic_write_json

__all__ = ["CHECKPOINT", "RUN_FILE", "best_evaluation", "make_run_dir", "save_checkpoint", "save_policy_dir", "swap_dir", "write_meta"]

RUN_FILE = "run.json"
CHECKPOINT = "checkpoint"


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
    """The full SB3 model (optimiser state included), the VecNormalize statistics and the replay buffer."""
    tmp = Path(tempfile.mkdtemp(dir=run, prefix=f".{CHECKPOINT}.tmp-"))
    try:
        model.save(tmp / "model.zip")
        norm = model.get_vec_normalize_env()
        if norm is not None:
            norm.save(str(tmp / "vecnormalize.pkl"))
        if getattr(model, "replay_buffer", None) is not None:
            model.save_replay_buffer(tmp / "replay_buffer.pkl")
        swap_dir(tmp, run / CHECKPOINT)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)


def write_meta(run: Path, meta: dict[str, Any]) -> None:
    """run.json, strict JSON (a best return of -inf, before any evaluation, is null)."""
    atomic_write_json(run / RUN_FILE, meta)




def best_evaluation(history: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The evaluation that ``best/`` holds: the first with the highest training return (the env's return for a
    run without a training reward, whose rows have none), or None before any evaluation."""
    return max(history, key=lambda h: h.get("train_return", h["return"]), default=None)
