"""autopilot.control.exact_hypot: CPython 3.11's math.hypot / math.dist, bit for bit, compiled and in Python.

numba's own ``math.hypot`` is libm's, which rounds differently from CPython's ``vector_norm`` for a fraction of a
percent of pairs (counted below, so the comparison is known to be able to fail); the port must match CPython's bit
patterns on more than 10**6 random pairs over many scales and on the edge cases (zeros of both signs, inf, NaN, inf
with NaN, subnormals, the largest doubles, ratios up to 2**1000), and compile without fused multiply-adds.
"""
import math
import os

import numpy as np
import pytest

from autopilot.control import exact_hypot as eh
from autopilot.control import traj_kernel

needs_numba = pytest.mark.skipif(not traj_kernel.JITABLE, reason="numba off (SITL_NO_NUMBA=1) or missing")

_TINY = [5e-324, 1e-320, 4e-309, 1e-310, 2.2250738585072014e-308, 2.225073858507201e-308, 1e-300]
_EDGE = [0.0, -0.0, 1.0, -1.0, 3.0, 4.0, math.inf, -math.inf, math.nan, 1.7976931348623157e308,
         8.98846567431158e307, 1e-160, 1e160, 2.0 ** 500, 2.0 ** -500, 0.1, 1e-17] + _TINY


def _random_pairs(n, seed):
    with np.errstate(over="ignore"):
        return _random_pairs_raw(n, seed)


def _random_pairs_raw(n, seed):
    rng = np.random.default_rng(seed)
    a = rng.standard_normal(n) * 10.0 ** rng.uniform(-12, 12, n)
    b = rng.standard_normal(n) * 10.0 ** rng.uniform(-12, 12, n)
    k = n // 4                                   # same scale: where the roundings differ most often
    b[:k] = a[:k] * rng.uniform(-3, 3, k)
    k2 = n // 20                                 # huge and tiny ratios, subnormal and overflow-prone scales
    a[k:k + k2] = rng.standard_normal(k2) * 10.0 ** rng.uniform(-320, -290, k2)
    b[k:k + k2] = rng.standard_normal(k2) * 10.0 ** rng.uniform(-320, 300, k2)
    a[k + k2:k + 2 * k2] = rng.standard_normal(k2) * 10.0 ** rng.uniform(290, 308, k2)
    return a, b


def _edge_pairs():
    e = _EDGE + [-x for x in _EDGE]
    a = np.array([x for x in e for _ in e])
    b = np.array([y for _ in e for y in e])
    return a, b


def _bits(x):
    return np.asarray(x, dtype=np.float64).view(np.int64)


def _ref2(a, b):
    return np.array([math.hypot(x, y) for x, y in zip(a.tolist(), b.tolist())])


def test_python_port_matches_cpython():
    a, b = _random_pairs(100_000, 1)
    ea, eb = _edge_pairs()
    a, b = np.concatenate([a, ea]), np.concatenate([b, eb])
    got = np.array([eh.vector_norm2(x, y) for x, y in zip(a.tolist(), b.tolist())])
    assert (_bits(got) == _bits(_ref2(a, b))).all()
    c = np.roll(a, 7)
    got3 = np.array([eh.vector_norm3(x, y, z) for x, y, z in zip(a.tolist(), b.tolist(), c.tolist())])
    ref3 = np.array([math.hypot(x, y, z) for x, y, z in zip(a.tolist(), b.tolist(), c.tolist())])
    assert (_bits(got3) == _bits(ref3)).all()


def test_wrappers_are_cpython():
    assert eh.hypot(3.0, 4.0) == math.hypot(3.0, 4.0)
    assert eh.hypot3(1.0, 2.0, 2.0) == 3.0
    assert eh.dist3(1.0, 2.0, 3.0, 4.0, 6.0, 3.0) == math.dist((1.0, 2.0, 3.0), (4.0, 6.0, 3.0))


