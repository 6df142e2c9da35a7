"""Position control's arithmetic as one flat kernel (numba-compiled when it is there).

:meth:`PositionControl.update <autopilot.control.position.PositionControl.update>` keeps its bookkeeping (the
limits of this step, the derivative filter's coefficient and ``cos``/``sin`` of the tilt limit while their inputs
repeat, the previous velocity) and hands the arithmetic to :func:`position_step`: position P + feed-forward, the
horizontal and vertical speed limits, the velocity PID with D on the measured derivative, acceleration -> thrust
with the tilt limit, vertical priority with the horizontal margin and both anti-windups, the expressions of the
former method in their order.  ``math.hypot`` is :func:`autopilot.control.exact_hypot.hypot` (CPython's algorithm
when compiled); ``x ** 2`` reads its exponent 2.0 from an argument so that the compiled code calls libm's ``pow``
as CPython does (numba turns a constant ``x ** 2`` into ``x * x``, which rounds differently for about one argument
in a thousand).  One source serves both paths (:func:`kernel`): ``numba.njit(cache=True)``, explicit signature, no
fastmath, or the function itself (``SITL_NO_NUMBA=1``, no numba); the same doubles
(``tests/unit/test_position_inline.py`` against the stepwise formulation, both forms).
"""
from __future__ import annotations

import math

from autopilot.constants import GRAVITY_M_S2 as G
from autopilot.control import exact_hypot, traj_kernel
from autopilot.control.exact_hypot import hypot
from autopilot.control.inner_kernel import thrust_attitude
from autopilot.control.state_views import S_VEL_DOT, S_VEL_INT, Slots3, views  # noqa: F401  (the views: PositionControl)
from autopilot.numba_cache import lazy_njit

_G_SQ = G ** 2
_COMPILED: dict = {}


