"""A sweep's results: CSV tables, the Markdown report and the figures.

* ``trials.csv``: one row per completed trial, disturbance and evaluation seed: the coordinates, every metric,
  the Ray node (``node_id``) and host the trial ran on;
* ``status.csv``: one row per trial: completed, failed (with the error) or unfinished;
* ``curves.csv``: the agents' learning curves (validation return, training return, errors and torque
  fluctuation against training steps and training wall time);
* ``summary.csv``: per policy x env x disturbance: the trials and episodes pooled, the diverged episodes, and
  for every metric the mean and the interquartile mean with 95% percentile-bootstrap intervals over training
  seeds and evaluation seeds (:mod:`uwmanip_gym.statistics`);
* ``report.md``; ``fig_curves_<env>.png``, ``fig_final_<env>.png`` and, for each grid,
  ``fig_grid_<env>_<grid>.png``; ``figures.json``, the figures written with their SHA-256 (a later report into
  the folder removes those it does not draw again, if they are unchanged).

Diverged episodes are counted (``diverged`` and ``diverged_share``) and drawn, never dropped; their metrics
enter the statistics like any other episode's (the IQM is robust to a few of them).
"""

from __future__ import annotations

import math
import re
from collections import defaultdict
from pathlib import Path
from typing import Any, Iterable

import numpy as np

__all__ = ["HEADLINE", "cell_statistics", "plot_grid", "summary_rows", "write_report"]

HEADLINE = ("joint_rmse", "task_rmse", "return")        # the report's table
ESTIMATES = ("mean", "iqm")
FIGURES_RECORD = "figures.json"                           # the figures this folder's report drew, by SHA-256



def _short(env_id: str) -> str:
    from uwmanip_gym.registry import short_name

    return short_name(env_id)

def _metrics() -> list[str]:
    from uwmanip_gym.evaluation import METRICS

    return list(METRICS)


def _coords(t) -> dict[str, Any]:
    return {"trial": t.key, "policy": t.policy, "kind": t.kind, "source": t.source, "env_id": t.env_id,
            "train_seed": "" if t.train_seed is None else t.train_seed}


# ---- statistics ----------------------------------------------------------------------------------------------
def cell_statistics(matrix: np.ndarray, resamples: int, seed: int, confidence: float) -> dict[str, float]:
    """Mean and IQM with intervals of one metric's runs x episodes matrix; episodes (columns) where the metric is
    NaN for some run are left out (a metric that does not apply is NaN for all, giving NaN)."""
    from uwmanip_gym.statistics import summarize

    keep = np.all(np.isfinite(matrix), axis=0)
    if not keep.any():
        return {k: math.nan for e in ESTIMATES for k in (e, f"{e}_low", f"{e}_high")}
    return summarize(matrix[:, keep], confidence=confidence, n_resamples=resamples, seed=seed,
                     estimators=ESTIMATES)


def summary_rows(outcomes, resamples: int = 2000, seed: int = 0, confidence: float = 0.95) -> list[dict]:
    """One row per (policy, env id, disturbance) over the completed trials (see the module docstring)."""
    metrics = _metrics()
    cells: dict[tuple, dict] = {}
    for o in outcomes:
        if o.status != "completed":
            continue
        for ep in o.episodes:
            key = (o.trial.policy, o.trial.env_id, ep["disturbance"])
            cell = cells.setdefault(key, {"kind": o.trial.kind, "grid": ep["grid"], "grid_value": ep["grid_value"],
                                          "runs": defaultdict(dict)})
            cell["runs"][o.trial.train_seed][ep["eval_seed"]] = ep
    rows = []
    for (policy, env_id, dist), cell in cells.items():
        runs = cell["runs"]
        run_keys = sorted(runs, key=lambda s: -1 if s is None else s)
        seeds = sorted(set.intersection(*(set(runs[r]) for r in run_keys)))   # the episodes every run has
        row: dict[str, Any] = {"policy": policy, "kind": cell["kind"], "env_id": env_id, "disturbance": dist,
                               "grid": cell["grid"] or "", "grid_value": "" if cell["grid_value"] is None
                               else cell["grid_value"], "runs": len(run_keys), "episodes": len(seeds),
                               "n": len(run_keys) * len(seeds)}
        div = np.array([[runs[r][s]["diverged"] or 0.0 for s in seeds] for r in run_keys], dtype=float)
        row["diverged"] = int(np.sum(div > 0.5))
        row["diverged_share"] = row["diverged"] / row["n"] if row["n"] else math.nan
        for m in metrics:
            x = np.array([[math.nan if runs[r][s][m] is None else runs[r][s][m] for s in seeds] for r in run_keys],
                         dtype=float)
            for k, v in cell_statistics(x, resamples, seed, confidence).items():
                if k in ("runs", "episodes", "n"):
                    continue
                row[f"{m}_{k}"] = v
        rows.append(row)
    return rows


