"""Checks of user-given arguments, shared by the envs, ArmParams, DisturbanceConfig and the tasks.

Each check returns the value as a plain Python object (numpy scalars are accepted and converted) or raises:
TypeError when the kind of value is wrong (a bool is not a number, a string is not a flag), ValueError when it is
of the right kind but out of range. The message names the argument, shows the value and says what is allowed.
They run at construction and reset, never in the per-step path.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

__all__ = ["check_choice", "check_flag", "check_int", "check_no_options", "check_real", "check_reals", "check_seed"]

_BOOL_TYPES = (bool, np.bool_)


def _shown(value: Any) -> str:
    return f"{value!r} ({type(value).__name__})"


def _interval(lo: float, hi: float, lo_open: bool, hi_open: bool) -> str:
    return f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"


def check_flag(name: str, value: Any) -> bool:
    """A bool or numpy bool -> bool (TypeError for anything else: ``"no"`` or 1 are not flags)."""
    if isinstance(value, _BOOL_TYPES):
        return bool(value)
    raise TypeError(f"{name} must be a bool (True or False), got {_shown(value)}")


def check_real(name: str, value: Any, lo: float = -math.inf, hi: float = math.inf, *, lo_open: bool = False,
               hi_open: bool = False) -> float:
    """A finite real number (int, float or numpy scalar; not a bool) in [lo, hi] -> float.

    ``lo_open`` / ``hi_open`` exclude the bound. NaN and inf are refused whatever the bounds.
    """
    if isinstance(value, _BOOL_TYPES) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {_shown(value)}")
    x = float(value)
    if not math.isfinite(x) or x < lo or x > hi or (lo_open and x == lo) or (hi_open and x == hi):
        raise ValueError(f"{name} must be a finite number in {_interval(lo, hi, lo_open, hi_open)}, got {value!r}")
    return x


def check_reals(name: str, value: Any, n: int, lo: float = -math.inf, hi: float = math.inf, *,
                lo_open: bool = False, hi_open: bool = False) -> tuple[float, ...]:
    """A sequence (or 1-D array) of n real numbers, each checked as :func:`check_real` -> tuple of floats."""
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise TypeError(f"{name} must be a sequence of {n} real numbers, got {_shown(value)}")
    if isinstance(value, np.ndarray) and value.ndim != 1:
        raise ValueError(f"{name} must have {n} entries, got an array of shape {value.shape}")
    if len(value) != n:
        raise ValueError(f"{name} must have {n} entries, got {len(value)}: {value!r}")
    return tuple(check_real(f"{name}[{i}]", v, lo, hi, lo_open=lo_open, hi_open=hi_open)
                 for i, v in enumerate(value))


def check_int(name: str, value: Any, lo: int, hi: int) -> int:
    """An integer (int or numpy integer; not a bool, not a float such as 2.0) in [lo, hi] -> int."""
    if isinstance(value, _BOOL_TYPES) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer, got {_shown(value)}")
    i = int(value)
    if not lo <= i <= hi:
        raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}")
    return i


def check_choice(name: str, value: Any, choices) -> str:
    """One of the given strings."""
    if not isinstance(value, str):
        raise TypeError(f"{name} must be one of {list(choices)}, got {_shown(value)}")
    if value not in choices:
        raise ValueError(f"{name} must be one of {list(choices)}, got {value!r}")
    return value


def check_seed(seed: Any, name: str = "seed") -> int | None:
    """A seed as Gymnasium accepts it: None or a non-negative integer (numpy integers too) -> None or int.

    The single env and the vector env (per sub-env) both check seeds with this function.
    """
    if seed is None:
        return None
    if isinstance(seed, _BOOL_TYPES) or not isinstance(seed, numbers.Integral):
        raise TypeError(f"{name} must be None or a non-negative integer, got {_shown(seed)}")
    s = int(seed)
    if s < 0:
        raise ValueError(f"{name} must be None or a non-negative integer, got {seed!r}")
    return s


def check_no_options(options: Any) -> None:
    """``reset(options=...)`` of the envs: they take no options, so only None or an empty dict is accepted."""
    if options is None:
        return
    if not isinstance(options, dict):
        raise TypeError(f"options must be None or a dict, got {_shown(options)}")
    if options:
        raise ValueError(f"reset() takes no options, got {sorted(map(str, options))}: the task, disturbances and "
                         f"settings are arguments of the env's constructor (gym.make)")
