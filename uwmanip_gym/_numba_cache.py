"""numba's cache folder: a writable one when the installed package's is not, so that import never fails; and a
notice when a cold cache makes the first run compile."""

from __future__ import annotations

import os
import stat
import tempfile
import warnings
from pathlib import Path

_CACHE_PREFIX = "uwmanip-gym-numba-cache"
_PACKAGE = "uwmanip_gym"


def _can_write(folder: Path) -> bool:
    """Whether this process can create ``folder`` and a file in it (the test numba's cache locators make)."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
    except OSError:
        return False
    return True


def _numba_user_cache_dir() -> Path:
    try:
        from numba.misc.appdirs import AppDirs

        return Path(AppDirs(appname="numba", appauthor=False).user_cache_dir)
    except ImportError:                      # numba moved its helper: the Linux default it computes
        return Path(os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache"))) / "numba"


def _private_temp_dir() -> Path | None:
    """A cache folder under the temporary folder that only this user can write, or None if there is none.

    The cache holds pickles that numba loads, so a folder that another user created or can write is never used
    (a fresh private folder is made instead)."""
    try:
        uid = os.getuid() if hasattr(os, "getuid") else None
        folder = Path(tempfile.gettempdir()) / f"{_CACHE_PREFIX}-{uid if uid is not None else 'user'}"
        folder.mkdir(mode=0o700, exist_ok=True)
        st = folder.lstat()
        private = (stat.S_ISDIR(st.st_mode) and not st.st_mode & 0o022
                   and (uid is None or st.st_uid == uid))
        if private and _can_write(folder):
            return folder
        return Path(tempfile.mkdtemp(prefix=f"{_CACHE_PREFIX}-"))
    except OSError:                          # gettempdir raises FileNotFoundError when no folder is writable
        return None


def _run_uncached() -> bool:
    """Compile this package's kernels without numba's cache (``cache=True`` needs a writable folder)."""
    try:
        from numba.core.dispatcher import Dispatcher
    except ImportError:
        return False
    enable_caching = Dispatcher.enable_caching

    def enable_caching_except_here(self):
        if getattr(self.py_func, "__module__", "").split(".")[0] != _PACKAGE:
            enable_caching(self)

    Dispatcher.enable_caching = enable_caching_except_here
    return True


def ensure_numba_cache() -> None:
    """Give numba a writable cache folder when neither of its defaults is writable, or run uncached.

    numba caches next to the source (``__pycache__``) or in the user's cache folder; with a read-only
    site-packages and no writable HOME it finds neither and refuses to compile any ``cache=True`` function.
    Then the cache goes to a private folder under the temporary folder (NUMBA_CACHE_DIR, also seen by child
    processes); if none is writable either, this package's kernels compile uncached. Each case warns once.
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    import numba.core.config

    user_dir = _numba_user_cache_dir()
    if _can_write(Path(__file__).resolve().parent / "__pycache__") or _can_write(user_dir):
        return
    folder = _private_temp_dir()
    if folder is not None:
        os.environ["NUMBA_CACHE_DIR"] = str(folder)
        numba.core.config.reload_config()
        warnings.warn(f"uwmanip_gym: numba cannot cache next to the package (read-only) nor in {user_dir}; "
                      f"caching compiled kernels in {folder} (set NUMBA_CACHE_DIR to choose)", RuntimeWarning,
                      stacklevel=3)
    elif _run_uncached():
        warnings.warn("uwmanip_gym: no writable folder for numba's cache (package, user cache, temporary folder); "
                      "kernels run uncached and compile in every process (set NUMBA_CACHE_DIR to a writable "
                      "folder)", RuntimeWarning, stacklevel=3)


_ANNOUNCED = False


def announce_first_compile() -> bool:
    """Say once, on stderr (the ``uwmanip_gym`` logger, level WARNING), when numba starts compiling this
    package's kernels: the first run after installing or changing the package otherwise stalls for 15-20 s
    without a word. numba's ``numba:compile`` event fires only when a function is not in its cache, so a run
    that loads every kernel from disk says nothing. Returns False if numba's event API is not there (then
    nothing is installed)."""
    try:
        from numba.core import event
    except ImportError:
        return False

    class _FirstCompile(event.Listener):
        def on_start(self, ev) -> None:
            global _ANNOUNCED
            dispatcher = (ev.data or {}).get("dispatcher")
            module = getattr(getattr(dispatcher, "py_func", None), "__module__", "") or ""
            if _ANNOUNCED or module.split(".")[0] != _PACKAGE:
                return
            _ANNOUNCED = True
            import logging

            logging.getLogger(_PACKAGE).warning(
                "uwmanip_gym: compiling the simulator's kernels with numba, 15-20 s on two cores (the first run "
                "after installing or changing the package; later runs load them from disk)")

        def on_end(self, ev) -> None:
            pass

    event.register("numba:compile", _FirstCompile())
    return True
