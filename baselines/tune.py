"""The one tuning procedure for the gains the paper does not give (PID, SMC, and TSMC's gamma).

The paper tunes its baselines "so that all controllers show satisfactory performance in ideal conditions". We
make that a rule, applied identically to every controller:

* ideal conditions: the nominal plant, ``disturbance="none"`` (no current, noise, payload or model error);
* the cost of a gain set: on both paper tasks, the mean over time of the summed absolute joint error [rad]
  plus ``FLUCTUATION_WEIGHT`` times the mean summed change of the normalised action per step (it rules out
  chattering, bang-bang gains, which win on error alone);
* every term of a law stays active: PID is designed by pole placement (a triple pole at -omega on each joint's
  nominal inertia, so the integral gain follows from omega), CTC likewise (a double pole at -omega of its
  linearised loop, Kp = omega^2, Kd = 2 omega) and SMC's switching gain stays above zero (in
  ideal conditions both terms only cost, and a search free to drop them would return PD laws);
* the gains: scaled by the nominal model's diagonal inertia at the middle of the positioning move (design
  data, not the plant) and searched on a fixed log-grid of one to three shape parameters; the best grid point
  is kept. Table II's values (Ks = 10, alpha = 2, beta = 0.75) stay fixed. The model-based laws need no
  inertia scaling (CTC's gains act on accelerations; NMPC's weights on normalised errors and torques), and
  NMPC's grid is over its rate and torque weights, with the horizon (0.3 s) and the position weight fixed.

Run ``python -m baselines.tune`` (all controllers but NMPC, which takes minutes and needs CasADi: ``python -m
baselines.tune nmpc nmpc_dob``) or ``python -m baselines.tune pid``; the frozen gains in pid.py, smc.py,
tsmc_dob.py, ctc.py and nmpc.py are its output.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
from dataclasses import asdict
from typing import Callable, Iterable

import gymnasium as gym
import numpy as np

import uwmanip_gym  # noqa: F401  (registers the envs)
from baselines.ctc import CTC, CTCDOB, CTCGains
from baselines.nmpc import NMPC, NMPCDOB, NMPCGains
from baselines.pid import PID, PIDGains
from baselines.smc import SMC, SMCGains
from baselines.tsmc_dob import TSMCDOB, TSMCDOBEq, TSMCDOBGains
from uwmanip_gym import PAPER_POSITIONING, registry
from uwmanip_gym.evaluation import run_episode

FLUCTUATION_WEIGHT = 0.1
TASKS = tuple(t.env_id for t in registry.TASKS if t.tune and t.robot == "paper-arm")   # the paper's two tasks


def tasks_of(robot: str) -> tuple[str, ...]:
    """The env ids a robot's gains are tuned on (its ``tune`` entries of uwmanip_gym/registry.py)."""
    ids = tuple(t.env_id for t in registry.TASKS if t.tune and t.robot == robot)
    if not ids:
        raise ValueError(f"robot {robot!r} has no tasks to tune on; robots with some: "
                         f"{sorted({t.robot for t in registry.TASKS if t.tune})}")
    return ids

# the grids of shape parameters (see the module docstring)
PID_GRID = {"omega": np.geomspace(1.0, 40.0, 25)}
SMC_GRID = {"lam": (1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0), "k": np.geomspace(1.0, 300.0, 10),
            "sigma": (0.05, 0.1, 0.2, 0.4)}
SMC_PHI = 0.1              # boundary layer [rad/s]
TSMC_GRID = {"gamma": np.geomspace(0.3, 20.0, 19)}
CTC_GRID = {"omega": np.geomspace(1.0, 100.0, 31)}      # up to where dt = 10 ms limits the loop
NMPC_GRID = {"qd_weight": np.geomspace(1e-4, 1e-1, 7), "torque_weight": np.geomspace(1e-4, 1e-1, 4)}


def design_inertia(env: gym.Env, robot: str = "paper-arm") -> np.ndarray:
    """Diagonal of the nominal mass matrix halfway along the robot's positioning move [kg m^2]."""
    if robot == "paper-arm":
        move = PAPER_POSITIONING
    else:
        entry = next(t for t in registry.TASKS if t.robot == robot and t.kind == "setpoint")
        move = entry.build(env.unwrapped.params, "shoulder")
    q_mid = 0.5 * (np.array(move.q0) + np.array(move.qf))
    return np.diag(env.unwrapped.nominal_model.mass_matrix(q_mid)).copy()


def pid_gains(m: np.ndarray, omega: float) -> PIDGains:
    """Pole placement on m s^3 + Kd s^2 + Kp s + Ki = m (s + omega)^3: Kp = 3 m w^2, Ki = m w^3, Kd = 3 m w."""
    return PIDGains(kp=_round(3.0 * m * omega ** 2), ki=_round(m * omega ** 3), kd=_round(3.0 * m * omega))


def smc_gains(m: np.ndarray, limits: np.ndarray, lam: float, k: float, sigma: float) -> SMCGains:
    """Ks = m k, Ksat = sigma * torque limit, boundary layer SMC_PHI."""
    n = len(m)
    return SMCGains(lam=_round([lam] * n), ks=_round(m * k), ksat=_round(sigma * limits), phi=(SMC_PHI,) * n)


def tsmc_gains(gamma: float, equivalent_term: bool = False, n: int = 3) -> TSMCDOBGains:
    return TSMCDOBGains(gamma=_round([gamma] * n), equivalent_term=equivalent_term)


