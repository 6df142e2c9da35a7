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
import os

import numpy as np

from autopilot.estimation.ekf_history import push_history
from autopilot.estimation.ekf_mag import heading_sample
from autopilot.estimation.ekf_covariance import (_predict, check_covariance, predict_covariance, propagate_predict,
                                                 variance_outputs)
from autopilot.estimation.ekf_strapdown_kernel import (NS, _clamp, inject_kernel, kernel_outputs, kernel_state,
                                                       sample_motion, strapdown_kernel, strapdown_outputs)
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
    :data:`NK` = 272: the work buffer (225), ``q`` (15), ``vmin`` (15), ``vmax`` (15), two accuracy requirements
    (:func:`pack_constants`).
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
    """The numba-compiled :func:`autopilot.estimation.ekf_strapdown_kernel.strapdown_outputs` (the strapdown and its
    results as Python values; once per process, cached on disk).

    Returns
    -------
    numba dispatcher

    Raises
    ------
    RuntimeError
        numba is not installed.
    """
    return _jit("strapdown_outputs", strapdown_outputs, sample_motion, strapdown_kernel, kernel_outputs, push_history)


def compiled_propagation():
    """The numba-compiled :func:`autopilot.estimation.ekf_covariance.propagate_predict` (once per process, cached
    on disk): the strapdown and the covariance step of a prediction tick in one call.

    Returns
    -------
    numba dispatcher

    Raises
    ------
    RuntimeError
        numba is not installed.
    """
    return _jit("propagate_predict", propagate_predict, sample_motion, strapdown_kernel, kernel_outputs, push_history,
                _predict, variance_outputs, predict_covariance, check_covariance)


def compiled_inject():
    """The numba-compiled :func:`autopilot.estimation.ekf_strapdown_kernel.inject_kernel` (the error injection after
    a measurement update; once per process, cached on disk).

    Returns
    -------
    numba dispatcher

    Raises
    ------
    RuntimeError
        numba is not installed.
    """
    return _jit("inject_kernel", inject_kernel, kernel_state, _clamp)


def compiled_heading():
    """The numba-compiled :func:`autopilot.estimation.ekf_mag.heading_sample` (a magnetometer sample's heading
    innovation; once per process, cached on disk).

    Returns
    -------
    numba dispatcher

    Raises
    ------
    RuntimeError
        numba is not installed.
    """
    return _jit("heading_sample", heading_sample)


#: Length of the compiled step's packed array: work buffer, process noise, variance floors, ceilings, then the two
#: accuracy requirements of the status's covariance test (``EKF2_REQ_EPH``, ``EKF2_REQ_EPV``, m).
NK = N2 + 3 * N + 2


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
    numpy.ndarray, shape (272,)
        (the last two: the status's accuracy requirements, m; set to the parameters' defaults)
    """
    K = np.zeros(NK)
    K[N2:N2 + N] = q
    K[N2 + N:N2 + 2 * N] = vmin
    K[N2 + 2 * N:N2 + 3 * N] = vmax
    K[N2 + 3 * N:] = (3.0, 5.0)        # (the parameters' defaults; the filter writes its own)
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
        return check_covariance(of, K[N2 + N:N2 + 2 * N], K[N2 + 2 * N:N2 + 3 * N])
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


def _filter_args() -> dict:
    """Example arguments of the four kernels the filter calls, by kernel name: the types every call of the filter
    passes (C-contiguous float64 arrays, ``int`` times and counts, ``float`` samples, a ``bool`` check flag); one
    strapdown buffer shared by all four, as :func:`warm_up` calls them in this order."""
    from .ekf_constants import VAR_DIVERGED, VAR_MIN
    S = np.zeros(NS)
    S[0] = 1.0
    return {"strapdown_outputs": (S, 4000, 0.0, 0.0, -9.8, 0.0, 0.0, 0.0, 0.004),
            "propagate_predict": (S, np.eye(N), np.empty((N, N)), pack_constants(np.zeros(N), VAR_MIN, VAR_DIVERGED),
                                  8000, 0.0, 0.0, -9.8, 0.0, 0.0, 0.0, 0.004, 0.008, True),
            "inject_kernel": (S, np.zeros((N, 1)), 0.4),
            "heading_sample": (S, 0.2, 0.0, 0.4, 0.0, 0.0, 0)}


def warm_up() -> None:
    """Compile the EKF's kernels (or load them from numba's disk cache) with the argument types the EKF passes.

    The four the filter calls: the nominal-state strapdown (:func:`compiled_strapdown`), the strapdown with the
    covariance step (:func:`compiled_propagation`), the error injection (:func:`compiled_inject`) and a
    magnetometer sample's heading innovation (:func:`compiled_heading`), one call each on scratch arrays
    (:func:`_filter_args`); nothing of a filter is touched.  On a cold cache the vehicle shell runs this in a child
    process (:class:`sitl.kernel_warm_up.EkfKernelWarmUp`) while the vehicle starts and flies its first seconds on
    the Python forms; when the child is done the EKF loads the compiled kernels from the cache.

    Raises
    ------
    RuntimeError
        numba is not installed.
    """
    a = _filter_args()
    compiled_strapdown()(*a["strapdown_outputs"])
    compiled_propagation()(*a["propagate_predict"])
    compiled_inject()(*a["inject_kernel"])
    compiled_heading()(*a["heading_sample"])


def cache_warm() -> bool:
    """True when numba's on-disk indexes of the EKF kernels exist (a previous run compiled them: loading is quick).

    Returns
    -------
    bool
        False on a cold cache, without numba, or when this numba's cache internals are not the known ones.
    """
    if not JITABLE:
        return False
    return (cache_index_exists(compiled_strapdown()) and cache_index_exists(compiled_propagation())
            and cache_index_exists(compiled_inject()) and cache_index_exists(compiled_heading()))
