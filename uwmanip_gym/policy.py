"""What every policy of the benchmark shares, controllers and agents alike: the protocol the evaluation drives
(SB3's ``predict`` with ``reset``), ``episode_start`` read per row, and the refusal of non-finite observations.

It lives in the env package so that both sides build on it without importing each other (baselines and agents
sit above uwmanip_gym; docs/contributing.md).
"""

from __future__ import annotations

import math
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = ["Policy", "episode_starts", "require_finite"]


@runtime_checkable
class Policy(Protocol):
    """A policy as the evaluation and ``uwmanip compare`` use it: Stable-Baselines3's ``predict`` over single
    ((obs_dim,)) and batched ((N, obs_dim)) observations, and ``reset`` of its per-episode state."""

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]: ...

    def reset(self, n: int | None = None) -> None: ...


def episode_starts(episode_start, n: int) -> np.ndarray:
    """SB3's ``episode_start`` as n bools, one per row (None: no row starts; one value: all rows alike)."""
    if episode_start is None:
        return np.zeros(n, dtype=bool)
    return np.broadcast_to(np.asarray(episode_start, dtype=bool).reshape(-1), (n,))


def require_finite(parts: dict[str, np.ndarray]) -> None:
    """Raise ValueError if an unpacked observation (fields of shape (n,) or (N, n)) holds NaN or inf.

    Every policy refuses such an observation alike, rather than acting on it (a NaN torque, or a saturated one
    from an infinite error); the message names the fields and rows."""
    if math.isfinite(sum(float(v.sum()) for v in parts.values())):
        return                      # the fast path: a finite sum has no NaN or inf in it (both propagate)
    bad = {name: np.nonzero(~np.isfinite(np.atleast_2d(v)).all(axis=-1))[0] for name, v in parts.items()}
    bad = {name: rows for name, rows in bad.items() if rows.size}
    if bad:
        name, rows = next(iter(bad.items()))
        raise ValueError(f"observation must be finite; NaN or inf in field(s) {sorted(bad)} (rows "
                         f"{sorted({int(r) for rs in bad.values() for r in rs})}), e.g. {name} = "
                         f"{np.atleast_2d(parts[name])[rows[0]].tolist()}")
