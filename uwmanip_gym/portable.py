"""Elementary functions that give the same bits on every CPU: what decides an episode is computed with these.

The C library, numpy and OpenBLAS pick their code by the CPU they run on: glibc's ``sin``, ``exp`` or ``atan2``
have FMA variants chosen at load time, numpy's ufuncs have AVX2 and AVX-512 loops chosen at import, and LAPACK's QR
rounds by the OpenBLAS kernel (``OPENBLAS_CORETYPE``). Each is accurate, but their last bits differ between
machines, and an episode that uses them differs too (issue 19: 45% of 3x3 QRs differed in the last bits between two
OpenBLAS kernels, and so did randomised episodes). The functions here use only IEEE-754 additions, multiplications,
divisions, square roots and exact operations (floor, frexp, ldexp, copysign) in one fixed order, which every
x86-64 and ARM64 CPU rounds alike; numba compiles them without fast-math, so LLVM neither reorders nor fuses them.

Each is within about 1 ulp of the true value on the ranges the simulator uses (tests/test_portable.py measures it
against the C library): range reduction by a constant split into exact parts (Cody and Waite, "Software Manual for
the Elementary Functions", 1980) and Taylor polynomials on the reduced interval, with enough terms that the
truncation is below 1e-17. Constants are derived below from the decimal digits of pi and ln 2, at import.

Scalar kernels (``sin``, ``cos``, ``sincos``, ``exp``, ``log``, ``atan2``, ``acos``, ``tanh``, ``power``) are
numba functions that the compiled kernels call; the ``*_array`` helpers apply them elementwise to numpy arrays,
for Python code.
"""

from __future__ import annotations

import math
from decimal import Decimal, localcontext
from fractions import Fraction

import numpy as np
from numba import njit

__all__ = ["acos", "acos_array", "atan2", "atan2_array", "cos", "cos_array", "exp", "exp_array", "log", "log_array",
           "power", "power_array", "sin", "sin_array", "sincos", "solve", "solve3", "tanh", "tanh_array"]

# ---- constants, derived exactly from decimal digits (Fraction arithmetic: no rounding until the final float) ----
_PI = Fraction(Decimal("3.14159265358979323846264338327950288419716939937510582097494459230781640628620899863"))
_LN2 = Fraction(Decimal("0.69314718055994530941723212145817656807550013436025525412068000949339362196969471560"))


def _leading_bits(x: Fraction, bits: int) -> Fraction:
    """x truncated to its leading ``bits`` significant bits (exact: a double whose products by small integers are
    exact)."""
    e = math.floor(math.log2(abs(float(x))))
    scale = Fraction(2) ** (bits - 1 - e)
    return Fraction(math.floor(x * scale)) / scale


def _split(x: Fraction, bits: int, parts: int) -> tuple[float, ...]:
    """x as ``parts`` doubles whose sum is x to about 53 + (parts - 1) * bits bits; all but the last have only
    ``bits`` significant bits."""
    out = []
    rest = x
    for _ in range(parts - 1):
        head = _leading_bits(rest, bits)
        out.append(float(head))
        assert Fraction(out[-1]) == head
        rest -= head
    out.append(float(rest))
    return tuple(out)


# pi/2 in three parts of 33 bits: k * part is exact for |k| < 2^20, so the reduction x - k pi/2 is accurate for
# |x| < 1.6e6 (beyond, it stays deterministic but loses accuracy; the simulator's phases stay far below)
PIO2_1, PIO2_2, PIO2_3 = _split(_PI / 2, 33, 3)
TWO_OVER_PI = float(2 / _PI)
PIO2_HI, PIO2_LO = _split(_PI / 2, 53, 2)
PI_HI, PI_LO = _split(_PI, 53, 2)
# ln 2 in two parts, the first of 32 bits: k * LN2_HI is exact for every exponent of a double
LN2_HI, LN2_LO = _split(_LN2, 32, 2)
INV_LN2 = float(1 / _LN2)
SQRT_HALF = float(Fraction(Decimal(2).sqrt() / 2))


def _inverse_factorials(n: int) -> tuple[float, ...]:
    return tuple(float(Fraction(1, math.factorial(k))) for k in range(n + 1))


