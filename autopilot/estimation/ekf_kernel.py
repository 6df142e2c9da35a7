"""The EKF's covariance prediction ``P = F P F^T + Q`` on F's block structure (numba-compiled when it is there).

The error-state transition ``F = I + A dt`` (:mod:`autopilot.estimation.ekf`) has at most seven non-zeros per
row: the identity, ``-R dt`` in ``F[0:3, 9:12]`` and ``F[3:6, 12:15]``, ``skew(a) dt`` in ``F[3:6, 0:3]``
(zero diagonal) and ``I dt`` in ``F[6:9, 3:6]``.  :func:`predict_covariance` forms ``F P`` and ``(F P) F^T``
over those non-zeros only (about 800 multiply-adds instead of 2 x 3375), in ascending column order, then
symmetrises (``(G + G^T) / 2``) and adds ``q dt^2`` to the diagonal -- the operations of the former dense
``F @ P @ F.T`` path except the summation: numpy's ``@`` goes to the BLAS, whose order and fused
multiply-adds depend on the CPU's kernel, so the two agree to round-off, not bit for bit.

One source serves both paths, as :mod:`sitl.plant_kernel` does: :func:`compiled` builds
``numba.njit(cache=True)`` of it (no fastmath: IEEE arithmetic in source order, no contraction into fused
multiply-adds), the fallback (``SITL_NO_NUMBA=1`` in the environment, or no numba) calls the very
same function on flat Python lists.  Both give the same doubles bit for bit (tests/unit/test_ekf_kernel.py).
Only indexing, ``+ - *`` and comparisons are used.
"""
from __future__ import annotations

import importlib.util
import math
import os

import numpy as np

from autopilot.estimation.ekf_strapdown_kernel import NS, strapdown_kernel
from autopilot.numba_cache import cache_index_exists

#: True when numba is installed (it is imported only when :func:`compiled` is first called).
JITABLE = importlib.util.find_spec("numba") is not None


def numba_default() -> bool:
    """Whether a new :class:`~autopilot.estimation.ekf.EkfEstimator` runs the compiled kernel by default.

    Returns
    -------
    bool
        True when numba is installed and ``SITL_NO_NUMBA`` (read now, the switch the simulator's kernels
        obey) is unset, empty or "0".
    """
    return JITABLE and os.environ.get("SITL_NO_NUMBA", "") in ("", "0")

_COMPILED: dict = {}

N = 15
N2 = N * N


def compiled():
    """The numba-compiled :func:`predict_covariance` (built once per process, cached on disk).

    Returns
    -------
    numba dispatcher

    Raises
    ------
    RuntimeError
        numba is not installed.
    """
    return _jit("predict_covariance", predict_covariance)


def compiled_step():
    """The numba-compiled covariance step (built once per process, cached on disk): :func:`predict_step` with the
    work buffer and the constant vectors packed into one array (one array argument instead of four: numba's
    dispatch costs ~0.3 us per array argument).

    Signature ``step(P2, out2, K, qw, qx, qy, qz, a_n, a_e, a_d, dt, check) -> int``; ``K`` is a float64 array of
    :data:`NK` = 270: the work buffer (225), ``q`` (15), ``vmin`` (15), ``vmax`` (15) (:func:`pack_constants`).
    :func:`predict_covariance` and :func:`check_covariance` are registered with numba (``register_jitable``) so
    the compiled step calls them compiled; called from Python they stay Python.

    Returns
    -------
    numba dispatcher

    Raises
    ------
    RuntimeError
        numba is not installed.
    """
    return _jit("predict_step_packed", _step, predict_covariance, check_covariance)


def compiled_strapdown():
    """The numba-compiled :func:`autopilot.estimation.ekf_strapdown_kernel.strapdown_kernel` (once per process,
    cached on disk).

    Returns
    -------
    numba dispatcher

    Raises
    ------
    RuntimeError
        numba is not installed.
    """
    return _jit("strapdown_kernel", strapdown_kernel)


#: Length of the compiled step's packed array: work buffer, process noise, variance floors, ceilings.
NK = N2 + 3 * N


def pack_constants(q, vmin, vmax) -> np.ndarray:
    """The packed array ``K`` of the compiled step (:func:`compiled_step`): work buffer, then ``q``, ``vmin``, ``vmax``.

    Parameters
    ----------
    q : sequence of 15 float
        Process noise added to the diagonal, SI units squared (rewrite ``K[225:240]`` when it changes).
    vmin, vmax : sequences of 15 float
        Variance floors and divergence ceilings, SI units squared.

    Returns
    -------
    numpy.ndarray, shape (270,)
    """
    K = np.zeros(NK)
    K[N2:N2 + N] = q
    K[N2 + N:N2 + 2 * N] = vmin
    K[N2 + 2 * N:] = vmax
    return K


