"""Random streams keyed by name (issue 13): -v0's streams keep their keys, a new stream re-rolls nothing, and no
two streams share a key."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from uwmanip_gym import streams
from uwmanip_gym.streams import LEGACY_WORDS, STREAMS, StreamKeys, counter_uniforms, derived_key


def test_legacy_streams_keep_the_words_they_had_by_position():
    """-v0 assigned the streams the words of generate_state(7) in this order; the names keep exactly those."""
    order = ("plant", "payload", "current_mean", "task", "current", "torque", "sensor")
    for seed in (0, 1, 2024, 2 ** 40 + 3):
        seq = np.random.SeedSequence(seed)
        words = seq.generate_state(len(order), np.uint64)
        keys = StreamKeys(seq)
        for i, name in enumerate(order):
            assert keys[name] == words[i], (seed, name)
    assert set(LEGACY_WORDS) == set(order) <= set(STREAMS)
    assert sorted(LEGACY_WORDS.values()) == list(range(len(order)))


def test_adding_a_stream_leaves_every_other_draw_unchanged():
    seq = np.random.SeedSequence(99)
    before = StreamKeys(seq)
    extended = {"vortex_phase_extra": "a new stream", **STREAMS, "another_new": "and one at the end"}
    after = StreamKeys(seq, streams=extended)
    for name in STREAMS:
        assert after[name] == before[name], name
        np.testing.assert_array_equal(counter_uniforms(after[name], 8), counter_uniforms(before[name], 8))
    # the new streams have keys of their own, which depend on the name only
    assert after["vortex_phase_extra"] != after["another_new"]
    assert after["another_new"] == StreamKeys(seq, streams={"another_new": ""})["another_new"]


def test_names_never_collide_with_legacy_keys_or_each_other():
    candidates = list(dict.fromkeys(list(STREAMS) + ["plant2", "task ", "Plant", "wave_phase2"]))
    for seed in range(300):
        keys = StreamKeys(np.random.SeedSequence(seed), streams=dict.fromkeys(candidates, ""))
        values = [int(keys[name]) for name in candidates]
        assert len(set(values)) == len(values), seed


def test_derived_keys_are_stable_across_processes():
    """The key of a new stream is a keyed hash of its name (not Python's salted hash()): pinned here, and the same
    in a fresh interpreter with another hash seed."""
    words = np.random.SeedSequence(0).generate_state(7, np.uint64)
    key = derived_key(words, "vortex_phase")
    code = ("import numpy as np; from uwmanip_gym.streams import derived_key; "
            "print(int(derived_key(np.random.SeedSequence(0).generate_state(7, np.uint64), 'vortex_phase')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={"PYTHONHASHSEED": "12345", "PATH": ""})
    assert int(out.stdout.strip()) == int(key)
    assert int(key) == 2704794473025591139


def test_unknown_stream_names_are_refused():
    keys = StreamKeys(np.random.SeedSequence(0))
    with pytest.raises(KeyError, match="no random stream named 'plnat'"):
        keys["plnat"]


def test_every_stream_is_documented():
    assert all(isinstance(v, str) and len(v) > 10 for v in STREAMS.values())
    assert streams.__doc__ and "blake2b" in streams.__doc__
