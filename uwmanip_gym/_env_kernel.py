"""Compiled environment step: one function advances one arm; the single and the batched env both call it.

All per-episode data of one env lives in one :data:`~uwmanip_gym.layouts.EPISODE` record (the plant's
coefficients before and after the payload event, the nominal model's, the task, the exogenous-signal parameters,
the settings, the state and the stream keys), passed as a float64 buffer and read by field name, so a step is one
compiled call with few arguments. Random signals during the episode (ocean current innovations, torque noise,
sensor noise) come from the counter-based generator of :mod:`uwmanip_gym.streams`: normal number n of a stream
is a pure function of the stream's key and n. The realisation therefore depends only on the episode's seed and
the step index, never on the actions, and the batched env reproduces the single env exactly.

A step takes one of two compiled paths: -v0's (no joint friction, no lift, no waves: those terms compiled out, the
arithmetic of -v0 exactly) or the ocean physics' (docs/model.md, section 12), chosen by the episode's record.
"""

from __future__ import annotations

import math

from numba import njit, prange

from uwmanip_gym import portable as pm
from uwmanip_gym._kernels import (STICK_SLIP, JointState, Torque, Water, accelerations, advance, arm_trig,
                                  coriolis_entries, friction_torque, gravity_entries, has_friction, hydro_entries,
                                  mass_entries, reference, signum, steady_water, strip_normal_speeds, tip_position)
from uwmanip_gym.layouts import EPISODE, N_STRIPS, N_WAVES, OBS_ENCODER, OBS_FULL, STEP_RECORD
from uwmanip_gym.streams import counter_normal_pair, normal3

STATUS_OK, STATUS_DIVERGED, STATUS_BAD_ACTION = 0, 1, -1
STATUS_BAD_REFERENCE = 2                    # the arm env's: its task's reference could not be solved
Q_MAX = 1e3                                 # |q| [rad] beyond which the state counts as a runaway


@njit(cache=True)
def _plant(e, k):
    """The true plant's coefficients during step k."""
    if k >= e.exo.event_step:
        return e.plant1
    return e.plant0


@njit(cache=True)
def _ocean_physics(plant, fl):
    """Whether a step of the plant in the water motion fl (a FLOW record) needs the ocean physics' terms (joint
    friction, lift, the waves' acceleration); else it takes -v0's path, with those terms compiled out."""
    return fl.lifting or fl.accelerating or has_friction(plant)


@njit(cache=True, inline='always')
def _water(fl):
    """The :class:`~uwmanip_gym._kernels.Water` record of a FLOW record."""
    return Water(fl.v[0], fl.v[1], fl.v[2], fl.a[0], fl.a[1], fl.a[2], fl.lift)


@njit(cache=True)
def _plant_accelerations(plant, state, torque, fl):
    """qdd of the true plant at a JointState under a Torque in the water motion fl (a FLOW record), with the joints'
    friction modes decided at that state: the ocean physics' terms when the step needs them, else -v0's (the
    dispatch of step_one). A function of its own: inlined into _lumped_disturbance, the two calls cost its cold
    compile some 5 s more (LLVM's memory churn)."""
    if _ocean_physics(plant, fl):
        return accelerations(plant, state, torque, _water(fl), friction=STICK_SLIP, lifting=True, accelerating=True)
    return accelerations(plant, state, torque, steady_water(fl.v[0], fl.v[1], fl.v[2]))


@njit(cache=True)
def _lumped_disturbance(e, plant, r):
    """tau_dis = M_nom qdd + C_nom qd + D_nom(qd, still water) + G_nom + F_nom(qd) - tau_cmd at the true qdd,
    written to r.

    That is: the torque the true plant adds to the nominal model, with the sign of eq. (10), at the left limit
    of the current time (the plant, torque and water motion of the step that ended here)."""
    st = e.state
    x = st.x
    fl = st.flow_last
    a1, a2, a3 = _plant_accelerations(plant, JointState(x[0], x[1], x[2], x[3], x[4], x[5]),
                                      Torque(st.tau[0], st.tau[1], st.tau[2]), fl)
    nom = e.nominal
    s1, c1, s2, c2, s3, c3, s23, c23 = arm_trig(x[0], x[1], x[2])
    m11, m22, m23, m33 = mass_entries(nom, s2, c2, s3, c3, s23, c23)
    h1, h2, h3 = coriolis_entries(nom, s2, c2, s3, c3, s23, c23, x[3], x[4], x[5])
    g2, g3 = gravity_entries(nom, c2, c23)
    f1, f2, f3 = hydro_entries(nom, s1, c1, s2, c2, s23, c23, x[3], x[4], x[5], 0.0, 0.0, 0.0)
    r.tau_dis[0] = m11 * a1 + h1 - f1 - r.tau[0]
    r.tau_dis[1] = m22 * a2 + m23 * a3 + h2 + g2 - f2 - r.tau[1]
    r.tau_dis[2] = m23 * a2 + m33 * a3 + h3 + g3 - f3 - r.tau[2]
    if has_friction(nom):                         # the nominal model's friction, sliding law
        for i in range(3):
            r.tau_dis[i] += friction_torque(nom, i, x[3 + i], signum(x[3 + i]))