_F = _inverse_factorials(21)
# sin r = r + r^3 S(r^2), cos r = 1 - r^2/2 + r^4 C(r^2) on |r| <= pi/4: terms to r^19 and r^20 (the next < 1e-21)
S1, S2, S3, S4, S5, S6, S7, S8, S9 = (-_F[3], _F[5], -_F[7], _F[9], -_F[11], _F[13], -_F[15], _F[17], -_F[19])
C1, C2, C3, C4, C5, C6, C7, C8 = (_F[4], -_F[6], _F[8], -_F[10], _F[12], -_F[14], _F[16], -_F[18])
# exp r = 1 + r + r^2 E(r) on |r| <= ln2/2: terms to r^14 (the next < 1e-19)
E2, E3, E4, E5, E6, E7, E8, E9, E10, E11, E12, E13, E14 = _F[2:15]
# log(1 + f) = f - (f^2/2 - s (f^2/2 + R(s^2))), s = f / (2 + f), R(z) = sum 2 z^k / (2k + 1), k = 1..11
L1, L2, L3, L4, L5, L6, L7, L8, L9, L10, L11 = (float(Fraction(2, 2 * k + 1)) for k in range(1, 12))
# atan t = t + t^3 A(t^2) on |t| <= 1/16: terms to t^17 (the next < 1e-21)
A1, A2, A3, A4, A5, A6, A7, A8 = (float(Fraction((-1) ** k, 2 * k + 1)) for k in range(1, 9))
# expm1 u = u + u^2 M(u) on |u| <= 1/2: terms to u^16 (the next < 1e-19)
M2, M3, M4, M5, M6, M7, M8, M9, M10, M11, M12, M13, M14, M15, M16 = _F[2:17]


def _atan_exact(y: Fraction, digits: int = 60) -> Fraction:
    """atan(y) for 0 <= y <= 1 to ``digits`` decimals: halved twice (atan y = 2 atan(y / (1 + sqrt(1 + y^2)))),
    then its Taylor series."""
    with localcontext() as ctx:
        ctx.prec = digits + 10
        x = Decimal(y.numerator) / Decimal(y.denominator)
        for _ in range(2):
            x = x / (1 + (1 + x * x).sqrt())
        term, total, k, x2 = x, Decimal(0), 0, x * x
        while abs(term) > Decimal(10) ** -(digits + 5):
            total += term / (2 * k + 1)
            term = -term * x2
            k += 1
        return Fraction(4 * total)


# atan(j/8), j = 0..8, as head + tail: the centres of the reduction atan x = atan c + atan((x - c) / (1 + x c))
_ATAN_CENTRES = [_split(_atan_exact(Fraction(j, 8)), 53, 2) if j else (0.0, 0.0) for j in range(9)]
ATAN_HI = np.array([h for h, _ in _ATAN_CENTRES])
ATAN_LO = np.array([t for _, t in _ATAN_CENTRES])
ATAN_HI.setflags(write=False)
ATAN_LO.setflags(write=False)


# ---- scalar kernels -----------------------------------------------------------------------------------------------
@njit(cache=True)
def _reduce(x):
    """x = k pi/2 + r with |r| <= pi/4 (about): (k mod 4, r)."""
    k = math.floor(x * TWO_OVER_PI + 0.5)
    r = ((x - k * PIO2_1) - k * PIO2_2) - k * PIO2_3
    return int(k) & 3, r


@njit(cache=True)
def _sin_poly(r):
    z = r * r
    p = S8 + z * S9
    p = S7 + z * p
    p = S6 + z * p
    p = S5 + z * p
    p = S4 + z * p
    p = S3 + z * p
    p = S2 + z * p
    p = S1 + z * p
    return r + (r * z) * p


@njit(cache=True)
def _cos_poly(r):
    z = r * r
    p = C7 + z * C8
    p = C6 + z * p
    p = C5 + z * p
    p = C4 + z * p
    p = C3 + z * p
    p = C2 + z * p
    p = C1 + z * p
    hz = 0.5 * z
    w = 1.0 - hz
    return w + (((1.0 - w) - hz) + (z * z) * p)     # (1 - w) - hz: the rounding error of w, exactly


@njit(cache=True)
def sin(x):
    """sin x (NaN for infinite or NaN x)."""
    if not math.isfinite(x):
        return x - x
    n, r = _reduce(x)
    if n == 0:
        return _sin_poly(r)
    if n == 1:
        return _cos_poly(r)
    if n == 2:
        return -_sin_poly(r)
    return -_cos_poly(r)


@njit(cache=True)
def cos(x):
    """cos x (NaN for infinite or NaN x)."""
    if not math.isfinite(x):
        return x - x
    n, r = _reduce(x)
    if n == 0:
        return _cos_poly(r)
    if n == 1:
        return -_sin_poly(r)
    if n == 2:
        return -_cos_poly(r)
    return _sin_poly(r)


