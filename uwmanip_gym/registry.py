"""The one table of robots and tasks: every env id, what it runs, and what the comparison does with it.

Gymnasium registration (``import uwmanip_gym``), the env's named tasks, ``uwmanip compare``'s tasks, figures and
claims, the tuner, sweep validation, training and the command line's choices all read this module, so a new env
id is one :class:`TaskEntry` in :data:`TASKS` (and a new robot one :class:`Robot` in :data:`ROBOTS`);
docs/contributing.md has the recipes.

    from uwmanip_gym import registry
    registry.env_ids()                      # ('UWManip-Position-v0', 'UWManip-Track-v0')
    registry.task("UWManip-Track-v0").name  # 'track' (``uwmanip compare --tasks track``)
    registry.by_name("position").env_id     # 'UWManip-Position-v0'

The module holds data only (names, numbers, strings); it imports neither controllers nor agents, so the claims
name their policies as the comparison shows them ("TSMC+DOB").
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

from uwmanip_gym.params import ArmParams
from uwmanip_gym.tasks import PAPER_POSITIONING, PathTask, SetpointTask, paper_path

__all__ = ["AGENT", "Claim", "Figure", "ROBOTS", "Robot", "TASKS", "TaskEntry", "by_name", "env_ids", "n_joints",
           "robot", "short_name", "task", "task_names"]

AGENT = "{agent}"            # in a claim: each shipped agent of the task (by its display name)


@dataclass(frozen=True)
class Robot:
    """A robot the envs simulate.

    Attributes:
        name: the robot's key in :data:`ROBOTS` (lower case, hyphens).
        title: how documents and reports name it.
        params: builds its nominal parameters (the env's ``params`` default: ArmParams for the paper's arm, an
            :class:`~uwmanip_gym.arms.ArmSpec` for an arm of :class:`~uwmanip_gym.envs.ArmEnv`).
        entry_point, vector_entry_point: the Gymnasium entry points of its single and native vector env.
        source: where its numbers come from.
    """

    name: str
    title: str
    params: Callable[[], ArmParams]
    entry_point: str = "uwmanip_gym.envs:UWManipEnv"
    vector_entry_point: str = "uwmanip_gym.envs:UWManipVectorEnv"
    source: str = ""


@dataclass(frozen=True)
class Figure:
    """A figure ``uwmanip compare`` draws for a task: ``file`` (a .png name), the ``uwmanip_gym.plotting``
    function that draws it, and whether it shows one episode (``seeded``: the comparison's first seed) or all."""

    file: str
    function: str
    seeded: bool = False


@dataclass(frozen=True)
class Claim:
    """One claim the comparison checks on a task, by paired differences over the seeds (or a threshold).

    ``better`` beats ``worse`` on ``metric`` (smaller is better) when the 95% CI of the paired difference
    ``better - worse`` lies below 0; with ``limit`` instead of ``worse``, when the mean of ``better`` lies below
    it. :data:`AGENT` in ``text``, ``better`` or ``worse`` stands for each shipped agent of the task; ``agents``
    says which of them the claim applies to: "plain" (an agent on its own), "smooth" (a plain agent trained
    for smooth torques, "smooth" in its name) or "residual" (an agent on top of a controller, "+res(" in its
    name). A claim without :data:`AGENT` is about controllers and ``agents`` is None.
    """

    text: str
    metric: str
    better: str
    worse: str | None = None
    limit: float | None = None
    agents: str | None = None

    def __post_init__(self) -> None:
        if (self.worse is None) == (self.limit is None):
            raise ValueError(f"claim {self.text!r}: give exactly one of worse (paired) and limit (threshold)")
        mentions = AGENT in self.better or AGENT in (self.worse or "")
        if mentions != (self.agents is not None) or self.agents not in (None, "plain", "smooth", "residual"):
            raise ValueError(f"claim {self.text!r}: agents must be 'plain', 'smooth' or 'residual' exactly when "
                             f"the claim names {AGENT}")


@dataclass(frozen=True)
class TaskEntry:
    """One env id: a robot on a task.

    Attributes:
        env_id: the Gymnasium id.
        robot: a key of :data:`ROBOTS`.
        name: the task's name, unique per robot: the env's ``task=`` string and ``uwmanip compare --tasks``.
        kind: "setpoint" (hold a joint goal) or "path" (follow a tip path).
        title: what the task is, for help texts and reports.
        build: the task from the robot's parameters and the path reading (``path=``, docs/tasks.md).
        random_variant: what ``randomize=True`` draws instead.
        figures: what ``uwmanip compare`` draws for it.
        claims: what ``uwmanip compare`` checks on it (the paper's claims and the RL targets).
        tune: whether ``python -m baselines.tune`` scores its gains on this task (the tuning rule is defined on
            a robot's two tasks; the frozen gains are its output on them, ``--robot`` for another robot's).
        compare: whether ``uwmanip compare`` runs it by default (``--tasks`` can name any task).
        hyperparams: the env id whose section of a hyperparameter file (agents/hyperparams/*.yml) training uses
            for this one when the file has none of its own (None: its own only).
        kwargs: the keyword arguments ``gym.make(env_id)`` passes to the env (e.g. ``{"task": "track"}``).
    """

    env_id: str
    robot: str
    name: str
    kind: str
    title: str
    build: Callable[[ArmParams, str], SetpointTask | PathTask]
    random_variant: str
    figures: tuple[Figure, ...] = ()
    claims: tuple[Claim, ...] = ()
    tune: bool = False
    compare: bool = True
    hyperparams: str | None = None
    kwargs: dict = field(default_factory=dict)

    @property
    def duration(self) -> float:
        """The task's length [s] (the env truncates after round(duration / dt) steps)."""
        return self.build(ROBOTS[self.robot].params(), "shoulder").duration


def _paper_positioning(params: ArmParams, path: str) -> SetpointTask:
    return PAPER_POSITIONING


def _paper_tracking(params: ArmParams, path: str) -> PathTask:
    return paper_path(path, d1=params.lengths[0])


def _alpha5():
    from uwmanip_gym.arms.alpha5 import alpha5

    return alpha5()


def _alpha5_positioning(spec, path: str):
    from uwmanip_gym.arms.tasks import alpha5_positioning

    return alpha5_positioning()


def _alpha5_tracking(spec, path: str):
    from uwmanip_gym.arms.tasks import alpha5_path

    return alpha5_path()


ROBOTS: dict[str, Robot] = {r.name: r for r in (
    Robot("paper-arm", "the 3-DOF arm of Venkatesan, Mohan & Kim (ICARCV 2014)", ArmParams,
          source="the paper's Table I; shared/PAPER-NOTES.md"),
    Robot("alpha5", "the Reach Alpha 5 (Reach Robotics), four joints and closed jaws", _alpha5,
          entry_point="uwmanip_gym.envs:ArmEnv", vector_entry_point="uwmanip_gym.envs:ArmVectorEnv",
          source="Reach Robotics' datasheet and reach_robotics_sdk URDF; docs/arms.md section 6"),
)}

_T = "TSMC+DOB"
TASKS: tuple[TaskEntry, ...] = (
    TaskEntry(
        "UWManip-Position-v0", "paper-arm", "position", "setpoint",
        "positioning, Table III: from q0 = (0.5, -0.8, 1.8) to qf = (pi/2, pi/6, pi/4) rad in 5 s",
        _paper_positioning, "a random start and goal",
        figures=(Figure("fig_position_joint_errors.png", "plot_joint_errors"),
                 Figure("fig_position_torques.png", "plot_torques", seeded=True)),
        claims=(
            Claim("positioning: TSMC+DOB settles faster than SMC", "settling_time", _T, "SMC"),
            Claim("positioning: TSMC+DOB settles faster than PID", "settling_time", _T, "PID"),
            Claim("positioning: TSMC+DOB shows no oscillation (overshoot below 5%)", "overshoot", _T, limit=5.0),
            Claim("positioning: SMC keeps a larger steady-state error than TSMC+DOB", "steady_state_error", _T,
                  "SMC"),
            Claim("positioning: PID is more sluggish than TSMC+DOB (settling)", "settling_time", _T, "PID"),
            Claim("positioning: PID oscillates more than TSMC+DOB (overshoot)", "overshoot", _T, "PID"),
            Claim("positioning: {agent} settles faster than TSMC+DOB", "settling_time", AGENT, _T, agents="plain"),
            Claim("positioning: {agent} overshoots less than 5%", "overshoot", AGENT, limit=5.0, agents="plain"),
        ),
        tune=True, kwargs={"task": "position"}),
    TaskEntry(
        "UWManip-Track-v0", "paper-arm", "track", "path",
        "tracking, Table IV: the tip along the paper's ellipse for 7 s, from rest on its start",
        _paper_tracking, "a random elliptic path in the workspace",
        figures=(Figure("fig_track_joint_errors.png", "plot_joint_errors"),
                 Figure("fig_track_torques.png", "plot_torques", seeded=True),
                 Figure("fig_track_tip_path.png", "plot_tip_paths", seeded=True)),
        claims=(
            Claim("tracking: TSMC+DOB stays closer to the path than PID", "task_rmse", _T, "PID"),
            Claim("tracking: TSMC+DOB stays closer to the path than SMC", "task_rmse", _T, "SMC"),
            Claim("tracking: TSMC+DOB needs less torque fluctuation than PID", "torque_fluctuation", _T, "PID"),
            Claim("tracking: TSMC+DOB needs less torque fluctuation than SMC", "torque_fluctuation", _T, "SMC"),
            Claim("tracking: {agent} beats TSMC+DOB alone (joint RMSE)", "joint_rmse", AGENT, _T,
                  agents="residual"),
            Claim("tracking: {agent} beats PID (joint RMSE)", "joint_rmse", AGENT, "PID", agents="plain"),
            Claim("tracking: {agent} beats SMC (joint RMSE)", "joint_rmse", AGENT, "SMC", agents="plain"),
            Claim("tracking: {agent} beats TSMC+DOB (joint RMSE)", "joint_rmse", AGENT, _T, agents="plain"),
            Claim("tracking: {agent} needs less torque fluctuation than SMC", "torque_fluctuation", AGENT, "SMC",
                  agents="smooth"),
            Claim("tracking: {agent} needs less torque fluctuation than TSMC+DOB", "torque_fluctuation", AGENT, _T,
                  agents="smooth"),
        ),
        tune=True, kwargs={"task": "track"}),
    TaskEntry(
        "UWManip-Alpha5-Position-v0", "alpha5", "position", "setpoint",
        "positioning of the Reach Alpha 5: a set-point move of its joints in 5 s (uwmanip_gym.arms.tasks)",
        _alpha5_positioning, "a random start and goal within the joint ranges",
        figures=(Figure("fig_alpha5_position_joint_errors.png", "plot_joint_errors"),),
        tune=True, compare=False, hyperparams="UWManip-Position-v0", kwargs={"task": "position", "robot": "alpha5"}),
    TaskEntry(
        "UWManip-Alpha5-Track-v0", "alpha5", "track", "path",
        "tracking with the Reach Alpha 5: the jaws along an ellipse for 7 s within its 0.52 rad/s joint speeds",
        _alpha5_tracking, "a random elliptic path in its workspace",
        figures=(Figure("fig_alpha5_track_joint_errors.png", "plot_joint_errors"),
                 Figure("fig_alpha5_track_tip_path.png", "plot_tip_paths", seeded=True)),
        tune=True, compare=False, hyperparams="UWManip-Track-v0", kwargs={"task": "track", "robot": "alpha5"}),
)


def _check_table() -> None:
    ids = [t.env_id for t in TASKS]
    if len(set(ids)) != len(ids):
        raise ValueError(f"registry: env ids must be unique, got {ids}")
    for t in TASKS:
        if t.robot not in ROBOTS:
            raise ValueError(f"registry: {t.env_id} names robot {t.robot!r}, not one of {sorted(ROBOTS)}")
        if t.kind not in ("setpoint", "path"):
            raise ValueError(f"registry: {t.env_id} has kind {t.kind!r}, not 'setpoint' or 'path'")
        if t.hyperparams is not None and t.hyperparams not in ids:
            raise ValueError(f"registry: {t.env_id} borrows the hyperparameters of {t.hyperparams!r}, not an env id")
    pairs = [(t.robot, t.name) for t in TASKS]
    if len(set(pairs)) != len(pairs):
        raise ValueError(f"registry: task names must be unique per robot, got {pairs}")


_check_table()
_BY_ID = {t.env_id: t for t in TASKS}


def env_ids(robot_name: str | None = None) -> tuple[str, ...]:
    """Every registered env id (of one robot if ``robot_name`` is given), in table order."""
    return tuple(t.env_id for t in TASKS if robot_name is None or t.robot == robot_name)


def task(env_id: str) -> TaskEntry:
    """The entry of ``env_id``; ValueError naming the known ids if it is not one."""
    try:
        return _BY_ID[env_id]
    except (KeyError, TypeError):
        raise ValueError(f"unknown env id {env_id!r}; registered: {list(_BY_ID)}") from None


def task_names(robot_name: str = "paper-arm") -> tuple[str, ...]:
    """The task names of a robot (the env's ``task=`` strings), in table order."""
    return tuple(t.name for t in TASKS if t.robot == robot_name)


def by_name(name: str, robot_name: str = "paper-arm") -> TaskEntry:
    """The entry of a robot's task ``name`` ("position", "track"); ValueError naming the known ones."""
    for t in TASKS:
        if t.robot == robot_name and t.name == name:
            return t
    raise ValueError(f"unknown task {name!r} of robot {robot_name!r}; known: {list(task_names(robot_name))}")


def robot(name: str) -> Robot:
    """The robot ``name``; ValueError naming the known ones."""
    if name not in ROBOTS:
        raise ValueError(f"unknown robot {name!r}; known: {sorted(ROBOTS)}")
    return ROBOTS[name]


def n_joints(env_id: str) -> int:
    """The joint count of an env id's robot (its action's size)."""
    return getattr(ROBOTS[task(env_id).robot].params(), "n_joints", 3)     # ArmParams: the paper's 3 joints


def short_name(env_id: str) -> str:
    """How tables and figures name an env: "UWManip-Track-v0" -> "Track" (the id's middle part); an id that is
    not of the form Prefix-Name-vN is shown whole."""
    parts = env_id.split("-")
    return "-".join(parts[1:-1]) if len(parts) >= 3 else env_id
