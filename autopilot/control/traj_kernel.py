"""The trajectory's three-axis smoothing step as one flat kernel (numba-compiled when it is there).

:meth:`Trajectory._integrate <autopilot.control.trajectory.Trajectory._integrate>` plans each axis
(:meth:`~autopilot.control.velocity_smoothing.VelocitySmoothing.update_durations`), synchronises the shorter
axes to the longest (``update_durations_given_total_time``) and integrates them
(``update_traj``): :func:`integrate_axes` is that arithmetic on scalars, the methods' expressions in their
order.  One source serves both paths, as :mod:`autopilot.control.inner_kernel` does: :func:`kernel` returns
``numba.njit(cache=True)`` of it (explicit signature, no fastmath: IEEE arithmetic in source order, no fused
multiply-adds) or the function itself (``SITL_NO_NUMBA=1``, no numba); both give what the methods give, bit for
bit (tests/unit/test_traj_kernel.py).  Only ``+ - * /``, ``abs``, ``math.sqrt`` and comparisons are used.
"""
from __future__ import annotations

import importlib.util
import math
import os

from autopilot.numba_cache import lazy_njit

#: True when numba is installed and ``SITL_NO_NUMBA`` is unset, empty or "0" (read at import; as
#: :data:`autopilot.control.inner_kernel.JITABLE`).
JITABLE = importlib.util.find_spec("numba") is not None and os.environ.get("SITL_NO_NUMBA", "") in ("", "0")

_EPS = 1.1920929e-07
_COMPILED: dict = {}


def _sgn(x):
    """Sign of ``x`` as an int (NaN: 0), ``(x > 0.0) - (x < 0.0)``."""
    return 1 if x > 0.0 else (-1 if x < 0.0 else 0)


def _plan(a0, v0, max_jerk, a_max, max_vel, vel_setpoint):
    """``VelocitySmoothing.update_durations``: returns (vel_sp, direction, t1, t2, t3)."""
    mv = max_vel
    m = vel_setpoint if vel_setpoint < mv else mv
    vel_sp = m if m > -mv else -mv
    vel = v0
    if abs(a0) > _EPS:
        j_zero = -_sgn(a0) * max_jerk
        t_zero = -a0 / j_zero
        vel = v0 + a0 * t_zero + 0.5 * j_zero * t_zero * t_zero
    x = vel_sp - vel
    direction = _sgn(x)
    if direction == 0:
        direction = _sgn(a0)
    if direction == 0:
        return vel_sp, 0, 0.0, 0.0, 0.0
    j1 = direction * max_jerk
    dv = vel_sp - v0
    delta = 2.0 * a0 * a0 + 4.0 * j1 * dv
    if delta < 0.0:
        t1 = 0.0
    else:
        sqrt_delta = math.sqrt(delta)
        t1_plus = (-a0 + 0.5 * sqrt_delta) / j1
        t1_minus = (-a0 - 0.5 * sqrt_delta) / j1
        t3_plus = a0 / j1 + t1_plus
        t3_minus = a0 / j1 + t1_minus
        t1 = 0.0
        if t1_plus >= 0.0 and t3_plus >= 0.0:
            t1 = t1_plus
        elif t1_minus >= 0.0 and t3_minus >= 0.0:
            t1 = t1_minus
        accel_t1 = a0 + j1 * t1
        if accel_t1 > a_max:
            t1 = (a_max - a0) / j1
        elif accel_t1 < -a_max:
            t1 = (-a_max - a0) / j1
        if 0.0 > t1:
            t1 = 0.0
    t3 = a0 / j1 + t1
    if 0.0 > t3:
        t3 = 0.0
    den = a0 + j1 * t1
    t2 = 0.0
    if abs(den) > _EPS:
        t2 = (-0.5 * t1 * t1 * j1 - t1 * t3 * j1 - t1 * a0 + 0.5 * t3 * t3 * j1 - t3 * a0 + dv) / den
    t2 = t2 if not 0.0 > t2 else 0.0
    return vel_sp, direction, t1, t2, t3


def _plan_given_total(a0, v0, vel_sp, direction, max_jerk, a_max, t123):
    """``VelocitySmoothing.update_durations_given_total_time`` (direction non-zero): returns (t1, t2, t3)."""
    j1 = direction * max_jerk
    dv = vel_sp - v0
    b = j1 * t123 - a0
    delta = t123 * t123 * j1 * j1 + 2.0 * t123 * a0 * j1 - a0 * a0 - 4.0 * j1 * dv
    if delta < 0.0:
        t1 = 0.0
    else:
        sqrt_delta = math.sqrt(delta)
        den_inv = 1.0 / (2.0 * -j1)
        t1_plus = (-b + sqrt_delta) * den_inv
        t1_plus = t1_plus if not 0.0 > t1_plus else 0.0
        t1_minus = (-b - sqrt_delta) * den_inv
        t1_minus = t1_minus if not 0.0 > t1_minus else 0.0
        t3_plus = a0 / j1 + t1_plus
        t3_minus = a0 / j1 + t1_minus
        t1 = 0.0
        if t1_plus >= 0.0 and t3_plus >= 0.0 and t1_plus + t3_plus <= t123:
            t1 = t1_plus
        elif t1_minus >= 0.0 and t3_minus >= 0.0 and t1_minus + t3_minus <= t123:
            t1 = t1_minus
        accel_t1 = a0 + j1 * t1
        if accel_t1 > a_max:
            t1 = (a_max - a0) / j1
        elif accel_t1 < -a_max:
            t1 = (-a_max - a0) / j1
    t3 = a0 / j1 + t1
    t3 = t3 if not 0.0 > t3 else 0.0
    t2 = t123 - t1 - t3
    return t1, (t2 if not 0.0 > t2 else 0.0), t3


