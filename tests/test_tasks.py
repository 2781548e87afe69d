"""Tests of the tasks: the paper's path in its two readings, the reference rates, the randomised tasks and the
validation of custom tasks."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

from uwmanip_gym import PAPER_POSITIONING, ArmModel, ArmParams, PathTask, SetpointTask, paper_path
from uwmanip_gym._kernels import REACH_MARGIN
from uwmanip_gym.tasks import SETPOINT_BOX, random_path

PARAMS = ArmParams()
D1, L2, L3 = PARAMS.lengths
SHOULDER = np.array([0.0, 0.0, D1])
REACH = L2 + L3


def shoulder_distance(points):
    return np.linalg.norm(np.asarray(points) - SHOULDER, axis=-1)


def shell_q3():
    """q3 of a tip on the shell that clipped points are projected on, (1 - REACH_MARGIN) * reach."""
    d = (1.0 - REACH_MARGIN) * REACH
    return math.acos((d * d - L2 * L2 - L3 * L3) / (2 * L2 * L3))


def shell_leaving_time():
    """When the literal path comes inside the projection shell (the reference stops being clipped)."""
    t = np.linspace(0.0, 7.0, 700_001)
    d = shoulder_distance(paper_path("literal").position(t))
    return float(t[np.argmax(d < (1.0 - REACH_MARGIN) * REACH)])


def reference_trace(env, seed=0, steps=700):
    """q_ref, qd_ref, qdd_ref, ee_ref and t over an episode (zero action: the reference depends on t only)."""
    _, info = env.reset(seed=seed)
    keys = ("q_ref", "qd_ref", "qdd_ref", "ee_ref", "t")
    out = {k: [np.copy(info[k])] for k in keys}
    for _ in range(steps):
        _, _, terminated, _, info = env.step(np.zeros(3))
        assert not terminated
        for k in keys:
            out[k].append(np.copy(info[k]))
    return {k: np.array(v) for k, v in out.items()}


# ---- the paper's path ------------------------------------------------------------------------------------------------
def test_paper_path_definition():
    """Table IV: x = 0.3 + 0.2 sin(0.1 t), y = 0.3 + 0.2 cos(0.1 t), z = z0 + 0.2 sin(0.1 t)."""
    t = np.linspace(0, 7, 71)
    s, c = np.sin(0.1 * t), np.cos(0.1 * t)
    lit = paper_path("literal").position(t)
    sh = paper_path("shoulder").position(t)
    assert np.allclose(lit, np.stack([0.3 + 0.2 * s, 0.3 + 0.2 * c, 0.1 + 0.2 * s], axis=1), atol=1e-14)
    assert np.allclose(sh, np.stack([0.3 + 0.2 * s, 0.3 + 0.2 * c, D1 + 0.1 + 0.2 * s], axis=1), atol=1e-14)
    assert paper_path("shoulder", d1=0.8).position(0.0)[2] == pytest.approx(0.9)
    assert paper_path().duration == 7.0
    assert paper_path() == paper_path("shoulder")          # the documented default
    with pytest.raises(ValueError):
        paper_path("upside-down")


def test_shoulder_path_fully_reachable():
    t = np.linspace(0.0, 7.0, 7001)
    d = shoulder_distance(paper_path("shoulder").position(t))
    assert d.max() < REACH
    assert d.min() > abs(L2 - L3)
    # and the nominal IK succeeds on the whole path without clipping, landing on the path
    model = ArmModel(PARAMS)
    p = paper_path("shoulder").position(t[::50])
    q = model.ik(p, "down", clip=False)
    assert np.allclose(model.fk(q), p, atol=1e-10)


def test_literal_path_leaves_the_workspace_until_2_26_s():
    t = np.linspace(0.0, 7.0, 700_001)
    d = shoulder_distance(paper_path("literal").position(t))
    outside = d > REACH
    assert outside[0]
    t_cross = t[np.argmax(~outside)]                    # first time back inside
    assert t_cross == pytest.approx(2.26, abs=0.05)
    assert np.all(outside[t < t_cross - 1e-3])           # outside on all of [0, t_cross)
    assert not np.any(outside[t > t_cross + 1e-3])       # inside afterwards
    assert 0.005 < d.max() - REACH < 0.008               # "by up to 7 mm"
    with pytest.raises(ValueError):
        ArmModel(PARAMS).ik(paper_path("literal").position(0.0))


def test_literal_path_env_runs_with_finite_obs():
    env = gym.make("UWManip-Track-v0", path="literal")
    obs, info = env.reset(seed=0)
    model = env.unwrapped.nominal_model
    # the start is projected onto the workspace boundary: stretched out, q3 near 0
    assert shoulder_distance(model.fk(info["q_ref"])) == pytest.approx(REACH, rel=2e-3)
    assert 0.0 < info["q_ref"][2] < 0.1
    assert info["q_ref"][2] == pytest.approx(shell_q3(), abs=1e-9)
    assert shoulder_distance(info["ee_ref"]) > REACH      # ee_ref is the literal (unreachable) target
    n = 0
    truncated = False
    while not truncated:
        obs, r, terminated, truncated, info = env.step(np.zeros(3))
        n += 1
        assert not terminated
        assert np.all(np.isfinite(obs)) and math.isfinite(r)
        assert env.observation_space.contains(obs)
        for k in ("q_ref", "qd_ref", "qdd_ref", "ee_pos", "tau_dis"):
            assert np.all(np.isfinite(info[k])), k
    assert n == 700


def test_literal_path_reference_is_continuous_and_exact_after_crossing():
    env = gym.make("UWManip-Track-v0", path="literal", disturbance="none")
    ref = reference_trace(env)
    model = env.unwrapped.nominal_model
    assert np.max(np.abs(np.diff(ref["q_ref"], axis=0))) < 0.01         # no jump in q_d(t)
    t_leave = shell_leaving_time()
    assert 2.26 < t_leave < 2.6
    inside = ref["t"] > t_leave
    assert np.allclose(model.fk(ref["q_ref"][inside]), ref["ee_ref"][inside], atol=1e-9)
    # while clipped: on the shell, stretched out at the shell's q3, radially below the literal target
    clipped = ref["t"] < t_leave - 0.01
    tip = model.fk(ref["q_ref"][clipped])
    assert np.allclose(shoulder_distance(tip), (1 - REACH_MARGIN) * REACH, rtol=1e-9)
    assert np.allclose(ref["q_ref"][clipped, 2], shell_q3(), atol=1e-9)
    radial = (ref["ee_ref"][clipped] - SHOULDER) / shoulder_distance(ref["ee_ref"][clipped])[:, None]
    assert np.allclose((tip - SHOULDER) / shoulder_distance(tip)[:, None], radial, atol=1e-9)


@pytest.mark.parametrize("path", ["shoulder", "literal"])
def test_reference_rates_match_finite_differences(path):
    env = gym.make("UWManip-Track-v0", disturbance="none", path=path)
    ref = reference_trace(env)
    dt = env.unwrapped.dt
    assert np.allclose(np.diff(ref["t"]), dt)
    q, qd, qdd = ref["q_ref"], ref["qd_ref"], ref["qdd_ref"]
    fd_qd = (q[2:] - q[:-2]) / (2 * dt)
    fd_qdd = (qd[2:] - qd[:-2]) / (2 * dt)
    if path == "literal":
        # away from the instant the path comes off the projection shell: the rates have a kink there, and
        # change fast just after it (near the stretched-out singularity), where the O(dt^2) error of the
        # central difference is large
        t_mid, t_leave = ref["t"][1:-1], shell_leaving_time()
        keep = (t_mid < t_leave - 2.5 * dt) | (t_mid > t_leave + 0.3)
        fd_qd, fd_qdd = fd_qd[keep], fd_qdd[keep]
        qd_c, qdd_c = qd[1:-1][keep], qdd[1:-1][keep]
    else:
        qd_c, qdd_c = qd[1:-1], qdd[1:-1]
    assert np.max(np.abs(qd_c)) > 0.01 and np.max(np.abs(qdd_c)) > 1e-3      # not trivially zero
    assert np.max(np.abs(fd_qd - qd_c)) < 1e-6 + 1e-4 * np.max(np.abs(qd_c))
    assert np.max(np.abs(fd_qdd - qdd_c)) < 1e-6 + 1e-3 * np.max(np.abs(qdd_c))


def test_reference_on_shoulder_path_is_ik_of_the_path():
    env = gym.make("UWManip-Track-v0", disturbance="none")
    ref = reference_trace(env)
    model = env.unwrapped.nominal_model
    task = env.unwrapped.episode_task
    assert np.allclose(ref["ee_ref"], task.position(ref["t"]), atol=1e-12)
    assert np.allclose(model.fk(ref["q_ref"]), ref["ee_ref"], atol=1e-9)
    assert np.all(ref["q_ref"][:, 2] > 0)                         # elbow-down branch
    # the tip velocity J qd_ref equals the path's derivative
    J = model.jacobian(ref["q_ref"])
    pd = np.einsum("nij,nj->ni", J, ref["qd_ref"])
    w = task.omega
    ph = w * ref["t"][:, None] + task.phase
    pd_exact = w * (np.cos(ph) * np.array(task.axis_sin) - np.sin(ph) * np.array(task.axis_cos))
    assert np.allclose(pd, pd_exact, atol=1e-10)


def test_track_starts_at_rest_on_the_path():
    env = gym.make("UWManip-Track-v0", disturbance="none")
    _, info = env.reset(seed=0)
    assert np.allclose(info["q"], info["q_ref"], atol=1e-12)
    assert np.all(info["qd"] == 0.0)
    assert np.allclose(info["ee_pos"], paper_path("shoulder").position(0.0), atol=1e-10)


def test_position_task_paper_values():
    env = gym.make("UWManip-Position-v0", disturbance="none")
    obs, info = env.reset(seed=0)
    assert np.allclose(info["q"], [0.5, -0.8, 1.8])
    assert np.all(info["qd"] == 0)
    for _ in range(3):
        assert np.allclose(info["q_ref"], [math.pi / 2, math.pi / 6, math.pi / 4])
        assert np.all(info["qd_ref"] == 0) and np.all(info["qdd_ref"] == 0)
        assert np.allclose(info["ee_ref"], env.unwrapped.nominal_model.fk(info["q_ref"]))
        _, _, _, _, info = env.step(np.zeros(3))
    assert env.unwrapped.episode_task == PAPER_POSITIONING


# ---- randomised tasks ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", ["UWManip-Track-v0", "UWManip-Position-v0"])
def test_randomized_tasks_depend_on_seed_only(env_id):
    env = gym.make(env_id, randomize=True)
    tasks = {}
    refs = {}
    for seed in (0, 1, 2, 0):
        _, info = env.reset(seed=seed)
        t = env.unwrapped.episode_task
        if seed in tasks:
            assert t == tasks[seed]
            assert np.array_equal(info["q_ref"], refs[seed])
        tasks[seed], refs[seed] = t, info["q_ref"].copy()
    assert tasks[0] != tasks[1] != tasks[2] != tasks[0]
    assert not np.allclose(refs[0], refs[1])
    assert env.unwrapped.task != tasks[0]                 # the env's base task is not the drawn one
    # a fresh env with the same seed draws the same task
    env2 = gym.make(env_id, randomize=True)
    env2.reset(seed=1)
    assert env2.unwrapped.episode_task == tasks[1]
    # without randomize the task is the paper's, whatever the seed
    env3 = gym.make(env_id)
    env3.reset(seed=5)
    first = env3.unwrapped.episode_task
    env3.reset(seed=6)
    assert env3.unwrapped.episode_task == first


def test_random_setpoints_in_box_and_start_there():
    env = gym.make("UWManip-Position-v0", randomize=True, disturbance="none")
    for seed in range(20):
        _, info = env.reset(seed=seed)
        task = env.unwrapped.episode_task
        assert isinstance(task, SetpointTask)
        for q in (task.q0, task.qf):
            assert np.all(np.array(q) >= SETPOINT_BOX[:, 0]) and np.all(np.array(q) <= SETPOINT_BOX[:, 1])
        assert np.allclose(info["q"], task.q0) and np.all(info["qd"] == 0)
        assert np.allclose(info["q_ref"], task.qf)


def test_random_paths_reachable_with_margin():
    env = gym.make("UWManip-Track-v0", randomize=True, disturbance="none")
    model = env.unwrapped.nominal_model
    s = np.linspace(0.0, 2 * math.pi, 2001)
    for seed in range(25):
        _, info = env.reset(seed=seed)
        task = env.unwrapped.episode_task
        assert isinstance(task, PathTask) and not task.clip
        assert 0.1 <= task.omega <= 1.0
        loop = (np.array(task.center) + np.sin(s)[:, None] * np.array(task.axis_sin)
                + np.cos(s)[:, None] * np.array(task.axis_cos))
        d = shoulder_distance(loop)
        assert d.max() < REACH - 0.04, (seed, d.max())
        assert d.min() > abs(L2 - L3) + 0.07, (seed, d.min())
        assert np.hypot(loop[:, 0], loop[:, 1]).min() > 0.09
        # starts at rest on the path, and the reference is the IK of the path
        assert np.allclose(info["ee_pos"], task.position(0.0), atol=1e-9)
        assert np.all(info["qd"] == 0)
        for _ in range(50):
            _, _, terminated, _, info = env.step(np.zeros(3))
            assert not terminated
        assert np.allclose(model.fk(info["q_ref"]), info["ee_ref"], atol=1e-9)
        assert np.allclose(info["ee_ref"], task.position(info["t"]), atol=1e-12)


def test_random_path_function_is_seeded():
    model = ArmModel(PARAMS)
    a = random_path(np.random.default_rng(5), model)
    b = random_path(np.random.default_rng(5), model)
    c = random_path(np.random.default_rng(6), model)
    assert a == b and a != c


# ---- custom tasks ----------------------------------------------------------------------------------------------------
def test_unreachable_path_task_raises_at_construction():
    far = PathTask(center=(0.6, 0.0, 0.5), axis_sin=(0.3, 0.0, 0.0), axis_cos=(0.0, 0.3, 0.0), omega=0.5)
    with pytest.raises(ValueError, match="unreachable"):
        gym.make("UWManip-Track-v0", task=far)
    # the same path with clip=True is accepted, and runs
    clipped = PathTask(center=(0.6, 0.0, 0.5), axis_sin=(0.3, 0.0, 0.0), axis_cos=(0.0, 0.3, 0.0), omega=0.5,
                       clip=True)
    env = gym.make("UWManip-Track-v0", task=clipped)
    obs, info = env.reset(seed=0)
    assert np.all(np.isfinite(obs))
    assert shoulder_distance(env.unwrapped.nominal_model.fk(info["q_ref"])) <= REACH
    # a path through the inner hole (too close to the shoulder) is rejected as well
    inner = PathTask(center=(0.0, 0.0, 0.5), axis_sin=(0.05, 0.0, 0.0), axis_cos=(0.0, 0.05, 0.0), omega=0.5)
    with pytest.raises(ValueError):
        gym.make("UWManip-Track-v0", task=inner)


def test_custom_tasks_are_used():
    task = PathTask(center=(0.0, 0.4, 0.6), axis_sin=(0.1, 0.0, 0.0), axis_cos=(0.0, 0.0, 0.1), omega=0.8)
    env = gym.make("UWManip-Track-v0", task=task, disturbance="none")
    _, info = env.reset(seed=0)
    assert env.unwrapped.episode_task is task
    assert np.allclose(info["ee_pos"], task.position(0.0), atol=1e-10)
    sp = SetpointTask(q0=(0.1, 0.2, 0.3), qf=(-0.5, 0.4, 1.0))
    env = gym.make("UWManip-Position-v0", task=sp, disturbance="none")
    _, info = env.reset(seed=0)
    assert np.allclose(info["q"], sp.q0) and np.allclose(info["q_ref"], sp.qf)


def test_task_validation():
    with pytest.raises(ValueError):
        SetpointTask(q0=(0.0, 0.0), qf=(0.0, 0.0, 0.0))
    with pytest.raises(ValueError):
        SetpointTask(q0=(0.0, float("nan"), 0.0), qf=(0.0, 0.0, 0.0))
    with pytest.raises(ValueError):
        PathTask(center=(0.3, 0.3, 0.6), axis_sin=(0.1, 0, 0), axis_cos=(0, 0.1, 0), omega=0.5, elbow="sideways")
    with pytest.raises(ValueError):
        PathTask(center=(0.3, 0.3, 0.6), axis_sin=(0.1, 0, 0), axis_cos=(0, 0.1, 0), omega=float("inf"))
