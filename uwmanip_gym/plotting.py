"""Figures of an :class:`~uwmanip_gym.evaluation.Evaluation` in the style of the paper's Figs. 3-9."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from uwmanip_gym.evaluation import Evaluation

__all__ = ["DPI", "TRACE_KEYS_READ", "plot_joint_errors", "plot_tip_paths", "plot_torques", "to_png"]

DPI = 120                                # of the saved figures
TRACE_KEYS_READ = {"plot_joint_errors": ("t", "q", "q_ref"), "plot_tip_paths": ("ee_pos", "ee_ref"),
                   "plot_torques": ("t", "tau")}            # what each figure reads of a trace
COLORS = {"PID": "tab:orange", "SMC": "tab:green", "TSMC+DOB": "tab:blue"}


def _pyplot():
    """pyplot, imported on first use (the caller chooses the backend: inline in notebooks, Agg in the CLI)."""
    import matplotlib.pyplot as plt

    return plt


def _color(policy: str, i: int) -> str:
    return COLORS.get(policy, f"C{(i + 3) % 10}")


def _traces(ev: Evaluation, policy: str, env_id: str, seed: int | None = None) -> list:
    """The episodes of a policy on an env that kept their traces (only the given seed's, if any)."""
    return [e for e in ev.select(policy, env_id) if e.trace is not None and (seed is None or e.seed == seed)]


def _finish(plt, fig, path, title: str):
    """Title, layout, and save-and-close when a path is given; returns the figure (for notebooks)."""
    fig.suptitle(title)
    fig.tight_layout()
    if path is not None:
        from uwmanip_gym.atomic import atomic_open

        try:
            with atomic_open(path, "wb") as f:     # a failed or interrupted save leaves the old figure
                fig.savefig(f, dpi=DPI, format=Path(path).suffix[1:] or None)
        finally:
            plt.close(fig)
    return fig


def to_png(fig) -> bytes:
    """The figure as PNG bytes, as a path ending in .png would hold it; closes the figure."""
    import io

    buf = io.BytesIO()
    try:
        fig.savefig(buf, dpi=DPI, format="png")
    finally:
        _pyplot().close(fig)
    return buf.getvalue()


def _joints(ev: Evaluation, env_id: str) -> int:
    """The joint count of an env's traces (3 when there are none)."""
    for e in ev.select(env_id=env_id):
        for key in ("q", "q_ref", "tau"):
            if e.trace is not None and key in e.trace:
                return int(np.shape(e.trace[key])[1])
    return 3


def _joint_panels(plt, ylabel: str, joints: int = 3):
    fig, axes = plt.subplots(joints, 1, figsize=(7, 2.5 * joints), sharex=True)
    for j, ax in enumerate(axes):
        ax.set_ylabel(ylabel.format(j=j + 1))
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    return fig, axes


def plot_joint_errors(ev: Evaluation, env_id: str, path: str | Path | None = None, title: str = ""):
    """Joint errors q_d - q over time, one panel per joint: the median over seeds and the 10-90% band."""
    plt = _pyplot()
    fig, axes = _joint_panels(plt, "error in q{j} [rad]", _joints(ev, env_id))
    for i, policy in enumerate(ev.policies):
        eps = _traces(ev, policy, env_id)
        if not eps:
            continue
        n = min(len(e.trace["t"]) for e in eps)
        t = eps[0].trace["t"][:n]
        err = np.stack([(e.trace["q_ref"] - e.trace["q"])[:n] for e in eps])
        med = np.median(err, axis=0)
        lo, hi = np.percentile(err, [10, 90], axis=0)
        for j, ax in enumerate(axes):
            ax.plot(t, med[:, j], color=_color(policy, i), lw=1.4, label=policy)
            if len(eps) > 1:
                ax.fill_between(t, lo[:, j], hi[:, j], color=_color(policy, i), alpha=0.2, lw=0)
    for ax in axes:
        ax.axhline(0.0, color="k", lw=0.5)
    axes[0].legend(loc="upper right")
    n_seeds = len({e.seed for e in ev.select(env_id=env_id) if e.trace is not None})
    return _finish(plt, fig, path, title or f"{env_id}: joint errors (median and 10-90% band over {n_seeds} seeds)")


def plot_tip_paths(ev: Evaluation, env_id: str, path: str | Path | None = None, seed: int | None = None,
                   title: str = ""):
    """The tip's path of every policy on one seed against the reference, in 3-D (Fig. 6)."""
    plt = _pyplot()
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    ref_drawn = False
    points = []
    for i, policy in enumerate(ev.policies):
        eps = _traces(ev, policy, env_id, seed)
        if not eps:
            continue
        tr = eps[0].trace
        if not ref_drawn:
            r = tr["ee_ref"]
            ax.plot(r[:, 0], r[:, 1], r[:, 2], "k--", lw=2.0, label="reference")
            ref_drawn = True
        p = tr["ee_pos"]
        points += [p, tr["ee_ref"]]
        ax.plot(p[:, 0], p[:, 1], p[:, 2], color=_color(policy, i), lw=1.4, label=policy)
    if points:                                          # equal scale on the three axes
        allp = np.concatenate(points)
        centre = 0.5 * (allp.min(axis=0) + allp.max(axis=0))
        half = 0.55 * float(np.max(allp.max(axis=0) - allp.min(axis=0))) + 1e-3
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_zlim(centre[2] - half, centre[2] + half)
        ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(loc="upper left")
    shown = seed if seed is not None else (ev.episodes[0].seed if ev.episodes else "")
    return _finish(plt, fig, path, title or f"{env_id}: tip path, seed {shown}")


def plot_torques(ev: Evaluation, env_id: str, path: str | Path | None = None, seed: int | None = None,
                 title: str = ""):
    """Commanded joint torques over time on one seed, one panel per joint."""
    plt = _pyplot()
    fig, axes = _joint_panels(plt, "tau{j} [N m]", _joints(ev, env_id))
    for i, policy in enumerate(ev.policies):
        eps = _traces(ev, policy, env_id, seed)
        if not eps:
            continue
        tr = eps[0].trace
        for j, ax in enumerate(axes):
            ax.plot(tr["t"][1:], tr["tau"][1:, j], color=_color(policy, i), lw=0.9, label=policy)
    axes[0].legend(loc="upper right")
    return _finish(plt, fig, path, title or f"{env_id}: commanded torques")
