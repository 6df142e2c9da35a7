"""VIBRATION's metric fold as one flat kernel over the kept IMU samples (numba-compiled when it is there).

:class:`~autopilot.mavlink.telemetry_px4.VibrationMetric` keeps every control tick's IMU sample (six floats,
flat) and folds them into PX4's three metrics when the metrics are read or every 256 samples.  Per sample,
after the first ever: the norms of the change of specific force and of the rate, and of the cross product of
consecutive rates, each low-passed 0.99 / 0.01 (PX4 ``vehicle_imu``).  The squares are ``pow(d, 2.0)``
(CPython's ``d ** 2`` calls the C library's ``pow``, which differs from ``d * d`` in the last bit for about
one value in a thousand): the exponent is an argument of the kernel (``two``), so the compiled form calls the
same ``pow`` too (a constant exponent would let LLVM rewrite it into a multiplication).

One source serves both paths, as :mod:`autopilot.estimation.ekf_kernel` does: :func:`compiled` builds
``numba.njit(cache=True)`` of :func:`fold_samples` (no fastmath: IEEE arithmetic in source order, no fused
multiply-adds), the fallback (``SITL_NO_NUMBA=1`` or no numba) calls the very same function on Python lists.
Both give the doubles of the former per-sample Python code, bit for bit (tests/unit/test_vibration_metric.py).
"""
from __future__ import annotations

import math

from autopilot.estimation.ekf_kernel import JITABLE, numba_default  # noqa: F401  (the shared switch)
from autopilot.numba_cache import cache_index_exists, entry_point  # noqa: F401  (entry_point: the fold's caller,
# after its first call: numba's dispatcher costs ~100 us per fold from cold caches, its entry point ~4 us)

_COMPILED: dict = {}

#: length of the fold's state: accel, gyro and coning metrics, a has-last flag (0.0 / 1.0), the last sample (6)
STATE_LEN = 10


def fold_samples(buf, n, state, two):
    """Fold ``n`` IMU samples into the vibration metrics, in order.

    Parameters
    ----------
    buf : sequence of float
        The samples, flat: ``ax, ay, az, gx, gy, gz`` per sample (specific force m/s^2, rate rad/s, body FRD);
        at least ``6 n`` values.
    n : int
        Number of samples in ``buf``.
    state : sequence of float, length :data:`STATE_LEN` (written)
        ``[accel metric m/s^2, gyro metric rad/s, coning metric rad^2/s^2, has-last flag, last sample (6)]``.
    two : float
        2.0: the exponent of the squares (an argument, so the compiled form calls ``pow`` as CPython does).

    Returns
    -------
    int
        ``n``.
    """
    acc = state[0]
    gyr = state[1]
    con = state[2]
    k = 0
    if state[3] == 0.0:
        if n == 0:
            return n
        k = 1                              # the first sample ever: nothing to compare with yet
        ax0, ay0, az0, gx0, gy0, gz0 = buf[0], buf[1], buf[2], buf[3], buf[4], buf[5]
    else:
        ax0, ay0, az0, gx0, gy0, gz0 = state[4], state[5], state[6], state[7], state[8], state[9]
    sqrt = math.sqrt
    for i in range(k, n):
        j = 6 * i
        ax, ay, az, gx, gy, gz = buf[j], buf[j + 1], buf[j + 2], buf[j + 3], buf[j + 4], buf[j + 5]
        acc = 0.99 * acc + 0.01 * sqrt((ax - ax0) ** two + (ay - ay0) ** two + (az - az0) ** two)
        gyr = 0.99 * gyr + 0.01 * sqrt((gx - gx0) ** two + (gy - gy0) ** two + (gz - gz0) ** two)
        c0 = gy0 * gz - gz0 * gy
        c1 = gz0 * gx - gx0 * gz
        c2 = gx0 * gy - gy0 * gx
        con = 0.99 * con + 0.01 * sqrt(c0 * c0 + c1 * c1 + c2 * c2)
        ax0, ay0, az0, gx0, gy0, gz0 = ax, ay, az, gx, gy, gz
    state[0] = acc
    state[1] = gyr
    state[2] = con
    state[3] = 1.0
    state[4] = ax0
    state[5] = ay0
    state[6] = az0
    state[7] = gx0
    state[8] = gy0
    state[9] = gz0
    return n


def compiled():
    """The numba-compiled :func:`fold_samples` (built once per process, cached on disk).

    Returns
    -------
    numba dispatcher
        Takes a float64 array ``buf``, an int ``n``, a float64 array ``state`` and the float ``two``.

    Raises
    ------
    RuntimeError
        numba is not installed.
    """
    if not JITABLE:
        raise RuntimeError("numba is not installed: the vibration fold runs in Python")
    f = _COMPILED.get("fold_samples")
    if f is None:
        from numba import njit
        f = _COMPILED["fold_samples"] = njit(cache=True)(fold_samples)
    return f


def warm_up() -> None:
    """Compile :func:`compiled` (or load it from numba's disk cache) with the argument types the metric passes.

    One call on scratch arrays (for a cold cache, e.g. in the simulator's start-up child process beside
    :func:`autopilot.estimation.ekf_kernel.warm_up`).

    Raises
    ------
    RuntimeError
        numba is not installed.
    """
    import numpy as np
    compiled()(np.zeros(6), 1, np.zeros(STATE_LEN), 2.0)


def cache_warm() -> bool:
    """True when numba's on-disk index of the compiled fold exists (a previous run compiled it: loading is quick).

    Returns
    -------
    bool
        False on a cold cache, without numba, or when this numba's cache internals are not the known ones.
    """
    if not JITABLE:
        return False
    return cache_index_exists(compiled())
