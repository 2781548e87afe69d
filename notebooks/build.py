"""Writes the notebooks from the cells below and, with --execute, runs them and stores their outputs.

    python notebooks/build.py --execute          # full runs, outputs committed
    UWMANIP_QUICK=1 python notebooks/build.py --execute   # quick mode (fewer seeds and steps), as the tests run

Keeping the cells here makes the notebooks reviewable as code; the .ipynb files are what GitHub shows.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import nbformat
from nbclient import NotebookClient

HERE = Path(__file__).parent

SETUP = """\
import os
import numpy as np
import matplotlib.pyplot as plt
from IPython.display import Markdown, display

import uwmanip_gym
from uwmanip_gym.evaluation import evaluate
from uwmanip_gym import plotting

QUICK = os.environ.get("UWMANIP_QUICK") == "1"   # fewer seeds and steps (the test suite runs this mode)
print("quick mode" if QUICK else "full mode")"""


def md(text: str):
    return nbformat.v4.new_markdown_cell(text)


def code(text: str):
    return nbformat.v4.new_code_cell(text)


NOTEBOOKS = {
    "01_paper_reproduction.ipynb": [
        md("# 01 — The paper reproduced\n\n"
           "The paper's two tasks (positioning, Table III; tracking, Table IV) with its three controllers (PID with "
           "gravity compensation, SMC, TSMC+DOB), every controller on the same episodes (same seeds: same plant, "
           "current, noise and payload pick-up) under the `\"paper\"` disturbances. Figures in the style of the "
           "paper's Figs. 3–9, a table with 95% confidence intervals, and each of the paper's claims checked with "
           "paired differences. The same comparison is `uwmanip compare` (see the README)."),
        code(SETUP + """
from baselines import CONTROLLERS
from uwmanip.claims import paper_claims

SEEDS = range(3) if QUICK else range(30)
controllers = {name: CONTROLLERS[name].from_env for name in ("PID", "SMC", "TSMC+DOB")}
ev = evaluate(controllers, uwmanip_gym.ENV_IDS, SEEDS, env_kwargs={"disturbance": "paper"}, progress=False)
print(len(ev.episodes), "episodes")"""),
        md("## Positioning: joint errors (the paper's Figs. 3–5)\n\nMedian over the seeds and the 10–90% band."),
        code("""plotting.plot_joint_errors(ev, "UWManip-Position-v0"); plt.show()"""),
        md("## Tracking: joint errors (Figs. 7–9)"),
        code("""plotting.plot_joint_errors(ev, "UWManip-Track-v0"); plt.show()"""),
        md("## Tracking: the tip's path against the reference (Fig. 6)\n\nOne seed; the payload is picked up "
           "between 1 and 4 s."),
        code("""plotting.plot_tip_paths(ev, "UWManip-Track-v0", seed=0); plt.show()"""),
        md("## Torques (the paper's point about torque fluctuation)"),
        code("""plotting.plot_torques(ev, "UWManip-Track-v0", seed=0); plt.show()"""),
        md("## Metrics (mean ± 95% CI over the seeds)"),
        code("""display(Markdown(ev.table(("joint_rmse", "task_rmse", "settling_time", "overshoot",
                             "steady_state_error", "torque_fluctuation", "observer_error"))))"""),
        md("## The paper's claims, checked\n\nA claim \"A < B\" holds when the 95% confidence interval of the "
           "paired difference over the seeds lies below zero."),
        code("""rows = ["| claim | verdict | evidence |", "|---|---|---|"]
rows += [f"| {c['claim']} | **{c['verdict']}** | {c['evidence']} |" for c in paper_claims(ev)]
display(Markdown("\\n".join(rows)))"""),
        md("## Compared with the paper\n\n"
           "* **Tracking under disturbance** — the paper's main claim — holds clearly: TSMC+DOB stays within a "
           "few millimetres of the path while PID is thrown off by the payload pick-up and SMC keeps an offset.\n"
           "* **SMC's steady-state error** holds: without gravity compensation SMC can hold the arm only with a "
           "non-zero error.\n"
           "* **PID is sluggish and oscillates** holds for the pole-placement PID of the common tuning rule.\n"
           "* **TSMC+DOB settles fastest without oscillation** does not hold: SMC settles a little sooner, and "
           "TSMC+DOB overshoots by about 20%. The paper's control law (15) leaves out the equivalent-control term "
           "γβ|e|^(β−1)ė of the terminal surface; `TSMC+DOB+eq` (opt-in) adds it and removes the overshoot "
           "(docs/controllers.md).\n"
           "* **Less torque fluctuation** holds against SMC but not against PID: the signed powers amplify "
           "sensor noise near zero error.\n\n"
           "In quick mode (3 seeds) the intervals are wide and some verdicts may read \"inconclusive\"."),
    ],
    "02_rl_vs_controllers.ipynb": [
        md("# 02 — RL agents against the controllers\n\n"
           "A short PPO training run on the batched env, with the plain agents' recipe (task-scaled features, a "
           "training reward with slope at zero error; docs/agents.md), its validation error against training time "
           "beside the controllers'; then the shipped agents (`agents.PRETRAINED`) against the controllers on "
           "identical episodes, the per-seed paired differences, and the study behind the shipped agents "
           "(`sweeps/rl_track.yml`, three training seeds per agent): the accuracy–smoothness plane."),
        code(SETUP + """
