"""The ``uwmanip`` command line: ``uwmanip compare`` reproduces the paper's comparison.

It composes the layers without breaking them: the env and the evaluation (uwmanip_gym), the controllers
(baselines) and, when present, the trained agents (agents).
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

from uwmanip_gym import ENV_IDS, PROFILES

TASK_IDS = {"position": "UWManip-Position-v0", "track": "UWManip-Track-v0"}
PAIRED_METRICS = ("joint_rmse", "task_rmse", "settling_time", "overshoot", "steady_state_error",
                  "torque_fluctuation")


def _write_csv(path: Path, rows: list[dict]) -> None:
    if not rows:
        return
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def _agent_factory(env_id: str, algo: str):
    from agents.pretrained import load_pretrained

    return lambda env: load_pretrained(env_id, algo, env=env)


DEFAULT_CONTROLLERS = ("PID", "SMC", "TSMC+DOB")


def _policies_per_env(env_ids: list[str], names: list[str] | None, with_agents: bool) -> dict[str, dict]:
    """name -> policy factory, per env id: controllers everywhere, each shipped agent on its own env only.

    ``names`` None means the paper's three controllers plus (unless not with_agents) every shipped agent;
    otherwise exactly the named controllers and agents (agents by display name, e.g. "PPO")."""
    from agents.pretrained import PRETRAINED, display_name
    from baselines import CONTROLLERS

    out = {}
    for env_id in env_ids:
        wanted = DEFAULT_CONTROLLERS if names is None else names
        pol = {name: CONTROLLERS[name].from_env for name in wanted if name in CONTROLLERS}
        for (agent_env, algo) in PRETRAINED:
            shown = display_name(algo)
            if agent_env == env_id and ((names is None and with_agents) or (names is not None and shown in names)):
                pol[shown] = _agent_factory(env_id, algo)
        out[env_id] = pol
    return out


def compare(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")                          # files only, no window
    import uwmanip_gym.plotting as plots
    from baselines import CONTROLLERS
    from baselines.claims import paper_claims
    from uwmanip_gym.evaluation import Evaluation, evaluate

    from agents.pretrained import PRETRAINED, display_name

    env_ids = [TASK_IDS[t] for t in args.tasks]
    known = list(CONTROLLERS) + sorted({display_name(algo) for _, algo in PRETRAINED})
    unknown = set(args.policies or ()) - set(known)
    if unknown:
        print(f"uwmanip compare: unknown policies {sorted(unknown)}; known: {known}", file=sys.stderr)
        return 2
    per_env = _policies_per_env(env_ids, args.policies, not args.no_agents)
    policies = list(dict.fromkeys(name for pol in per_env.values() for name in pol))
    seeds = list(range(args.seed_start, args.seed_start + args.seeds))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    episodes = []
    for env_id in env_ids:
        episodes += evaluate(per_env[env_id], env_id, seeds, env_kwargs={"disturbance": args.disturbance},
                             progress=not args.no_progress).episodes
    ev = Evaluation(episodes)
    wall = time.perf_counter() - t0

    table = ev.table()
    paired = [ev.paired(m, "TSMC+DOB", other, env_id) for env_id in env_ids for m in PAIRED_METRICS
              for other in per_env[env_id] if other != "TSMC+DOB" and "TSMC+DOB" in per_env[env_id]]
    claims = paper_claims(ev)
    ev.to_csv(out / "episodes.csv")
    _write_csv(out / "summary.csv", ev.summary())
    _write_csv(out / "paired.csv", paired)
    settings = {"disturbance": args.disturbance, "seeds": seeds, "tasks": env_ids, "policies": policies,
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


def train_command(args: argparse.Namespace) -> int:
    import json
    import shlex

    from agents.pretrained import PRETRAINED_DIR
    from agents.train import copy_policy, train

    command = "uwmanip " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if args.command_line is None \
        else args.command_line
    run = train(args.algo, args.env, timesteps=args.timesteps, seed=args.seed, residual=args.residual,
                hyperparams=args.hyperparams, runs_dir=args.runs_dir, tensorboard=args.tensorboard,
                eval_every=args.eval_every, progress=not args.no_progress, command=command)
    meta = json.loads((run / "run.json").read_text())
    best = max(meta["eval_history"], key=lambda h: h["return"])
    print(f"run {run}: {meta['timesteps']} steps in {meta['wall_time_s']:.0f} s; best validation return "
          f"{best['return']:.2f} (joint RMSE {best['joint_rmse']:.4g} rad) at {best['timesteps']} steps")
    if args.export:
        dst = PRETRAINED_DIR / args.export
        copy_policy(run / "best", dst, {"env_id": meta["env_id"], "name": meta["name"], "command": meta["command"],
                                        "wall_time_s": meta["wall_time_s"], "trained_timesteps": meta["timesteps"],
                                        "seed": meta["seed"], "validation": best})
        print(f"exported the best model to {dst}")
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
    c.add_argument("--policies", nargs="+", default=None,
                   help="policies to compare: controllers (PID SMC TSMC+DOB TSMC+DOB+eq) and shipped agents by name "
                        "(e.g. PPO); default: PID SMC TSMC+DOB and every shipped agent on its own task")
    c.add_argument("--no-agents", action="store_true",
                   help="with the default policies, leave out the shipped RL agents (agents.PRETRAINED)")
    c.add_argument("--out", default="results/compare", help="output folder (default: results/compare)")
    c.add_argument("--no-figures", action="store_true", help="skip the figures")
    c.add_argument("--no-progress", action="store_true", help="no progress bar")
    c.set_defaults(func=compare)

    t = sub.add_parser(
        "train", help="train an SB3 agent (SAC, TD3, PPO), optionally residual on a controller",
        description="Train on the native batched env with the hyperparameters of agents/hyperparams/<algo>.yml "
                    "(rl-zoo3 layout), evaluate on fixed validation seeds during training and keep the best "
                    "model; the run goes to runs/<env>__<algo>__<seed>__<time>/.")
    t.add_argument("--algo", required=True, choices=["sac", "td3", "ppo"], help="the SB3 algorithm")
    t.add_argument("--env", default="UWManip-Track-v0", choices=list(ENV_IDS), help="env id (default: Track)")
    t.add_argument("--timesteps", type=int, default=None, help="training steps (default: the config's n_timesteps)")
    t.add_argument("--seed", type=int, default=0, help="seed of the run (algorithm, networks, episodes)")
    t.add_argument("--residual", default=None, metavar="CONTROLLER",
                   help="train a residual agent on top of this controller (TSMC+DOB, PID, ...); hyperparameters "
                        "then come from <algo>_residual.yml")
    t.add_argument("--hyperparams", default=None, help="a YAML file in rl-zoo3's layout instead of the default")
    t.add_argument("--runs-dir", default="runs", help="where runs go (default: runs)")
    t.add_argument("--tensorboard", action="store_true", help="write TensorBoard logs into the run folder")
    t.add_argument("--eval-every", type=int, default=None, help="evaluate every N steps (default: 10 per run)")
    t.add_argument("--export", default=None, metavar="NAME",
                   help="copy the best model to agents/pretrained/NAME (to ship it)")
    t.add_argument("--command-line", default=None, help=argparse.SUPPRESS)
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.set_defaults(func=train_command)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if getattr(args, "seeds", 1) < 1:
        print("uwmanip: --seeds must be >= 1", file=sys.stderr)
        return 2
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