@njit(cache=True)
def sincos(x):
    """(sin x, cos x) with one range reduction (what the kinematics need: half the work and code of two calls)."""
    if not math.isfinite(x):
        return x - x, x - x
    n, r = _reduce(x)
    s = _sin_poly(r)
    c = _cos_poly(r)
    if n == 0:
        return s, c
    if n == 1:
        return c, -s
    if n == 2:
        return -s, -c
    return -c, s


@njit(cache=True)
def exp(x):
    """e^x (inf above 709.78, 0 below -745.13, like the C library's)."""
    if x != x:
        return x
    if x > 709.782712893384:
        return math.inf
    if x < -745.1332191019412:
        return 0.0
    k = math.floor(x * INV_LN2 + 0.5)
    r = (x - k * LN2_HI) - k * LN2_LO
    p = E13 + r * E14
    p = E12 + r * p
    p = E11 + r * p
    p = E10 + r * p
    p = E9 + r * p
    p = E8 + r * p
    p = E7 + r * p
    p = E6 + r * p
    p = E5 + r * p
    p = E4 + r * p
    p = E3 + r * p
    p = E2 + r * p
    return math.ldexp(1.0 + (r + (r * r) * p), int(k))


@njit(cache=True)
def log(x):
    """Natural logarithm (NaN below 0, -inf at 0)."""
    if x != x or x < 0.0:
        return math.nan
    if x == 0.0:
        return -math.inf
    if x == math.inf:
        return x
    m, e = math.frexp(x)                 # x = m 2^e, 0.5 <= m < 1 (exact)
    if m < SQRT_HALF:
        m *= 2.0
        e -= 1
    f = m - 1.0                          # exact (Sterbenz): log(x) = e ln 2 + log(1 + f), |f| < 0.415
    s = f / (2.0 + f)
    z = s * s
    p = L10 + z * L11
    p = L9 + z * p
    p = L8 + z * p
    p = L7 + z * p
    p = L6 + z * p
    p = L5 + z * p
    p = L4 + z * p
    p = L3 + z * p
    p = L2 + z * p
    p = L1 + z * p
    hfsq = 0.5 * f * f
    k = float(e)
    return k * LN2_HI + (f - (hfsq - (s * (hfsq + z * p) + k * LN2_LO)))


@njit(cache=True)
def _atan_nonneg(x):
    """atan x for 0 <= x <= 1, as (head, tail): atan(j/8) + atan t, t = (x - j/8) / (1 + x j/8), |t| <= 1/16."""
    j = int(math.floor(8.0 * x + 0.5))
    if j == 0:
        t = x
    else:
        c = 0.125 * j
        t = (x - c) / (1.0 + x * c)
    z = t * t
    p = A7 + z * A8
    p = A6 + z * p
    p = A5 + z * p
    p = A4 + z * p
    p = A3 + z * p
    p = A2 + z * p
    p = A1 + z * p
    return ATAN_HI[j], ATAN_LO[j] + (t + (t * z) * p)


@njit(cache=True)
def atan2(y, x):
    """The angle of (x, y) in [-pi, pi], with the C library's signed zeros and infinities."""
    if x != x or y != y:
        return x + y
    ax = abs(x)
    ay = abs(y)
    if ax == math.inf and ay == math.inf:
        a = 0.25 * PI_HI
        if x < 0.0:
            a = 3.0 * a
        return math.copysign(a, y)
    if ay == 0.0 and ax == 0.0:
        hi, lo = 0.0, 0.0
    elif ay <= ax:
        hi, lo = _atan_nonneg(ay / ax)
    else:                                            # pi/2 - atan(x/y), head and tail apart
        head, tail = _atan_nonneg(ax / ay)
        hi, lo = PIO2_HI - head, PIO2_LO - tail
    if math.copysign(1.0, x) < 0.0:                  # pi - a, head and tail apart
        hi, lo = PI_HI - hi, PI_LO - lo
    a = hi + lo
    return math.copysign(a, y)


@njit(cache=True)
def acos(x):
    """arccos x in [0, pi] (NaN outside [-1, 1])."""
    if not abs(x) <= 1.0:
        return math.nan
    return atan2(math.sqrt((1.0 - x) * (1.0 + x)), x)


@njit(cache=True)
def _expm1(u):
    """e^u - 1 for 0 <= u."""
    if u > 0.5:
        return exp(u) - 1.0
    p = M15 + u * M16
    p = M14 + u * p
    p = M13 + u * p
    p = M12 + u * p
    p = M11 + u * p
    p = M10 + u * p
    p = M9 + u * p
    p = M8 + u * p
    p = M7 + u * p
    p = M6 + u * p
    p = M5 + u * p
    p = M4 + u * p
    p = M3 + u * p
    p = M2 + u * p
    return u + (u * u) * p