def ctc_gains(omega: float, n: int = 3) -> CTCGains:
    """A double pole at -omega of the linearised loop edd + Kd edot + Kp e = 0: Kp = omega^2, Kd = 2 omega."""
    return CTCGains(kp=_round([omega ** 2] * n), kd=_round([2.0 * omega] * n))


def nmpc_gains(qd_weight: float, torque_weight: float) -> NMPCGains:
    """NMPC's weights of the rate error and the torque (the position weight 1, the horizon 0.3 s)."""
    return NMPCGains(qd_weight=_round([qd_weight])[0], torque_weight=_round([torque_weight])[0])


def _round(values) -> tuple[float, ...]:
    """Four significant digits: the frozen gains in the code are exactly what the tuner evaluates."""
    return tuple(float(f"{v:.4g}") for v in values)


def cost(controller_cls, gains, envs: dict[str, gym.Env]) -> float:
    """The tuning cost of a gain set (inf if an episode diverges)."""
    total = 0.0
    for env in envs.values():
        trace = run_episode(env, controller_cls.from_env(env, gains), seed=0)
        if bool(trace["diverged"]):
            return math.inf
        err = np.abs(trace["q_ref"] - trace["q"]).sum(axis=1).mean()
        action = trace["tau"][1:] / trace["torque_limits"]
        fluct = np.abs(np.diff(action, axis=0)).sum(axis=1).mean()
        total += float(err + FLUCTUATION_WEIGHT * fluct)
    return total


def candidates(name: str, m: np.ndarray, limits: np.ndarray) -> Iterable[tuple[dict, object]]:
    grid = {"pid": PID_GRID, "smc": SMC_GRID, "tsmc_dob": TSMC_GRID, "tsmc_dob_eq": TSMC_GRID, "ctc": CTC_GRID,
            "ctc_dob": CTC_GRID, "nmpc": NMPC_GRID, "nmpc_dob": NMPC_GRID}[name]
    n = len(m)
    build: Callable = {"pid": lambda **p: pid_gains(m, **p), "smc": lambda **p: smc_gains(m, limits, **p),
                       "tsmc_dob": lambda **p: tsmc_gains(**p, n=n),
                       "tsmc_dob_eq": lambda **p: tsmc_gains(**p, equivalent_term=True, n=n),
                       "ctc": lambda **p: ctc_gains(**p, n=n), "ctc_dob": lambda **p: ctc_gains(**p, n=n),
                       "nmpc": lambda **p: nmpc_gains(**p), "nmpc_dob": lambda **p: nmpc_gains(**p)}[name]
    keys = list(grid)
    for values in itertools.product(*(grid[k] for k in keys)):
        point = {k: float(v) for k, v in zip(keys, values)}
        yield point, build(**point)


CONTROLLER_CLASSES = {"pid": PID, "smc": SMC, "tsmc_dob": TSMCDOB, "tsmc_dob_eq": TSMCDOBEq, "ctc": CTC,
                      "ctc_dob": CTCDOB, "nmpc": NMPC, "nmpc_dob": NMPCDOB}
SLOW = ("nmpc", "nmpc_dob")       # tuned only when named (minutes each, and CasADi)


def ideal_envs(robot: str = "paper-arm") -> dict[str, gym.Env]:
    return {env_id: gym.make(env_id, disturbance="none") for env_id in tasks_of(robot)}


def tune(name: str, progress: bool = True, robot: str = "paper-arm") -> dict:
    """Search the grid of one controller on a robot's tasks; returns the best point, its gains and cost."""
    from tqdm import tqdm

    envs = ideal_envs(robot)
    any_env = next(iter(envs.values()))
    m = design_inertia(any_env, robot)
    limits = np.asarray(any_env.unwrapped.torque_limits)
    cls = CONTROLLER_CLASSES[name]
    best = {"cost": math.inf}
    pts = list(candidates(name, m, limits))
    for point, gains in tqdm(pts, desc=f"tuning {name}", disable=not progress):
        c = cost(cls, gains, envs)
        if c < best["cost"]:
            best = {"controller": name, "robot": robot, "point": point, "gains": asdict(gains), "cost": c}
    best["grid_size"] = len(pts)
    return best


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("controllers", nargs="*", metavar="CONTROLLER",
                        help=f"controllers to tune, of {list(CONTROLLER_CLASSES)} (default: all but {list(SLOW)})")
    parser.add_argument("--robot", default="paper-arm", choices=sorted({t.robot for t in registry.TASKS if t.tune}),
                        help="the robot whose tasks the gains are tuned on (default: the paper's arm)")
    parser.add_argument("--out", default=None, help="write the results as JSON to this file")
    args = parser.parse_args(argv)
    unknown = set(args.controllers) - set(CONTROLLER_CLASSES)
    if unknown:
        parser.error(f"unknown controllers {sorted(unknown)}; choose from {list(CONTROLLER_CLASSES)}")
    if args.out is not None:                    # checked before the (long) tuning, not after it
        import os

        folder = os.path.dirname(os.path.abspath(args.out))
        if not args.out or os.path.isdir(args.out) or not os.path.isdir(folder) or not os.access(folder, os.W_OK):
            parser.error(f"--out {args.out!r} must be a file in an existing, writable folder")
    results = [tune(name, robot=args.robot)
               for name in args.controllers or [c for c in CONTROLLER_CLASSES if c not in SLOW]]
    for r in results:
        print(f"{r['controller']}: cost {r['cost']:.5f} at {r['point']} (grid of {r['grid_size']})")
        print(f"  gains = {r['gains']}")
    if args.out:
        from uwmanip_gym.atomic import atomic_write_text

        atomic_write_text(args.out, json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
