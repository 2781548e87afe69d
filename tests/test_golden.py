"""Golden test: what each registered env id produces for a few seeds, pinned bit for bit.

Gymnasium bumps an id's version (``-v4`` -> ``-v5``) whenever its dynamics, reward or episodes change; this test is
how this project notices such a change. For each id, variant and seed it runs 100 steps of a fixed action
sequence and hashes (sha256) the float64 bytes of every observation, reward, flag and ``info`` value, reset
included; ``tests/golden/v0.json`` holds the hashes of ``-v0``.

If the test fails, the episodes of ``-v0`` have changed. Either the change is a bug (fix it), or it is a deliberate
change of behaviour: then register the ids as ``-v1`` (uwmanip_gym/__init__.py), add a line to the env's Version
History, and write the new hashes with

    .venv/bin/python tests/test_golden.py --write tests/golden/v1.json

(the old file stays as the record of ``-v0``). New opt-in behaviour that leaves these variants alone needs no new
version. Besides the hashes, the file keeps a few values of each run (checkpoints), so that a failure says whether
the episodes changed (values differ) or only their last bits (values agree to 1e-9: a different CPU, libm or numba
build; the hashes are those of the machine that wrote the file).
"""

from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import uwmanip_gym

GOLDEN_FILE = Path(__file__).parent / "golden" / "v0.json"
STEPS = 100
SEEDS = (0, 1, 2024)
VARIANTS = {                       # name: kwargs of gym.make
    "paper": {},
    "none": {"disturbance": "none"},
    "rough": {"disturbance": "rough"},
    "randomize": {"randomize": True},
    "encoder_only": {"encoder_only": True},
    "literal": {"path": "literal"},
}
CHECKPOINT_STEPS = (1, STEPS)
CHECKPOINT_RTOL = 1e-9


def actions(n: int = STEPS) -> np.ndarray:
    """A fixed action sequence: smooth sweeps of each joint, with saturating (clipped) stretches."""
    k = np.arange(n)[:, None]
    j = np.arange(3)[None, :]
    return (1.4 * np.sin(0.13 * k + 1.7 * j) * np.cos(0.05 * k / (j + 1))).astype(np.float32)


def cases() -> list[tuple[str, str, dict, int]]:
    out = []
    for env_id in uwmanip_gym.ENV_IDS:
        for variant, kwargs in VARIANTS.items():
            if variant == "literal" and "Track" not in env_id:
                continue                  # the path reading only matters for the tracking task
            for seed in SEEDS:
                out.append((f"{env_id}/{variant}/seed={seed}", env_id, kwargs, seed))
    return out


def _update(h, value) -> None:
    h.update(np.asarray(value, dtype=np.float64).tobytes())


def _hash_step(h, obs, info, extra=()) -> None:
    _update(h, obs)
    for x in extra:
        _update(h, x)
    for key in sorted(info):
        h.update(key.encode())
        _update(h, info[key])


def run_case(env_id: str, kwargs: dict, seed: int) -> dict:
    """Hash and checkpoints of one run: reset(seed) and STEPS steps of actions()."""
    env = gym.make(env_id, **kwargs)
    h = hashlib.sha256()
    obs, info = env.reset(seed=seed)
    _hash_step(h, obs, info)
    checkpoints = {}

    def keep(k, obs, info):
        if k in CHECKPOINT_STEPS:
            checkpoints[str(k)] = [float(x) for x in np.concatenate(
                [np.asarray(obs, dtype=np.float64), info["q"], info["qd"], info["tau_dis"], info["current"],
                 [info["payload_mass"]]])]

    for k, a in enumerate(actions(), start=1):
        obs, reward, terminated, truncated, info = env.step(a)
        _hash_step(h, obs, info, (reward, terminated, truncated))
        keep(k, obs, info)
        if terminated or truncated:
            raise RuntimeError(f"{env_id} {kwargs} seed {seed} ended at step {k}: the golden runs must not end")
    env.close()
    return {"sha256": h.hexdigest(), "checkpoints": checkpoints}


def compute_all() -> dict:
    return {name: run_case(env_id, kwargs, seed) for name, env_id, kwargs, seed in cases()}


def _golden() -> dict:
    if not GOLDEN_FILE.exists():
        pytest.fail(f"{GOLDEN_FILE} is missing; write it with `python tests/test_golden.py --write {GOLDEN_FILE}`")
    return json.loads(GOLDEN_FILE.read_text())["cases"]


@pytest.mark.parametrize("name,env_id,kwargs,seed", cases(), ids=[c[0] for c in cases()])
def test_registered_ids_reproduce_their_golden_episodes(name, env_id, kwargs, seed):
    golden = _golden()
    assert name in golden, f"no golden record for {name}: write the file again (see the module docstring)"
    got = run_case(env_id, kwargs, seed)
    want = golden[name]
    if got["sha256"] == want["sha256"]:
        return
    worst = 0.0
    for k, values in want["checkpoints"].items():
        a, b = np.array(got["checkpoints"][k]), np.array(values)
        worst = max(worst, float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1.0))))
    if worst <= CHECKPOINT_RTOL:
        pytest.fail(f"{name}: the episode differs from the golden one in its last bits only (checkpoints agree to "
                    f"{worst:.1e}): a different CPU, libm or numba build, or a change of rounding. If this is the "
                    f"machine that wrote {GOLDEN_FILE.name}, something changed the arithmetic.")
    pytest.fail(f"{name}: the episode of {env_id} changed (checkpoints differ by up to {worst:.3g}, relative). "
                f"A deliberate change of behaviour bumps the env version; see the module docstring.")


def test_golden_file_covers_exactly_the_cases():
    assert sorted(_golden()) == sorted(c[0] for c in cases())


def test_the_action_sequence_clips_and_varies():
    """The golden runs exercise clipping (|a| > 1) and every joint in both directions."""
    a = actions()
    assert a.shape == (STEPS, 3) and a.dtype == np.float32
    assert np.any(np.abs(a) > 1.0, axis=0).all()
    assert (a.max(axis=0) > 0.5).all() and (a.min(axis=0) < -0.5).all()


def main() -> None:
    parser = argparse.ArgumentParser(description="Write the golden hashes of the registered env ids "
                                                 "(a deliberate change: see this module's docstring).")
    parser.add_argument("--write", type=Path, required=True, help="the JSON file to write, e.g. tests/golden/v1.json")
    args = parser.parse_args()
    data = {"about": "tests/test_golden.py: sha256 of 100 steps of each case; regenerate only with a version bump",
            "steps": STEPS, "ids": list(uwmanip_gym.ENV_IDS), "cases": compute_all()}
    args.write.parent.mkdir(parents=True, exist_ok=True)
    cases_ = sorted(data.pop("cases").items())
    lines = [f" {json.dumps(name)}: {json.dumps(case, sort_keys=True)}" for name, case in cases_]
    head = json.dumps(data, sort_keys=True)[:-1]               # one line per case, for readable diffs
    args.write.write_text(head + ', "cases": {\n' + ",\n".join(lines) + "\n}}\n")
    print(f"wrote {len(lines)} cases to {args.write}")


if __name__ == "__main__":
    main()