def _jit(name: str, fn, *callees):
    """``njit(cache=True)(fn)``, built once per process under ``name``; ``callees`` are registered with numba
    (``register_jitable``) first, so the compiled ``fn`` calls them compiled."""
    if not JITABLE:
        raise RuntimeError("numba is not installed: the EKF kernel runs in Python")
    f = _COMPILED.get(name)
    if f is None:
        from numba import njit
        from numba.extending import register_jitable
        for g in callees:
            register_jitable(g)
        f = _COMPILED[name] = njit(cache=True)(fn)
    return f


def _step(P2, out2, K, qw, qx, qy, qz, a_n, a_e, a_d, dt, check):
    """:func:`predict_step`'s compiled form: the same kernels on flat views of the 15x15 arrays and of ``K``."""
    of = out2.reshape(N2)
    predict_covariance(np.ascontiguousarray(P2).reshape(N2), K[:N2], of, K[N2:N2 + N], qw, qx, qy, qz, a_n, a_e,
                       a_d, dt)
    if check:
        return check_covariance(of, K[N2 + N:N2 + 2 * N], K[N2 + 2 * N:])
    return 0


def predict_step(P2, W, out2, q, qw, qx, qy, qz, a_n, a_e, a_d, dt, check, vmin, vmax):
    """:func:`predict_covariance` on 15x15 arrays, then (``check``) :func:`check_covariance` -- in Python.

    The compiled form (:func:`compiled_step`) does the same without the Python-level array reshapes (and takes
    ``W``, ``q``, ``vmin``, ``vmax`` packed into one array).

    Parameters
    ----------
    P2 : numpy.ndarray, shape (15, 15)
        Covariance before the prediction.
    W : numpy.ndarray or list, 225
        Work buffer.
    out2 : numpy.ndarray, shape (15, 15)
        The predicted covariance (written).
    q, qw, qx, qy, qz, a_n, a_e, a_d, dt
        As :func:`predict_covariance`.
    check : bool
        Check the variances' floors and ceilings (:func:`check_covariance`).
    vmin, vmax : sequences of 15 float
        Variance floors and divergence ceilings.

    Returns
    -------
    int
        :func:`check_covariance`'s code (0 when not checked).
    """
    out = [0.0] * N2
    predict_covariance(P2.ravel().tolist(), W, out, q, qw, qx, qy, qz, a_n, a_e, a_d, dt)
    code = check_covariance(out, vmin, vmax) if check else 0
    out2[:, :] = np.array(out).reshape(N, N)
    return code


def check_covariance(P, vmin, vmax):
    """Variance floors and divergence ceilings of a predicted covariance (the floors applied in place).

    Parameters
    ----------
    P : flat mutable sequence of 225 float
        Covariance, row-major.
    vmin, vmax : sequences of 15 float
        Per-state variance floor and ceiling (``VAR_MIN``, ``VAR_DIVERGED``), SI units squared.

    Returns
    -------
    int
        0: every variance strictly inside its bounds; 1: some at or below the floor (those strictly below
        were set to it); 2: diverged (a non-finite entry, or a variance at or above its ceiling).
    """
    ok = True
    for i in range(N):
        d = P[i * (N + 1)]
        if not (d > vmin[i] and d < vmax[i]):
            ok = False
    if ok:
        return 0
    for k in range(N2):
        if not math.isfinite(P[k]):
            return 2
    for i in range(N):
        if P[i * (N + 1)] >= vmax[i]:
            return 2
    for i in range(N):
        ii = i * (N + 1)
        if P[ii] < vmin[i]:
            P[ii] = vmin[i]
    return 1