@njit(cache=True)
def _copy_flow(dst, src):
    for i in range(3):
        dst.v[i] = src.v[i]
        dst.a[i] = src.a[i]
    dst.accelerating = src.accelerating
    dst.lifting = src.lifting
    for k in range(2):
        for j in range(N_STRIPS):
            dst.lift[k, j] = src.lift[k, j]


@njit(cache=True, inline='always')
def add_waves(exo, st, fl):
    """Add the waves' orbital velocity at the middle of the coming step to fl.v, set their acceleration fl.a, and
    turn each component's phase on to the next step (docs/model.md, section 12). Any env's records (EXO, STATE,
    FLOW or the arm env's) that have these fields."""
    uh = 0.0
    w = 0.0
    ah = 0.0
    aw = 0.0
    for i in range(N_WAVES):
        cp = st.wave_phase[i, 0]
        sp = st.wave_phase[i, 1]
        uh += exo.wave_u[i] * cp
        w += exo.wave_u[i] * sp
        ah += exo.wave_a[i] * sp
        aw -= exo.wave_a[i] * cp
        rc = exo.wave_rot[i, 0]               # psi_i = eps_i - omega_i t turns by -omega_i dt
        rs = exo.wave_rot[i, 1]
        st.wave_phase[i, 0] = cp * rc + sp * rs
        st.wave_phase[i, 1] = sp * rc - cp * rs
    fl.v[0] += uh * exo.wave_dir[0]
    fl.v[1] += uh * exo.wave_dir[1]
    fl.v[2] += w
    fl.a[0] = ah * exo.wave_dir[0]
    fl.a[1] = ah * exo.wave_dir[1]
    fl.a[2] = aw
    fl.accelerating = True


@njit(cache=True, inline='always')
def initial_current(e):
    """The water velocity of step 0, drawn from the Gauss-Markov current's stationary law (current normals 0..2)."""
    z = normal3(e.keys.current, 0)
    for i in range(3):
        e.state.v[i] = e.exo.mu[i] + e.exo.sig_stat[i] * z[i]


@njit(cache=True, inline='always')
def next_current(e, k):
    """v_k -> v_(k+1): the Gauss-Markov water velocity's exact AR(1) discretisation, with current normals
    4(k+1) .. 4(k+1) + 2 (normals 0 .. 2 drew v_0)."""
    z = normal3(e.keys.current, k + 1)
    st = e.state
    exo = e.exo
    for i in range(3):
        mu = exo.mu[i]
        st.v[i] = mu + exo.phi * (st.v[i] - mu) + exo.sig_innov[i] * z[i]


@njit(cache=True)
def _form_flow(e):
    """The water's motion in the coming step k (state.flow) at the state x_k: the current plus the waves at the
    middle of the step, their acceleration, and each strip's lift factor at its mid-step shedding phase; then the
    wave and shedding phases advance to step k + 1 (docs/model.md, section 12)."""
    st = e.state
    exo = e.exo
    fl = st.flow
    for i in range(3):
        fl.v[i] = st.v[i]
    fl.accelerating = False
    fl.lifting = False
    if exo.waves:
        add_waves(exo, st, fl)
    if exo.lifting:
        x = st.x
        dt = e.settings.dt
        strip_normal_speeds(e.nominal, x[0], x[1], x[2], x[3], x[4], x[5], fl.v[0], fl.v[1], fl.v[2], fl.lift)
        for k in range(2):
            for j in range(N_STRIPS):
                rate = exo.strouhal[k] * fl.lift[k, j]          # 2 pi St |w_n| / D [rad/s]
                fl.lift[k, j] = exo.lift[k] * pm.sin(st.lift_phase[k, j] + 0.5 * rate * dt)
                st.lift_phase[k, j] += rate * dt
        fl.lifting = True


@njit(cache=True)
def _observe(e, a_sq, r, obs):
    """Fill the record r (r.tau holds the commanded torque already) and the observation buffer at step k."""
    st = e.state
    cfg = e.settings
    exo = e.exo
    k = st.k
    t = k * cfg.dt
    x = st.x
    plant = _plant(e, max(k - 1, 0))
    reference(e.nominal, e.task, t, r.q_ref, r.qd_ref, r.qdd_ref, r.ee_ref)
    _lumped_disturbance(e, plant, r)
    e2 = 0.0
    ed2 = 0.0
    for i in range(3):
        r.q[i] = x[i]
        r.qd[i] = x[3 + i]
        r.current[i] = st.flow.v[i]
        err = r.q_ref[i] - x[i]
        ed = r.qd_ref[i] - x[3 + i]
        e2 += err * err
        ed2 += ed * ed
    r.ee_pos[0], r.ee_pos[1], r.ee_pos[2] = tip_position(plant, x[0], x[1], x[2])
    w = cfg.reward_weights
    cost_track = w[0] * e2
    cost_vel = w[1] * ed2
    cost_effort = w[2] * a_sq
    r.reward_tracking = -cost_track
    r.reward_velocity = -cost_vel
    r.reward_effort = -cost_effort
    r.reward = -(cost_track + cost_vel + cost_effort)
    r.t = t
    r.payload_mass = exo.payload1 if k >= exo.event_step else exo.payload0
    # observation: measured q (and qd), with sensor normals 6k .. 6k + 5; then the reference
    key = e.keys.sensor
    n0, n1 = counter_normal_pair(key, 3 * k)
    n2, n3 = counter_normal_pair(key, 3 * k + 1)
    n4, n5 = counter_normal_pair(key, 3 * k + 2)
    sq = exo.q_noise
    if cfg.full_obs:
        o = obs.view(OBS_FULL)[0]
        sqd = exo.qd_noise
        o.qd[0] = x[3] + sqd * n3
        o.qd[1] = x[4] + sqd * n4
        o.qd[2] = x[5] + sqd * n5
        _observe_common(o, x, sq, n0, n1, n2, r)
    else:
        _observe_common(obs.view(OBS_ENCODER)[0], x, sq, n0, n1, n2, r)


