"""The RL study of docs/agents.md: tables, figures and per-seed results from the sweeps that trained the agents.

    uwmanip sweep sweeps/rl_track.yml          # trains (results/sweeps/rl_track/)
    uwmanip sweep sweeps/rl_track_smoother.yml # and the further tracking agents
    uwmanip sweep sweeps/rl_track_lowpass.yml
    uwmanip sweep sweeps/rl_track_stack.yml
    uwmanip sweep sweeps/rl_track_observer.yml
    uwmanip sweep sweeps/rl_position.yml
    uwmanip sweep sweeps/rl_position_velocity.yml
    uwmanip sweep sweeps/rl_speed.yml          # optional: the learner configurations, time to result
    python scripts/rl_study.py [--ship]        # docs/results/rl/ (and, with --ship, agents/pretrained/)

What it writes into ``--out`` (default docs/results/rl/):

* ``per_seed.csv``: one row per (study, policy, training seed, condition): the means over the 30 evaluation seeds
  of the metrics, the training wall time and steps. Conditions: "paper path" (the sweeps' own evaluation on the
  seeds of ``uwmanip compare``) and, for tracking, "random paths" (the same seeds with ``randomize=True``: paths
  no agent saw in training, whose episodes start from seeds 1,000,000 and up) and "paper path, no sensor noise"
  (the paper's disturbances without the encoder and rate noise: how much of the torque fluctuation is noise
  amplified by the policy).
* ``summary.csv`` and ``summary.md``: per (study, policy, condition) the mean, the interquartile mean and their
  95% bootstrap intervals over training seeds and evaluation seeds together (uwmanip_gym.statistics, the
  two-way bootstrap), for the joint RMSE, the torque fluctuation, the settling time and the overshoot.
* ``time_to_result.csv``: per agent and seed, the training wall time until its validation joint RMSE first beat
  each controller's on the same validation episodes (empty when it never did).
* ``fig_accuracy_smoothness.png`` (joint RMSE against torque fluctuation, both tracking conditions),
  ``fig_time_to_result.png`` (validation RMSE against training wall time, controllers as lines) and, with the
  speed sweep, ``fig_learner_speed.png``.

``--ship`` exports the median training seed (by mean joint RMSE on the paper path) of the agents named by
``--ship-track``, ``--ship-smooth`` and ``--ship-position`` to agents/pretrained/ (replacing earlier exports of
the same folders); the shipped agent is the median seed, never the best.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from agents.runs import best_evaluation  # noqa: E402
from uwmanip_gym.atomic import atomic_write_csv, atomic_write_text  # noqa: E402
from uwmanip_gym.statistics import summarize  # noqa: E402

METRICS = ("joint_rmse", "torque_fluctuation", "settling_time", "overshoot", "task_rmse", "torque_rms", "diverged")
STATS = ("joint_rmse", "torque_fluctuation", "settling_time", "overshoot")
PAPER, RANDOM, NOISELESS = "paper path", "random paths", "paper path, no sensor noise"
UNITS = {"joint_rmse": 1e3, "torque_fluctuation": 1.0, "settling_time": 1.0, "overshoot": 1.0}
LABELS = {"joint_rmse": "joint RMSE [mrad]", "torque_fluctuation": "torque fluctuation [N m]",
          "settling_time": "settling time [s]", "overshoot": "overshoot [%]"}


# ---- reading the sweeps ----------------------------------------------------------------------------------------
def read_trials(sweep: Path) -> list[dict]:
    """Every completed trial of a sweep folder: its config, summary, curve, episodes and model folder."""
    out = []
    if not (sweep / "trials").is_dir():
        raise SystemExit(f"rl_study: {sweep} has no trials/ yet: is its sweep still running? (uwmanip sweep writes "
                         "trials/ at the end)")
    for folder in sorted((sweep / "trials").iterdir()):
        info_file = folder / "trial.json"
        if not info_file.is_file():
            continue
        info = json.loads(info_file.read_text())
        if info.get("status") != "completed":
            continue
        episodes = json.loads((folder / "episodes.json").read_text())
        run = folder / "model" / "run.json"
        out.append({"folder": folder, "sweep": sweep.name, "config": info["config"], "curve": info.get("curve", []),
                    "episodes": episodes, "run": json.loads(run.read_text()) if run.is_file() else None,
                    "wall_time_s": info.get("wall_time_s")})
    if not out:
        raise SystemExit(f"rl_study: no completed trials in {sweep}/trials; run the sweep first")
    return out


def _value(x) -> float:
    return math.nan if x is None else float(x)


def _mean(values: list[float]) -> float:
    """The mean of the values that are not NaN (NaN if none is: a metric that does not apply)."""
    x = np.asarray(values, dtype=float)
    return float(x[~np.isnan(x)].mean()) if np.any(~np.isnan(x)) else math.nan


def _episode_matrix(runs: list[list[dict]], metric: str) -> np.ndarray:
    """runs x evaluation seeds (the seeds in the same order in every run)."""
    return np.array([[_value(e[metric]) for e in sorted(r, key=lambda e: e["eval_seed"])] for r in runs])


# ---- evaluation under further conditions -----------------------------------------------------------------------
def _noiseless():
    import dataclasses

    from uwmanip_gym import PROFILES

    return dataclasses.replace(PROFILES["paper"], q_noise_std=0.0, qd_noise_std=0.0)


# label -> env arguments of the tracking study's further conditions (the sweep itself evaluates PAPER)
CONDITIONS = {RANDOM: lambda: {"disturbance": "paper", "randomize": True},
              NOISELESS: lambda: {"disturbance": _noiseless()}}


def condition_episodes(trial: dict, env_kwargs: dict) -> list[dict]:
    """The trial's policy (its best model for an agent) on the evaluation seeds with these env arguments."""
    from agents.policy import AgentPolicy
    from baselines import CONTROLLERS
    from uwmanip_gym.evaluation import evaluate

    cfg = trial["config"]
    if cfg["kind"] == "controller":
        factory = CONTROLLERS[cfg["source"]].from_env
    else:
        best = trial["folder"] / "model" / cfg["agent"]["model"]
        factory = lambda env: AgentPolicy.load(best, env=env)             # noqa: E731
    ev = evaluate({cfg["policy"]: factory}, cfg["env_id"], cfg["eval_seeds"], env_kwargs=env_kwargs,
                  keep_traces=False, progress=False)
    return [{"eval_seed": e.seed, **{m: e.metrics[m] for m in METRICS}} for e in ev.episodes]


