"""The observation vector and the helper to read it (no hard-coded indices anywhere else)."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from uwmanip_gym.layouts import MAX_CHAIN_JOINTS, field_slice, observation_record
from uwmanip_gym.validation import check_flag, check_int

__all__ = ["ObsLayout", "unpack_obs"]


@functools.cache
def _slices(n_joints: int, encoder_only: bool) -> dict[str, slice]:
    """field -> slice of the float32 observation (from the layouts, computed once per layout)."""
    dtype = observation_record(n_joints, encoder_only)
    return {name: field_slice(dtype, name, 4) for name in dtype.names}


@dataclass(frozen=True)
class ObsLayout:
    """Layout of the flat float32 observation of an arm of ``n_joints`` (3: the paper's, the record
    :data:`~uwmanip_gym.layouts.OBS_FULL`, or :data:`~uwmanip_gym.layouts.OBS_ENCODER` when ``encoder_only``;
    :func:`~uwmanip_gym.layouts.observation_record` for any count), as the kernels write it.

    Fields, in order, each of n_joints entries: ``q`` measured joint angles [rad], ``qd`` measured joint rates [rad/s] (absent when
    ``encoder_only``, the paper's assumption that only positions are measured), then the reference ``q_ref``
    [rad], ``qd_ref`` [rad/s] and ``qdd_ref`` [rad/s^2] at the same time.
    """

    encoder_only: bool = False
    n_joints: int = 3

    def __post_init__(self) -> None:
        object.__setattr__(self, "encoder_only", check_flag("encoder_only", self.encoder_only))
        object.__setattr__(self, "n_joints", check_int("n_joints", self.n_joints, 1, MAX_CHAIN_JOINTS))

    @property
    def dtype(self) -> np.dtype:
        """The observation's record layout."""
        return observation_record(self.n_joints, self.encoder_only)

    @property
    def fields(self) -> tuple[str, ...]:
        return self.dtype.names

    @property
    def size(self) -> int:
        return self.dtype.itemsize // 4

    def slice(self, name: str) -> slice:
        """The slice of field ``name`` in the last axis of an observation."""
        try:
            return _slices(self.n_joints, self.encoder_only)[name]
        except KeyError:
            raise KeyError(f"observation has no field {name!r}; fields are {self.fields}") from None

    def unpack(self, obs) -> dict[str, np.ndarray]:
        """Split an observation (shape (size,) or (N, size)) into its fields (float64 copies)."""
        arr = np.asarray(obs, dtype=np.float64)
        if arr.ndim not in (1, 2) or arr.shape[-1] != self.size:
            raise ValueError(f"observation must have shape ({self.size},) or (N, {self.size}) for fields "
                             f"{self.fields}, got {arr.shape}")
        return {name: arr[..., self.slice(name)] for name in self.fields}

    def pack(self, **parts) -> np.ndarray:
        """Build an observation from its fields (each shape (..., n_joints))."""
        missing = set(self.fields) - set(parts)
        extra = set(parts) - set(self.fields)
        if missing or extra:
            raise ValueError(f"pack needs exactly the fields {self.fields}; missing {missing}, unexpected {extra}")
        return np.concatenate([np.asarray(parts[n], dtype=np.float32) for n in self.fields], axis=-1)


def unpack_obs(obs, encoder_only: bool = False) -> dict[str, np.ndarray]:
    """Split an observation into ``q`` (``qd``), ``q_ref``, ``qd_ref``, ``qdd_ref``; see :class:`ObsLayout`."""
    return ObsLayout(encoder_only).unpack(obs)
