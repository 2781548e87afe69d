"""The observation vector and the helper to read it (no hard-coded indices anywhere else)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ObsLayout", "unpack_obs"]


@dataclass(frozen=True)
class ObsLayout:
    """Layout of the flat float32 observation.

    Fields, in order: ``q`` measured joint angles [rad], ``qd`` measured joint rates [rad/s] (absent when
    ``encoder_only``, the paper's assumption that only positions are measured), then the reference ``q_ref``
    [rad], ``qd_ref`` [rad/s] and ``qdd_ref`` [rad/s^2] at the same time.
    """

    encoder_only: bool = False

    @property
    def fields(self) -> tuple[str, ...]:
        base = ("q",) if self.encoder_only else ("q", "qd")
        return base + ("q_ref", "qd_ref", "qdd_ref")

    @property
    def size(self) -> int:
        return 3 * len(self.fields)

    def slice(self, name: str) -> slice:
        """The slice of field ``name`` in the last axis of an observation."""
        try:
            i = self.fields.index(name)
        except ValueError:
            raise KeyError(f"observation has no field {name!r}; fields are {self.fields}") from None
        return slice(3 * i, 3 * i + 3)

    def unpack(self, obs) -> dict[str, np.ndarray]:
        """Split an observation (shape (size,) or (N, size)) into its fields (float64 copies)."""
        arr = np.asarray(obs, dtype=np.float64)
        if arr.ndim not in (1, 2) or arr.shape[-1] != self.size:
            raise ValueError(f"observation must have shape ({self.size},) or (N, {self.size}) for fields "
                             f"{self.fields}, got {arr.shape}")
        return {name: arr[..., self.slice(name)] for name in self.fields}

    def pack(self, **parts) -> np.ndarray:
        """Build an observation from its fields (each shape (..., 3))."""
        missing = set(self.fields) - set(parts)
        extra = set(parts) - set(self.fields)
        if missing or extra:
            raise ValueError(f"pack needs exactly the fields {self.fields}; missing {missing}, unexpected {extra}")
        return np.concatenate([np.asarray(parts[n], dtype=np.float32) for n in self.fields], axis=-1)


def unpack_obs(obs, encoder_only: bool = False) -> dict[str, np.ndarray]:
    """Split an observation into ``q`` (``qd``), ``q_ref``, ``qd_ref``, ``qdd_ref``; see :class:`ObsLayout`."""
    return ObsLayout(encoder_only).unpack(obs)
