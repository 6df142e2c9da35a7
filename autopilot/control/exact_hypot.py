"""CPython 3.11's ``math.hypot`` and ``math.dist`` for numba kernels, bit for bit.

CPython does not call libm's ``hypot``: ``math.hypot`` and ``math.dist`` share ``vector_norm``
(``Modules/mathmodule.c``), which scales by a power of two (``frexp`` / ``ldexp``), squares each scaled component
exactly with Veltkamp's splitting (``2**27 + 1``), accumulates the squares in three compensated sums and applies
one differential correction after the square root; when the largest component's exponent is below -1023 it
divides by that component instead.  numba's ``math.hypot`` is libm's, which rounds differently for about 0.6 % of
random pairs.  :func:`vector_norm2` / :func:`vector_norm3` are that algorithm written on scalars (3.11.7's
variant: Veltkamp splitting, no ``fma``); compiled without fastmath, numba keeps every operation in source order
and contracts nothing into fused multiply-adds, so the compiled forms give CPython's doubles
(``tests/unit/test_exact_hypot.py`` compares bit patterns on more than 10**6 random and edge pairs).

Kernels call :func:`hypot`, :func:`hypot3` and :func:`dist3`: in Python they are ``math.hypot`` / ``math.dist``
themselves (a thin wrapper); :func:`install` registers numba overloads that make compiled callers use the port.
"""
from __future__ import annotations

import math

__all__ = ["hypot", "hypot3", "dist3", "vector_norm2", "vector_norm3", "install"]

_T27 = 134217729.0              # 2**27 + 1: Veltkamp's splitting constant
_INSTALLED: list = []


def hypot(x: float, y: float) -> float:
    """``math.hypot(x, y)`` (compiled callers: :func:`vector_norm2`, the same doubles).

    Parameters
    ----------
    x, y : float
        Components (any unit).

    Returns
    -------
    float
        The Euclidean norm, same unit.
    """
    return math.hypot(x, y)


def hypot3(x: float, y: float, z: float) -> float:
    """``math.hypot(x, y, z)`` (compiled callers: :func:`vector_norm3`).

    Parameters
    ----------
    x, y, z : float
        Components (any unit).

    Returns
    -------
    float
        The Euclidean norm, same unit.
    """
    return math.hypot(x, y, z)


def dist3(px: float, py: float, pz: float, qx: float, qy: float, qz: float) -> float:
    """``math.dist((px, py, pz), (qx, qy, qz))`` (compiled callers: :func:`vector_norm3` of the differences).

    Parameters
    ----------
    px, py, pz, qx, qy, qz : float
        The two points (any unit).

    Returns
    -------
    float
        Their distance, same unit.
    """
    return math.dist((px, py, pz), (qx, qy, qz))


def _split(x):
    """Veltkamp's split: (hi, lo) with hi + lo == x, hi with 26 significant bits."""
    t = x * _T27
    hi = t - (t - x)
    return hi, x - hi


def _norm_scaled(n, x0, x1, x2, mx):
    """``vector_norm`` for ``n`` (2 or 3) finite non-negative components, ``mx`` their maximum (> 0)."""
    _, max_e = math.frexp(mx)
    if max_e < -1023:           # ldexp(1.0, -max_e) would overflow: divide by the maximum
        csum, frac1 = 1.0, 0.0
        for i in range(n):
            x = x0 if i == 0 else (x1 if i == 1 else x2)
            x /= mx
            x = x * x
            oldcsum = csum
            csum += x
            frac1 += (oldcsum - csum) + x
        return mx * math.sqrt(csum - 1.0 + frac1)
    scale = math.ldexp(1.0, -max_e)
    csum, frac1, frac2, frac3 = 1.0, 0.0, 0.0, 0.0
    for i in range(n):
        x = x0 if i == 0 else (x1 if i == 1 else x2)
        x *= scale
        hi, lo = _split(x)
        x = hi * hi
        oldcsum = csum
        csum += x
        frac1 += (oldcsum - csum) + x
        x = 2.0 * hi * lo
        oldcsum = csum
        csum += x
        frac2 += (oldcsum - csum) + x
        frac3 += lo * lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2 + frac3))
    hi, lo = _split(h)
    x = -hi * hi
    oldcsum = csum
    csum += x
    frac1 += (oldcsum - csum) + x
    x = -2.0 * hi * lo
    oldcsum = csum
    csum += x
    frac2 += (oldcsum - csum) + x
    x = -lo * lo
    oldcsum = csum
    csum += x
    frac3 += (oldcsum - csum) + x
    x = csum - 1.0 + (frac1 + frac2 + frac3)
    h += x / (2.0 * h)          # differential correction
    return h / scale


def vector_norm2(x: float, y: float) -> float:
    """CPython 3.11's ``math.hypot(x, y)`` written out (``math_hypot`` + ``vector_norm``).

    Parameters
    ----------
    x, y : float
        Components (any unit; inf and NaN as CPython treats them: inf wins over NaN).

    Returns
    -------
    float
        The Euclidean norm, CPython's rounding.
    """
    x, y = abs(x), abs(y)
    found_nan = x != x or y != y
    mx = 0.0
    if x > mx:
        mx = x
    if y > mx:
        mx = y
    if math.isinf(mx):
        return mx
    if found_nan:
        return math.nan
    if mx == 0.0:
        return mx
    return _norm_scaled(2, x, y, 0.0, mx)


def vector_norm3(x: float, y: float, z: float) -> float:
    """CPython 3.11's ``math.hypot(x, y, z)`` written out (also ``math.dist`` of 3-D points: the differences).

    Parameters
    ----------
    x, y, z : float
        Components (any unit).

    Returns
    -------
    float
        The Euclidean norm, CPython's rounding.
    """
    x, y, z = abs(x), abs(y), abs(z)
    found_nan = x != x or y != y or z != z
    mx = 0.0
    if x > mx:
        mx = x
    if y > mx:
        mx = y
    if z > mx:
        mx = z
    if math.isinf(mx):
        return mx
    if found_nan:
        return math.nan
    if mx == 0.0:
        return mx
    return _norm_scaled(3, x, y, z, mx)


def install() -> None:
    """Register the numba overloads of :func:`hypot`, :func:`hypot3`, :func:`dist3` (once; imports numba).

    Call before compiling a kernel that uses them; loading such a kernel from numba's disk cache does not need it.
    """
    if _INSTALLED:
        return
    from numba.extending import overload, register_jitable
    for g in (_split, _norm_scaled, vector_norm2, vector_norm3):
        register_jitable(g)

    @overload(hypot, jit_options={"fastmath": False})
    def _ov_hypot(x, y):
        return lambda x, y: vector_norm2(x, y)

    @overload(hypot3, jit_options={"fastmath": False})
    def _ov_hypot3(x, y, z):
        return lambda x, y, z: vector_norm3(x, y, z)

    @overload(dist3, jit_options={"fastmath": False})
    def _ov_dist3(px, py, pz, qx, qy, qz):
        return lambda px, py, pz, qx, qy, qz: vector_norm3(px - qx, py - qy, pz - qz)

    _INSTALLED.append(True)