def position_step(kp0, kp1, kp2, ff0, ff1, ff2, ps0, ps1, ps2, x0, x1, x2, vel0, vel1, vel2, vmax_xy, up, dn,
                  vp0, vp1, vp2, vd0, vd1, vd2, dt_s, alpha, kvp0, kvp1, kvp2, kvd0, kvd1, kvd2, vi0, vi1, vi2,
                  af0, af1, af2, tilt_cos, tilt_sin, hover, thr_min, thr_max, xy_marg, kvi0, kvi1, kvi2, two):
    """One position-control step on scalars (``PositionControl.update`` after its bookkeeping).

    Parameters
    ----------
    kp0, kp1, kp2 : float
        Position gains, 1/s.
    ff0, ff1, ff2 : float
        Velocity setpoint / feed-forward, NED, m/s (NaN: none).
    ps0, ps1, ps2 : float
        Position setpoint, local NED, m (NaN: velocity-controlled axis).
    x0, x1, x2 : float
        Position, local NED, m.
    vel0, vel1, vel2 : float
        Velocity, NED, m/s.
    vmax_xy, up, dn : float
        Horizontal, ascent and descent speed limits, m/s.
    vp0, vp1, vp2 : float
        The previous step's velocity, NED, m/s.
    vd0, vd1, vd2 : float
        Filtered velocity derivative, NED, m/s^2.
    dt_s : float
        Step, s (the derivative is not updated unless > 0).
    alpha : float
        The derivative filter's coefficient for ``dt_s``.
    kvp0, kvp1, kvp2, kvd0, kvd1, kvd2 : float
        Velocity P (1/s) and D gains.
    vi0, vi1, vi2 : float
        Velocity integrator, NED, m/s^2.
    af0, af1, af2 : float
        Acceleration feed-forward, NED, m/s^2 (NaN: none).
    tilt_cos, tilt_sin : float
        Cosine and sine of the tilt limit.
    hover, thr_min, thr_max, xy_marg : float
        Hover thrust, collective limits and horizontal margin, normalised.
    kvi0, kvi1, kvi2 : float
        Velocity I gains, 1/s^2.
    two : float
        2.0 (the exponent of the squares, read at run time).

    Returns
    -------
    tuple of 13 float
        Thrust vector (NED, normalised), the velocity setpoint used (NED, m/s), the vertical acceleration
        setpoint (NED, m/s^2), the new integrator (3) and the new filtered derivative (3).
    """
    ff0 = 0.0 if ff0 != ff0 else ff0
    ff1 = 0.0 if ff1 != ff1 else ff1
    ff2 = 0.0 if ff2 != ff2 else ff2
    v0 = ff0 if ps0 != ps0 else kp0 * (ps0 - x0) + ff0
    v1 = ff1 if ps1 != ps1 else kp1 * (ps1 - x1) + ff1
    v2 = ff2 if ps2 != ps2 else kp2 * (ps2 - x2) + ff2
    h = hypot(v0, v1)
    if h > vmax_xy and vmax_xy > 0:
        v0 *= vmax_xy / h
        v1 *= vmax_xy / h
    lo = -up
    v2 = lo if v2 < lo else (dn if v2 > dn else v2)
    if dt_s > 0:
        d = (vel0 - vp0) / dt_s
        vd0 += alpha * (d - vd0)
        d = (vel1 - vp1) / dt_s
        vd1 += alpha * (d - vd1)
        d = (vel2 - vp2) / dt_s
        vd2 += alpha * (d - vd2)
    ev0, ev1, ev2 = v0 - vel0, v1 - vel1, v2 - vel2
    acc0 = kvp0 * ev0 + vi0 - kvd0 * vd0
    acc1 = kvp1 * ev1 + vi1 - kvd1 * vd1
    acc2 = kvp2 * ev2 + vi2 - kvd2 * vd2
    if af0 == af0:
        acc0 += af0
    if af1 == af1:
        acc1 += af1
    if af2 == af2:
        acc2 += af2
    b0, b1 = -acc0, -acc1
    n = math.sqrt(b0 ** two + b1 ** two + _G_SQ)
    b0, b1, b2 = b0 / n, b1 / n, G / n
    if b2 < tilt_cos:
        hxy = hypot(b0, b1)
        b0, b1, b2 = b0 / hxy * tilt_sin, b1 / hxy * tilt_sin, tilt_cos
    coll = acc2 * (hover / G) - hover
    coll /= b2
    m = -thr_min
    coll = m if m < coll else coll
    thr0, thr1, thr2 = b0 * coll, b1 * coll, b2 * coll
    ez = ev2
    if (thr2 >= -thr_min and ez >= 0.0) or (thr2 <= -thr_max and ez <= 0.0):
        ez = 0.0
    m = -thr_max
    thr_z = m if m > thr2 else thr2
    thr_max_xy_sq = thr_max ** two - thr_z ** two
    thr_xy_marg = xy_marg * thr_max
    if thr_max_xy_sq < thr_xy_marg ** two:
        thr_max_xy_sq = thr_xy_marg ** two
        m = thr_max ** two - thr_max_xy_sq
        thr_z = -math.sqrt(m if not 0.0 > m else 0.0)
    thr2 = thr_z
    thr_xy = hypot(thr0, thr1)
    max_xy = math.sqrt(thr_max_xy_sq if not 0.0 > thr_max_xy_sq else 0.0)
    if thr_xy > max_xy and max_xy > 0:
        thr0 *= max_xy / thr_xy
        thr1 *= max_xy / thr_xy
    g_hover = G / hover
    if thr_xy > max_xy:
        ev0 -= (2.0 / kvp0 if kvp0 > 0 else 0.0) * (acc0 - thr0 * g_hover)
        ev1 -= (2.0 / kvp1 if kvp1 > 0 else 0.0) * (acc1 - thr1 * g_hover)
    vi0 += ev0 * kvi0 * dt_s
    vi1 += ev1 * kvi1 * dt_s
    v = vi2 + ez * kvi2 * dt_s
    vi2 = -G if v < -G else (G if v > G else v)
    return thr0, thr1, thr2, v0, v1, v2, acc2, vi0, vi1, vi2, vd0, vd1, vd2