import json, tempfile
from pathlib import Path
from IPython.display import Image
from agents import PRETRAINED, load_pretrained
from agents.pretrained import display_name
from agents.train import train
from baselines import CONTROLLERS"""),
        md("## A short training run\n\nPPO with the shipped hyperparameters (`agents/hyperparams/ppo.yml`) on random "
           "paths (`randomize=True`), validated on random paths too, for a fraction of the shipped agents' budget. "
           "The dashed lines are the controllers' joint RMSE on the same validation episodes."),
        code("""steps = 16_384 if QUICK else 262_144
val_seeds = (900, 901) if QUICK else tuple(range(900, 905))
run = train("ppo", "UWManip-Track-v0", timesteps=steps, seed=0, runs_dir=tempfile.mkdtemp(), progress=False,
            eval_every=steps // 4 if QUICK else steps // 8, eval_seeds=val_seeds, env_kwargs={"randomize": True},
            command="notebook 02")
meta = json.loads((run / "run.json").read_text())
hist = meta["eval_history"]
refs = evaluate({n: CONTROLLERS[n].from_env for n in ("PID", "SMC", "TSMC+DOB")}, "UWManip-Track-v0", val_seeds,
                env_kwargs={"randomize": True}, keep_traces=False, progress=False)
fig, ax = plt.subplots(1, 2, figsize=(10, 3.5))
ax[0].semilogy([h["wall_time_s"] for h in hist], [1e3 * h["joint_rmse"] for h in hist], "o-", label="PPO")
for k, name in enumerate(("PID", "SMC", "TSMC+DOB")):
    ax[0].axhline(1e3 * np.mean(list(refs.values("joint_rmse", name, "UWManip-Track-v0").values())), ls="--",
                  color=f"C{k + 1}", label=name)
ax[0].set_xlabel("training wall time [s]"); ax[0].set_ylabel("validation joint RMSE [mrad]"); ax[0].legend(fontsize=8)
ax[1].semilogy([h["wall_time_s"] for h in hist], [h["torque_fluctuation"] for h in hist], "o-")
ax[1].set_xlabel("training wall time [s]"); ax[1].set_ylabel("validation torque fluctuation [N m]")
for a in ax:
    a.grid(alpha=0.3, which="both")
fig.suptitle(f"PPO on random paths: {meta['timesteps']} steps in {meta['wall_time_s']:.0f} s"); plt.show()"""),
        md("## The shipped agents and the controllers on the same episodes"),
        code("""for (env_id, algo), folder in sorted(PRETRAINED.items()):
    m = json.loads((folder / "policy.json").read_text())
    print(f"{env_id:22s} {display_name(algo):20s} trained {m['trained_timesteps']:>9,} steps in "
          f"{m['wall_time_s'] / 60:4.1f} min:  {m['command']}")

SEEDS = range(3) if QUICK else range(30)
episodes = []
for env_id in uwmanip_gym.ENV_IDS:
    pol = {name: CONTROLLERS[name].from_env for name in ("PID", "SMC", "TSMC+DOB", "CTC+DOB")}
    for (agent_env, algo) in PRETRAINED:
        if agent_env == env_id:
            pol[display_name(algo)] = (lambda e, a=algo, i=env_id: load_pretrained(i, a, env=e))
    episodes += evaluate(pol, env_id, SEEDS, env_kwargs={"disturbance": "paper"}, progress=False).episodes
