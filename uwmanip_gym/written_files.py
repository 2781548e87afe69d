"""The files a command wrote into an output folder, recorded by name and SHA-256, so that a later run into the
same folder removes those it no longer writes (a figure of a task left out, or of a run without figures) and
nothing else: a file that was replaced, edited or linked since is somebody else's and stays."""

from __future__ import annotations

import hashlib
import json
import stat
import warnings
from collections.abc import Mapping
from pathlib import Path

__all__ = ["is_figure_name", "recorded_files", "remove_unchanged", "sha256_of"]


def is_figure_name(name: object) -> bool:
    """Whether ``name`` is a plain file name of a PNG in the output folder (no folder, no way out of it)."""
    return (isinstance(name, str) and name.endswith(".png") and not name.startswith(".")
            and name == Path(name).name)


def sha256_of(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def recorded_files(record: Path, key: str = "figures") -> dict[str, str]:
    """The figures (name -> SHA-256 of the bytes) that the JSON file ``record`` lists under ``key``; nothing if
    there is none, or it is not one of ours."""
    try:
        with open(record, encoding="utf-8") as f:
            recorded = json.load(f).get(key)
    except (OSError, ValueError, AttributeError):   # none, unreadable, not JSON, not an object
        return {}
    if not isinstance(recorded, dict):
        return {}
    return {name: digest for name, digest in recorded.items() if is_figure_name(name) and isinstance(digest, str)}


def remove_unchanged(out: Path, files: Mapping[str, str]) -> None:
    """Remove the files an earlier run wrote into ``out`` (name -> SHA-256), each only if it is still a regular
    file with those bytes."""
    for name, digest in files.items():
        path = out / name
        try:
            if not stat.S_ISREG(path.lstat().st_mode) or sha256_of(path) != digest:
                continue
            path.unlink()
        except FileNotFoundError:
            continue
        except OSError as exc:
            warnings.warn(f"could not remove {path}, a file an earlier run wrote into {out}: {exc}",
                          RuntimeWarning, stacklevel=3)