#: layout of the gains array of :func:`position_attitude` (:meth:`PositionControl.load` fills it)
G_KP, G_KVP, G_KVD, G_KVI, G_THR_MIN, G_THR_MAX, G_XY_MARG, G_TWO = 0, 3, 6, 9, 12, 13, 14, 15
GAINS_SIZE = 16


def position_attitude(g, ff0, ff1, ff2, ps0, ps1, ps2, x0, x1, x2, vel0, vel1, vel2, vmax_xy, up, dn,
                      vp0, vp1, vp2, vd0, vd1, vd2, dt_s, alpha, vi0, vi1, vi2, af0, af1, af2, tilt_cos, tilt_sin,
                      hover, yaw_sp_rad):
    """:func:`position_step` then :func:`~autopilot.control.inner_kernel.thrust_attitude` (one call per outer step).

    Parameters
    ----------
    g : sequence of float
        :data:`GAINS_SIZE` gains and limits (layout ``G_*``: position, velocity P, D and I gains, collective
        limits, horizontal margin, the exponent 2.0).
    ff0, ff1, ff2, ps0, ps1, ps2, x0, x1, x2, vel0, vel1, vel2 : float
        Velocity setpoint (NED, m/s), position setpoint (local NED, m), position (m), velocity (m/s).
    vmax_xy, up, dn : float
        Speed limits, m/s.
    vp0, vp1, vp2, vd0, vd1, vd2 : float
        Previous velocity (m/s) and filtered derivative (m/s^2), NED.
    dt_s, alpha : float
        Step (s) and the derivative filter's coefficient.
    vi0, vi1, vi2 : float
        Velocity integrator, NED, m/s^2.
    af0, af1, af2 : float
        Acceleration feed-forward, NED, m/s^2 (NaN: none).
    tilt_cos, tilt_sin, hover : float
        Cosine and sine of the tilt limit, hover thrust.
    yaw_sp_rad : float
        Yaw setpoint, rad.

    Returns
    -------
    tuple of 12 float
        Attitude setpoint ``(w, x, y, z)`` (body FRD -> NED), collective thrust, the vertical acceleration
        setpoint (NED, m/s^2), the new integrator (3) and filtered derivative (3).
    """
    two = g[G_TWO]
    (t0, t1, t2, v0, v1, v2, acc2, vi0, vi1, vi2, vd0, vd1, vd2) = position_step(
        g[G_KP], g[G_KP + 1], g[G_KP + 2], ff0, ff1, ff2, ps0, ps1, ps2, x0, x1, x2, vel0, vel1, vel2, vmax_xy, up, dn,
        vp0, vp1, vp2, vd0, vd1, vd2, dt_s, alpha, g[G_KVP], g[G_KVP + 1], g[G_KVP + 2], g[G_KVD], g[G_KVD + 1],
        g[G_KVD + 2], vi0, vi1, vi2, af0, af1, af2, tilt_cos, tilt_sin, hover, g[G_THR_MIN], g[G_THR_MAX],
        g[G_XY_MARG], g[G_KVI], g[G_KVI + 1], g[G_KVI + 2], two)
    w, x, y, z, mag = thrust_attitude(t0, t1, t2, yaw_sp_rad, two)
    return w, x, y, z, mag, acc2, vi0, vi1, vi2, vd0, vd1, vd2


#: layout of the state vector of :func:`position_attitude_state` (``PositionControl``'s ``vel_int``, ``_vel_dot``,
#: whether ``_vel_prev`` is set, ``_vel_prev``)
S_HAS_PREV, S_VEL_PREV = 6, 7           # (S_VEL_INT 0, S_VEL_DOT 3: autopilot.control.state_views)
STATE_SIZE = 10


