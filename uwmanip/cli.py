"""The ``uwmanip`` command line: ``uwmanip compare`` reproduces the paper's comparison.

It composes the layers without breaking them: the env and the evaluation (uwmanip_gym), the controllers
(baselines) and, when present, the trained agents (agents).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from uwmanip_gym import ENV_IDS, PROFILES, registry

from uwmanip.compare import DEFAULT_TASKS, TASK_IDS

DEFAULT_TRAIN_ENV = registry.by_name("track").env_id     # the paper's tracking task


def _compare_errors(args: argparse.Namespace) -> str | None:
    """What is wrong with compare's arguments, or None; checked before anything runs or is created."""
    if args.seeds < 1:
        return f"--seeds must be >= 1 (the number of episodes per policy and task), got {args.seeds}"
    if args.seed_start < 0:
        return f"--seed-start must be >= 0, got {args.seed_start}"
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        return f"--out {args.out!r} exists and is not a folder (compare writes a folder of results)"
    probe = out
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        return f"--out {args.out!r}: {probe} is a file, not a folder"
    if not os.access(probe, os.W_OK | os.X_OK):
        return f"--out {args.out!r}: cannot create or write files in {probe}"
    return None


def compare(args: argparse.Namespace) -> int:
    """``uwmanip compare``: uwmanip.compare's run and files, with the argument checks, the figures and the
    printout."""
    error = _compare_errors(args)
    if error:
        print(f"uwmanip compare: {error}", file=sys.stderr)
        return 2
    from uwmanip.compare import comparison_policies, run_comparison, write_comparison
    from uwmanip.figures import FigureError, FigureWorkers, figure_episodes
    from agents.pretrained import MissingAgentError

    args.tasks = list(dict.fromkeys(args.tasks))   # a task named twice runs once (as a policy named twice)
    env_ids = [TASK_IDS[t] for t in args.tasks]
    try:                                           # every check before anything runs, forks or is created
        comparison_policies(env_ids, args.policies, not args.no_agents)
    except (ValueError, ImportError, MissingAgentError) as err:   # MissingAgentError: an incomplete installation
        print(f"uwmanip compare: {err}", file=sys.stderr)
        return 2
    seeds = list(range(args.seed_start, args.seed_start + args.seeds))

    # the figures of each task are drawn in worker processes while the next task runs (uwmanip/figures.py)
    with FigureWorkers(0 if args.no_figures else None) as figures:
        def start_figures(episodes: list, env_id: str) -> None:
            if not args.no_figures:
                for figure in _figures(env_id, seeds[0]):
                    figures.submit(figure_episodes(episodes, env_id, figure[1], figure[2].get("seed")), env_id,
                                   figure)

        t0 = time.perf_counter()
        ev = run_comparison(args.tasks, args.policies, seeds, args.disturbance, not args.no_agents,
                            per_episode=args.per_episode, progress=not args.no_progress, on_task=start_figures)
        wall = time.perf_counter() - t0
        try:
            pngs = figures.results()
        except FigureError as err:                 # nothing written: a failed run leaves no folder behind
            print(f"uwmanip compare: {err}", file=sys.stderr)
            return 1
    out = Path(args.out)
    claims = write_comparison(ev, out, args.disturbance, wall, pngs)
    print(ev.table())
    print()
    for c in claims:
        print(f"[{c['verdict']:>13}] {c['claim']}  ({c['evidence']})")
    print(f"\n{len(ev.episodes)} episodes in {wall:.1f} s; results in {out}/ (report.md, summary.csv, "
          f"episodes.csv, paired.csv, results.json{', figures' if not args.no_figures else ''})")
    return 0


def _figures(env_id: str, seed: int) -> list[tuple[str, str, dict]]:
    """compare's figures of one task (its registry entry's): (file name, uwmanip_gym.plotting function, keyword
    arguments)."""
    return [(f.file, f.function, {"seed": seed} if f.seeded else {}) for f in registry.task(env_id).figures]


