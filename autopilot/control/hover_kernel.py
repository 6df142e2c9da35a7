"""The hover-thrust filter's step as one flat kernel (numba-compiled when it is there).

:meth:`HoverThrustEstimator._estimate <autopilot.control.hover_thrust.HoverThrustEstimator._estimate>` keeps its
bookkeeping (the validity hysteresis, the status record) and hands the arithmetic to :func:`hte_step`: PX4's
``ZeroOrderHoverThrustEkf`` predict, the speed-dependent measurement-noise scale, the gated fusion of one vertical
acceleration, the residual and test-ratio low-passes and the measurement-noise learning, the expressions of the
former method in their order.  ``math.hypot`` is :func:`autopilot.control.exact_hypot.hypot` (CPython's algorithm
when compiled).  One source serves both paths (:func:`kernel`): ``numba.njit(cache=True)``, explicit signature, no
fastmath, or the function itself (``SITL_NO_NUMBA=1``, no numba); the same doubles
(``tests/unit/test_hover_thrust_inline.py`` against the layered filter, both forms).  It belongs to the control
kernels' family (:func:`autopilot.control.inner_step.warm_up` compiles it; a cold cache flies the Python form).
"""
from __future__ import annotations

import math

from autopilot.constants import GRAVITY_M_S2 as G
from autopilot.control import exact_hypot, inner_kernel
from autopilot.control.exact_hypot import hypot
from autopilot.numba_cache import lazy_njit

_COMPILED: dict = {}
_LPF_TC_S = 1.0                 # residual / signed test-ratio low-pass time constant, s (hover_thrust's)
_NOISE_LEARNING_TC_S = 2.0      # measurement-variance learning time constant, s (hover_thrust's)


def hte_step(dt, vel0, vel1, vel2, acc_z_up, thrust_up, pvar, state_var, vz_thr, vxy_thr, th, acc_var, gate, lo,
             hi, signed_ratio_lpf, residual_lpf):
    """One filter step: predict over ``dt``, fuse one vertical acceleration (gated), the low-passes.

    Parameters
    ----------
    dt : float
        Time since the previous step, s.
    vel0, vel1, vel2 : float
        Velocity estimate, NED, m/s.
    acc_z_up : float
        Vertical kinematic acceleration, up positive, m/s^2.
    thrust_up : float
        Allocated collective thrust projected on the vertical, up positive, normalised.
    pvar : float
        Process noise variance ``HTE_HT_NOISE^2``, (normalised thrust / s)^2.
    state_var : float
        State variance before the step, normalised thrust^2.
    vz_thr, vxy_thr : float
        ``HTE_VZ_THR``, ``HTE_VXY_THR``, m/s.
    th : float
        Hover thrust before the step, normalised.
    acc_var : float
        Learnt measurement variance, (m/s^2)^2.
    gate : float
        ``HTE_ACC_GATE``, standard deviations.
    lo, hi : float
        State limits, normalised thrust.
    signed_ratio_lpf, residual_lpf : float
        The low-passed signed test ratio and residual (m/s^2) before the step.

    Returns
    -------
    tuple of 9 float
        (hover thrust, state variance, measurement-noise scale, innovation m/s^2, its variance (m/s^2)^2, test
        ratio, residual low-pass m/s^2, signed test-ratio low-pass, measurement variance (m/s^2)^2).
    """
    sv = state_var + pvar * dt * dt                             # ekf.predict(dt)
    coeff_z = abs(vel2) - vz_thr + 1.0                          # max(c, 1.0), max(coeff_xy, coeff_z) as conditionals
    coeff_z = 1.0 if 1.0 > coeff_z else coeff_z
    coeff_xy = hypot(vel0, vel1) - vxy_thr + 1.0
    coeff_xy = 1.0 if 1.0 > coeff_xy else coeff_xy
    scale = coeff_z if coeff_z > coeff_xy else coeff_xy
    acc_var_scale = scale * scale
    # ekf.fuse_acc_z(acc_z_up, thrust_up)
    h = -G * thrust_up / (th * th)
    r = acc_var * acc_var_scale
    v = h * sv * h + r
    innov_var = r if r > v else v
    innov = acc_z_up - (G * thrust_up / th - G)
    k = sv * h / innov_var
    ratio = innov * innov / (gate * gate * innov_var)
    residual = innov
    if ratio < 1.0:
        v = th + k * innov
        th = lo if v < lo else (hi if v > hi else v)
        v = (1.0 - k * h) * sv
        sv = 1e-10 if v < 1e-10 else (1.0 if v > 1.0 else v)
        residual = acc_z_up - (G * thrust_up / th - G)
    elif abs(signed_ratio_lpf) > 0.2:
        sv = sv + 1e3 * pvar * dt * dt
    signed_ratio = math.copysign(ratio, innov) if innov != 0.0 else 0.0
    alpha = dt / (_LPF_TC_S + dt)
    lpf = (1.0 - alpha) * residual_lpf + alpha * residual
    c = -1.0 if signed_ratio < -1.0 else (1.0 if signed_ratio > 1.0 else signed_ratio)
    srl = (1.0 - alpha) * signed_ratio_lpf + alpha * c
    beta = dt / (_NOISE_LEARNING_TC_S + dt)
    res = residual - lpf
    v = (1.0 - beta) * acc_var + beta * (res * res + h * sv * h)
    acc_var = 1.0 if v < 1.0 else (400.0 if v > 400.0 else v)
    return th, sv, acc_var_scale, innov, innov_var, ratio, lpf, srl, acc_var


def kernel(compiled: bool):
    """:func:`hte_step`, numba-compiled (built once per process, cached on disk) or as it is.

    Parameters
    ----------
    compiled : bool
        True: the compiled form (needs numba, ``SITL_NO_NUMBA`` unset); False: the Python function.

    Returns
    -------
    callable
        The kernel.

    Raises
    ------
    RuntimeError
        ``compiled`` without numba.
    """
    if not compiled:
        return hte_step

    def sig():
        from numba import types
        return types.UniTuple(types.float64, 9)(*([types.float64] * 17))
    return lazy_njit(_COMPILED, hte_step, inner_kernel.JITABLE, "hover-thrust", sig, before=exact_hypot.install)


_ENTRY: dict = {}               # kernel(compiled)'s entry point by the flag


def entry(compiled: bool):
    """:func:`kernel`'s form called through its entry point (:func:`autopilot.control.inner_kernel.entry_point`).

    Parameters
    ----------
    compiled : bool
        The compiled form (True) or the Python function (False).

    Returns
    -------
    callable
        The kernel (compiled: without the dispatcher's type resolution; the same machine code).
    """
    k = _ENTRY.get(compiled)
    if k is None:
        k = _ENTRY[compiled] = inner_kernel.entry_point(kernel(compiled))
    return k
