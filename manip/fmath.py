"""Float64 functions that give the same bits on every x86-64 CPU (docs/method.md, Determinism).

NumPy 2.x picks its code for some float64 ufuncs by the CPU it runs on: with AVX-512 it takes
SIMD versions of arctan, arctan2, arcsin, arccos, exp, log and power whose last bits differ
from the scalar libm path that an AVX2 CPU takes; `@`, `np.dot` and `np.linalg.norm` of a
vector go through OpenBLAS, which picks its kernels by CPU too. Where such a result decides a
run (a start, a plan, a route's progress), the host code calls this module instead.

Every function here is built from IEEE 754 operations that round the same on every CPU (+, -,
*, /, sqrt, comparisons) and from NumPy calls whose results do not depend on the dispatch
(np.sin, np.cos, np.hypot, sqrt and pairwise sums: `tests/test_fmath.py` checks them under limited
dispatch). The arctangent is Cephes' (S. L. Moshier): three argument ranges, a rational
approximation of degree 4/5, within 2 ulp of the correctly rounded value.
"""

from __future__ import annotations

import numpy as np

_P = (
    -8.750608600031904122785e-1,
    -1.615753718733365076637e1,
    -7.500855792314704667340e1,
    -1.228866684490136173410e2,
    -6.485021904942025371773e1,
)
_Q = (
    2.485846490142306297962e1,
    1.650270098316988542046e2,
    4.328810604912902668951e2,
    4.853903996359136964868e2,
    1.945506571482613964425e2,
)
_T3P8 = 2.41421356237309504880  # tan(3 pi / 8)
_MOREBITS = 6.123233995736765886130e-17  # pi / 2 - float(pi / 2)


def arctan(x) -> np.ndarray:
    """arctan(x) [rad], elementwise."""
    x = np.asarray(x, float)
    a = np.abs(x)
    big, mid = a > _T3P8, (a > 0.66) & (a <= _T3P8)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t = np.where(big, -1.0 / a, np.where(mid, (a - 1.0) / (a + 1.0), a))
    z = t * t
    p = (((_P[0] * z + _P[1]) * z + _P[2]) * z + _P[3]) * z + _P[4]
    q = ((((z + _Q[0]) * z + _Q[1]) * z + _Q[2]) * z + _Q[3]) * z + _Q[4]
    r = t * (z * p / q) + t
    y = np.where(big, np.pi / 2 + (r + _MOREBITS), np.where(mid, np.pi / 4 + (r + 0.5 * _MOREBITS), r))
    y = np.where(np.isinf(a), np.pi / 2, y)
    return np.where(np.signbit(x), -y, y)


def arctan2(y, x) -> np.ndarray:
    """The angle of (x, y) in [-pi, pi] [rad], elementwise, with np.arctan2's quadrants and
    signed zeros."""
    y, x = np.broadcast_arrays(np.asarray(y, float), np.asarray(x, float))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        r = arctan(y / x)
    neg_y = np.signbit(y)
    turn = np.where(neg_y, -np.pi, np.pi)
    out = np.where(np.signbit(x), turn + r, r)
    # x = 0 (either sign) with y != 0: straight up or down.
    out = np.where((x == 0) & (y != 0), np.where(neg_y, -np.pi / 2, np.pi / 2), out)
    # y = 0: 0 or pi, carrying y's sign.
    out = np.where(y == 0, np.where(np.signbit(x), turn, np.where(neg_y, -0.0, 0.0)), out)
    both_inf = np.isinf(x) & np.isinf(y)
    if np.any(both_inf):
        corner = np.where(np.signbit(x), 3 * np.pi / 4, np.pi / 4)
        out = np.where(both_inf, np.where(neg_y, -corner, corner), out)
    return out if out.ndim else out[()]


def arcsin(x) -> np.ndarray:
    """arcsin(x) [rad] for x in [-1, 1], elementwise (NaN outside)."""
    x = np.asarray(x, float)
    with np.errstate(invalid="ignore"):
        return arctan2(x, np.sqrt((1.0 - x) * (1.0 + x)))


def arccos(x) -> np.ndarray:
    """arccos(x) [rad] for x in [-1, 1], elementwise (NaN outside)."""
    x = np.asarray(x, float)
    with np.errstate(invalid="ignore"):
        return arctan2(np.sqrt((1.0 - x) * (1.0 + x)), x)


def dot(a, b) -> np.ndarray:
    """Sum of a * b over the last axis (no BLAS)."""
    return np.sum(np.asarray(a, float) * np.asarray(b, float), axis=-1)


def norm(v) -> np.ndarray:
    """Euclidean length over the last axis, sqrt(x^2 + y^2 + ...) summed in order (no BLAS)."""
    v = np.asarray(v, float)
    return np.sqrt(np.sum(v * v, axis=-1))