def validation_rmse(controller: str, env_id: str, seeds, env_kwargs: dict) -> float:
    """A controller's mean joint RMSE on the validation episodes the agents were selected on."""
    from baselines import CONTROLLERS
    from uwmanip_gym.evaluation import evaluate

    ev = evaluate({controller: CONTROLLERS[controller].from_env}, env_id, list(seeds),
                  env_kwargs={"disturbance": "paper", **env_kwargs}, keep_traces=False, progress=False)
    return float(np.mean([e.metrics["joint_rmse"] for e in ev.episodes]))


# ---- tables ----------------------------------------------------------------------------------------------------
def per_seed_rows(study: str, trials: list[dict], episodes_of) -> list[dict]:
    rows = []
    for t in trials:
        cfg = t["config"]
        for condition, eps in episodes_of(t).items():
            run = t["run"] or {}
            best = best_evaluation(run.get("eval_history", [])) or {}
            rows.append({"study": study, "policy": cfg["policy"], "kind": cfg["kind"], "env_id": cfg["env_id"],
                         "train_seed": "" if cfg["train_seed"] is None else cfg["train_seed"],
                         "condition": condition, "episodes": len(eps),
                         **{m: _mean([_value(e[m]) for e in eps]) for m in METRICS},
                         "train_wall_time_s": run.get("wall_time_s", ""), "train_timesteps": run.get("timesteps", ""),
                         "best_timesteps": best.get("timesteps", "")})
    return rows


def summary_rows(study: str, groups: dict, resamples: int = 2000) -> list[dict]:
    """groups: (policy, kind, env_id, condition) -> list of runs (each a list of episode dicts)."""
    rows = []
    for (policy, kind, env_id, condition), runs in groups.items():
        row = {"study": study, "policy": policy, "kind": kind, "env_id": env_id, "condition": condition,
               "runs": len(runs), "episodes": len(runs[0])}
        for m in STATS:
            x = _episode_matrix(runs, m)
            if np.all(np.isnan(x)):
                continue
            s = summarize(x, n_resamples=resamples, estimators=("mean", "iqm"))
            row.update({f"{m}_{k}": v for k, v in s.items() if k.startswith(("mean", "iqm"))})
        rows.append(row)
    return rows