# ---- formatting --------------------------------------------------------------------------------------------
def _fmt(x: Any) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    x = float(x)
    if x == 0:
        return "0"
    if abs(x) >= 100:
        return f"{x:.0f}"
    if abs(x) >= 0.01:
        return f"{x:.3g}"
    return f"{x:.2e}"


def _ci(row: dict, m: str, est: str) -> str:
    v = row.get(f"{m}_{est}")
    if v is None or not math.isfinite(v):
        return "–"
    return f"{_fmt(v)} [{_fmt(row[f'{m}_{est}_low'])}, {_fmt(row[f'{m}_{est}_high'])}]"


def _file_part(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", text).strip("_").lower()


def _report_md(spec, outcomes, summary: list[dict], figures: list[str], confidence: float) -> str:
    from uwmanip_gym.evaluation import METRICS

    done = [o for o in outcomes if o.status == "completed"]
    failed = [o for o in outcomes if o.status == "failed"]
    unfinished = [o for o in outcomes if o.status == "unfinished"]
    pct = f"{100 * confidence:g}%"
    lines = [f"# Sweep {spec.name}", "",
             f"{len(done)} of {len(outcomes)} trials completed"
             + (f", {len(failed)} failed" if failed else "") + (f", {len(unfinished)} unfinished (continue with "
                                                                "`--resume`)" if unfinished else "") + ".",
             f"Env ids: {', '.join(spec.env_ids)}. Evaluation seeds: {len(spec.eval_seeds)} "
             f"({spec.eval_seeds[0]}..{spec.eval_seeds[-1]})"
             + (f"; training seeds: {list(spec.train_seeds)}." if any(p.kind == "agent" for p in spec.policies)
                else "."),
             "",
             f"Interquartile mean (IQM) and mean with {pct} percentile-bootstrap confidence intervals over the "
             f"training seeds and the evaluation seeds ({spec.bootstrap_resamples} resamples of both, seed "
             f"{spec.bootstrap_seed}); 'runs' are training seeds (1 for a policy that is not trained), 'diverged' "
             "counts the episodes that ended on divergence (included in the statistics).", ""]
    head = ["policy", "disturbance", "runs x episodes", "diverged"]
    for m in HEADLINE:
        head += [f"{m} [{METRICS[m][0]}] IQM", "mean"]
    for env_id in spec.env_ids:
        rows = [r for r in summary if r["env_id"] == env_id]
        if not rows:
            continue
        lines += [f"## {env_id}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for r in rows:
            cells = [r["policy"], r["disturbance"], f"{r['runs']} x {r['episodes']}", f"{r['diverged']}/{r['n']}"]
            for m in HEADLINE:
                cells += [_ci(r, m, "iqm"), _ci(r, m, "mean")]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    if failed:
        lines += ["## Failed trials", ""]
        for o in failed:
            last = (o.error or "").strip().splitlines()
            lines += [f"* `{o.trial.key}`: {last[-1] if last else 'failed'}", "", "  ```",
                      *("  " + s for s in (o.error or "").strip().splitlines()[-12:]), "  ```", ""]
    if unfinished:
        lines += ["## Unfinished trials", "", *(f"* `{o.trial.key}`" for o in unfinished), ""]
    nodes = sorted({o.info.get("node_id", "") for o in done})
    if done:
        lines += [f"Trials ran on {len(nodes)} Ray node(s); `trials.csv` has the node of each.", ""]
    if figures:
        lines += ["## Figures", "", *(f"![{f}]({f})" for f in figures), ""]
    return "\n".join(lines)


# ---- figures ------------------------------------------------------------------------------------------------
def _color(policy: str, i: int) -> str:
    from uwmanip_gym.plotting import COLORS

    return COLORS.get(policy, f"C{(i + 3) % 10}")


def plot_grid(ax, summary: Iterable[dict], policy: str, grid: str, env_id: str | None = None,
              metric: str = "joint_rmse", estimator: str = "iqm", color=None, label: str | None = None) -> None:
    """One policy's metric along a grid, with its bootstrap interval as a band (a positive metric keeps a
    positive band, so it suits a log axis); points with diverged episodes are ringed in red and labelled with
    their count (k/n)."""
    rows = [r for r in summary if r["policy"] == policy and r["grid"] == grid
            and (env_id is None or r["env_id"] == env_id)]
    rows.sort(key=lambda r: float(r["grid_value"]))
    if not rows:
        return
    x = np.array([float(r["grid_value"]) for r in rows])
    y = np.array([r[f"{metric}_{estimator}"] for r in rows], dtype=float)
    lo = np.array([r[f"{metric}_{estimator}_low"] for r in rows], dtype=float)
    hi = np.array([r[f"{metric}_{estimator}_high"] for r in rows], dtype=float)
    line, = ax.plot(x, y, "o-", color=color, label=label or policy, ms=4)
    ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.2, lw=0)
    for r, xi, yi in zip(rows, x, y):
        if r["diverged"] > 0 and math.isfinite(yi):
            ax.plot(xi, yi, "o", ms=10, mfc="none", mec="red", mew=1.5)
            ax.annotate(f"{r['diverged']}/{r['n']}", (xi, yi), textcoords="offset points", xytext=(4, 6),
                        fontsize=7, color="red")


def _plot_curves(plt, outcomes, env_id: str, path: Path, confidence: float, resamples: int, seed: int) -> bool:
    from uwmanip_gym.statistics import bootstrap_ci

    groups: dict[tuple, dict[int, dict[int, float]]] = defaultdict(dict)
    for o in outcomes:
        if o.status == "completed" and o.trial.kind == "agent" and o.trial.env_id == env_id and o.info.get("curve"):
            groups[(o.trial.policy, o.trial.disturbance)][o.trial.train_seed] = \
                {int(h["timesteps"]): float(h["return"]) for h in o.info["curve"]}
    if not groups:
        return False
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for i, ((policy, dist), by_seed) in enumerate(sorted(groups.items())):
        steps = sorted(set.intersection(*(set(c) for c in by_seed.values())))
        est, lo, hi = [], [], []
        for s in steps:
            e, a, b = bootstrap_ci([c[s] for c in by_seed.values()], "iqm", confidence, resamples, seed)
            est.append(e), lo.append(a), hi.append(b)
        line, = ax.plot(steps, est, "-", color=_color(policy, i),
                        label=f"{policy} ({dist}, {len(by_seed)} seeds)")
        ax.fill_between(steps, lo, hi, color=line.get_color(), alpha=0.2, lw=0)
    ax.set_xlabel("training steps")
    ax.set_ylabel("validation return (IQM over seeds)")
    ax.set_title(f"{_short(env_id)}: learning curves (IQM, {100 * confidence:g}% bootstrap band over training seeds)",
                 fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def _plot_final(plt, outcomes, summary, env_id: str, path: Path, metric: str = "joint_rmse") -> bool:
    """Per (policy, profile) cell: every episode's metric (diverged ones as red crosses), IQM and its interval."""
    rows = [r for r in summary if r["env_id"] == env_id and not r["grid"]]
    if not rows:
        return False
    fig, ax = plt.subplots(figsize=(max(6.0, 0.9 * len(rows) + 2), 4.2))
    rng = np.random.default_rng(0)                     # the jitter only
    for i, r in enumerate(rows):
        eps = [ep for o in outcomes if o.status == "completed" and o.trial.policy == r["policy"]
               and o.trial.env_id == env_id for ep in o.episodes if ep["disturbance"] == r["disturbance"]]
        vals = np.array([math.nan if ep[metric] is None else ep[metric] for ep in eps], dtype=float)
        div = np.array([bool(ep["diverged"]) for ep in eps])
        jit = i + rng.uniform(-0.18, 0.18, len(vals))
        color = _color(r["policy"], i)
        ax.plot(jit[~div], vals[~div], ".", color=color, alpha=0.5, ms=4)
        if div.any():
            ax.plot(jit[div], vals[div], "x", color="red", ms=6)
        y, lo, hi = r[f"{metric}_iqm"], r[f"{metric}_iqm_low"], r[f"{metric}_iqm_high"]
        if math.isfinite(y):
            ax.errorbar([i + 0.3], [y], yerr=[[y - lo], [hi - y]], fmt="D", color="k", ms=4, capsize=3)
    ax.set_xticks(range(len(rows)))
    ax.set_xticklabels([f"{r['policy']}\n{r['disturbance']}" + (f"\n{r['diverged']}/{r['n']} diverged"
                                                               if r["diverged"] else "") for r in rows], fontsize=7)
    positive = all(r[f"{metric}_iqm_low"] > 0 for r in rows if math.isfinite(r[f"{metric}_iqm_low"]))
    if positive:
        ax.set_yscale("log")
    ax.set_ylabel(metric)
    ax.set_title(f"{_short(env_id)}: {metric} per episode (◆ IQM, 95% CI; red x: diverged)", fontsize=9)
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def _plot_grids(plt, summary, env_id: str, out: Path, metric: str = "joint_rmse") -> list[str]:
    names = []
    grids = list(dict.fromkeys(r["grid"] for r in summary if r["env_id"] == env_id and r["grid"]))
    for grid in grids:
        fig, ax = plt.subplots(figsize=(6.5, 4.2))
        policies = list(dict.fromkeys(r["policy"] for r in summary if r["env_id"] == env_id and r["grid"] == grid))
        for i, p in enumerate(policies):
            plot_grid(ax, summary, p, grid, env_id, metric, color=_color(p, i))
        if all(r[f"{metric}_iqm_low"] > 0 for r in summary if r["env_id"] == env_id and r["grid"] == grid
               and math.isfinite(r[f"{metric}_iqm_low"])):
            ax.set_yscale("log")
        ax.set_xlabel(grid)
        ax.set_ylabel(f"{metric} (IQM)")
        ax.set_title(f"{_short(env_id)}: {metric} along {grid} (IQM, 95% bootstrap band; red: diverged)",
                     fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        fig.tight_layout()
        name = f"fig_grid_{_file_part(_short(env_id))}_{_file_part(grid)}.png"
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        names.append(name)
    return names


def _figures(out: Path, spec, outcomes, summary) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = []
    for env_id in spec.env_ids:
        short = _file_part(_short(env_id))
        if _plot_curves(plt, outcomes, env_id, out / f"fig_curves_{short}.png", spec.confidence,
                        spec.bootstrap_resamples, spec.bootstrap_seed):
            names.append(f"fig_curves_{short}.png")
        if _plot_final(plt, outcomes, summary, env_id, out / f"fig_final_{short}.png"):
            names.append(f"fig_final_{short}.png")
        names += _plot_grids(plt, summary, env_id, out)
    return names


# ---- all of it ----------------------------------------------------------------------------------------------
def write_report(out: str | Path, spec, outcomes, figures: bool = True) -> list[dict]:
    """Write every file of the module docstring into ``out``; returns the summary rows."""
    from uwmanip_gym.written_files import recorded_files, remove_unchanged, sha256_of
    from uwmanip_gym.atomic import atomic_write_csv, atomic_write_json, atomic_write_text

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    metrics = _metrics()
    rows, status, curves = [], [], []
    for o in outcomes:
        t, info = o.trial, o.info
        status.append({**_coords(t), "disturbance": t.disturbance, "status": o.status,
                       "node_id": info.get("node_id", ""), "host": info.get("host", ""),
                       "started": info.get("started", ""), "wall_time_s": info.get("wall_time_s", ""),
                       "error": (o.error or "").strip().splitlines()[-1] if o.error else ""})
        for ep in o.episodes:
            rows.append({**_coords(t), "disturbance": ep["disturbance"], "grid": ep["grid"] or "",
                         "grid_value": "" if ep["grid_value"] is None else ep["grid_value"],
                         "eval_seed": ep["eval_seed"], **{m: ep[m] for m in metrics},
                         "node_id": info.get("node_id", ""), "host": info.get("host", ""),
                         "started": info.get("started", "")})
        for h in info.get("curve", []):
            curves.append({**_coords(t), "disturbance": t.disturbance, **h})
    coord_cols = ["trial", "policy", "kind", "source", "env_id", "disturbance"]
    atomic_write_csv(out / "trials.csv", rows, coord_cols + ["grid", "grid_value", "train_seed", "eval_seed"] + metrics
               + ["node_id", "host", "started"])
    atomic_write_csv(out / "status.csv", status, coord_cols + ["train_seed", "status", "node_id", "host", "started",
                                                         "wall_time_s", "error"])
    atomic_write_csv(out / "curves.csv", curves, coord_cols + ["train_seed", "timesteps", "wall_time_s", "return",
                                                         "train_return", "joint_rmse", "task_rmse",
                                                         "torque_fluctuation"])
    summary = summary_rows(outcomes, spec.bootstrap_resamples, spec.bootstrap_seed, spec.confidence)
    atomic_write_csv(out / "summary.csv", summary, list(summary[0]) if summary else ["policy", "env_id", "disturbance"])
    earlier = recorded_files(out / FIGURES_RECORD)
    names = _figures(out, spec, outcomes, summary) if figures and summary else []
    written = {name: sha256_of(out / name) for name in names}
    # figures of an earlier report into this folder that this one does not draw (a resume without figures)
    remove_unchanged(out, {name: digest for name, digest in earlier.items() if name not in written})
    atomic_write_json(out / FIGURES_RECORD, {"figures": written})
    atomic_write_text(out / "report.md", _report_md(spec, outcomes, summary, names, spec.confidence) + "\n")
    return summary