def _advance(a0, v0, x0, mj, d, t1, t2_, t3, t_rem):
    """``VelocitySmoothing.update_traj`` from the plan's start over ``t_rem``: returns (j, a, v, x)."""
    t = t1 if t1 < t_rem else t_rem
    jt = d * mj
    t2 = t * t
    j, a, v, x = jt, a0 + jt * t, v0 + a0 * t + 0.5 * jt * t2, x0 + v0 * t + 0.5 * a0 * t2 + jt * t2 * t / 6.0
    t_rem -= t
    if t_rem > 0.0:
        t = t2_ if t2_ < t_rem else t_rem
        jt = 0 * 0.0
        t2 = t * t
        j, a, v, x = jt, a + jt * t, v + a * t + 0.5 * jt * t2, x + v * t + 0.5 * a * t2 + jt * t2 * t / 6.0
        t_rem -= t
    if t_rem > 0.0:
        t = t3 if t3 < t_rem else t_rem
        jt = -d * mj
        t2 = t * t
        j, a, v, x = jt, a + jt * t, v + a * t + 0.5 * jt * t2, x + v * t + 0.5 * a * t2 + jt * t2 * t / 6.0
        t_rem -= t
    if t_rem > 0.0:
        t = t_rem
        jt = 0 * 0.0
        t2 = t * t
        a = 0.0
        j, a, v, x = jt, a + jt * t, v + a * t + 0.5 * jt * t2, x + v * t + 0.5 * a * t2 + jt * t2 * t / 6.0
    return j, a, v, x


def integrate_axes(a0, v0, x0, mj0, ma0, mv0, a1, v1, x1, mj1, ma1, mv1, a2, v2, x2, mj2, ma2, mv2,
                   vs0, vs1, vs2, dt_s, stretch):
    """Plan, synchronise and integrate the three axes (``Trajectory._integrate`` after its time stretch).

    Parameters
    ----------
    a0, v0, x0, mj0, ma0, mv0 : float
        North axis: acceleration (m/s^2), velocity (m/s), position (m), jerk, acceleration and velocity limits.
    a1, v1, x1, mj1, ma1, mv1 : float
        East axis, the same.
    a2, v2, x2, mj2, ma2, mv2 : float
        Down axis, the same.
    vs0, vs1, vs2 : float
        Velocity setpoints, NED, m/s.
    dt_s : float
        Step, s.
    stretch : float
        Clock factor of the horizontal axes in [0, 1] (the down axis runs at 1).

    Returns
    -------
    tuple
        Per axis (north, east, down): ``j, a, v, x, vel_sp, local_time, direction (int), t1, t2, t3``.
    """
    n_vs, n_d, n_t1, n_t2, n_t3 = _plan(a0, v0, mj0, ma0, mv0, vs0)
    e_vs, e_d, e_t1, e_t2, e_t3 = _plan(a1, v1, mj1, ma1, mv1, vs1)
    d_vs, d_d, d_t1, d_t2, d_t3 = _plan(a2, v2, mj2, ma2, mv2, vs2)
    t0 = n_t1 + n_t2 + n_t3
    t1 = e_t1 + e_t2 + e_t3
    t2 = d_t1 + d_t2 + d_t3
    desired, longest = 0.0, 0
    if t0 > desired:
        desired, longest = t0, 0
    if t1 > desired:
        desired, longest = t1, 1
    if t2 > desired:
        desired, longest = t2, 2
    if desired > _EPS:
        if longest != 0 and t0 < desired and n_d != 0:
            n_t1, n_t2, n_t3 = _plan_given_total(a0, v0, n_vs, n_d, mj0, ma0, desired)
        if longest != 1 and t1 < desired and e_d != 0:
            e_t1, e_t2, e_t3 = _plan_given_total(a1, v1, e_vs, e_d, mj1, ma1, desired)
        if longest != 2 and t2 < desired and d_d != 0:
            d_t1, d_t2, d_t3 = _plan_given_total(a2, v2, d_vs, d_d, mj2, ma2, desired)
    lt_xy = 0.0
    lt_xy += dt_s * stretch
    lt_z = 0.0
    lt_z += dt_s * 1.0
    nj, na, nv, nx = _advance(a0, v0, x0, mj0, n_d, n_t1, n_t2, n_t3, lt_xy)
    ej, ea, ev, ex = _advance(a1, v1, x1, mj1, e_d, e_t1, e_t2, e_t3, lt_xy)
    dj, da, dv, dx = _advance(a2, v2, x2, mj2, d_d, d_t1, d_t2, d_t3, lt_z)
    return (nj, na, nv, nx, n_vs, lt_xy, n_d, n_t1, n_t2, n_t3,
            ej, ea, ev, ex, e_vs, lt_xy, e_d, e_t1, e_t2, e_t3,
            dj, da, dv, dx, d_vs, lt_z, d_d, d_t1, d_t2, d_t3)


def kernel(compiled: bool):
    """:func:`integrate_axes`, numba-compiled (built once per process, cached on disk) or as it is.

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
        return integrate_axes

    def sig():
        from numba import types
        axis = [types.float64] * 6 + [types.int64] + [types.float64] * 3
        return types.Tuple(axis * 3)(*([types.float64] * 23))
    return lazy_njit(_COMPILED, integrate_axes, JITABLE, "trajectory", sig,
                     helpers=(_sgn, _plan, _plan_given_total, _advance))