def _fmt(row: dict, m: str, est: str) -> str:
    if f"{m}_{est}" not in row:
        return "–"
    u = UNITS[m]
    v, lo, hi = (row[f"{m}_{est}{s}"] * u for s in ("", "_low", "_high"))
    digits = 2 if max(abs(v), 1e-12) < 10 else 1
    return f"{v:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def summary_markdown(rows: list[dict]) -> str:
    lines = []
    for (study, condition) in dict.fromkeys((r["study"], r["condition"]) for r in rows):
        sub = [r for r in rows if r["study"] == study and r["condition"] == condition]
        metrics = [m for m in STATS if any(f"{m}_mean" in r for r in sub)]
        lines += [f"### {study}, {condition}", "",
                  "| policy | runs x episodes | " + " | ".join(f"{LABELS[m]}: mean [95% CI] | IQM [95% CI]"
                                                          for m in metrics) + " |",
                  "|---|---|" + "---|---|" * len(metrics)]
        for r in sub:
            lines.append(f"| {r['policy']} | {r['runs']} x {r['episodes']} | "
                         + " | ".join(f"{_fmt(r, m, 'mean')} | {_fmt(r, m, 'iqm')}" for m in metrics) + " |")
        lines.append("")
    return "\n".join(lines)


def time_to_result(trials: list[dict], references: dict[str, float]) -> list[dict]:
    rows = []
    for t in trials:
        cfg = t["config"]
        if cfg["kind"] != "agent":
            continue
        row = {"policy": cfg["policy"], "train_seed": cfg["train_seed"],
               "steps_per_s": (t["run"]["timesteps"] / t["run"]["wall_time_s"]) if t["run"] else ""}
        for name, ref in references.items():
            hit = next((h for h in t["curve"] if h["joint_rmse"] < ref), None)
            row[f"beats_{name}_s"] = "" if hit is None else round(hit["wall_time_s"], 1)
            row[f"beats_{name}_steps"] = "" if hit is None else hit["timesteps"]
        row["final_validation_rmse_mrad"] = t["curve"][-1]["joint_rmse"] * 1e3 if t["curve"] else ""
        rows.append(row)
    return rows


# ---- figures ---------------------------------------------------------------------------------------------------
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _family(policy: str) -> tuple[str, float] | None:
    """("PPO", 4.0) for "ppo-smooth-4", ("PPO, low-pass action", 0.0) for "ppo-lowpass", ("PPO, 4-frame
    history", 16.0) for "ppo-stack4-smooth-16"; None for others."""
    family = "PPO, low-pass action" if policy.startswith("ppo-lowpass") else \
        "PPO, 4-frame history" if policy.startswith("ppo-stack4") else \
        "PPO, observer input" if policy.startswith("ppo-observer") else "PPO" if policy.startswith("ppo") else None
    if family is None:
        return None
    if "smooth" not in policy:
        return family, 0.0
    try:
        return family, float(policy.rsplit("-", 1)[-1])
    except ValueError:
        return None


FAMILY_COLORS = {"PPO": "tab:blue", "PPO, low-pass action": "tab:purple", "PPO, 4-frame history": "tab:orange",
                 "PPO, observer input": "tab:red"}


