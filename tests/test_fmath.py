"""manip.fmath: within 2 ulp of libm, NumPy's edge cases, and the same bits whatever NumPy's
CPU dispatch (docs/method.md, Determinism)."""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from manip import fmath

ULP = 2.0
"""the largest error allowed against the C library, in units in the last place"""

EDGES = [0.0, -0.0, 1e-320, -1e-300, 1.0, -1.0, 0.66, 2.41421356237309504880, 1e300, np.inf, -np.inf]


def _ulps(got, ref):
    got, ref = np.asarray(got), np.asarray(ref)
    return np.abs(got - ref) / np.spacing(np.maximum(np.abs(ref), 1e-300))


def _same(a: float, b: float) -> bool:
    return a == b and math.copysign(1.0, a) == math.copysign(1.0, b)


def test_arctan_is_within_two_ulp_of_libm():
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.uniform(-4, 4, 20000), rng.standard_cauchy(20000), EDGES])
    assert _ulps(fmath.arctan(x), [math.atan(v) for v in x]).max() <= ULP


@pytest.mark.parametrize("y", EDGES + [-v for v in EDGES[2:]])
@pytest.mark.parametrize("x", EDGES + [-v for v in EDGES[2:]])
def test_arctan2_keeps_quadrants_signed_zeros_and_infinities(y, x):
    got, ref = float(fmath.arctan2(y, x)), math.atan2(y, x)
    assert _same(got, ref) or abs(got - ref) <= ULP * np.spacing(abs(ref)), (y, x, got, ref)


def test_arctan2_arcsin_arccos_are_within_two_ulp_of_libm():
    rng = np.random.default_rng(1)
    y = rng.standard_normal(20000) * np.exp(rng.uniform(-6, 6, 20000))
    x = rng.standard_normal(20000)
    assert _ulps(fmath.arctan2(y, x), [math.atan2(a, b) for a, b in zip(y, x, strict=True)]).max() <= ULP
    u = np.concatenate([rng.uniform(-1, 1, 20000), [-1.0, 1.0, 0.0, -0.0, 1 - 1e-16]])
    assert _ulps(fmath.arcsin(u), [math.asin(v) for v in u]).max() <= ULP
    # arccos near 1 is small: its error is bounded absolutely, by arctan2's on pi
    assert np.abs(fmath.arccos(u) - [math.acos(v) for v in u]).max() <= ULP * np.spacing(np.pi)


def test_dot_and_norm_sum_in_order():
    v = np.array([[3.0, 4.0], [1e-3, 2.0], [0.1, 0.2]])
    np.testing.assert_array_equal(fmath.norm(v), np.sqrt(v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1]))
    np.testing.assert_array_equal(fmath.dot(v, v[::-1]), v[:, 0] * v[::-1, 0] + v[:, 1] * v[::-1, 1])


_DIGESTS = """
import hashlib, json, numpy as np
from manip import fmath
rng = np.random.default_rng(2)
x, y, u = rng.uniform(-9, 9, 5001), rng.uniform(-9, 9, 5001), rng.uniform(-1, 1, 5001)
outs = {"arctan2": fmath.arctan2(y, x), "arcsin": fmath.arcsin(u), "arccos": fmath.arccos(u),
        "norm": fmath.norm(np.stack([x, y], -1)), "dot": fmath.dot(x.reshape(-1, 3), y.reshape(-1, 3)),
        "sin": np.sin(x), "cos": np.cos(x), "hypot": np.hypot(x, y), "sqrt": np.sqrt(np.abs(x)),
        "sum": np.array([x.sum(), x.reshape(-1, 3).sum(1).sum()]), "cumsum": np.cumsum(x)}
print(json.dumps({k: hashlib.sha256(np.ascontiguousarray(v).tobytes()).hexdigest() for k, v in outs.items()}))
"""


def _digests(env: dict) -> dict:
    out = subprocess.run([sys.executable, "-c", _DIGESTS], env={**os.environ, **env}, capture_output=True,
                         text=True, check=True)  # fmt: skip
    return json.loads(out.stdout.splitlines()[-1])


def test_results_do_not_depend_on_numpy_cpu_dispatch():
    """What NumPy computes for the host's geometry, with its AVX-512 paths and without them
    (NPY_DISABLE_CPU_FEATURES: the stand-in for an AVX2 CPU), bit for bit."""
    assert _digests({}) == _digests({"NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR"})
