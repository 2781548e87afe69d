"""The controllers on the Reach Alpha 5's two env ids, on identical episodes (docs/results/alpha5/).

    python scripts/alpha5_compare.py [--seeds 30] [--disturbance paper] [--out docs/results/alpha5]

Each controller of ``uwmanip compare``'s default set (PID, SMC, TSMC+DOB, CTC, CTC+DOB) runs with its gains tuned
for the Alpha 5 by the paper arm's rule (``python -m baselines.tune --robot alpha5``) on the nominal spec only,
over the same seeds (the same plants, water, payloads and noise for every controller). Writes ``results.md`` (the
table of means with 95% confidence intervals, and the command), ``episodes.csv`` (every episode's metrics) and
``fig_<task>_joint_errors.png``. NMPC is not in it: its CasADi model is the paper arm's closed form (issue 21).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import uwmanip_gym
from baselines import CONTROLLERS
from uwmanip.compare import DEFAULT_CONTROLLERS
from uwmanip_gym import plotting
from uwmanip_gym.atomic import atomic_write_text
from uwmanip_gym.evaluation import evaluate

ROOT = Path(__file__).resolve().parents[1]
METRICS = ("joint_rmse", "task_rmse", "settling_time", "overshoot", "torque_fluctuation", "saturation_ratio")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=30, help="episodes per controller and task (seeds 0..N-1)")
    parser.add_argument("--disturbance", default="paper", choices=sorted(uwmanip_gym.PROFILES))
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "results" / "alpha5")
    args = parser.parse_args(argv)
    if args.seeds < 2:
        parser.error("--seeds must be at least 2 (confidence intervals)")
    args.out.mkdir(parents=True, exist_ok=True)
    policies = {name: CONTROLLERS[name].from_env for name in DEFAULT_CONTROLLERS}
    env_ids = uwmanip_gym.registry.env_ids("alpha5")
    ev = evaluate(policies, env_ids, range(args.seeds), env_kwargs={"disturbance": args.disturbance})
    command = "python scripts/alpha5_compare.py" + "".join(f" {a}" for a in (argv if argv is not None
                                                                           else sys.argv[1:]))
    text = (f"# The controllers on the Reach Alpha 5\n\nMade by `{command}`: {args.seeds} episodes per controller "
            f"and task under \"{args.disturbance}\" (scaled to the arm), every controller on the same seeds.\n\n"
            + ev.table(METRICS) + "\n")
    atomic_write_text(args.out / "results.md", text)
    ev.to_csv(args.out / "episodes.csv")
    for env_id in env_ids:
        name = uwmanip_gym.registry.task(env_id).name
        plotting.plot_joint_errors(ev, env_id, args.out / f"fig_{name}_joint_errors.png")
    print(text)


if __name__ == "__main__":
    main()