from uwmanip_gym.evaluation import Evaluation
ev = Evaluation(episodes)
display(Markdown(ev.table(("joint_rmse", "task_rmse", "settling_time", "overshoot", "steady_state_error",
                           "torque_fluctuation", "saturation_ratio"))))"""),
        code("""plotting.plot_joint_errors(ev, "UWManip-Track-v0"); plt.show()"""),
        md("## Per-seed paired differences (tracking, joint RMSE)\n\nEach point is one seed: the agent's joint "
           "RMSE minus the controller's on exactly the same episode; below zero the agent is better. The bar is "
           "the mean with its 95% confidence interval."),
        code("""env_id = "UWManip-Track-v0"
agents_here = [p for p in ev.policies if p not in CONTROLLERS and ev.select(p, env_id)]
pairs = [(a, c) for a in agents_here for c in ("PID", "SMC", "TSMC+DOB")]
fig, ax = plt.subplots(figsize=(9, 3.8))
for k, (a, c) in enumerate(pairs):
    va, vc = ev.values("joint_rmse", a, env_id), ev.values("joint_rmse", c, env_id)
    d = np.array([va[s] - vc[s] for s in sorted(va)])
    p = ev.paired("joint_rmse", a, c, env_id)
    ax.plot(np.full(len(d), k) + np.linspace(-0.15, 0.15, len(d)), d, ".", alpha=0.6)
    ax.errorbar(k + 0.3, p["mean_diff"], yerr=p["ci95"] if np.isfinite(p["ci95"]) else 0, fmt="ks", capsize=4)
ax.axhline(0, color="k", lw=0.6)
ax.set_xticks(range(len(pairs)), [f"{a.replace('(TSMC+DOB)', '')}\\n− {c}" for a, c in pairs], fontsize=7)
ax.set_yscale("symlog", linthresh=1e-3); ax.set_ylabel("Δ joint RMSE [rad]"); ax.grid(alpha=0.3)
plt.show()
for a, c in pairs:
    p = ev.paired("joint_rmse", a, c, env_id)
    print(f"{a} − {c}: {p['mean_diff']:+.4g} ± {p['ci95']:.2g} rad; agent better on {100 * p['a_better_share']:.0f}% of seeds")"""),
        md("## The study: accuracy against smoothness, over three training seeds\n\n"
           "Made by `uwmanip sweep sweeps/rl_track.yml`, `sweeps/rl_track_lowpass.yml` and `sweeps/rl_position.yml`, "
           "then `python scripts/rl_study.py` (about an hour on this 2-core machine, so not rerun here): every "
           "agent over three training seeds, trained and validated on random paths, evaluated on the 30 seeds of "
           "`uwmanip compare` on the paper's path, on 30 unseen random paths, and without sensor noise. "
           "Mean and 95% bootstrap intervals over training seeds and episodes; the per-seed results are in "
           "`docs/results/rl/per_seed.csv`."),
        code("""import csv
root = Path("docs/results/rl") if Path("docs/results/rl").is_dir() else Path("../docs/results/rl")
rows = list(csv.DictReader(open(root / "summary.csv")))
def cell(r, m, scale=1.0):
    if not r.get(f"{m}_mean"):
        return "–"
    v, lo, hi = (scale * float(r[f"{m}_mean{k}"]) for k in ("", "_low", "_high"))
    return f"{v:.2f} [{lo:.2f}, {hi:.2f}]"
lines = ["| study | condition | policy | runs | joint RMSE [mrad] | torque fluctuation [N m] | settling [s] | overshoot [%] |",
         "|---|---|---|---|---|---|---|---|"]
for r in rows:
    lines.append(f"| {r['study']} | {r['condition']} | {r['policy']} | {r['runs']} | {cell(r, 'joint_rmse', 1e3)} | "
                 f"{cell(r, 'torque_fluctuation')} | {cell(r, 'settling_time')} | {cell(r, 'overshoot')} |")
