"""Compiled environment step: one function advances one arm; the single and the batched env both call it.

All per-episode data of one env lives in one float64 "block" (the plant's coefficients before and after the
payload event, the nominal model's, the task, the exogenous-signal parameters, the settings and the state), so
a step is one compiled call with few arguments. Random signals during the episode (ocean current innovations,
torque noise, sensor noise) come from a counter-based generator: normal number n of a stream is a pure function
of the stream's key and n (splitmix64 + Box-Muller). The realisation therefore depends only on the episode's
seed and the step index, never on the actions, and the batched env reproduces the single env exactly.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from uwmanip_gym._kernels import (
    N_COEF, N_TASK, accelerations, coriolis_entries, gravity_entries, hydro_entries, mass_entries, reference,
    rk4, tip_position,
)

# ---- block layout ---------------------------------------------------------------------------------------------
B_PLANT0 = 0                                # plant coefficients before the payload event
B_PLANT1 = N_COEF                           # ... and after it
B_NOMINAL = 2 * N_COEF                      # nominal model coefficients (for the lumped disturbance)
B_TASK = 3 * N_COEF
B_EXO = B_TASK + N_TASK
# exogenous parameters, offsets within the exo part
E_EVENT = 0                                 # step index from which the post-event plant applies
E_MU = 1                                    # mean water velocity (3) [m/s]
E_PHI = 4                                   # AR(1) factor exp(-dt / T) of the Gauss-Markov current
E_SIG_INNOV = 5                             # innovation std per axis (3) [m/s]
E_SIG_STAT = 8                              # stationary std per axis (3) [m/s]
E_TAU_NOISE = 11                            # torque noise std [N m]
E_Q_NOISE = 12                              # position sensor noise std [rad]
E_QD_NOISE = 13                             # velocity sensor noise std [rad/s]
E_PAYLOAD0 = 14                             # payload before / after the event [kg]
E_PAYLOAD1 = 15
N_EXO = 16
B_CFG = B_EXO + N_EXO
G_DT = 0                                    # control period [s]
G_NSUB = 1                                  # RK4 substeps per control period
G_TLIM = 2                                  # torque limits (3) [N m]
G_W = 5                                     # reward weights: tracking, velocity, effort
G_FULL_OBS = 8                              # 1: observe q and qd, 0: encoders only (q)
G_QD_MAX = 9                                # joint speed beyond which the state counts as diverged [rad/s]
N_CFG = 10
B_STATE = B_CFG + N_CFG
S_X = 0                                     # q (3), qd (3)
S_V = 6                                     # water velocity for the coming step (3) [m/s]
S_K = 9                                     # step index
S_TAU = 10                                  # torque that acted during the last step, noise included (3) [N m]
S_V_LAST = 13                               # water velocity of the last step (3) [m/s]
N_STATE = 16
N_BLOCK = B_STATE + N_STATE

# keys of the counter-based streams
K_CURRENT, K_TORQUE, K_SENSOR = 0, 1, 2
N_KEYS = 3

# ---- step record (the ground truth behind info; the vectors first, in the order of envs.INFO_VECTORS) ---------
R_Q, R_QD, R_QREF, R_QDREF, R_QDDREF = 0, 3, 6, 9, 12
R_EE, R_EEREF, R_CURRENT, R_TAU_DIS, R_TAU = 15, 18, 21, 24, 27
R_COST_TRACK, R_COST_VEL, R_COST_EFFORT, R_REWARD, R_TIME, R_PAYLOAD = 30, 31, 32, 33, 34, 35
N_REC = 36

STATUS_OK, STATUS_DIVERGED, STATUS_BAD_ACTION = 0, 1, -1
Q_MAX = 1e3                                 # |q| [rad] beyond which the state counts as a runaway

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)


@njit(cache=True)
def _splitmix(key, n):
    z = key + (np.uint64(n) + np.uint64(1)) * _GOLDEN
    z = (z ^ (z >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    return z ^ (z >> np.uint64(31))


@njit(cache=True)
def counter_normal_pair(key, m):
    """Normal numbers 2m and 2m + 1 of the stream with the given key (Box-Muller on splitmix64 outputs 2m, 2m + 1)."""
    scale = 1.0 / 9007199254740992.0         # 2^-53
    u1 = (float(_splitmix(key, 2 * m) >> np.uint64(11)) + 0.5) * scale
    u2 = float(_splitmix(key, 2 * m + 1) >> np.uint64(11)) * scale
    r = math.sqrt(-2.0 * math.log(u1))
    return r * math.cos(2.0 * math.pi * u2), r * math.sin(2.0 * math.pi * u2)


@njit(cache=True)
def _normal3(key, m):
    """Three normals from pairs 2m and 2m + 1 (normals 4m .. 4m + 2 of the stream)."""
    z0, z1 = counter_normal_pair(key, 2 * m)
    z2, _ = counter_normal_pair(key, 2 * m + 1)
    return z0, z1, z2


@njit(cache=True)
def counter_uniforms(key, n):
    """The first n uniform numbers on [0, 1) of the stream with the given key."""
    out = np.empty(n)
    for i in range(n):
        out[i] = float(_splitmix(key, i) >> np.uint64(11)) / 9007199254740992.0
    return out


@njit(cache=True)
def _plant_row(block, k):
    if k >= block[B_EXO + E_EVENT]:
        return block[B_PLANT1:B_PLANT1 + N_COEF]
    return block[B_PLANT0:B_PLANT0 + N_COEF]


@njit(cache=True)
def _lumped_disturbance(block, plant, x, st, rec):
    """tau_dis = M_nom qdd + C_nom qd + D_nom(qd, still water) + G_nom - tau_cmd at the true qdd, written to rec.

    That is: the torque the true plant adds to the nominal model, with the sign of eq. (10), at the left limit
    of the current time (the plant, torque and water velocity of the step that ended here)."""
    a1, a2, a3 = accelerations(plant, x[0], x[1], x[2], x[3], x[4], x[5], st[S_TAU], st[S_TAU + 1], st[S_TAU + 2],
                               st[S_V_LAST], st[S_V_LAST + 1], st[S_V_LAST + 2])
    nom = block[B_NOMINAL:B_NOMINAL + N_COEF]
    s1 = math.sin(x[0])
    c1 = math.cos(x[0])
    s2 = math.sin(x[1])
    c2 = math.cos(x[1])
    s3 = math.sin(x[2])
    c3 = math.cos(x[2])
    s23 = s2 * c3 + c2 * s3
    c23 = c2 * c3 - s2 * s3
    m11, m22, m23, m33 = mass_entries(nom, s2, c2, s3, c3, s23, c23)
    h1, h2, h3 = coriolis_entries(nom, s2, c2, s3, c3, s23, c23, x[3], x[4], x[5])
    g2, g3 = gravity_entries(nom, c2, c23)
    f1, f2, f3 = hydro_entries(nom, s1, c1, s2, c2, s23, c23, x[3], x[4], x[5], 0.0, 0.0, 0.0)
    rec[R_TAU_DIS] = m11 * a1 + h1 - f1 - rec[R_TAU]
    rec[R_TAU_DIS + 1] = m22 * a2 + m23 * a3 + h2 + g2 - f2 - rec[R_TAU + 1]
    rec[R_TAU_DIS + 2] = m23 * a2 + m33 * a3 + h3 + g3 - f3 - rec[R_TAU + 2]


@njit(cache=True)
def _observe(block, keys, a_sq, rec, obs):
    """Fill the record (rec[R_TAU] holds the commanded torque already) and the observation at step k."""
    st = block[B_STATE:B_STATE + N_STATE]
    cfg = block[B_CFG:B_CFG + N_CFG]
    exo = block[B_EXO:B_EXO + N_EXO]
    k = int(st[S_K])
    t = k * cfg[G_DT]
    x = st[S_X:S_X + 6]
    plant = _plant_row(block, max(k - 1, 0))
    reference(block[B_NOMINAL:B_NOMINAL + N_COEF], block[B_TASK:B_TASK + N_TASK], t,
              rec[R_QREF:R_QREF + 9], rec[R_EEREF:R_EEREF + 3])
    _lumped_disturbance(block, plant, x, st, rec)
    e2 = 0.0
    ed2 = 0.0
    for i in range(3):
        rec[R_Q + i] = x[i]
        rec[R_QD + i] = x[3 + i]
        rec[R_CURRENT + i] = st[S_V + i]
        e = rec[R_QREF + i] - x[i]
        ed = rec[R_QDREF + i] - x[3 + i]
        e2 += e * e
        ed2 += ed * ed
    rec[R_EE], rec[R_EE + 1], rec[R_EE + 2] = tip_position(plant, x[0], x[1], x[2])
    rec[R_COST_TRACK] = cfg[G_W] * e2
    rec[R_COST_VEL] = cfg[G_W + 1] * ed2
    rec[R_COST_EFFORT] = cfg[G_W + 2] * a_sq
    rec[R_REWARD] = -(rec[R_COST_TRACK] + rec[R_COST_VEL] + rec[R_COST_EFFORT])
    rec[R_TIME] = t
    rec[R_PAYLOAD] = exo[E_PAYLOAD1] if k >= exo[E_EVENT] else exo[E_PAYLOAD0]
    # observation: measured q (and qd), with sensor normals 6k .. 6k + 5; then the reference
    key = keys[K_SENSOR]
    n0, n1 = counter_normal_pair(key, 3 * k)
    n2, n3 = counter_normal_pair(key, 3 * k + 1)
    n4, n5 = counter_normal_pair(key, 3 * k + 2)
    sq = exo[E_Q_NOISE]
    obs[0] = x[0] + sq * n0
    obs[1] = x[1] + sq * n1
    obs[2] = x[2] + sq * n2
    j = 3
    if cfg[G_FULL_OBS] != 0.0:
        sqd = exo[E_QD_NOISE]
        obs[3] = x[3] + sqd * n3
        obs[4] = x[4] + sqd * n4
        obs[5] = x[5] + sqd * n5
        j = 6
    for i in range(9):
        obs[j + i] = rec[R_QREF + i]


@njit(cache=True)
def reset_one(block, keys, rec, obs):
    """Start the episode: draw the initial water velocity from the stationary law and observe step 0
    (tau_dis at t = 0 is the one for zero torque in the initial current)."""
    st = block[B_STATE:B_STATE + N_STATE]
    exo = block[B_EXO:B_EXO + N_EXO]
    st[S_K] = 0.0
    z = _normal3(keys[K_CURRENT], 0)
    for i in range(3):
        st[S_V + i] = exo[E_MU + i] + exo[E_SIG_STAT + i] * z[i]
        st[S_V_LAST + i] = st[S_V + i]
        st[S_TAU + i] = 0.0
        rec[R_TAU + i] = 0.0
    _observe(block, keys, 0.0, rec, obs)


@njit(cache=True)
def step_one(block, keys, action, rec, obs):
    """Advance one env by one control period; returns STATUS_OK, STATUS_DIVERGED or STATUS_BAD_ACTION."""
    for i in range(3):
        if not math.isfinite(action[i]):
            return STATUS_BAD_ACTION
    st = block[B_STATE:B_STATE + N_STATE]
    cfg = block[B_CFG:B_CFG + N_CFG]
    exo = block[B_EXO:B_EXO + N_EXO]
    k = int(st[S_K])
    # torque: clipped action times the limits, plus actuator noise (torque normals 4k .. 4k + 2)
    w = _normal3(keys[K_TORQUE], k)
    a_sq = 0.0
    for i in range(3):
        a = min(1.0, max(-1.0, float(action[i])))
        a_sq += a * a
        rec[R_TAU + i] = a * cfg[G_TLIM + i]
        st[S_TAU + i] = rec[R_TAU + i] + exo[E_TAU_NOISE] * w[i]
        st[S_V_LAST + i] = st[S_V + i]
    x = st[S_X:S_X + 6]
    x0, x1, x2, x3, x4, x5 = x[0], x[1], x[2], x[3], x[4], x[5]
    rk4(_plant_row(block, k), x, st[S_TAU], st[S_TAU + 1], st[S_TAU + 2],
        st[S_V_LAST], st[S_V_LAST + 1], st[S_V_LAST + 2], cfg[G_DT], int(cfg[G_NSUB]))
    status = STATUS_OK
    for i in range(6):
        limit = cfg[G_QD_MAX] if i >= 3 else Q_MAX
        if not abs(x[i]) <= limit:                # also catches NaN
            status = STATUS_DIVERGED
    if status == STATUS_DIVERGED:                 # keep the last finite state; the episode terminates
        x[0], x[1], x[2], x[3], x[4], x[5] = x0, x1, x2, x3, x4, x5
    # Gauss-Markov water velocity, exact AR(1) discretisation; current normals 4(k+1) .. 4(k+1) + 2 drive
    # v_k -> v_(k+1) (normals 0 .. 2 drew v_0)
    z = _normal3(keys[K_CURRENT], k + 1)
    for i in range(3):
        mu = exo[E_MU + i]
        st[S_V + i] = mu + exo[E_PHI] * (st[S_V + i] - mu) + exo[E_SIG_INNOV + i] * z[i]
    st[S_K] = k + 1
    _observe(block, keys, a_sq, rec, obs)
    return status


@njit(cache=True, parallel=True)
def step_batch(blocks, keys, actions, active, recs, obs, status):
    """step_one over the active envs of a batch, in parallel threads (the same code as the single env)."""
    for i in prange(blocks.shape[0]):
        if active[i]:
            status[i] = step_one(blocks[i], keys[i], actions[i], recs[i], obs[i])


@njit(cache=True)
def step_batch_serial(blocks, keys, actions, active, recs, obs, status):
    """step_batch in one thread: for small batches, where starting threads costs more than it saves."""
    for i in range(blocks.shape[0]):
        if active[i]:
            status[i] = step_one(blocks[i], keys[i], actions[i], recs[i], obs[i])
