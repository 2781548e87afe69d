"""Shipping a trained agent: ``uwmanip train --export NAME`` copies a policy folder into agents/pretrained/NAME.

Export writes only there, under a name of lower-case letters, digits and "_"; it replaces an existing folder only
when asked (``overwrite``) and only if export wrote it (it holds nothing but :data:`EXPORT_FILES`), file by file,
and never deletes anything else.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import tempfile
from pathlib import Path
from typing import Any

from agents.pipeline import stage_files

__all__ = ["EXPORT_FILES", "check_export", "export_policy"]

# What an exported agent folder holds (the stages' files: agents/pipeline.py); export replaces these files and
# nothing else.
EXPORT_FILES = ("model.zip", "actor.npz", *stage_files(), "policy.json")
EXPORT_NAME = re.compile(r"[a-z0-9][a-z0-9_]*")


def _pretrained_dir() -> Path:
    from agents import pretrained

    return Path(pretrained.PRETRAINED_DIR)


def _is_export_folder(folder: Path) -> bool:
    """A folder that export wrote: nothing but EXPORT_FILES, with a policy.json of an agent."""
    if folder.is_symlink() or not folder.is_dir():
        return False
    names = {p.name for p in folder.iterdir()}
    if not names <= set(EXPORT_FILES) or "policy.json" not in names or "model.zip" not in names:
        return False
    try:
        meta = json.loads((folder / "policy.json").read_text())
    except (OSError, ValueError):
        return False
    return isinstance(meta, dict) and "algo" in meta and "env_id" in meta


def check_export(name: Any, overwrite: bool = False, key: tuple[str, str] | None = None,
                 root: str | Path | None = None) -> Path:
    """The folder ``--export NAME`` writes, if export may write it; raises ValueError otherwise.

    Export writes only ``agents/pretrained/NAME`` with NAME of lower-case letters, digits and "_" (no path).
    An existing NAME is replaced only with ``overwrite`` and only if export wrote it (it holds nothing but
    EXPORT_FILES: model.zip, actor.npz, the stages' files (obs_rms.npz) and policy.json); then only those files
    are replaced.

    Args:
        name: the folder name.
        overwrite: allow replacing an earlier export of that name.
        key: the agent's (env_id, name); an agent of the same key in another folder would shadow it.
        root: the folder of the shipped agents (default agents.pretrained.PRETRAINED_DIR).
    """
    root = Path(root) if root is not None else _pretrained_dir()
    if not isinstance(name, str) or not EXPORT_NAME.fullmatch(name):
        raise ValueError(f"--export {name!r}: export writes only into {root}, under a name of lower-case letters, "
                         "digits and '_' (starting with a letter or digit; no path, no '..')")
    if not root.is_dir() or not os.access(root, os.W_OK | os.X_OK):
        raise ValueError(f"--export {name!r}: {root} is not a writable folder")
    dst = root / name
    if os.path.lexists(dst):
        if not _is_export_folder(dst):
            raise ValueError(f"--export {name!r}: {dst} exists and is not an agent folder export wrote (it must "
                             f"hold only {', '.join(EXPORT_FILES)}); refusing to touch it")
        if not overwrite:
            raise ValueError(f"--export {name!r}: {dst} already holds an exported agent; pass --overwrite to "
                             f"replace its {', '.join(EXPORT_FILES)}")
    if key is not None:
        for other in sorted(root.glob("*/policy.json")):
            if other.parent.name != name and not other.parent.name.startswith("."):
                try:
                    meta = json.loads(other.read_text())
                except (OSError, ValueError):
                    continue
                if (meta.get("env_id"), meta.get("name")) == tuple(key):
                    raise ValueError(f"--export {name!r}: {other.parent} already ships the agent {tuple(key)}; "
                                     f"export to --export {other.parent.name} --overwrite to replace it")
    return dst


def export_policy(src: str | Path, name: str, meta: dict[str, Any], overwrite: bool = False,
                  key: tuple[str, str] | None = None, root: str | Path | None = None) -> Path:
    """Copy the policy folder ``src`` to ``agents/pretrained/NAME`` with the run's metadata added to policy.json.

    The checks are :func:`check_export`'s. The new folder is assembled next to the target and moved in whole
    (or, over an earlier export, file by file with os.replace); nothing that export did not write is deleted.
    """
    dst = check_export(name, overwrite, key, root)
    src = Path(src)
    if not (src / "policy.json").is_file() or not (src / "model.zip").is_file():
        raise ValueError(f"{src} is not a policy folder (no policy.json and model.zip)")
    from agents.policy import read_meta

    read_meta(src)                                 # never ship an agent whose policy.json would not load
    tmp = Path(tempfile.mkdtemp(dir=dst.parent, prefix=f".{name}.export-"))
    try:
        for f in EXPORT_FILES:
            if (src / f).exists():
                shutil.copy2(src / f, tmp / f)
        policy_meta = json.loads((tmp / "policy.json").read_text())
        policy_meta.update(meta)
        (tmp / "policy.json").write_text(json.dumps(policy_meta, indent=1, default=float))
        if not os.path.lexists(dst):
            os.rename(tmp, dst)
        else:
            for f in EXPORT_FILES:
                if (tmp / f).exists():
                    os.replace(tmp / f, dst / f)
                elif (dst / f).exists():               # e.g. obs_rms.npz of an earlier, normalised export
                    (dst / f).unlink()
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)
    return dst
