"""Rendering of the arm in 3-D with its reference (matplotlib; imported only when an env renders)."""

from __future__ import annotations

import math

import numpy as np

from uwmanip_gym.model import ArmModel

__all__ = ["ArmRenderer", "ChainRenderer"]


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

    def _limits(self) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
        reach = self.model.params.reach
        d1 = self.model.params.lengths[0]
        return (-reach, reach), (-reach, reach), (0.0, d1 + reach)

    def _draw_arm(self, q: np.ndarray) -> None:
        ax = self.ax
        pts = self._joints(q)
        ax.plot(pts[:2, 0], pts[:2, 1], pts[:2, 2], color="0.4", lw=8, solid_capstyle="round", zorder=1)
        ax.plot(pts[1:, 0], pts[1:, 1], pts[1:, 2], color="tab:blue", lw=5, marker="o", solid_capstyle="round",
                zorder=1)

    def draw(self, q: np.ndarray, trace: np.ndarray, task, t: float):
        """The frame at time t: the arm at q, the tip's trace so far and the task's path or goal."""
        ax = self.ax
        ax.cla()
        self._draw_arm(np.asarray(q))
        for name, lim in zip("xyz", self._limits()):
            getattr(ax, f"set_{name}lim")(*lim)
            getattr(ax, f"set_{name}label")(f"{name} [m]")
        if hasattr(task, "position"):                  # a path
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


class ChainRenderer(ArmRenderer):
    """The renderer of any arm (a :class:`~uwmanip_gym.arms.SerialArmModel`): its hull cylinders, joint axes and tip
    (:func:`uwmanip_gym.arms.drawing.draw_arm`) in fixed axes around its workspace."""

    def __init__(self, model, human: bool = False, fps: int = 25, size: tuple[int, int] = (480, 480)):
        super().__init__(model, human=human, fps=fps, size=size)
        spec = model.spec
        reach = sum(math.hypot(*j.origin_xyz) for j in spec.joints) + math.hypot(*spec.tip)
        self._half = 0.8 * reach
        self._base = np.asarray(spec.joints[0].origin_xyz, dtype=float)

    def _limits(self):
        b, h = self._base, self._half
        return (b[0] - h, b[0] + h), (b[1] - h, b[1] + h), (b[2] - h, b[2] + h)

    def _draw_arm(self, q: np.ndarray) -> None:
        from uwmanip_gym.arms.drawing import draw_arm

        draw_arm(self.model.spec, q, ax=self.ax)
        self.ax.set_box_aspect((1.0, 1.0, 1.0))
