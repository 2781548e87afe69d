"""Solve time of NMPC per control step against the control period dt = 10 ms, and what horizon runs in real time.

    python benchmarks/bench_mpc.py              # horizons 0.1 ... 0.5 s, both tasks (a few minutes)
    python benchmarks/bench_mpc.py --quick      # the default horizon only, shorter episodes
    python benchmarks/bench_mpc.py --json out.json

For each horizon (shooting intervals of 20 ms, and the default 0.3 s also with 10 ms intervals) it runs NMPC
and NMPC+DOB on one episode of each task under the "paper" disturbances (single env, seed 0) and reports, over
every solve: the median, 99th percentile and largest wall time of a solve, the fraction of solves longer than
dt, the median of IPOPT's iterations, the solver failures, and the episode's joint RMSE (what the horizon buys).
A horizon "runs in real time" here when the 99th percentile of the solve's wall time is below dt (the 99th
percentile, not the mean, decides whether deadlines are missed); the CPU time of the solves is reported too,
since on a machine shared with other work the wall time also counts the waits for a core.
The NLP is built (and, the first time on a machine, compiled to C) before the timing starts; the build time is
reported separately. Timings on a machine shared with other work vary; the load average is printed.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import time

import gymnasium as gym
import numpy as np

import uwmanip_gym  # noqa: F401  (registers the envs)
from baselines import NMPC, NMPCDOB, NMPCGains
from uwmanip_gym import PAPER_POSITIONING, paper_path
from uwmanip_gym.evaluation import episode_metrics, run_episode

DT = 0.01
TASKS = {"Track": ("UWManip-Track-v0", paper_path()), "Position": ("UWManip-Position-v0", PAPER_POSITIONING)}


def settings(quick: bool) -> list[tuple[float, int]]:
    """(horizon [s], intervals) to measure."""
    if quick:
        return [(NMPCGains().horizon, NMPCGains().intervals)]
    return [(0.1, 5), (0.2, 10), (0.3, 15), (0.3, 30), (0.5, 25)]


def measure(cls, gains: NMPCGains, env_id: str, task, seconds: float | None) -> dict:
    if seconds is not None:
        task = dataclasses.replace(task, duration=min(task.duration, seconds))
    env = gym.make(env_id, task=task, disturbance="paper")
    start = time.perf_counter()
    ctrl = cls.from_env(env, gains)
    build = time.perf_counter() - start
    trace = run_episode(env, ctrl, seed=0)
    t = np.asarray(ctrl.solve_times) * 1e3
    cpu = np.asarray(ctrl.solve_cpu_times) * 1e3
    return {"policy": cls.name, "task": env_id, "horizon_s": gains.horizon, "intervals": gains.intervals,
            "build_s": build, "solves": len(t), "median_ms": float(np.median(t)),
            "p99_ms": float(np.percentile(t, 99)), "max_ms": float(t.max()),
            "cpu_median_ms": float(np.median(cpu)), "cpu_p99_ms": float(np.percentile(cpu, 99)),
            "over_dt": float(np.mean(t > DT * 1e3)), "iterations": float(np.median(ctrl.iterations)),
            "failures": int(ctrl.n_solver_failures), "joint_rmse": episode_metrics(trace)["joint_rmse"]}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="the default horizon only, 2 s episodes")
    parser.add_argument("--json", default=None, help="also write the rows as JSON to this file")
    args = parser.parse_args(argv)
    seconds = 2.0 if args.quick else None
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, load average "
          f"{load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; dt = {DT * 1e3:.0f} ms\n")
    rows = []
    for horizon, intervals in settings(args.quick):
        gains = dataclasses.replace(NMPCGains(), horizon=horizon, intervals=intervals)
        for cls in (NMPC, NMPCDOB):
            for name, (env_id, task) in TASKS.items():
                row = measure(cls, gains, env_id, task, seconds)
                row["task"] = name
                rows.append(row)
    print("| policy | task | horizon [s] | intervals | wall median [ms] | wall p99 [ms] | wall max [ms] | "
          "CPU median [ms] | CPU p99 [ms] | solves > dt | iterations (median) | failures | joint RMSE [rad] | "
          "build [s] |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['policy']} | {r['task']} | {r['horizon_s']:.1f} | {r['intervals']} | {r['median_ms']:.2f} | "
              f"{r['p99_ms']:.2f} | {r['max_ms']:.1f} | {r['cpu_median_ms']:.2f} | {r['cpu_p99_ms']:.2f} | "
              f"{100 * r['over_dt']:.1f}% | {r['iterations']:.0f} | {r['failures']} | {r['joint_rmse']:.2e} | "
              f"{r['build_s']:.1f} |")
    print()
    for horizon, intervals in settings(args.quick):
        sel = [r for r in rows if r["horizon_s"] == horizon and r["intervals"] == intervals]
        p99, cpu = max(r["p99_ms"] for r in sel), max(r["cpu_p99_ms"] for r in sel)
        verdict = "runs in real time" if p99 < DT * 1e3 else "does not run in real time"
        core = "would" if cpu < DT * 1e3 else "would not"
        print(f"horizon {horizon:.1f} s, {intervals} intervals: worst wall p99 {p99:.2f} ms -> {verdict} at dt = "
              f"{DT * 1e3:.0f} ms on this machine now; worst CPU p99 {cpu:.2f} ms: on a core of its own it {core}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
