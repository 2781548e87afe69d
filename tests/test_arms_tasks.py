"""uwmanip_gym.arms.tasks and its compiled reference (uwmanip_gym._arm_reference): the path reference against the
forward kinematics and finite differences, the batch against stepwise calls, the Alpha 5's two tasks, random
tasks, and the errors of bad tasks.

The independent references share no code with the kernel: the tip and Jacobian of SerialArmModel (uwmanip_gym._chain),
numpy's SVD, and central differences of the reference in time.
"""

from __future__ import annotations

import math
import re
from dataclasses import replace

import numpy as np
import pytest
from arm_fixtures import rich_spec

from uwmanip_gym import _arm_reference as R
from uwmanip_gym.arms import (
    ALPHA5_WORK_POSE,
    ArmPath,
    ArmSetpoint,
    ArmSpec,
    Joint,
    Link,
    SerialArmModel,
    alpha5,
    alpha5_path,
    alpha5_positioning,
    paper_arm,
    random_arm_path,
    random_arm_setpoint,
)
from uwmanip_gym.layouts import ARM_TASK, TASK_PATH, TASK_SETPOINT

EPS = np.finfo(float).eps


def _unit(rng) -> tuple[float, float, float]:
    v = rng.normal(size=3)
    return tuple(float(x) for x in v / np.linalg.norm(v))


def _chain5(seed: int = 7) -> ArmSpec:
    """A random 5-joint chain: random unit axes, origins and frame rotations (the kinematics are what count here),
    ranges [-pi, pi], speed limits 1 rad/s."""
    rng = np.random.default_rng(seed)
    joints = tuple(Joint(f"j{i}", tuple(rng.uniform(-0.2, 0.2, 3)) if i else (0.0, 0.0, 0.1),
                         tuple(rng.uniform(-math.pi, math.pi, 3)), _unit(rng)) for i in range(5))
    links = tuple(Link(f"l{i}", 1.0, (0.05, 0.0, 0.0), (0.01, 0.01, 0.01, 0.0, 0.0, 0.0)) for i in range(5))
    return ArmSpec("chain5", joints, links, tip=(0.15, 0.02, -0.03))


@pytest.fixture(scope="module")
def a5() -> SerialArmModel:
    return SerialArmModel(alpha5())


@pytest.fixture(scope="module")
def c5() -> SerialArmModel:
    return SerialArmModel(_chain5())


@pytest.fixture(scope="module")
def c5_path(c5) -> ArmPath:
    """A random trackable path of the 5-joint chain moved by joints 1, 3, 4 (0 and 2 held)."""
    return random_arm_path(np.random.default_rng(11), c5, moving=(1, 3, 4))


def _paths(a5, c5, c5_path):
    return [(a5, alpha5_path()), (c5, c5_path)]


# ---- the path reference -------------------------------------------------------------------------------------------
def test_the_reference_puts_the_tip_on_the_path(a5, c5, c5_path):
    for model, task in _paths(a5, c5, c5_path):
        times = np.arange(701) * 0.01
        ref = task.reference(model, times)
        assert ref.ok.all()
        err = np.abs(model.fk(ref.q) - task.position(times)).max()
        assert err < 1e-12, (model, err)                 # measured: 1.7e-16 (Alpha 5), 2.8e-16 (chain5) m
        np.testing.assert_array_equal(ref.ee, task.position(times))         # ee_ref is p(t), to the bit
        held = [i for i in range(model.n_joints) if i not in task.moving]
        np.testing.assert_array_equal(ref.q[:, held], np.broadcast_to(task.start(model)[held], (701, len(held))))
        assert not ref.qd[:, held].any() and not ref.qdd[:, held].any()
        # the start: on the path, the held joints at the posture
        q0 = task.start(model)
        assert np.abs(model.fk(q0) - task.position(0.0)).max() < 1e-12
        np.testing.assert_array_equal(q0[held], np.asarray(task.default_posture(model))[held])
        assert np.abs(ref.q[0] - q0).max() < 1e-14


