"""Golden test: what each registered env id produces for a few seeds, step by step.

Gymnasium bumps an id's version (``-v4`` -> ``-v5``) whenever its dynamics, reward or episodes change; this test is
how this project notices such a change. For each id, variant and seed it runs 100 steps of a fixed action
sequence and keeps every observation, reward, flag and ``info`` value, reset included, as one float64 row per
step; ``tests/golden/v0.npz`` holds those of ``-v0`` (one array per case, and its column names).

What is pinned, and how tightly:

- **Across CPUs, bit for bit.** Nothing that decides an episode uses CPU-dispatched numerics: the kernels and the
  episode draws take their sin, cos, exp, log, atan2 from :mod:`uwmanip_gym.portable` (plain IEEE arithmetic in
  one order), never glibc's FMA variants, numpy's AVX2/AVX-512 loops or LAPACK. ``test_cpu_dispatch_changes_no_bit``
  reruns every case, and the controllers' and shipped agents' randomised episodes, in a process with another
  OpenBLAS kernel (``OPENBLAS_CORETYPE``), numba compiling for another CPU (``NUMBA_CPU_NAME``), glibc without its
  AVX/FMA variants (``GLIBC_TUNABLES``) and numpy without its AVX2 and AVX-512 loops (``NPY_DISABLE_CPU_FEATURES``),
  and asserts the same bytes.
- **On one machine, bit for bit**, every case (``test_the_same_seed_gives_the_same_bytes``).
- **Against the stored file, to GOLDEN_RTOL** of each column's largest magnitude, or of 1 where that is smaller
  (SI units). Other versions of numpy, numba or LLVM may still evaluate an expression differently; the tolerance
  lets them pass while it still catches a real change (``test_a_small_change_of_the_arm_fails_the_golden_test``:
  a 1e-6 relative change of any non-zero ArmParams default moves some column by more than 100 x GOLDEN_RTOL).

If the test fails, the episodes of ``-v0`` have changed. Either the change is a bug (fix it), or it is a deliberate
change of behaviour: then register the ids as ``-v1`` (uwmanip_gym/__init__.py), add a line to the env's Version
History, and write the new values with

    .venv/bin/python tests/test_golden.py --write tests/golden/v1.npz

(the old file stays as the record of ``-v0``). New opt-in behaviour that leaves these variants alone needs no new
version. A newly registered id (docs/contributing.md) gets its cases with ``--add tests/golden/v0.npz``, which
first checks that the file's cases still come out and keeps them unchanged.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import os
import platform
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import uwmanip_gym
from uwmanip_gym import ArmParams

GOLDEN_FILE = Path(__file__).parent / "golden" / "v0.npz"
STEPS = 100
SEEDS = (0, 1, 2024)
VARIANTS = {                       # name: kwargs of gym.make
    "paper": {},
    "none": {"disturbance": "none"},
    "rough": {"disturbance": "rough"},
    "ocean": {"disturbance": "ocean"},
    "randomize": {"randomize": True},
    "encoder_only": {"encoder_only": True},
    "literal": {"path": "literal"},
}
GOLDEN_RTOL = 1e-11
# the settings under which test_cpu_dispatch_changes_no_bit reruns the cases, besides this process's own (the
# host CPU everywhere): each changes what the libraries pick by CPU. numpy's names are its feature groups (X86_V3
# = AVX2 + FMA3); "generic" also has numba compile the kernels for a baseline x86-64 (SSE2 only), afresh.
CPU_SETTINGS = {
    "sandybridge-libraries": {"OPENBLAS_CORETYPE": "Sandybridge", "GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2,-FMA",
                              "NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX512_ICL AVX512_SPR"},
    "generic": {"OPENBLAS_CORETYPE": "Prescott", "NUMBA_CPU_NAME": "generic",
                "GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2,-FMA,-AVX",
                "NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX512_ICL AVX512_SPR"},
}
EVAL_SEEDS = range(6)              # randomised episodes of every comparison policy, in the cross-CPU test


def actions(n: int = STEPS, joints: int = 3) -> np.ndarray:
    """A fixed action sequence: smooth sweeps of each joint, with saturating (clipped) stretches."""
    k = np.arange(n)[:, None]
    j = np.arange(joints)[None, :]
    return (1.4 * np.sin(0.13 * k + 1.7 * j) * np.cos(0.05 * k / (j + 1))).astype(np.float32)


def cases() -> list[tuple[str, str, dict, int]]:
    out = []
    for env_id in uwmanip_gym.ENV_IDS:
        for variant, kwargs in VARIANTS.items():
            entry = uwmanip_gym.registry.task(env_id)
            if variant == "literal" and (entry.kind != "path" or entry.robot != "paper-arm"):
                continue                  # the path reading only matters for the paper arm's path task
            for seed in SEEDS:
                out.append((f"{env_id}/{variant}/seed={seed}", env_id, kwargs, seed))
    return out


def _row(obs, info, extra) -> tuple[list[str], np.ndarray]:
    names = [f"obs[{i}]" for i in range(len(obs))] + ["reward", "terminated", "truncated"]
    parts = [np.asarray(obs, dtype=np.float64), np.asarray(extra, dtype=np.float64)]
    for key in sorted(info):
        v = np.asarray(info[key], dtype=np.float64).ravel()
        names += [key] if v.size == 1 and np.ndim(info[key]) == 0 else [f"{key}[{i}]" for i in range(v.size)]
        parts.append(v)
    return names, np.concatenate(parts)


def run_case(env_id: str, kwargs: dict, seed: int, params: ArmParams | None = None,
             ) -> tuple[list[str], np.ndarray]:
    """The column names and the (STEPS + 1, columns) float64 values of one run: reset(seed) (reward and flags 0)
    and STEPS steps of actions()."""
    env = gym.make(env_id, **kwargs, **({} if params is None else {"params": params}))
    obs, info = env.reset(seed=seed)
    names, first = _row(obs, info, (0.0, 0.0, 0.0))
    rows = [first]
    for k, a in enumerate(actions(joints=env.action_space.shape[0]), start=1):
        obs, reward, terminated, truncated, info = env.step(a)
        step_names, row = _row(obs, info, (reward, terminated, truncated))
        assert step_names == names, "the info keys of a step differ from those of reset"
        rows.append(row)
        if terminated or truncated:
            raise RuntimeError(f"{env_id} {kwargs} seed {seed} ended at step {k}: the golden runs must not end")
    env.close()
    return names, np.array(rows)


def compute_all(params: ArmParams | None = None) -> dict[str, tuple[list[str], np.ndarray]]:
    return {name: run_case(env_id, kwargs, seed, params) for name, env_id, kwargs, seed in cases()}


def deviation(got: np.ndarray, want: np.ndarray) -> tuple[float, int, int]:
    """The largest |got - want| relative to its column's largest |want|, but at least 1 (SI units: a column that
    stays near zero, such as the disturbance torque without disturbances, is compared in absolute terms), with the
    step and column where it is; NaN where the other is not counts as infinite."""
    scale = np.maximum(np.max(np.abs(np.nan_to_num(want)), axis=0), 1.0)
    rel = np.abs(got - want) / scale
    rel = np.where(np.isnan(got) | np.isnan(want), np.where(np.isnan(got) == np.isnan(want), 0.0, np.inf), rel)
    step, col = np.unravel_index(int(np.argmax(rel)), rel.shape)
    return float(rel[step, col]), int(step), int(col)


_golden_cache: dict | None = None


def _golden() -> dict[str, tuple[list[str], np.ndarray]]:
    global _golden_cache
    if _golden_cache is None:
        if not GOLDEN_FILE.exists():
            pytest.fail(f"{GOLDEN_FILE} is missing; write it with "
                        f"`python tests/test_golden.py --write {GOLDEN_FILE}`")
        with np.load(GOLDEN_FILE, allow_pickle=False) as z:
            names = [str(n) for n in z["cases"]]
            _golden_cache = {n: ([str(c) for c in z[f"{n}:columns"]], z[n]) for n in names}
            _golden_cache["__about__"] = str(z["about"])
    return _golden_cache


@pytest.mark.parametrize("name,env_id,kwargs,seed", cases(), ids=[c[0] for c in cases()])
def test_registered_ids_reproduce_their_golden_episodes(name, env_id, kwargs, seed):
    golden = _golden()
    assert name in golden, (f"no golden record for {name}: a newly registered id? add its cases with `python "
                            f"tests/test_golden.py --add {GOLDEN_FILE}` (see the module docstring)")
    want_names, want = golden[name]
    names, got = run_case(env_id, kwargs, seed)
    assert names == want_names, f"{name}: the observation or info layout changed ({names} vs {want_names})"
    worst, step, col = deviation(got, want)
    assert worst <= GOLDEN_RTOL, (
        f"{name}: the episode of {env_id} changed: {names[col]} at step {step} is {got[step, col]!r}, golden "
        f"{want[step, col]!r} ({worst:.3g} of the column's magnitude; tolerance {GOLDEN_RTOL:g}). A deliberate "
        f"change of behaviour bumps the env version; see the module docstring. File written by: "
        f"{golden['__about__']}")


def test_golden_file_covers_exactly_the_cases():
    assert sorted(k for k in _golden() if k != "__about__") == sorted(c[0] for c in cases())


def test_add_fills_in_a_missing_id_and_refuses_a_moved_episode(tmp_path):
    """``--add`` (a newly registered id, docs/contributing.md) computes only the cases a file lacks, and refuses,
    leaving the file as it was, when a case the file holds no longer comes out."""
    with np.load(GOLDEN_FILE, allow_pickle=False) as z:
        full = {k: z[k] for k in z.files}
    names = [str(n) for n in full["cases"]]
    missing = [n for n in names if n.startswith(names[-1].split("/")[0] + "/")]     # every case of one id
    lacking = {k: v for k, v in full.items() if k.split(":")[0] not in missing}
    lacking["cases"] = np.array([n for n in names if n not in missing])
    part = tmp_path / "part.npz"
    np.savez(part, **lacking)
    run = [sys.executable, __file__, "--add", str(part)]
    result = subprocess.run(run, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    with np.load(part, allow_pickle=False) as z:
        assert sorted(map(str, z["cases"])) == sorted(names)
        for n in names:
            assert np.array_equal(z[n], full[n]) and list(z[f"{n}:columns"]) == list(full[f"{n}:columns"]), n
        assert "cases added by" in str(z["about"])
    moved = dict(lacking)
    moved[names[0]] = lacking[names[0]] * (1 + 1e-6)
    np.savez(part, **moved)
    before = part.read_bytes()
    result = subprocess.run(run, capture_output=True, text=True, timeout=600)
    assert result.returncode != 0 and "no longer reproduces" in result.stderr
    assert part.read_bytes() == before


def test_the_action_sequence_clips_and_varies():
    """The golden runs exercise clipping (|a| > 1) and every joint in both directions."""
    a = actions()
    assert a.shape == (STEPS, 3) and a.dtype == np.float32
    assert np.any(np.abs(a) > 1.0, axis=0).all()
    assert (a.max(axis=0) > 0.5).all() and (a.min(axis=0) < -0.5).all()


def test_the_same_seed_gives_the_same_bytes():
    """Every case, run twice in one process, gives identical bytes (and so do new env objects)."""
    for name, env_id, kwargs, seed in cases():
        a = run_case(env_id, kwargs, seed)[1]
        b = run_case(env_id, kwargs, seed)[1]
        assert a.tobytes() == b.tobytes(), name


def _perturbed_fields() -> list[tuple[str, ArmParams]]:
    """ArmParams with one non-zero default (or one entry of a tuple) made 1e-6 larger, relatively."""
    base = ArmParams()
    out = []
    for f in dataclasses.fields(ArmParams):
        v = getattr(base, f.name)
        entries = list(enumerate(v)) if isinstance(v, tuple) else [(None, v)]
        for i, x in entries:
            if x == 0.0:
                continue                 # a relative change of zero is no change
            new = x * (1.0 + 1e-6)
            value = new if i is None else tuple(new if j == i else y for j, y in enumerate(v))
            out.append((f.name if i is None else f"{f.name}[{i}]", dataclasses.replace(base, **{f.name: value})))
    return out


@pytest.mark.parametrize("field,params", _perturbed_fields(), ids=[f for f, _ in _perturbed_fields()])
def test_a_small_change_of_the_arm_fails_the_golden_test(field, params):
    """A 1e-6 relative change of any ArmParams default moves some golden column by far more than GOLDEN_RTOL."""
    golden = _golden()
    worst = 0.0
    for name, env_id, kwargs, seed in cases():
        if uwmanip_gym.registry.task(env_id).robot != "paper-arm":
            continue                     # ArmParams are the paper arm's
        worst = max(worst, deviation(run_case(env_id, kwargs, seed, params)[1], golden[name][1])[0])
        if worst > 100 * GOLDEN_RTOL:
            return
    pytest.fail(f"changing ArmParams.{field} by 1e-6 moved the golden episodes by only {worst:.3g} of a column")


# ---- across CPUs -----------------------------------------------------------------------------------------------
def policy_metrics() -> dict[str, np.ndarray]:
    """joint_rmse and torque_fluctuation of every comparison policy (controllers and shipped agents) over
    EVAL_SEEDS randomised episodes of each task: what `uwmanip compare` and the sweeps report."""
    from uwmanip.compare import comparison_policies
    from uwmanip_gym.evaluation import evaluate

    out = {}
    paper_ids = uwmanip_gym.registry.env_ids("paper-arm")          # the controllers run on the paper's arm
    for env_id, policies in comparison_policies(paper_ids).items():
        ev = evaluate(policies, env_id, EVAL_SEEDS, env_kwargs={"randomize": True}, keep_traces=False,
                      progress=False)
        for r in ev.episodes:
            out[f"{env_id}/{r.policy}/seed={r.seed}"] = np.array(
                [r.metrics["joint_rmse"], r.metrics["torque_fluctuation"], r.metrics["return"]])
    return out


@functools.lru_cache(maxsize=1)
def _dumped() -> dict[str, np.ndarray]:
    """Every case's values and every policy's metrics (what the cross-CPU test compares), computed once."""
    return {**{f"case:{n}": v for n, (_, v) in compute_all().items()},
            **{f"policy:{n}": v for n, v in policy_metrics().items()}}


@pytest.mark.parametrize("setting", sorted(CPU_SETTINGS))
def test_cpu_dispatch_changes_no_bit(setting, tmp_path):
    """Under other CPU-dispatch settings every golden case and every policy's randomised episodes are the same
    bytes as here (kernels for another CPU compile afresh, in a cache folder of their own)."""
    env = {**os.environ, **CPU_SETTINGS[setting]}
    if "NUMBA_CPU_NAME" in env:
        env["NUMBA_CACHE_DIR"] = str(tmp_path / "numba")
    out = tmp_path / "dump.npz"
    proc = subprocess.run([sys.executable, __file__, "--dump", str(out)], env=env, capture_output=True, text=True,
                          timeout=600, cwd=Path(__file__).parent.parent)
    assert proc.returncode == 0, proc.stderr[-3000:]
    here = _dumped()
    with np.load(out, allow_pickle=False) as z:
        assert sorted(z.files) == sorted(here)
        differ = [k for k in here if z[k].tobytes() != here[k].tobytes()]
    assert not differ, f"under {CPU_SETTINGS[setting]}: {len(differ)} of {len(here)} differ, e.g. {differ[:5]}"


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def main() -> None:
    parser = argparse.ArgumentParser(description="Write the golden values of the registered env ids "
                                                 "(a deliberate change: see this module's docstring).")
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--write", type=Path, help="the npz file to write, e.g. tests/golden/v1.npz")
    group.add_argument("--add", type=Path, help="add the cases of newly registered ids to this npz file (e.g. "
                                                  "tests/golden/v0.npz), after checking that its cases still come "
                                                  "out within GOLDEN_RTOL; they are kept as they are")
    group.add_argument("--dump", type=Path, help=argparse.SUPPRESS)       # test_cpu_dispatch_changes_no_bit's
    args = parser.parse_args()
    if args.dump:
        np.savez(args.dump, **_dumped())
        return
    import numba

    if args.add:
        with np.load(args.add, allow_pickle=False) as z:
            kept = {str(n): ([str(c) for c in z[f"{n}:columns"]], z[str(n)]) for n in z["cases"]}
            about = str(z["about"])
        todo = {name: (env_id, kwargs, seed) for name, env_id, kwargs, seed in cases()}
        gone = sorted(set(kept) - set(todo))
        if gone:
            sys.exit(f"{args.add} holds cases no registered id runs ({gone[:3]}...): a removed id is a new file")
        for name in kept:
            names, got = run_case(*todo[name])
            if names != kept[name][0] or deviation(got, kept[name][1])[0] > GOLDEN_RTOL:
                sys.exit(f"{name} no longer reproduces {args.add}: the change moves existing episodes (a new "
                         f"version, see this module's docstring), so nothing was added")
        computed = {**kept, **{name: run_case(*todo[name]) for name in sorted(set(todo) - set(kept))}}
        args.write = args.add
    else:
        computed = compute_all()
        about = None
    written_by = (f"uwmanip-gym {uwmanip_gym.__version__}, numpy {np.__version__}, numba {numba.__version__}, "
                  f"{platform.machine()}, {_cpu_model()}")
    arrays = {"cases": np.array(sorted(computed)),
              "about": np.array(written_by if about is None else f"{about}; cases added by {written_by}")}
    for name, (names, values) in computed.items():
        arrays[name] = values
        arrays[f"{name}:columns"] = np.array(names)
    args.write.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(args.write, **arrays)
    print(f"wrote {len(computed)} cases to {args.write}")


if __name__ == "__main__":
    main()