def position_attitude_state(g, s, ff0, ff1, ff2, ps0, ps1, ps2, x0, x1, x2, vel0, vel1, vel2, vmax_xy, up, dn,
                            dt_s, alpha, af0, af1, af2, tilt_cos, tilt_sin, hover, yaw_sp_rad):
    """:func:`position_attitude` on the controller's state vector ``s`` (read and updated in place).

    Parameters
    ----------
    g : sequence of float
        The gains (as :func:`position_attitude`).
    s : float64 array or list of float
        :data:`STATE_SIZE` slots (layout ``S_*``): velocity integrator (NED, m/s^2), filtered velocity derivative
        (NED, m/s^2), 1.0 when the previous velocity is set (0.0: this step's velocity stands in), the previous
        velocity (NED, m/s).
    ff0, ff1, ff2, ps0, ps1, ps2, x0, x1, x2, vel0, vel1, vel2, vmax_xy, up, dn, dt_s, alpha, af0, af1, af2
        As :func:`position_attitude`.
    tilt_cos, tilt_sin, hover, yaw_sp_rad : float
        As :func:`position_attitude`.

    Returns
    -------
    tuple of 6 float
        Attitude setpoint ``(w, x, y, z)`` (body FRD -> NED), collective thrust, the vertical acceleration setpoint
        (NED, m/s^2); the integrator, the derivative and the previous velocity are written to ``s``.
    """
    if s[S_HAS_PREV] == 0.0:
        vp0, vp1, vp2 = vel0, vel1, vel2
    else:
        vp0, vp1, vp2 = s[S_VEL_PREV], s[S_VEL_PREV + 1], s[S_VEL_PREV + 2]
    (w, x, y, z, mag, acc2, vi0, vi1, vi2, vd0, vd1, vd2) = position_attitude(
        g, ff0, ff1, ff2, ps0, ps1, ps2, x0, x1, x2, vel0, vel1, vel2, vmax_xy, up, dn, vp0, vp1, vp2,
        s[S_VEL_DOT], s[S_VEL_DOT + 1], s[S_VEL_DOT + 2], dt_s, alpha, s[S_VEL_INT], s[S_VEL_INT + 1],
        s[S_VEL_INT + 2], af0, af1, af2, tilt_cos, tilt_sin, hover, yaw_sp_rad)
    s[S_VEL_INT], s[S_VEL_INT + 1], s[S_VEL_INT + 2] = vi0, vi1, vi2
    s[S_VEL_DOT], s[S_VEL_DOT + 1], s[S_VEL_DOT + 2] = vd0, vd1, vd2
    s[S_HAS_PREV], s[S_VEL_PREV], s[S_VEL_PREV + 1], s[S_VEL_PREV + 2] = 1.0, vel0, vel1, vel2
    return w, x, y, z, mag, acc2


def fused_state(compiled: bool):
    """:func:`position_attitude_state`, numba-compiled (built once per process, cached on disk) or as it is.

    Parameters
    ----------
    compiled : bool
        True: the compiled form (``g`` and ``s`` C-contiguous float64 arrays); False: the Python function (lists).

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
        return position_attitude_state

    def sig():
        from numba import types
        arr = types.float64[::1]
        return types.UniTuple(types.float64, 6)(arr, arr, *([types.float64] * 24))
    from autopilot.control.traj_state import calling     # (calls fused(True)'s kernel: not compiled twice)
    return lazy_njit(_COMPILED, calling(position_attitude_state, position_attitude=fused(True)), traj_kernel.JITABLE,
                     "position", sig, before=exact_hypot.install)


def fused(compiled: bool):
    """:func:`position_attitude`, numba-compiled (built once per process, cached on disk) or as it is.

    Parameters
    ----------
    compiled : bool
        True: the compiled form (``g`` a C-contiguous float64 array); False: the Python function (``g`` a list).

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
        return position_attitude

    def sig():
        from numba import types
        return types.UniTuple(types.float64, 12)(types.float64[::1], *([types.float64] * 33))
    return lazy_njit(_COMPILED, position_attitude, traj_kernel.JITABLE, "position", sig,
                     helpers=(position_step, thrust_attitude), before=exact_hypot.install)


def kernel(compiled: bool):
    """:func:`position_step`, numba-compiled (built once per process, cached on disk) or as it is.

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
        return position_step

    def sig():
        from numba import types
        return types.UniTuple(types.float64, 13)(*([types.float64] * 48))
    return lazy_njit(_COMPILED, position_step, traj_kernel.JITABLE, "position", sig, before=exact_hypot.install)