display(Markdown("\\n".join(lines)))
display(Image(filename=str(root / "fig_accuracy_smoothness.png")))"""),
        md("## Reading\n\n"
           "See docs/agents.md for the numbers against each target and what still fails. In short:\n\n"
           "* The **plain PPO** agent tracks more precisely than PID, SMC and TSMC+DOB, also on random paths it never "
           "saw; only CTC+DOB, which knows the nominal model, is more precise. It pays with a torque fluctuation "
           "twenty times TSMC+DOB's, which is its own switching, not noise (it stays without sensor noise).\n"
           "* The **action-rate weight** of the training reward trades accuracy for smoothness along a front that "
           "passes through TSMC+DOB's point; the shipped **PPO-smooth** (the median of three seeds at weight 16) "
           "beats TSMC+DOB on both axes on these episodes, but not every seed does, nor on random paths.\n"
           "* Without sensor noise every controller's torque fluctuation falls to about a third and the smooth "
           "agents' to about half: the limit of a memoryless policy is the noise it passes through its gain.\n"
           "* The **residual** agent improves on its controller on every seed."),
    ],
    "03_robustness.ipynb": [
        md("# 03 — Robustness to disturbances\n\n"
           "Every policy on the tracking task while one kind of disturbance grows from zero to several times its "
           "`\"paper\"` value: the ocean current, the parameter uncertainty (masses, hydrodynamic coefficients, "
           "payload), the sensor noise, and all of them together; where each policy breaks down.\n\n"
           "The grid runs as a sweep (`agents.sweep`, [docs/sweeps.md](../docs/sweeps.md)): one trial per policy "
           "and grid point, on Ray (here started in this process; `uwmanip sweep` runs the same spec on a "
           "cluster). Each point shows the interquartile mean (IQM) of the joint RMSE over the episodes with its "
           "95% percentile-bootstrap interval, which stays within the range of the errors and so positive on the "
           "log axis; episodes that diverge are counted and ringed in red, not averaged away."),
        code(SETUP + """
import tempfile
import time
from pathlib import Path

from agents import PRETRAINED
from agents.sweep import run_sweep
from agents.sweep.report import plot_grid

SCALES = [0.0, 4.0] if QUICK else [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0, 6.0]
SEEDS = 2 if QUICK else 30
ENV = "UWManip-Track-v0"
GROUPS = {
    "ocean current": ["current_speed", "current_std", "current_vertical_std"],
    "parameter uncertainty": ["mass_uncertainty", "hydro_uncertainty", "payload_range", "payload_change_mass"],
    "sensor noise": ["q_noise_std", "qd_noise_std"],
}
# the sweep spec (what a sweeps/*.yml file holds): each group of the "paper" profile scaled by k, the others
# as in the paper; "all" scales the whole profile
spec = {
    "name": "robustness",
    "env_ids": [ENV],
    "disturbances": [{"grid": g, "base": "paper", "scale": SCALES, "fields": f} for g, f in GROUPS.items()]
                    + [{"grid": "all", "base": "paper", "scale": SCALES}],
    "policies": [{"controller": c} for c in ("PID", "SMC", "TSMC+DOB")]
                + [{"pretrained": algo} for (env_id, algo) in PRETRAINED if env_id == ENV][:1 if QUICK else None],
    "eval_seeds": {"start": 0, "count": SEEDS},
    "cpus_per_trial": 1,
}"""),
        code("""t0 = time.perf_counter()
scratch = tempfile.TemporaryDirectory(prefix="uwmanip-robustness-") if QUICK else None   # quick: nothing kept
out = Path(scratch.name) if QUICK else Path("results/sweeps") / time.strftime("robustness-%Y%m%d-%H%M%S")
result = run_sweep(spec, out=out, verbose=0, figures=False)
if scratch is not None:
    scratch.cleanup()
assert not result.failed and not result.interrupted, [(t.trial.key, t.error) for t in result.failed]
summary = result.summary                   # one row per policy and grid point (summary.csv)
policies = [p.name for p in result.spec.policies]
print(f"{len(result.trials)} trials, {SEEDS} episodes each, in {time.perf_counter() - t0:.0f} s; policies: {policies}")
if not QUICK:
    print(f"results (trials.csv, summary.csv, report.md): {out}")"""),
        code("""fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), sharey=True)
for ax, grid in zip(axes.ravel(), list(GROUPS) + ["all"]):
    for i, name in enumerate(policies):
        plot_grid(ax, summary, name, grid, ENV, "joint_rmse", color=plotting.COLORS.get(name, f"C{(i + 3) % 10}"))
    ax.axhline(0.05, color="k", ls=":", lw=0.8)
    ax.set_yscale("log"); ax.set_title(grid); ax.set_xlabel("× the paper's magnitude"); ax.grid(alpha=0.3)
axes[0, 0].set_ylabel("joint RMSE [rad]"); axes[1, 0].set_ylabel("joint RMSE [rad]")
axes[0, 0].legend(fontsize=8)
fig.suptitle(f"Tracking error as the disturbances grow (IQM and 95% bootstrap CI over {SEEDS} episodes; "
             "red rings: diverged episodes k/n; dotted: 0.05 rad)", fontsize=10)