def test_the_rates_equal_central_differences_of_the_reference(a5, c5, c5_path):
    # Central differences of step h err by h^2/6 |q'''| (truncation) plus ~ eps |q| / h (rounding); with
    # |q'''|, |q''''| below 1 rad/s^3, 1 rad/s^4 (omega <= 1 rad/s, |qdd_d| < 1 rad/s^2 here) and h = 1e-4 s that
    # is below 2e-9 + 1e-11; the bound allows 5x. An error of the analytic rates (a wrong Jdot qd) is ~1e-2.
    h = 1e-4
    tol = 5.0 * (h * h / 6.0 + 4.0 * 10.0 * EPS / h)
    for model, task in _paths(a5, c5, c5_path):
        times = np.arange(int(task.duration / h) + 1) * h
        ref = task.reference(model, times)
        assert ref.ok.all()
        qd_fd = (ref.q[2:] - ref.q[:-2]) / (2.0 * h)
        qdd_fd = (ref.qd[2:] - ref.qd[:-2]) / (2.0 * h)
        e_qd = np.abs(qd_fd - ref.qd[1:-1]).max()
        e_qdd = np.abs(qdd_fd - ref.qdd[1:-1]).max()
        assert e_qd < tol and e_qdd < tol, (model, e_qd, e_qdd, tol)       # measured ~3e-10, ~5e-10
        assert np.abs(ref.qdd).max() > 1e-2                                  # the accelerations are not trivial
        # the tip's velocity and acceleration through the Jacobian: J qd = pdot
        J = model.jacobian(ref.q[::1000])
        w = task.omega
        ph = w * times[::1000, None] + task.phase
        pdot = w * (np.cos(ph) * task.axis_sin - np.sin(ph) * task.axis_cos)
        assert np.abs(np.einsum("kij,kj->ki", J, ref.qd[::1000]) - pdot).max() < 1e-14


def test_jdot_qd_equals_finite_differences_of_the_jacobian(a5, c5):
    h = 1e-6          # truncation ~ h^2 |J'''| ~ 1e-12, rounding ~ eps |J| / h ~ 1e-10 (relative)
    rng = np.random.default_rng(5)
    for model in (a5, c5, SerialArmModel(rich_spec())):
        q = rng.uniform(-2.0, 2.0, (20, model.n_joints))
        qd = rng.uniform(-1.0, 1.0, (20, model.n_joints))
        out = np.empty((20, 3))
        R.batch_jdot_qd(model.coefficients, q, qd, out)
        Jdot = (model.jacobian(q + h * qd) - model.jacobian(q - h * qd)) / (2.0 * h)
        ref = np.einsum("kij,kj->ki", Jdot, qd)
        rel = np.abs(out - ref).max() / np.abs(ref).max()
        assert rel < 1e-8, (model, rel)                # measured ~1e-10
        # ... and it is not J qdd-like nonsense: zero rates give zero
        R.batch_jdot_qd(model.coefficients, q, np.zeros_like(qd), out)
        assert not out.any()


def test_the_batch_equals_stepwise_calls_to_the_bit(a5, c5, c5_path):
    for model, task in _paths(a5, c5, c5_path):
        dt = 0.01
        steps = 700
        times = np.arange(steps) * dt
        batch = task.reference(model, times)
        vector = task.vector(model)
        q = task.initial_q(model)
        qd, qdd, ee = np.empty(model.n_joints), np.empty(model.n_joints), np.empty(3)
        for k in range(steps):
            assert R.reference_once(model.coefficients, vector, k * dt, q, qd, qdd, ee)
            np.testing.assert_array_equal(q, batch.q[k])
            np.testing.assert_array_equal(qd, batch.qd[k])
            np.testing.assert_array_equal(qdd, batch.qdd[k])
            np.testing.assert_array_equal(ee, batch.ee[k])