def _export_folder(value: str | bool, env_id: str, name: str) -> str:
    """The folder ``--export`` writes: the one agent (env_id, name) derives (agents.pretrained.agent_folder). A
    folder named on the command line must be that one (ValueError otherwise): an agent has one name."""
    from agents.pretrained import agent_folder

    folder = agent_folder(env_id, name)
    if value is not True and value != folder:
        raise ValueError(f"--export {value!r}: agent {(env_id, name)} ships as agents/pretrained/{folder} (the "
                         f"folder derives from the env and the name); pass --export alone, and --name to choose "
                         f"another name")
    return folder


def train_command(args: argparse.Namespace) -> int:
    import json
    import shlex

    from agents.runs import CheckpointError, best_evaluation
    from agents.train import TrainingInterrupted, check_export, export_policy, plan_run, train

    command = "uwmanip " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if args.command_line is None \
        else args.command_line
    if args.resume is None and args.algo is None:
        print("uwmanip train: --algo is required (or --resume RUN_DIR to continue a run)", file=sys.stderr)
        return 2
    env_id = args.env if args.env is not None or args.resume is not None else DEFAULT_TRAIN_ENV
    kwargs = dict(algo=args.algo, env_id=env_id, timesteps=args.timesteps, seed=args.seed, residual=args.residual,
                  hyperparams=args.hyperparams, runs_dir=args.runs_dir, tensorboard=args.tensorboard,
                  eval_every=args.eval_every, resume=args.resume, name=args.name,
                  env_kwargs={"randomize": True} if args.randomize else None)
    try:                                           # every check before anything is trained or created
        plan = plan_run(**kwargs)
        if args.export is not None:
            args.export = _export_folder(args.export, plan.env_id, plan.name)
            check_export(args.export, args.overwrite, key=(plan.env_id, plan.name))
    except ValueError as exc:
        print(f"uwmanip train: {exc}", file=sys.stderr)
        return 2
    try:
        run = train(**kwargs, progress=not args.no_progress, command=command)
    except TrainingInterrupted as exc:
        print(f"uwmanip train: {exc}", file=sys.stderr)
        return 130
    except CheckpointError as exc:                 # a checkpoint that does not fit the run's model, found on loading
        print(f"uwmanip train: {exc}", file=sys.stderr)
        return 2
    meta = json.loads((run / "run.json").read_text())
    best = best_evaluation(meta["eval_history"])
    what = "training return" if "train_return" in best and best["train_return"] != best["return"] else "return"
    print(f"run {run}: {meta['timesteps']} steps in {meta['wall_time_s']:.0f} s; best validation {what} "
          f"{best.get('train_return', best['return']):.2f} (joint RMSE {best['joint_rmse']:.4g} rad, torque "
          f"fluctuation {best.get('torque_fluctuation', float('nan')):.3g} N m) at {best['timesteps']} steps")
    if args.export is not None:
        try:
            dst = export_policy(run / "best", args.export, {
                "env_id": meta["env_id"], "name": meta["name"], "command": meta["command"],
                "wall_time_s": meta["wall_time_s"], "trained_timesteps": meta["timesteps"], "seed": meta["seed"],
                "validation": best, "commands": [s["command"] for s in meta["segments"]]},
                overwrite=args.overwrite, key=(meta["env_id"], meta["name"]))
        except (ValueError, OSError) as exc:
            print(f"uwmanip train: the run is saved in {run}, but the export failed: {exc}", file=sys.stderr)
            return 1
        print(f"exported the best model to {dst}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from baselines import CONTROLLERS, MPC_CONTROLLERS
    from uwmanip.compare import DEFAULT_CONTROLLERS

    parser = argparse.ArgumentParser(prog="uwmanip", description="uwmanip-gym: the underwater manipulator benchmark")
    sub = parser.add_subparsers(dest="command", required=True)
    c = sub.add_parser(
        "compare", help="run the paper's controllers on identical episodes and report (the paper's Figs. 3-9)",
        description="Run PID, SMC and TSMC+DOB on the paper's positioning and tracking tasks over the same seeds "
                    "(every policy meets the same plants, currents, noise and payload events), print the table "
                    "with 95% confidence intervals and the paper's claims checked by paired differences, and "
                    "write CSV/JSON, a Markdown report and figures in the style of the paper's Figs. 3-9.")
    c.add_argument("--tasks", nargs="+", choices=list(TASK_IDS), default=list(DEFAULT_TASKS),
                   help="tasks to run, each once: " + "; ".join(f"{name} ({registry.task(env_id).title})"
                                                                for name, env_id in TASK_IDS.items())
                        + f" (default: {' '.join(DEFAULT_TASKS)})")
    c.add_argument("--disturbance", choices=sorted(PROFILES), default="paper",
                   help="disturbance profile (default: paper; 'none' is the ideal condition of the tuning)")
    c.add_argument("--seeds", type=int, default=30, help="number of seeds, i.e. episodes per policy and task "
                                                         "(default: 30)")
    c.add_argument("--seed-start", type=int, default=0, help="first seed (default: 0)")
    c.add_argument("--policies", nargs="+", default=None,
                   help=f"policies to compare: controllers ({' '.join(CONTROLLERS)}, and {' '.join(MPC_CONTROLLERS)}"
                        f", a few ms a step, with the mpc extra) and shipped agents by name (e.g. PPO); default: "
                        f"{' '.join(DEFAULT_CONTROLLERS)} and every shipped agent on its own task")
    c.add_argument("--no-agents", action="store_true",
                   help="with the default policies, leave out the shipped RL agents (agents.PRETRAINED)")
    c.add_argument("--out", default="results/compare", help="output folder (default: results/compare)")
    c.add_argument("--no-figures", action="store_true", help="skip the figures")
    c.add_argument("--no-progress", action="store_true", help="no progress bar")
    c.add_argument("--per-episode", action="store_true",
                   help="run every episode on its own in the single env (the reference path, about 10x slower; "
                        "same results) instead of all seeds of a policy together in the vector env")
    c.set_defaults(func=compare)

    t = sub.add_parser(
        "train", help="train an SB3 agent (SAC, TD3, PPO), optionally residual on a controller",
        description="Train on the native batched env with the hyperparameters of agents/hyperparams/<algo>.yml "
                    "(rl-zoo3 layout), evaluate on fixed validation seeds during training and keep the best "
                    "model; the run goes to runs/<env>__<algo>__<seed>__<time>/. Ctrl-C saves the run (final/, "
                    "checkpoint/, run.json marked interrupted) and exits with 130; --resume continues it.")
    t.add_argument("--algo", default=None, choices=["sac", "td3", "ppo"],
                   help="the SB3 algorithm (required unless --resume)")
    t.add_argument("--env", default=None, choices=list(ENV_IDS), help=f"env id (default: {DEFAULT_TRAIN_ENV})")
    t.add_argument("--timesteps", type=int, default=None,
                   help="training steps (default: the config's n_timesteps; with --resume, the run's total). SB3 "
                        "stops between rollouts: PPO rounds up to whole rollouts of n_envs x n_steps (below one "
                        "rollout it reduces n_steps), SAC/TD3 to multiples of n_envs; a printed note says so")
    t.add_argument("--seed", type=int, default=None, help="seed of the run (algorithm, networks, episodes; default 0)")
    t.add_argument("--residual", default=None, metavar="CONTROLLER",
                   help="train a residual agent on top of this controller (TSMC+DOB, PID, ...); hyperparameters "
                        "then come from <algo>_residual.yml")
    t.add_argument("--hyperparams", default=None, help="a YAML file in rl-zoo3's layout instead of the default")
    t.add_argument("--randomize", action="store_true",
                   help="train and validate on random tasks (random paths for tracking, random start and goal for "
                        "positioning): the env's randomize=True")
    t.add_argument("--name", default=None,
                   help="the agent's name (default: the algorithm, e.g. ppo, or ppo-residual-tsmc+dob): the run "
                        "folder's and, with --export, the key (env_id, name) it ships under, e.g. ppo-smooth")
    t.add_argument("--runs-dir", default="runs", help="where runs go (default: runs)")
    t.add_argument("--tensorboard", action="store_true", help="write TensorBoard logs into the run folder")
    t.add_argument("--eval-every", type=int, default=None,
                   help="evaluate every N steps, at the next rollout boundary (default: 10 per run)")
    t.add_argument("--resume", default=None, metavar="RUN_DIR",
                   help="continue an interrupted run in its folder (same step count, optimiser state, replay "
                        "buffer, normalisation, evaluation history); its settings are kept, so leave out --algo, "
                        "--env, --seed, --residual, --hyperparams; --timesteps sets a new total")
    t.add_argument("--export", nargs="?", const=True, default=None, metavar="FOLDER",
                   help="copy the best model to agents/pretrained/<folder>, the folder the agent's env and name "
                        "derive (e.g. track_ppo_smooth for --name ppo-smooth on UWManip-Track-v0), to ship it; "
                        "FOLDER, if given, must be that one. Checked before training: an existing folder is refused "
                        "unless --overwrite is given and it holds only what export writes (model.zip, actor.npz, "
                        "obs_rms.npz, policy.json); then only those files are replaced, nothing else is deleted")
    t.add_argument("--overwrite", action="store_true", help="let --export replace an earlier export of the agent")
    t.add_argument("--command-line", default=None, help=argparse.SUPPRESS)
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.set_defaults(func=train_command)

    w = sub.add_parser(
        "sweep", help="run a sweep spec (policies x env ids x disturbances x seeds) on Ray Tune",
        description="Train and evaluate every trial of SPEC (one per policy, env id, disturbance and training "
                    "seed) on Ray Tune: locally in this process by default, on a cluster with --address. Writes "
                    "trials.csv, summary.csv (mean and IQM with bootstrap intervals), report.md, figures and the "
                    "trained models to --out. See docs/sweeps.md.")
    w.add_argument("spec", help="the sweep spec (YAML; e.g. sweeps/quick.yml)")
    w.add_argument("--address", default=None,
                   help="a Ray cluster to run on: auto, ray://HOST:10001 or HOST:PORT (default: start Ray here)")
    w.add_argument("--connect-timeout", type=float, default=10.0, metavar="SECONDS",
                   help="with --address, give up when the cluster has not answered after this long (default: 10)")
    w.add_argument("--out", default=None,
                   help="output folder (default: results/sweeps/<name>); a new sweep needs a new or empty one")
    w.add_argument("--resume", action="store_true",
                   help="continue the interrupted sweep in --out (same spec): finished trials are not rerun")
    w.add_argument("--retry-failed", action="store_true", help="with --resume, run the failed trials again")
    w.add_argument("--max-concurrent", type=int, default=None, metavar="K",
                   help="at most K trials at once (default: as many as the CPUs allow)")
    w.add_argument("--storage", default=None,
                   help="where Tune keeps its state and the trials' folders (default: --out); on a cluster "
                        "without a shared file system, a URI every node can write, e.g. s3://bucket/sweeps; "
                        "--resume keeps the sweep's own")
    w.add_argument("--verbose", type=int, choices=(0, 1, 2), default=1, help="Tune's output (default: 1)")
    w.add_argument("--no-figures", action="store_true", help="skip the figures")
    w.set_defaults(func=sweep_command)
    return parser


def sweep_command(args: argparse.Namespace) -> int:
    from agents.sweep import SpecError, SweepError, run_sweep
    from agents.sweep.runner import describe

    try:
        result = run_sweep(args.spec, out=args.out, address=args.address, resume=args.resume,
                           max_concurrent=args.max_concurrent, retry_failed=args.retry_failed,
                           storage=args.storage, verbose=args.verbose, figures=not args.no_figures,
                           connect_timeout=args.connect_timeout)
    except (SpecError, SweepError) as exc:
        text = str(exc)                            # one short message, whatever value it quotes
        print(f"uwmanip sweep: {text if len(text) <= 2000 else text[:2000] + '...'}", file=sys.stderr)
        return 2
    print(describe(result))
    return 130 if result.interrupted else (1 if result.failed else 0)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