@njit(cache=True)
def _observe_common(o, x, sq, n0, n1, n2, r):
    """The fields every observation has: measured q and the reference."""
    o.q[0] = x[0] + sq * n0
    o.q[1] = x[1] + sq * n1
    o.q[2] = x[2] + sq * n2
    for i in range(3):
        o.q_ref[i] = r.q_ref[i]
        o.qd_ref[i] = r.qd_ref[i]
        o.qdd_ref[i] = r.qdd_ref[i]


@njit(cache=True)
def reset_one(episode, record, obs):
    """Start the episode (an EPISODE buffer): draw the initial water velocity from the stationary law and observe
    step 0 into the STEP_RECORD buffer and the observation (tau_dis at t = 0 is the one for zero torque in the
    initial current)."""
    e = episode.view(EPISODE)[0]
    r = record.view(STEP_RECORD)[0]
    st = e.state
    st.k = 0
    initial_current(e)
    for i in range(3):
        st.tau[i] = 0.0
        r.tau[i] = 0.0
    _form_flow(e)
    _copy_flow(st.flow_last, st.flow)
    _observe(e, 0.0, r, obs)


@njit(cache=True)
def step_one(episode, action, record, obs):
    """Advance one env (an EPISODE buffer) by one control period; returns STATUS_OK, STATUS_DIVERGED or
    STATUS_BAD_ACTION."""
    for i in range(3):
        if not math.isfinite(action[i]):
            return STATUS_BAD_ACTION
    e = episode.view(EPISODE)[0]
    r = record.view(STEP_RECORD)[0]
    st = e.state
    cfg = e.settings
    exo = e.exo
    k = st.k
    # torque: clipped action times the limits, plus actuator noise (torque normals 4k .. 4k + 2)
    w = normal3(e.keys.torque, k)
    a_sq = 0.0
    for i in range(3):
        a = min(1.0, max(-1.0, float(action[i])))
        a_sq += a * a
        r.tau[i] = a * cfg.torque_limits[i]
        st.tau[i] = r.tau[i] + exo.tau_noise * w[i]
    fl = st.flow_last
    _copy_flow(fl, st.flow)
    x = st.x
    x0, x1, x2, x3, x4, x5 = x[0], x[1], x[2], x[3], x[4], x[5]
    plant = _plant(e, k)
    torque = Torque(st.tau[0], st.tau[1], st.tau[2])
    if _ocean_physics(plant, fl):
        advance(plant, x, torque, _water(fl), cfg.dt, cfg.substeps, friction=STICK_SLIP, lifting=True,
                accelerating=True)
    else:                                         # the same, with the terms that are zero compiled out
        advance(plant, x, torque, steady_water(fl.v[0], fl.v[1], fl.v[2]), cfg.dt, cfg.substeps)
    status = STATUS_OK
    for i in range(6):
        limit = cfg.qd_max if i >= 3 else Q_MAX
        if not abs(x[i]) <= limit:                # also catches NaN
            status = STATUS_DIVERGED
    if status == STATUS_DIVERGED:                 # keep the last finite state; the episode terminates
        x[0], x[1], x[2], x[3], x[4], x[5] = x0, x1, x2, x3, x4, x5
    next_current(e, k)
    st.k = k + 1
    _form_flow(e)
    _observe(e, a_sq, r, obs)
    return status


@njit(cache=True, parallel=True)
def step_batch(episodes, actions, active, records, obs, status):
    """step_one over the active envs of a batch (rows of EPISODE buffers), in parallel threads (the same code as
    the single env)."""
    for i in prange(episodes.shape[0]):
        if active[i]:
            status[i] = step_one(episodes[i], actions[i], records[i], obs[i])


@njit(cache=True)
def step_batch_serial(episodes, actions, active, records, obs, status):
    """step_batch in one thread: for small batches, where starting threads costs more than it saves."""
    for i in range(episodes.shape[0]):
        if active[i]:
            status[i] = step_one(episodes[i], actions[i], records[i], obs[i])