def plot_front(rows: list[dict], path: Path, conditions=(PAPER, RANDOM, NOISELESS),
               env_id: str = "UWManip-Track-v0") -> None:
    plt = _plt()
    fig, axes = plt.subplots(1, len(conditions), figsize=(6.0 * len(conditions), 4.8), squeeze=False)
    for ax, condition in zip(axes[0], conditions):
        sub = [r for r in rows if r["condition"] == condition and r["env_id"] == env_id and "joint_rmse_mean" in r]
        for r in sub:
            x, y = r["torque_fluctuation_mean"], r["joint_rmse_mean"] * 1e3
            xerr = [[x - r["torque_fluctuation_mean_low"]], [r["torque_fluctuation_mean_high"] - x]]
            yerr = [[y - r["joint_rmse_mean_low"] * 1e3], [r["joint_rmse_mean_high"] * 1e3 - y]]
            fam = _family(r["policy"])
            color = FAMILY_COLORS[fam[0]] if fam else ("tab:green" if r["kind"] == "agent" else "0.3")
            ax.errorbar([x], [y], xerr=xerr, yerr=yerr, fmt="o" if r["kind"] == "agent" else "s", ms=5, capsize=2,
                        color=color)
            label = r["policy"] if fam is None else f"w={fam[1]:g}"
            ax.annotate(label, (x, y), textcoords="offset points", xytext=(5, 3), fontsize=7, color=color)
        for family, color in FAMILY_COLORS.items():
            line = sorted((r for r in sub if (_family(r["policy"]) or ("",))[0] == family),
                          key=lambda r: _family(r["policy"])[1])
            if line:
                ax.plot([r["torque_fluctuation_mean"] for r in line], [r["joint_rmse_mean"] * 1e3 for r in line],
                        "-", color=color, alpha=0.5, label=f"{family} over the action-rate weight w")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("torque fluctuation [N m] (mean |tau_k - tau_k-1|)")
        ax.set_ylabel("joint RMSE [mrad]")
        ax.set_title(f"tracking, {condition}", fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(loc="upper right", fontsize=7)
    fig.suptitle("Accuracy against smoothness (lower left is better): mean and 95% bootstrap CI; agents over 3 "
                 "training seeds x 30 episodes, controllers (squares) over 30 episodes", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_curves(trials: list[dict], references: dict[str, float], path: Path, title: str) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    colors = {}
    for t in trials:
        cfg = t["config"]
        if cfg["kind"] != "agent" or not t["curve"]:
            continue
        c = colors.setdefault(cfg["policy"], f"C{len(colors)}")
        ax.plot([h["wall_time_s"] for h in t["curve"]], [h["joint_rmse"] * 1e3 for h in t["curve"]], "-", color=c,
                alpha=0.8, label=cfg["policy"] if cfg["train_seed"] == min(
                    x["config"]["train_seed"] for x in trials if x["config"]["policy"] == cfg["policy"]) else None)
    for i, (name, ref) in enumerate(references.items()):
        ax.axhline(ref * 1e3, color="0.3", ls=("--", ":", "-.", (0, (5, 1)))[i % 4], lw=1)
        ax.text(0.005, ref * 1e3, f" {name}", transform=ax.get_yaxis_transform(), va="bottom", fontsize=8)
    ax.set_yscale("log")
    ax.set_xlabel("training wall time [s] (evaluations excluded)")
    ax.set_ylabel("validation joint RMSE [mrad]")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# ---- shipping --------------------------------------------------------------------------------------------------
def median_seed(trials: list[dict], policy: str) -> dict:
    runs = [t for t in trials if t["config"]["policy"] == policy and t["config"]["kind"] == "agent"]
    if not runs:
        raise SystemExit(f"rl_study: no trained policy {policy!r} in the sweep")
    ranked = sorted(runs, key=lambda t: np.mean([e["joint_rmse"] for e in t["episodes"]]))
    return ranked[(len(ranked) - 1) // 2]


def ship(trial: dict, name: str) -> Path:
    """Export a trial's model as agent (its env id, ``name``), in the folder that key derives."""
    from agents.pretrained import agent_folder
    from agents.train import export_policy

    cfg, run = trial["config"], trial["run"]
    best = best_evaluation(run["eval_history"])
    meta = {"env_id": cfg["env_id"], "name": name, "seed": cfg["train_seed"], "wall_time_s": run["wall_time_s"],
            "trained_timesteps": run["timesteps"], "validation": best,
            "command": f"uwmanip sweep sweeps/{trial['sweep']}.yml (trial {cfg['key']}, the median of its "
                       "training seeds), then python scripts/rl_study.py --ship",
            "env_kwargs": run.get("env_kwargs", {})}
    return export_policy(trial["folder"] / "model" / cfg["agent"]["model"], agent_folder(cfg["env_id"], name), meta,
                         overwrite=True, key=(cfg["env_id"], name))


# ---- main ------------------------------------------------------------------------------------------------------
def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--track", type=Path, nargs="+",
                   default=[ROOT / "results" / "sweeps" / name
                            for name in ("rl_track", "rl_track_smoother", "rl_track_lowpass", "rl_track_stack",
                                         "rl_track_observer")],
                   help="the tracking sweeps (their trials are pooled; the first holds the controllers)")
    p.add_argument("--position", type=Path, nargs="+",
                   default=[ROOT / "results" / "sweeps" / name for name in ("rl_position", "rl_position_velocity")],
                   help="the positioning sweeps (pooled; the first holds the controllers)")
    p.add_argument("--speed", type=Path, default=ROOT / "results" / "sweeps" / "rl_speed")
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "results" / "rl")
    p.add_argument("--ship", action="store_true", help="export the median seeds to agents/pretrained/")
    p.add_argument("--ship-track", default="ppo")
    p.add_argument("--ship-smooth", default="ppo-smooth-16")
    p.add_argument("--ship-position", default="ppo-velocity-20")
    p.add_argument("--resamples", type=int, default=2000)
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)

    per_seed, summary, ttr = [], [], []
    studies = [("tracking", args.track), ("positioning", args.position)]
    loaded = {}
    for study, sweeps in studies:
        present = [s for s in sweeps if s.is_dir()]
        for missing in set(sweeps) - set(present):
            print(f"rl_study: {missing} missing, left out of the {study} study", file=sys.stderr)
        if not present:
            continue
        # the controllers come from the first sweep only (a later sweep may evaluate one again for its own report)
        trials = [t for i, sweep in enumerate(present) for t in read_trials(sweep)
                  if i == 0 or t["config"]["kind"] != "controller"]
        loaded[study] = (present, trials)
        track = study == "tracking"
        further = {}
        if track:
            from tqdm import tqdm

            for t in tqdm(trials, desc="random paths and no sensor noise", unit="trial"):
                further[t["config"]["key"]] = {label: condition_episodes(t, make())
                                               for label, make in CONDITIONS.items()}

        def episodes_of(t, further=further):
            return {PAPER: t["episodes"], **further.get(t["config"]["key"], {})}

        per_seed += per_seed_rows(study, trials, episodes_of)
        groups = defaultdict(list)
        for t in trials:
            cfg = t["config"]
            for condition, eps in episodes_of(t).items():
                groups[(cfg["policy"], cfg["kind"], cfg["env_id"], condition)].append(eps)
        summary += summary_rows(study, groups, args.resamples)
        # time to result: against the controllers on the agents' own validation episodes
        agents = [t for t in trials if t["config"]["kind"] == "agent"]
        if agents:
            run = agents[0]["run"]
            refs = {t["config"]["policy"]: validation_rmse(t["config"]["source"], t["config"]["env_id"],
                                                            run["validation_seeds"],
                                                            {k: v for k, v in run["env_kwargs"].items()
                                                             if k != "disturbance"})
                    for t in trials if t["config"]["kind"] == "controller"}
            ttr += [{"study": study, **r} for r in time_to_result(trials, refs)]
            plot_curves(trials, refs, args.out / f"fig_time_to_result_{study}.png",
                        f"{study}: validation RMSE against training time (one line per seed)")
    if args.speed.is_dir():
        sweep_trials = read_trials(args.speed)
        run = next(t["run"] for t in sweep_trials if t["run"])
        refs = {name: validation_rmse(name, run["env_id"], run["validation_seeds"], {})
                for name in ("PID", "SMC", "TSMC+DOB")}
        ttr += [{"study": "learner speed", **r} for r in time_to_result(sweep_trials, refs)]
        plot_curves(sweep_trials, refs, args.out / "fig_learner_speed.png",
                    "PPO learner configurations: validation RMSE against training time")

    atomic_write_csv(args.out / "per_seed.csv", per_seed)
    atomic_write_csv(args.out / "summary.csv", summary)
    atomic_write_csv(args.out / "time_to_result.csv", ttr)
    atomic_write_text(args.out / "summary.md", summary_markdown(summary))
    if "tracking" in loaded:
        plot_front(summary, args.out / "fig_accuracy_smoothness.png")
    print(summary_markdown(summary))
    if args.ship:
        if "tracking" in loaded:
            _, trials = loaded["tracking"]
            print("shipped", ship(median_seed(trials, args.ship_track), "ppo"))
            print("shipped", ship(median_seed(trials, args.ship_smooth), "ppo-smooth"))
        if "positioning" in loaded:
            _, trials = loaded["positioning"]
            print("shipped", ship(median_seed(trials, args.ship_position), "ppo"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