def predict_covariance(P, W, out, q, qw, qx, qy, qz, a_n, a_e, a_d, dt):
    """``out = sym(F P F^T) + diag(q)`` for the EKF's 15-state error transition over ``dt``.

    One straight-line function (about 90 lines): the two sparse products written out per block of F, so the
    Python fallback runs without calls inside its loops.

    Parameters
    ----------
    P : flat sequence of 225 float
        Covariance before the prediction, row-major (error-state order theta, v, p, bg, ba; SI units squared).
    W : flat mutable sequence of 225 float
        Work buffer (``F P`` is left in it).
    out : flat mutable sequence of 225 float
        The predicted covariance, row-major (written; exactly symmetric).
    q : sequence of 15 float
        Process noise added to the diagonal (``EKF2_*_NOISE^2 dt^2``), SI units squared.
    qw, qx, qy, qz : float
        Nominal attitude, body FRD -> NED, unit quaternion (w, x, y, z).
    a_n, a_e, a_d : float
        Mean specific force over the interval, NED, m/s^2 (gravity not added).
    dt : float
        Prediction interval, s.
    """
    # R(q) as autopilot.frames.quat_to_dcm, then the entries of F that change (as the former F.put)
    ndt = -dt
    m0 = (1 - 2 * (qy * qy + qz * qz)) * ndt
    m1 = (2 * (qx * qy - qw * qz)) * ndt
    m2 = (2 * (qx * qz + qw * qy)) * ndt
    m3 = (2 * (qx * qy + qw * qz)) * ndt
    m4 = (1 - 2 * (qx * qx + qz * qz)) * ndt
    m5 = (2 * (qy * qz - qw * qx)) * ndt
    m6 = (2 * (qx * qz - qw * qy)) * ndt
    m7 = (2 * (qy * qz + qw * qx)) * ndt
    m8 = (1 - 2 * (qx * qx + qy * qy)) * ndt
    s01 = a_d * dt
    s02 = -a_e * dt
    s10 = -a_d * dt
    s12 = a_n * dt
    s20 = a_e * dt
    s21 = -a_n * dt
    # W = F P, column by column (each sum over F's non-zeros of the row, ascending k)
    for j in range(N):
        p9 = P[135 + j]
        p10 = P[150 + j]
        p11 = P[165 + j]
        p12 = P[180 + j]
        p13 = P[195 + j]
        p14 = P[210 + j]
        p0 = P[j]
        p1 = P[15 + j]
        p2 = P[30 + j]
        p3 = P[45 + j]
        p4 = P[60 + j]
        p5 = P[75 + j]
        W[j] = p0 + m0 * p9 + m1 * p10 + m2 * p11
        W[15 + j] = p1 + m3 * p9 + m4 * p10 + m5 * p11
        W[30 + j] = p2 + m6 * p9 + m7 * p10 + m8 * p11
        W[45 + j] = s01 * p1 + s02 * p2 + p3 + m0 * p12 + m1 * p13 + m2 * p14
        W[60 + j] = s10 * p0 + s12 * p2 + p4 + m3 * p12 + m4 * p13 + m5 * p14
        W[75 + j] = s20 * p0 + s21 * p1 + p5 + m6 * p12 + m7 * p13 + m8 * p14
        W[90 + j] = dt * p3 + P[90 + j]
        W[105 + j] = dt * p4 + P[105 + j]
        W[120 + j] = dt * p5 + P[120 + j]
        for r in range(135, N2, N):
            W[r + j] = P[r + j]
    # out = W F^T, row by row (each sum over F's non-zeros of the column's row, ascending k)
    for i in range(0, N2, N):
        w0 = W[i]
        w1 = W[i + 1]
        w2 = W[i + 2]
        w9 = W[i + 9]
        w10 = W[i + 10]
        w11 = W[i + 11]
        w12 = W[i + 12]
        w13 = W[i + 13]
        w14 = W[i + 14]
        w3 = W[i + 3]
        w4 = W[i + 4]
        w5 = W[i + 5]
        out[i] = w0 + w9 * m0 + w10 * m1 + w11 * m2
        out[i + 1] = w1 + w9 * m3 + w10 * m4 + w11 * m5
        out[i + 2] = w2 + w9 * m6 + w10 * m7 + w11 * m8
        out[i + 3] = w1 * s01 + w2 * s02 + w3 + w12 * m0 + w13 * m1 + w14 * m2
        out[i + 4] = w0 * s10 + w2 * s12 + w4 + w12 * m3 + w13 * m4 + w14 * m5
        out[i + 5] = w0 * s20 + w1 * s21 + w5 + w12 * m6 + w13 * m7 + w14 * m8
        out[i + 6] = w3 * dt + W[i + 6]
        out[i + 7] = w4 * dt + W[i + 7]
        out[i + 8] = w5 * dt + W[i + 8]
        for c in range(9, N):
            out[i + c] = W[i + c]
    # symmetrise ((G + G^T) / 2, exact on the diagonal) and add the process noise
    for i in range(N):
        ii = i * (N + 1)
        out[ii] = (out[ii] + out[ii]) * 0.5 + q[i]
        for j in range(i + 1, N):
            a = i * N + j
            b = j * N + i
            v = (out[a] + out[b]) * 0.5
            out[a] = v
            out[b] = v


def warm_up() -> None:
    """Compile the EKF's kernels (or load them from numba's disk cache) with the argument types the EKF passes.

    The covariance step (:func:`compiled_step`) and the nominal-state strapdown
    (:func:`compiled_strapdown`): one call each on scratch arrays;
    nothing of a filter is touched.  On a cold cache the vehicle shell runs this in a child process
    (:class:`sitl.kernel_warm_up.EkfKernelWarmUp`) while the vehicle starts and flies its first seconds on the
    Python forms; when the child is done the EKF loads the compiled kernels from the cache.

    Raises
    ------
    RuntimeError
        numba is not installed.
    """
    from .ekf_constants import VAR_DIVERGED, VAR_MIN
    f = compiled_step()
    f(np.eye(N), np.empty((N, N)), pack_constants(np.zeros(N), VAR_MIN, VAR_DIVERGED), 1.0, 0.0, 0.0, 0.0, 0.0, 0.0,
      -9.8, 0.004, True)
    S = np.zeros(NS)
    S[0] = 1.0
    compiled_strapdown()(S, 0.0, 0.0, -9.8, 0.0, 0.0, 0.0, 0.004)


def cache_warm() -> bool:
    """True when numba's on-disk indexes of both EKF kernels exist (a previous run compiled them: loading is quick).

    Returns
    -------
    bool
        False on a cold cache, without numba, or when this numba's cache internals are not the known ones.
    """
    if not JITABLE:
        return False
    return cache_index_exists(compiled_step()) and cache_index_exists(compiled_strapdown())