@njit(cache=True)
def tanh(x):
    """tanh x = (e^2|x| - 1) / (e^2|x| - 1 + 2), with the sign of x."""
    if x != x:
        return x
    a = abs(x)
    if a > 22.0:
        return math.copysign(1.0, x)
    e = _expm1(2.0 * a)
    return math.copysign(e / (e + 2.0), x)


@njit(cache=True)
def power(x, y):
    """x^y = e^(y log x) for x > 0 (1 for y = 0, 0 at x = 0 for y > 0; NaN for x < 0). Its relative error grows
    with |y log x| (about that many ulp), enough for the controllers' fractional powers."""
    if y == 0.0:
        return 1.0
    if x == 0.0 and y > 0.0:
        return 0.0
    return exp(y * log(x))


# ---- numpy-facing forms -------------------------------------------------------------------------------------------
@njit(cache=True)
def _map1(code, x):
    out = np.empty_like(x)
    flat, res = x.ravel(), out.ravel()
    for i in range(flat.size):
        v = flat[i]
        if code == 0:
            res[i] = sin(v)
        elif code == 1:
            res[i] = cos(v)
        elif code == 2:
            res[i] = exp(v)
        elif code == 3:
            res[i] = log(v)
        elif code == 4:
            res[i] = tanh(v)
        else:
            res[i] = acos(v)
    return out


@njit(cache=True)
def _map2(code, a, b):
    out = np.empty_like(a)
    fa, fb, res = a.ravel(), b.ravel(), out.ravel()
    for i in range(fa.size):
        if code == 0:
            res[i] = atan2(fa[i], fb[i])
        else:
            res[i] = power(fa[i], fb[i])
    return out


def _as_f64(x) -> np.ndarray:
    return np.array(x, dtype=np.float64, order="C")           # a copy that keeps a scalar's 0-d shape


def _unary(code: int, x):
    arr = _as_f64(x)
    out = _map1(code, arr.reshape(-1)).reshape(arr.shape)
    return out if out.ndim else float(out)


def _binary(code: int, a, b):
    a, b = (_as_f64(v) for v in np.broadcast_arrays(_as_f64(a), _as_f64(b)))
    out = _map2(code, a.reshape(-1), b.reshape(-1)).reshape(a.shape)
    return out if out.ndim else float(out)


def sin_array(x):
    """:func:`sin` of each element (float64; a float for a scalar)."""
    return _unary(0, x)


def cos_array(x):
    """:func:`cos` of each element."""
    return _unary(1, x)


def exp_array(x):
    """:func:`exp` of each element."""
    return _unary(2, x)


def log_array(x):
    """:func:`log` of each element."""
    return _unary(3, x)


def tanh_array(x):
    """:func:`tanh` of each element."""
    return _unary(4, x)


def acos_array(x):
    """:func:`acos` of each element."""
    return _unary(5, x)


def atan2_array(y, x):
    """:func:`atan2` of each pair (broadcast)."""
    return _binary(0, y, x)


def power_array(x, y):
    """:func:`power` of each pair (broadcast)."""
    return _binary(1, x, y)


@njit(cache=True)
def solve(a, b, out):
    """x of a x = b for each row: a (N, n, n), b and out (N, n); Gaussian elimination with partial pivoting in one
    fixed order (LAPACK's result rounds by the CPU's kernel)."""
    n = a.shape[1]
    m = np.empty((n, n + 1))
    for row in range(a.shape[0]):
        for i in range(n):
            for j in range(n):
                m[i, j] = a[row, i, j]
            m[i, n] = b[row, i]
        for col in range(n):
            piv = col
            for i in range(col + 1, n):
                if abs(m[i, col]) > abs(m[piv, col]):
                    piv = i
            if piv != col:
                for j in range(n + 1):
                    m[col, j], m[piv, j] = m[piv, j], m[col, j]
            for i in range(col + 1, n):
                f = m[i, col] / m[col, col]
                for j in range(col, n + 1):
                    m[i, j] = m[i, j] - f * m[col, j]
        for i in range(n - 1, -1, -1):
            s = m[i, n]
            for j in range(i + 1, n):
                s = s - m[i, j] * m[j, n]
            m[i, n] = s / m[i, i]
            out[row, i] = m[i, n]
    return out


def solve3(a, b, out):
    """:func:`solve` of 3 x 3 systems (its arithmetic, in its order)."""
    return solve(a, b, out)