def test_the_warm_start_only_changes_rounding(a5):
    """The solve converges from any nearby warm start to the same point, to rounding."""
    task = alpha5_path()
    fine = task.reference(a5, np.arange(7001) * 1e-3)
    coarse = task.reference(a5, np.arange(71) * 0.1)
    diff = np.abs(fine.q[::100] - coarse.q).max()
    assert diff < 1e-14, diff
    assert np.abs(fine.qdd[::100] - coarse.qdd).max() < 1e-12


def test_sigma_is_the_smallest_singular_value(a5, c5, c5_path):
    for model, task in _paths(a5, c5, c5_path):
        ref = task.reference(model, np.arange(8) * 0.9)
        sigma = np.empty(8)
        R.batch_moving_sigma(model.coefficients, task.vector(model), ref.q, sigma)
        J = model.jacobian(ref.q)[:, :, list(task.moving)]
        np.testing.assert_allclose(sigma, np.linalg.svd(J, compute_uv=False)[:, -1], rtol=1e-10, atol=0.0)


def test_a_failed_solve_says_so_and_keeps_the_warm_start(a5):
    """A path that leaves the reach: ok is False from there on, the warm start stays and the rates are 0."""
    far = ArmPath(center=(0.3, 0.0, 0.05), axis_sin=(0.0, 0.0, 0.0), axis_cos=(0.0, 0.0, 0.0), omega=0.0,
                  posture=ALPHA5_WORK_POSE)
    q_ok = far.start(a5)
    vector = far.vector(a5)
    vector.view(ARM_TASK)[0]["center"] = (0.6, 0.0, 0.05)          # 0.6 m: beyond the 0.4 m reach
    q, qd, qdd, ee = q_ok.copy(), np.ones(4), np.ones(4), np.empty(3)
    assert not R.reference_once(a5.coefficients, vector, 0.0, q, qd, qdd, ee)
    np.testing.assert_array_equal(q, q_ok)
    assert not qd.any() and not qdd.any()
    np.testing.assert_array_equal(ee, (0.6, 0.0, 0.05))


# ---- set-points ------------------------------------------------------------------------------------------------------
def test_setpoint_reference(a5):
    task = alpha5_positioning()
    vector = task.vector(a5)
    v = vector.view(ARM_TASK)[0]
    assert v["kind"] == TASK_SETPOINT
    np.testing.assert_array_equal(v["qf"][:4], task.qf)
    ref = task.reference(a5, np.linspace(0.0, 5.0, 6))
    assert ref.ok.all()
    np.testing.assert_array_equal(ref.q, np.broadcast_to(task.qf, (6, 4)))
    assert not ref.qd.any() and not ref.qdd.any()
    np.testing.assert_array_equal(ref.ee, np.broadcast_to(a5.fk(np.array(task.qf)), (6, 3)))
    np.testing.assert_array_equal(task.initial_q(a5), task.q0)


# ---- the Alpha 5's tasks -----------------------------------------------------------------------------------------------
def test_alpha5_path_passes_its_check_well_inside_the_limits(a5):
    task = alpha5_path()
    assert task.vector(a5).view(ARM_TASK)[0]["kind"] == TASK_PATH
    assert task.moving == (0, 1, 2) and task.posture[3] == math.pi
    assert abs(abs(task.omega) * task.duration - 2.0 * math.pi) < 1e-12     # one loop in 7 s
    check = task.check_reference(a5)
    assert max(check.speed_ratio) < 0.8 and min(check.speed_ratio[:3]) > 0.1
    assert check.peak_speed[3] == 0.0                                        # B holds
    assert min(check.limit_margin) > 0.5 and check.sigma_min > 0.05
    # the docstring's numbers
    np.testing.assert_allclose(check.peak_speed[:3], (0.141, 0.144, 0.105), atol=5e-4)
    np.testing.assert_allclose(task.start(a5), (math.pi, 0.7545, 1.7430, math.pi), atol=5e-5)
    # the start is the working pose's tip to 6 mm
    assert np.linalg.norm(a5.fk(np.array(ALPHA5_WORK_POSE)) - task.position(0.0)) < 6e-3
    # the same task at the joints' speed limits fails: 4x faster is beyond them
    with pytest.raises(ValueError, match="speed limit"):
        replace(task, omega=4.0 * task.omega).check_reference(a5)