@pytest.fixture(scope="module")
def compiled_loops():
    eh.install()
    from numba import njit, types
    arr = types.float64[::1]

    @njit(arr(arr, arr))
    def h2(a, b):
        out = np.empty(a.size)
        for i in range(a.size):
            out[i] = eh.hypot(a[i], b[i])
        return out

    @njit(arr(arr, arr, arr))
    def h3(a, b, c):
        out = np.empty(a.size)
        for i in range(a.size):
            out[i] = eh.hypot3(a[i], b[i], c[i])
        return out

    @njit(arr(arr, arr, arr, arr, arr, arr))
    def d3(a, b, c, d, e, f):
        out = np.empty(a.size)
        for i in range(a.size):
            out[i] = eh.dist3(a[i], b[i], c[i], d[i], e[i], f[i])
        return out

    @njit(arr(arr, arr))
    def libm(a, b):
        out = np.empty(a.size)
        for i in range(a.size):
            out[i] = math.hypot(a[i], b[i])
        return out
    return h2, h3, d3, libm


@needs_numba
def test_compiled_hypot_matches_cpython_on_a_million_pairs(compiled_loops):
    h2, _, _, libm = compiled_loops
    a, b = _random_pairs(1_000_000, 2)
    ea, eb = _edge_pairs()
    a, b = np.concatenate([a, ea]), np.concatenate([b, eb])
    ref = _ref2(a, b)
    got = h2(a, b)
    bad = np.flatnonzero(_bits(got) != _bits(ref))
    assert bad.size == 0, [(a[i], b[i], got[i], ref[i]) for i in bad[:5]]
    libm_diff = int((_bits(libm(a, b)) != _bits(ref)).sum())
    print(f"{a.size} pairs: port 0 differ, libm hypot {libm_diff} ({libm_diff / a.size:.3%})")
    assert libm_diff > 100          # the comparison can fail: libm rounds otherwise


@needs_numba
def test_compiled_hypot3_and_dist_match_cpython(compiled_loops):
    _, h3, d3, _ = compiled_loops
    a, b = _random_pairs(300_000, 3)
    c = np.roll(b, 11)
    ref = np.array([math.hypot(x, y, z) for x, y, z in zip(a.tolist(), b.tolist(), c.tolist())])
    assert (_bits(h3(a, b, c)) == _bits(ref)).all()
    p = np.random.default_rng(4).uniform(-50, 50, (6, 300_000))
    ref = np.array([math.dist((p[0, i], p[1, i], p[2, i]), (p[3, i], p[4, i], p[5, i])) for i in range(p.shape[1])])
    assert (_bits(d3(*[np.ascontiguousarray(r) for r in p])) == _bits(ref)).all()


@needs_numba
def test_no_fused_multiply_add_in_the_kernels(compiled_loops):
    """No ``vfmadd``/``vfmsub``/``vfnmadd`` in the machine code (fma would change the split and the products)."""
    from numba import njit
    from autopilot.control import position_kernel, traj_setpoint
    h2 = compiled_loops[0]
    kernels = [h2]
    for cached in (traj_setpoint.kernel(True), position_kernel.fused(True)):   # registers the helpers
        kernels.append(njit(cached.signatures[0], cache=False)(cached.py_func))     # fresh: cached code has no asm
    for k in kernels:
        asm = k.inspect_asm(k.signatures[0]).lower()
        assert "mulsd" in asm
        assert "vfmadd" not in asm and "vfmsub" not in asm and "vfnmadd" not in asm and "vfnmsub" not in asm


def test_fallback_without_numba_is_math_hypot():
    """``SITL_NO_NUMBA=1``: the kernels call these wrappers, i.e. CPython's own functions."""
    if os.environ.get("SITL_NO_NUMBA", "") not in ("", "0"):
        assert not traj_kernel.JITABLE
    for x, y in ((3.0, 4.0), (1e-310, 5e-324), (math.inf, math.nan), (0.1, 0.2)):
        assert _bits(eh.hypot(x, y)) == _bits(math.hypot(x, y))
