"""uwmanip_gym.portable: elementary functions accurate to about 1 ulp, with the C library's special values, and the
LAPACK-free pieces of the episode draw (the random path's basis, the 3x3 solve) equal to what they replace."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uwmanip_gym import portable as pm
from uwmanip_gym.model import ArmModel
from uwmanip_gym.params import ArmParams
from uwmanip_gym.tasks import _householder_pair, random_path

mpmath = pytest.importorskip("mpmath")
mpmath.mp.prec = 200

rng = np.random.default_rng(20261219)
DOMAINS = {       # name: (portable array form, mpmath reference, arguments)
    "sin": (pm.sin_array, mpmath.sin, np.concatenate([rng.uniform(-7, 7, 3000), rng.uniform(-1e5, 1e5, 500),
                                                       rng.uniform(-1e-6, 1e-6, 200), [0.0, -0.0, 1e-300]])),
    "cos": (pm.cos_array, mpmath.cos, np.concatenate([rng.uniform(-7, 7, 3000), rng.uniform(-1e5, 1e5, 500),
                                                       [0.0, math.pi / 2, 1e-300]])),
    "exp": (pm.exp_array, mpmath.exp, np.concatenate([rng.uniform(-700, 700, 2000), rng.uniform(-1, 1, 1000),
                                                       [0.0, 1e-300, -1e-300]])),
    "log": (pm.log_array, mpmath.log, np.concatenate([np.exp(rng.uniform(-700, 700, 2000)),
                                                       rng.uniform(0.6, 1.5, 1000), [1.0, 5e-324, 2.0 ** -1060]])),
    "tanh": (pm.tanh_array, mpmath.tanh, np.concatenate([rng.uniform(-6, 6, 3000), rng.uniform(-1e-4, 1e-4, 500),
                                                         [0.0, 25.0, -25.0]])),
    "acos": (pm.acos_array, mpmath.acos, np.concatenate([rng.uniform(-1, 1, 3000),
                                                         1.0 - np.exp(rng.uniform(-35, -1, 500)), [-1.0, 0.0, 1.0]])),
}


def ulps(got: np.ndarray, exact: list) -> float:
    """The largest error in units of the last place of the exact value (the spacing of doubles there)."""
    ref = np.array([float(v) for v in exact])
    err = np.array([abs(mpmath.mpf(g) - e) for g, e in zip(got, exact)], dtype=float)
    return float(np.max(err / np.spacing(np.maximum(np.abs(ref), 2.0 ** -1022))))


@pytest.mark.parametrize("name", sorted(DOMAINS))
def test_within_two_ulp_of_the_exact_value(name):
    f, exact, x = DOMAINS[name]
    assert ulps(f(x), [exact(mpmath.mpf(float(v))) for v in x]) <= 2.0


def test_atan2_within_two_ulp_in_every_quadrant():
    y = rng.normal(size=3000) * np.exp(rng.uniform(-8, 8, 3000))
    x = rng.normal(size=3000) * np.exp(rng.uniform(-8, 8, 3000))
    exact = [mpmath.atan2(mpmath.mpf(float(a)), mpmath.mpf(float(b))) for a, b in zip(y, x)]
    assert ulps(pm.atan2_array(y, x), exact) <= 2.0


@pytest.mark.parametrize("y,x", [(0.0, 0.0), (-0.0, 0.0), (0.0, -0.0), (-0.0, -0.0), (1.0, 0.0), (-1.0, -0.0),
                                 (math.inf, math.inf), (-math.inf, -math.inf), (1.0, -math.inf), (math.inf, 1.0),
                                 (-2.0, -1e-300), (1e-300, -2.0), (3.0, 3.0), (-3.0, 3.0)])
def test_atan2_special_values_are_the_c_librarys(y, x):
    got, want = pm.atan2(y, x), math.atan2(y, x)
    assert got == want and math.copysign(1.0, got) == math.copysign(1.0, want)


def test_special_values():
    assert pm.exp(710.0) == math.inf and pm.exp(-800.0) == 0.0 and pm.exp(0.0) == 1.0
    assert pm.log(0.0) == -math.inf and pm.log(1.0) == 0.0 and pm.log(math.inf) == math.inf
    for f in (pm.sin, pm.cos):
        assert math.isnan(f(math.inf)) and math.isnan(f(math.nan))
    assert math.isnan(pm.log(-1.0)) and math.isnan(pm.acos(1.5)) and math.isnan(pm.exp(math.nan))
    assert pm.acos(1.0) == 0.0 and pm.acos(-1.0) == math.pi and pm.tanh(-30.0) == -1.0
    assert pm.power(0.0, 0.5) == 0.0 and pm.power(4.0, 0.5) == 2.0
    assert pm.power(0.0, 0.0) == 1.0 and pm.power(math.nan, 0.0) == 1.0 and pm.power(0.0, -1.0) == math.inf


def test_array_forms_equal_the_scalar_kernels_and_keep_shapes():
    x = rng.uniform(-3, 3, (4, 5))
    for arr, scalar in ((pm.sin_array, pm.sin), (pm.cos_array, pm.cos), (pm.tanh_array, pm.tanh)):
        out = arr(x)
        assert out.shape == x.shape and all(out[i, j] == scalar(x[i, j]) for i in range(4) for j in range(5))
    assert isinstance(pm.exp_array(1.0), float)
    assert pm.power_array(np.abs(x), 0.7).shape == x.shape
    assert pm.atan2_array(x, 1.0).shape == x.shape                  # broadcast


def test_householder_pair_is_numpys_qr_without_lapack():
    """Same directions and the same signs as numpy.linalg.qr's first two columns (to rounding), on many draws."""
    g = np.random.default_rng(7).normal(size=(5000, 3, 3))
    for m in g:
        q, _ = np.linalg.qr(m)
        a, b = _householder_pair(m)
        np.testing.assert_allclose(a, q[:, 0], rtol=0, atol=1e-13)
        np.testing.assert_allclose(b, q[:, 1], rtol=0, atol=1e-12)