def test_alpha5_positioning_fits_the_arm_and_its_speeds(a5):
    task = alpha5_positioning()
    task.check_reference(a5)
    lower = np.array([j.lower for j in a5.spec.joints])
    upper = np.array([j.upper for j in a5.spec.joints])
    velocity = np.array([j.velocity for j in a5.spec.joints])
    for q in (task.q0, task.qf):
        assert (np.minimum(np.array(q) - lower, upper - np.array(q)) > 0.7).all()
    move = np.abs(np.array(task.qf) - np.array(task.q0))
    assert (move > 0.5).all()                                     # every joint moves
    assert (move / velocity).max() < 0.35 * task.duration         # at most 1.53 s of 5 at the speed limits
    np.testing.assert_array_equal(task.qf, ALPHA5_WORK_POSE)


# ---- random tasks ----------------------------------------------------------------------------------------------------
def test_random_tasks_are_deterministic_and_valid(a5, c5):
    paper = SerialArmModel(paper_arm())
    for model in (a5, paper, c5):
        lower = np.array([j.lower for j in model.spec.joints])
        upper = np.array([j.upper for j in model.spec.joints])
        velocity = np.array([j.velocity for j in model.spec.joints])
        paths = []
        for seed in (0, 1):
            path = random_arm_path(np.random.default_rng(seed), model)
            paths.append(path)
            check = path.check_reference(model)
            assert max(check.speed_ratio) <= 0.8 * (1.0 + 1e-4) and check.sigma_min >= 0.02
            assert min(check.limit_margin) >= 0.1
            assert 0.1 <= abs(path.omega) <= 1.0
            assert np.abs(model.fk(path.start(model)) - path.position(0.0)).max() < 1e-12
            sp = random_arm_setpoint(np.random.default_rng(seed), model)
            assert random_arm_setpoint(np.random.default_rng(seed), model) == sp
            sp.check_reference(model)
            q0, qf = np.array(sp.q0), np.array(sp.qf)
            assert (q0 >= lower + 0.1).all() and (qf <= upper - 0.1).all()
            assert (np.abs(qf - q0) <= 0.4 * velocity * sp.duration + 1e-12).all()
        assert random_arm_path(np.random.default_rng(0), model) == paths[0] != paths[1]


def test_random_path_gives_up_clearly():
    # an arm whose tip sits on its only axes' line cannot move it: no candidate passes
    still = ArmSpec("still", tuple(Joint(f"j{i}", (0.0, 0.0, 0.1), axis=(0.0, 0.0, 1.0)) for i in range(3)),
                    tuple(Link(f"l{i}", 1.0) for i in range(3)), tip=(0.0, 0.0, 0.1))
    with pytest.raises(RuntimeError, match="no admissible random path"):
        random_arm_path(np.random.default_rng(0), SerialArmModel(still), max_tries=5)


