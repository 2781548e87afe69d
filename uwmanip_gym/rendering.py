"""Rendering of the arm in 3-D with its reference (matplotlib; imported only when an env renders)."""

from __future__ import annotations

import numpy as np

from uwmanip_gym.model import ArmModel
from uwmanip_gym.tasks import PathTask, SetpointTask

__all__ = ["ArmRenderer"]


class ArmRenderer:
    """Draws the column, the two links, the tip's trace and the reference path or goal.

    Args:
        model: the (nominal) arm, for its geometry.
        human: show the frames in a window instead of returning them.
        fps: frame rate of the window in human mode.
        size: image size in pixels (width, height).
    """

    def __init__(self, model: ArmModel, human: bool = False, fps: int = 25, size: tuple[int, int] = (480, 480)):
        dpi = 80
        figsize = (size[0] / dpi, size[1] / dpi)
        self.model = model
        self.human = human
        self.fps = fps
        if human:                      # a pyplot window
            import matplotlib.pyplot as plt

            self._plt = plt
            self.fig = plt.figure(figsize=figsize, dpi=dpi)
            plt.ion()
            plt.show(block=False)
        else:                          # an off-screen canvas, outside pyplot (no window, nothing shown inline)
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            self._plt = None
            self.fig = Figure(figsize=figsize, dpi=dpi)
            FigureCanvasAgg(self.fig)
        # draw in the order of zorder, not of depth: the tip's trace and the reference stay visible over the links
        self.ax = self.fig.add_subplot(projection="3d", computed_zorder=False)

    def _joints(self, q: np.ndarray) -> np.ndarray:
        d1, L2, _ = self.model.params.lengths
        elbow = np.array([np.cos(q[0]) * L2 * np.cos(q[1]), np.sin(q[0]) * L2 * np.cos(q[1]), d1 + L2 * np.sin(q[1])])
        return np.array([[0.0, 0.0, 0.0], [0.0, 0.0, d1], elbow, self.model.fk(q)])

    def draw(self, q: np.ndarray, trace: np.ndarray, task: SetpointTask | PathTask, t: float):
        ax = self.ax
        ax.cla()
        reach = self.model.params.reach
        d1 = self.model.params.lengths[0]
        ax.set_xlim(-reach, reach)
        ax.set_ylim(-reach, reach)
        ax.set_zlim(0.0, d1 + reach)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        pts = self._joints(np.asarray(q))
        ax.plot(pts[:2, 0], pts[:2, 1], pts[:2, 2], color="0.4", lw=8, solid_capstyle="round", zorder=1)
        ax.plot(pts[1:, 0], pts[1:, 1], pts[1:, 2], color="tab:blue", lw=5, marker="o", solid_capstyle="round",
                zorder=1)
        if isinstance(task, PathTask):
            ref = task.position(np.linspace(0.0, task.duration, 200))
            ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], "k--", lw=1.0, label="reference", zorder=2)
        else:
            goal = self.model.fk(np.array(task.qf))
            ax.scatter(*goal, color="k", marker="x", s=60, label="goal", zorder=2)
        if len(trace) > 1:
            ax.plot(trace[:, 0], trace[:, 1], trace[:, 2], color="tab:red", lw=1.5, label="tip", zorder=3)
        ax.set_title(f"t = {t:.2f} s")
        ax.legend(loc="upper left", fontsize=8)
        self.fig.canvas.draw()
        if self.human:
            self._plt.pause(1.0 / self.fps)
            return None
        return np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()

    def close(self) -> None:
        if self._plt is not None:
            self._plt.close(self.fig)
