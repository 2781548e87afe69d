"""The random streams of an episode, keyed by name, and the counter-based generator that draws from them.

Every random source of an episode has a stream with a name (:data:`STREAMS`) and a 64-bit key derived from the
episode's :class:`numpy.random.SeedSequence` and that name alone, so adding a stream re-rolls no other. The n-th
uniform or normal number of a stream is a pure function of its key and n (splitmix64, Box-Muller): the kernels
draw the in-episode signals step by step without any generator state, and no draw ever depends on an action.

Keys: the seven streams of ``-v0`` keep the words of ``seed_seq.generate_state(7, uint64)`` that they had when
streams were assigned by position (:data:`LEGACY_WORDS`, frozen: changing it changes every ``-v0`` episode). Every
other stream's key is ``blake2b(name, key=those seven words)``: a keyed hash of its name, independent of the order
or number of the other streams (never Python's ``hash()``, which is salted per process).
"""

from __future__ import annotations

import hashlib
import math

import numpy as np
from numba import njit

from uwmanip_gym import portable as pm

__all__ = ["LEGACY_WORDS", "STREAMS", "StreamKeys", "counter_normal_pair", "counter_uniforms", "derived_key",
           "normal3"]

# Every stream of an episode: name -> what it draws. A new stream needs only a line here.
STREAMS: dict[str, str] = {
    "plant": "the true plant: link density (masses), Ca, Cd, Cf, linear damping, initial payload",
    "payload": "whether, when and by how much the payload changes during the episode",
    "current_mean": "the heading of the mean ocean current",
    "task": "the random start, goal or path of the randomised tasks (a numpy generator seeded with the key)",
    "current": "the Gauss-Markov fluctuation of the current (normals, drawn inside the kernel)",
    "torque": "internal torque noise of the actuators (normals, inside the kernel)",
    "sensor": "measurement noise on q and qd (normals, inside the kernel)",
    "friction": "the true plant's joint friction (Coulomb and viscous of each joint)",
    "vortex_phase": "the initial vortex-shedding phase of each link",
    "wave_phase": "the phase of each wave component",
    "wave_heading": "the heading of the waves",
}
# -v0's keys: the word of SeedSequence(seed).generate_state(7, uint64) that each stream had (frozen).
LEGACY_WORDS: dict[str, int] = {"plant": 0, "payload": 1, "current_mean": 2, "task": 3, "current": 4, "torque": 5,
                                "sensor": 6}
_N_WORDS = 7
_PERSON = b"uwmanip-stream"


def derived_key(words: np.ndarray, name: str) -> np.uint64:
    """The key of a stream that is not a legacy one: blake2b of its name, keyed by the episode's seed words."""
    digest = hashlib.blake2b(name.encode(), digest_size=8, key=words.tobytes(), person=_PERSON).digest()
    return np.uint64(int.from_bytes(digest, "little"))


class StreamKeys:
    """The keys of one episode's streams, by name: ``keys["current"]`` (a numpy uint64).

    Args:
        seed_seq: the episode's seed sequence.
        streams: the names that may be asked for (default :data:`STREAMS`).
    """

    def __init__(self, seed_seq: np.random.SeedSequence, streams=None):
        self._words = seed_seq.generate_state(_N_WORDS, np.uint64)
        self._streams = STREAMS if streams is None else streams

    def __getitem__(self, name: str) -> np.uint64:
        if name not in self._streams:
            raise KeyError(f"no random stream named {name!r}; the streams are {sorted(self._streams)} "
                           f"(a new one is a line in uwmanip_gym.streams.STREAMS)")
        word = LEGACY_WORDS.get(name)
        return self._words[word] if word is not None else derived_key(self._words, name)


# ---- the counter-based generator ----------------------------------------------------------------------------------
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_SCALE = 1.0 / 9007199254740992.0           # 2^-53


@njit(cache=True)
def _splitmix(key, n):
    z = key + (np.uint64(n) + np.uint64(1)) * _GOLDEN
    z = (z ^ (z >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    return z ^ (z >> np.uint64(31))


@njit(cache=True)
def counter_normal_pair(key, m):
    """Normal numbers 2m and 2m + 1 of the stream with the given key (Box-Muller on splitmix64 outputs 2m, 2m + 1)."""
    u1 = (float(_splitmix(key, 2 * m) >> np.uint64(11)) + 0.5) * _SCALE
    u2 = float(_splitmix(key, 2 * m + 1) >> np.uint64(11)) * _SCALE
    r = math.sqrt(-2.0 * pm.log(u1))
    s, c = pm.sincos(2.0 * math.pi * u2)
    return r * c, r * s


@njit(cache=True)
def normal3(key, m):
    """Three normals from pairs 2m and 2m + 1 (normals 4m .. 4m + 2 of the stream)."""
    z0, z1 = counter_normal_pair(key, 2 * m)
    z2, _ = counter_normal_pair(key, 2 * m + 1)
    return z0, z1, z2


@njit(cache=True)
def counter_uniforms(key, n):
    """The first n uniform numbers on [0, 1) of the stream with the given key."""
    out = np.empty(n)
    for i in range(n):
        out[i] = float(_splitmix(key, i) >> np.uint64(11)) / 9007199254740992.0
    return out