# ---- bad tasks --------------------------------------------------------------------------------------------------------
def test_bad_setpoints_raise_clear_errors(a5):
    with pytest.raises(ValueError, match="same length"):
        ArmSetpoint(q0=(1.0, 1.0, 1.0, 1.0), qf=(1.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="has 3 entries but 'reach_alpha5' has 4 joints"):
        ArmSetpoint(q0=(1.0, 1.0, 1.0), qf=(1.0, 1.0, 1.0)).vector(a5)
    with pytest.raises(ValueError, match=r"qf\[1\] = 4 rad is outside the range \[0, 3.8\] of joint 'axis_d'"):
        ArmSetpoint(q0=(1.0, 1.0, 1.0, 1.0), qf=(1.0, 4.0, 1.0, 1.0)).vector(a5)
    with pytest.raises(ValueError, match=r"q0\[2\] = -0.5 rad is outside"):
        ArmSetpoint(q0=(1.0, 1.0, -0.5, 1.0), qf=(1.0, 1.0, 1.0, 1.0)).initial_q(a5)
    with pytest.raises(TypeError):
        ArmSetpoint(q0=(1.0, "a"), qf=(1.0, 1.0))
    with pytest.raises(ValueError, match="1 to 8 entries"):
        ArmSetpoint(q0=(), qf=())
    with pytest.raises(ValueError, match="duration"):
        ArmSetpoint(q0=(1.0,), qf=(1.0,), duration=0.0)
    with pytest.raises(TypeError, match="SerialArmModel"):
        alpha5_positioning().vector(alpha5())


def test_bad_paths_raise_clear_errors(a5):
    task = alpha5_path()
    with pytest.raises(ValueError, match="three different joints"):
        replace(task, moving=(0, 1, 1))
    with pytest.raises(ValueError, match="three joint indices"):
        replace(task, moving=(0, 1))
    with pytest.raises(ValueError, match="beyond the 4"):
        replace(task, moving=(0, 1, 4)).vector(a5)
    with pytest.raises(ValueError, match="posture has 3 entries"):
        replace(task, posture=(3.0, 1.0, 1.0)).vector(a5)
    with pytest.raises(ValueError, match=r"posture\[1\] = -1 rad is outside"):
        replace(task, posture=(3.0, -1.0, 1.0, 1.0)).vector(a5)
    with pytest.raises(ValueError, match="omega"):
        replace(task, omega=11.0)
    # unreachable: the start 0.8 m away
    with pytest.raises(ValueError, match=r"start p\(0\) = \[0.8, 0.0, 0.05\] m is out of reach"):
        replace(task, center=(0.8, -0.05, 0.05)).vector(a5)
    # reachable start, then out of reach: a 0.3 m ellipse
    with pytest.raises(ValueError, match="leaves the reach of 'reach_alpha5'.*at t = "):
        replace(task, center=(0.31, -0.3, 0.05), axis_cos=(0.0, 0.3, 0.0), axis_sin=(0.0, 0.0, 0.3)).check_reference(a5)
    # too fast: the joint, the time, the excess
    with pytest.raises(ValueError, match=r"needs \|qd_d\| = .* rad/s of joint 'axis_\w' \(\d\) .* at t = .* above its speed "
                                         r"limit 0.5236 rad/s"):
        replace(task, omega=4.0 * task.omega).check_reference(a5)
    # through joint E's axis: a singularity
    with pytest.raises(ValueError, match="singularity|leaves the reach"):
        ArmPath(center=(0.0, 0.0, 0.3), axis_sin=(0.0, 0.0, 0.0), axis_cos=(0.1, 0.0, 0.0), omega=1.0,
                posture=(math.pi, 2.0, 1.5, math.pi)).check_reference(a5)
    # a joint limit: the tip round joint E's axis from E = 0.25 rad, 0.7 rad either way: one way passes E's
    # lower limit 0 after 0.25 rad, the other stays inside
    posture = (0.25, 0.8, 1.8, math.pi)
    x, y, z = a5.fk(np.array(posture))
    errors = []
    for sign in (1.0, -1.0):
        turn = ArmPath(center=(0.0, 0.0, z), axis_sin=(-sign * y, sign * x, 0.0), axis_cos=(x, y, 0.0), omega=0.1,
                       posture=posture, duration=7.0)
        try:
            turn.check_reference(a5)
        except ValueError as e:
            errors.append(str(e))
    assert len(errors) == 1, errors
    assert re.search(r"takes joint 'axis_e' \(0\) of 'reach_alpha5' to q_d = -0.45 rad at t = 7 s .*, 0.45 rad "
                     r"beyond its lower limit 0 rad \(beyond it from t = 2.50?\d* s\)", errors[0]), errors[0]
    # the acceleration bound
    with pytest.raises(ValueError, match=r"needs \|qdd_d\|"):
        task.check_reference(a5, qdd_max=0.05)


def test_check_reference_is_kept(a5):
    task = alpha5_path()
    assert task.check_reference(a5) is task.check_reference(a5)
    assert task.check_reference(a5, dt=0.01) is not task.check_reference(a5)