fig.tight_layout(); plt.show()"""),
        md("## Where each policy breaks down\n\nThe smallest scale at which the IQM of the joint RMSE exceeds "
           "0.05 rad (about 3°) or an episode diverges (\"—\" if it never does within the sweep), and the diverged "
           "episodes along each grid (scale: count, of the episodes per point)."),
        code("""def row_of(name, grid, k):
    return next(r for r in summary if r["policy"] == name and r["grid"] == grid and r["grid_value"] == k)


head = "| policy | " + " | ".join(list(GROUPS) + ["all"]) + " |\\n|---|" + "---|" * (len(GROUPS) + 1)
broke_rows, diverged_rows = [head], [head]
for name in policies:
    broke, diverged = [], []
    for grid in list(GROUPS) + ["all"]:
        rows = [row_of(name, grid, k) for k in SCALES]
        first = next((f"{k:g}×" for k, r in zip(SCALES, rows) if r["joint_rmse_iqm"] > 0.05 or r["diverged"] > 0),
                     "—")
        broke.append(first)
        diverged.append(", ".join(f"{k:g}×: {r['diverged']}" for k, r in zip(SCALES, rows) if r["diverged"]) or "0")
    broke_rows.append(f"| {name} | " + " | ".join(broke) + " |")
    diverged_rows.append(f"| {name} | " + " | ".join(diverged) + " |")
display(Markdown("**Breakdown scale**\\n\\n" + "\\n".join(broke_rows)))
display(Markdown(f"**Diverged episodes** (of {SEEDS} per point)\\n\\n" + "\\n".join(diverged_rows)))"""),
        md("## Reading (full mode: 30 seeds per point)\n\n* **Ocean current**: up to 2× (a 0.5 m/s mean current) every "
           "controller tracks about as in calm water; at 4× the errors grow several-fold and at 6× (1.5 m/s) every "
           "policy loses the path, as the drag torques approach the actuator limits.\n* **Parameter uncertainty** "
           "(heavier links, larger payloads): PID breaks down first (3×), since its integral has to catch up after every"
           " pick-up; TSMC+DOB and the residual agent hold up to 4× and break down at 5×, SMC at 6×, where the payload "
           "reaches several kilograms.\n* **Sensor noise** up to 6× hardly changes the tracking error of any policy "
           "(TSMC+DOB: from 2.5 mrad without noise to 3.3 mrad at 6×); it shows in the torque fluctuation instead "
           "(notebook 01, README).\n* The **plain PPO agent** (trained on random paths under the \"paper\" profile only) is "
           "the most robust policy here: 3 mrad at 4× the current (TSMC+DOB 5.3), 6.8 mrad at 6× the parameter "
           "uncertainty, where TSMC+DOB and the residual agent have lost the path (0.35 rad); its hard-switching "
           "torque acts like a high-gain sliding mode. **PPO-smooth**, whose gentler torque is its point, breaks down "
           "first of all (3.5× the current, 4× the parameters, 3× everything): smoothness was bought with gain.\n"
           "* The **residual agent** keeps its lead over TSMC+DOB (about half its error at the paper's level, 0.8–0.9 "
           "of it at 4×) until both break down (5–6×). No episode diverged anywhere on the grid."),
    ],
}


def build(names, execute: bool) -> None:
    for name in names:
        nb = nbformat.v4.new_notebook(cells=NOTEBOOKS[name])
        nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
        if execute:
            t0 = time.perf_counter()
            NotebookClient(nb, timeout=1800, kernel_name="python3",
                           resources={"metadata": {"path": str(HERE.parent)}}).execute()
            print(f"{name}: executed in {time.perf_counter() - t0:.0f} s"
                  f"{' (quick mode)' if os.environ.get('UWMANIP_QUICK') == '1' else ''}")
        from uwmanip_gym.atomic import atomic_open

        with atomic_open(HERE / name, "w", encoding="utf-8") as f:    # an error leaves the committed notebook
            nbformat.write(nb, f)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("names", nargs="*", default=list(NOTEBOOKS), help="notebooks to build (default: all)")
    parser.add_argument("--execute", action="store_true", help="run them and store the outputs")
    args = parser.parse_args(argv)
    unknown = sorted(set(args.names) - set(NOTEBOOKS))
    if unknown:                                 # before building (and executing) any of them
        parser.error(f"unknown notebooks {unknown}; choose from {list(NOTEBOOKS)}")
    build(args.names, args.execute)


if __name__ == "__main__":
    main()
