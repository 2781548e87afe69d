"""Atomic writes of result files: a reader sees the old file or the complete new one, never a truncated one.

The data goes to a temporary file in the target's folder (same file system, so the final rename is atomic on
POSIX and Windows), is flushed to disk, and then replaces the target with :func:`os.replace`. On any error,
Ctrl-C included, the temporary file is removed and the target is left as it was.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
from pathlib import Path
from typing import IO, Iterator

__all__ = ["atomic_open", "atomic_write_bytes", "atomic_write_csv", "atomic_write_json", "atomic_write_text",
           "strict_json"]

_MODES = {"w", "wt", "wb"}


def _umask() -> int:
    """The process's umask (read without changing it where the OS allows)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except OSError:
        pass
    mask = os.umask(0o022)      # elsewhere: the classic set-and-restore
    os.umask(mask)
    return mask


def _fsync_dir(folder: Path) -> None:
    """Make the rename itself durable (POSIX; a no-op where folders cannot be opened)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike, mode: str = "w", **kwargs) -> Iterator[IO]:
    """Open ``path`` for writing through a temporary file that replaces it when the block ends without error.

    Args:
        path: the file to write; its folder must exist.
        mode: "w" (or "wt") for text, "wb" for bytes.
        **kwargs: passed to :func:`open` (encoding, newline, ...); text defaults to UTF-8.

    The new file gets the old file's permissions, or for a new file those :func:`open` would give
    (0o666 minus the umask), not the 0o600 of a temporary file.

    Raises:
        ValueError: a mode other than "w", "wt" or "wb".
        FileNotFoundError: the folder of ``path`` does not exist.
    """
    if mode not in _MODES:
        raise ValueError(f"mode must be one of {sorted(_MODES)}, got {mode!r}")
    path = Path(path)
    if "b" not in mode:
        kwargs.setdefault("encoding", "utf-8")
    try:
        perm = path.stat().st_mode & 0o7777
    except FileNotFoundError:
        perm = 0o666 & ~_umask()
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode, **kwargs) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, perm)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    _fsync_dir(path.parent)


def atomic_write_text(path: str | os.PathLike, text: str, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically (see :func:`atomic_open`)."""
    with atomic_open(path, "w", encoding=encoding) as f:
        f.write(text)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_open`)."""
    with atomic_open(path, "wb") as f:
        f.write(data)


def strict_json(x):
    """x with NaN and inf as None (strict JSON has neither) and numpy scalars as Python numbers, recursively
    through dicts, lists and tuples."""
    if hasattr(x, "item") and getattr(x, "shape", None) == ():      # numpy scalars
        x = x.item()
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: strict_json(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [strict_json(v) for v in x]
    return x


def atomic_write_json(path: str | os.PathLike, data) -> None:
    """Write data as strict JSON (:func:`strict_json`; indented), atomically."""
    atomic_write_text(path, json.dumps(strict_json(data), indent=1, allow_nan=False))


def atomic_write_csv(path: str | os.PathLike, rows, columns=None) -> None:
    """Rows (dicts) as CSV, atomically: the ``columns`` given (keys a row lacks are empty, keys not listed are
    left out), or every key of the rows in order of first appearance; no columns gives an empty file (not a
    stale one from an earlier run)."""
    import csv
    import io

    rows = list(rows)
    cols = list(columns) if columns is not None else list(dict.fromkeys(k for r in rows for k in r))
    buf = io.StringIO()
    if cols:
        w = csv.DictWriter(buf, fieldnames=cols, restval="", extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    atomic_write_text(path, buf.getvalue())
