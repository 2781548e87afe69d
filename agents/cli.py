"""The ``uwmanip`` command line: ``uwmanip compare`` reproduces the paper's comparison.

It composes the layers without breaking them: the env and the evaluation (uwmanip_gym), the controllers
(baselines) and, when present, the trained agents (agents).
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
from pathlib import Path

from uwmanip_gym import ENV_IDS, PROFILES

TASK_IDS = {"position": "UWManip-Position-v0", "track": "UWManip-Track-v0"}
PAIRED_METRICS = ("joint_rmse", "task_rmse", "settling_time", "overshoot", "steady_state_error",
                  "torque_fluctuation")


def _claims(ev) -> list[dict]:
    """The paper's claims (PAPER-NOTES.md) checked with paired differences over the seeds.

    A claim "a < b" holds when the 95% CI of the paired difference a - b lies below 0, fails when it lies
    above 0, and is inconclusive otherwise. Threshold claims compare the mean with the threshold."""
    pos, trk = TASK_IDS["position"], TASK_IDS["track"]
    out = []

    def paired(text, metric, a, b, env_id):
        if not (ev.select(a, env_id) and ev.select(b, env_id)):
            return
        p = ev.paired(metric, a, b, env_id)
        lo, hi = p["mean_diff"] - p["ci95"], p["mean_diff"] + p["ci95"]
        verdict = "holds" if hi < 0 else ("does not hold" if lo > 0 else "inconclusive")
        va = ev.summary([metric])
        means = {r["policy"]: r[metric] for r in va if r["env_id"] == env_id}
        out.append({"claim": text, "verdict": verdict, "evidence":
                    f"{metric}: {a} {means[a]:.4g} vs {b} {means[b]:.4g}; paired diff {p['mean_diff']:.3g} "
                    f"± {p['ci95']:.2g} (n = {p['n']})"})

    def threshold(text, metric, a, env_id, limit):
        if not ev.select(a, env_id):
            return
        mean = next(r[metric] for r in ev.summary([metric]) if r["env_id"] == env_id and r["policy"] == a)
        out.append({"claim": text, "verdict": "holds" if mean < limit else "does not hold",
                    "evidence": f"{metric}: {a} {mean:.4g} (threshold {limit})"})

    t = "TSMC+DOB"
    paired("positioning: TSMC+DOB settles faster than SMC", "settling_time", t, "SMC", pos)
    paired("positioning: TSMC+DOB settles faster than PID", "settling_time", t, "PID", pos)
    threshold("positioning: TSMC+DOB shows no oscillation (overshoot below 5%)", "overshoot", t, pos, 5.0)
    paired("positioning: SMC keeps a larger steady-state error than TSMC+DOB", "steady_state_error", t, "SMC", pos)
    paired("positioning: PID is more sluggish than TSMC+DOB (settling)", "settling_time", t, "PID", pos)
    paired("positioning: PID oscillates more than TSMC+DOB (overshoot)", "overshoot", t, "PID", pos)
    paired("tracking: TSMC+DOB stays closer to the path than PID", "task_rmse", t, "PID", trk)
    paired("tracking: TSMC+DOB stays closer to the path than SMC", "task_rmse", t, "SMC", trk)
    paired("tracking: TSMC+DOB needs less torque fluctuation than PID", "torque_fluctuation", t, "PID", trk)
    paired("tracking: TSMC+DOB needs less torque fluctuation than SMC", "torque_fluctuation", t, "SMC", trk)
    return out


def _write_csv(path: Path, rows: list[dict]) -> None:
    if not rows:
        return
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def compare(args: argparse.Namespace) -> int:
    import uwmanip_gym.plotting as plots
    from baselines import CONTROLLERS
    from uwmanip_gym.evaluation import evaluate

    env_ids = [TASK_IDS[t] for t in args.tasks]
    policies = {name: CONTROLLERS[name].from_env for name in args.policies if name in CONTROLLERS}
    unknown = set(args.policies) - set(policies)
    if unknown:
        print(f"uwmanip compare: unknown policies {sorted(unknown)}; known: {list(CONTROLLERS)}", file=sys.stderr)
        return 2
    seeds = list(range(args.seed_start, args.seed_start + args.seeds))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    ev = evaluate(policies, env_ids, seeds, env_kwargs={"disturbance": args.disturbance},
                  progress=not args.no_progress)
    wall = time.perf_counter() - t0

    table = ev.table()
    paired = [ev.paired(m, "TSMC+DOB", other, env_id) for env_id in env_ids for m in PAIRED_METRICS
              for other in policies if other != "TSMC+DOB" and "TSMC+DOB" in policies]
    claims = _claims(ev)
    ev.to_csv(out / "episodes.csv")
    _write_csv(out / "summary.csv", ev.summary())
    _write_csv(out / "paired.csv", paired)
    settings = {"disturbance": args.disturbance, "seeds": seeds, "tasks": env_ids, "policies": list(policies),
                "wall_time_s": wall}
    ev.to_json(out / "results.json", settings=settings, paired=paired, claims=claims)
    lines = [f"# uwmanip compare: disturbance {args.disturbance!r}, seeds {seeds[0]}..{seeds[-1]} "
             f"({len(seeds)} episodes per policy and task)", "", "Mean ± 95% confidence interval over the seeds.",
             "", table, "", "## The paper's claims", "", "| claim | verdict | evidence |", "|---|---|---|"]
    lines += [f"| {c['claim']} | {c['verdict']} | {c['evidence']} |" for c in claims]
    (out / "report.md").write_text("\n".join(lines) + "\n")

    if not args.no_figures:
        for env_id in env_ids:
            stem = "position" if env_id == TASK_IDS["position"] else "track"
            plots.plot_joint_errors(ev, env_id, out / f"fig_{stem}_joint_errors.png")
            plots.plot_torques(ev, env_id, out / f"fig_{stem}_torques.png", seed=seeds[0])
            if stem == "track":
                plots.plot_tip_paths(ev, env_id, out / "fig_track_tip_path.png", seed=seeds[0])
    print(table)
    print()
    for c in claims:
        print(f"[{c['verdict']:>13}] {c['claim']}  ({c['evidence']})")
    print(f"\n{len(ev.episodes)} episodes in {wall:.1f} s; results in {out}/ (report.md, summary.csv, "
          f"episodes.csv, paired.csv, results.json{', figures' if not args.no_figures else ''})")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="uwmanip", description="uwmanip-gym: the underwater manipulator benchmark")
    sub = parser.add_subparsers(dest="command", required=True)
    c = sub.add_parser(
        "compare", help="run the paper's controllers on identical episodes and report (the paper's Figs. 3-9)",
        description="Run PID, SMC and TSMC+DOB on the paper's positioning and tracking tasks over the same seeds "
                    "(every policy meets the same plants, currents, noise and payload events), print the table "
                    "with 95%% confidence intervals and the paper's claims checked by paired differences, and "
                    "write CSV/JSON, a Markdown report and figures in the style of the paper's Figs. 3-9.")
    c.add_argument("--tasks", nargs="+", choices=list(TASK_IDS), default=list(TASK_IDS),
                   help="tasks to run: position (Table III), track (Table IV) (default: both)")
    c.add_argument("--disturbance", choices=sorted(PROFILES), default="paper",
                   help="disturbance profile (default: paper; 'none' is the ideal condition of the tuning)")
    c.add_argument("--seeds", type=int, default=30, help="number of seeds, i.e. episodes per policy and task "
                                                         "(default: 30)")
    c.add_argument("--seed-start", type=int, default=0, help="first seed (default: 0)")
    c.add_argument("--policies", nargs="+", default=["PID", "SMC", "TSMC+DOB"],
                   help="policies to compare (default: PID SMC TSMC+DOB)")
    c.add_argument("--out", default="results/compare", help="output folder (default: results/compare)")
    c.add_argument("--no-figures", action="store_true", help="skip the figures")
    c.add_argument("--no-progress", action="store_true", help="no progress bar")
    c.set_defaults(func=compare)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if getattr(args, "seeds", 1) < 1:
        print("uwmanip: --seeds must be >= 1", file=sys.stderr)
        return 2
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