def test_householder_pair_of_a_column_with_nothing_to_reflect():
    m = np.array([[-2.0, 1.0, 0.3], [0.0, 3.0, 0.1], [0.0, 4.0, 0.2]])
    q, _ = np.linalg.qr(m)
    a, b = _householder_pair(m)
    np.testing.assert_allclose(np.stack([a, b], axis=1), q[:, :2], atol=1e-15)


def _lapack_random_path(rng, model):
    """random_path as it was written before uwmanip_gym.portable: np.linalg.qr, numpy's sin, cos and arctan2."""
    d1, L2, L3 = model.params.lengths
    s = np.linspace(0.0, 2.0 * math.pi, 129)
    while True:
        az = rng.uniform(-math.pi, math.pi)
        rad = rng.uniform(0.25, 0.5)
        center = np.array([rad * math.cos(az), rad * math.sin(az), d1 + rng.uniform(-0.25, 0.25)])
        basis, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        a_sin = basis[:, 0] * rng.uniform(0.05, 0.2)
        a_cos = basis[:, 1] * rng.uniform(0.05, 0.2)
        pts = center + np.sin(s)[:, None] * a_sin + np.cos(s)[:, None] * a_cos
        dist = np.linalg.norm(pts - np.array([0.0, 0.0, d1]), axis=1)
        horiz = np.hypot(pts[:, 0], pts[:, 1])
        dev = np.abs(np.angle(np.exp(1j * (np.arctan2(pts[:, 1], pts[:, 0]) - az))))
        if (dist.max() < L2 + L3 - 0.05 and dist.min() > abs(L2 - L3) + 0.08 and horiz.min() > 0.1
                and dev.max() < 2 * math.pi / 3):
            return center, a_sin, a_cos, rng.uniform(0.1, 1.0), rng.uniform(0, 2 * math.pi)


def test_random_paths_are_those_of_the_lapack_construction():
    """random_path draws the paths of its former LAPACK form, to rounding (so the -v0 episodes are unchanged)."""
    model = ArmModel(ArmParams())
    for seed in range(300):
        new = random_path(np.random.default_rng(seed), model)
        center, a_sin, a_cos, omega, phase = _lapack_random_path(np.random.default_rng(seed), model)
        for got, want in ((new.center, center), (new.axis_sin, a_sin), (new.axis_cos, a_cos)):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-13)
        assert (new.omega, new.phase) == (omega, phase)


def test_solve3_equals_lapack_to_rounding():
    a = np.random.default_rng(3).normal(size=(2000, 3, 3)) + 3.0 * np.eye(3)
    b = np.random.default_rng(4).normal(size=(2000, 3))
    got = pm.solve3(a, b, np.empty_like(b))
    np.testing.assert_allclose(got, np.linalg.solve(a, b[..., None])[..., 0], rtol=1e-12, atol=1e-12)
    # a row is independent of the others (the same bits alone as in a batch)
    assert pm.solve3(a[5:6], b[5:6], np.empty((1, 3)))[0].tobytes() == got[5].tobytes()


@pytest.mark.parametrize("n", [1, 2, 4, 8])
def test_solve_equals_lapack_to_rounding_for_n_unknowns(n):
    """The n x n elimination (the observer of any arm): LAPACK's answer to rounding, and for n = 3 solve3's bits."""
    rng = np.random.default_rng(n)
    a = rng.normal(size=(500, n, n)) + 3.0 * np.eye(n)
    b = rng.normal(size=(500, n))
    got = pm.solve(a, b, np.empty_like(b))
    np.testing.assert_allclose(got, np.linalg.solve(a, b[..., None])[..., 0], rtol=1e-11, atol=1e-11)
    a3, b3 = rng.normal(size=(50, 3, 3)) + 3.0 * np.eye(3), rng.normal(size=(50, 3))
    assert pm.solve(a3, b3, np.empty_like(b3)).tobytes() == pm.solve3(a3, b3, np.empty_like(b3)).tobytes()
