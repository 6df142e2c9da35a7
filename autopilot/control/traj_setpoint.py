"""The trajectory's velocity setpoint and smoothing step as one flat kernel (numba-compiled when it is there).

:meth:`Trajectory.update <autopilot.control.trajectory.Trajectory.update>`'s regular step (no braking, no
forced stop): the internal waypoints (:func:`~autopilot.control.traj_waypoints.internal_waypoints`), the
velocity setpoint (``Trajectory._velocity_setpoint`` with :func:`~autopilot.control.traj_waypoints.l1_point`,
:func:`~autopilot.control.traj_math.speed_at_waypoint`, :func:`~autopilot.control.traj_math.z_speed_at_waypoint`,
:func:`~autopilot.control.traj_math.max_speed_from_distance`), the time stretch and
:func:`~autopilot.control.traj_kernel.integrate_axes`, the same expressions in the same order on scalars.
``min``/``max`` are written as the conditionals the builtins evaluate (``min(a, b)`` keeps ``a`` unless
``b < a``), ``math.hypot`` / ``math.dist`` are :mod:`autopilot.control.exact_hypot`'s (CPython's algorithm when
compiled), ``acos`` / ``tan`` are libm's as in CPython, ``sqrt`` the correctly rounded instruction.  One source
serves both paths (:func:`kernel`): ``numba.njit(cache=True)`` with an explicit signature and no fastmath, or the
function itself (``SITL_NO_NUMBA=1``, no numba); both give the former methods' doubles
(``tests/unit/test_traj_setpoint.py``, ``bench/trace_flight.py``).
"""
from __future__ import annotations

import math

from autopilot.control import exact_hypot, traj_kernel
from autopilot.control.exact_hypot import dist3, hypot
from autopilot.control.traj_kernel import integrate_axes
from autopilot.numba_cache import lazy_njit

_EPS = 1.1920929e-07
_PI_EPS = math.pi - _EPS
_L1_TURN_MIN_M = 1.0            # traj_waypoints.L1_TURN_MIN_M
_L1_LINE_MIN_M = 3.0            # traj_waypoints.L1_LINE_MIN_M
_COMPILED: dict = {}


def _max_speed_from_distance(jerk, accel, distance, final_speed):
    """:func:`~autopilot.control.traj_math.max_speed_from_distance`."""
    b = 4.0 * accel * accel / jerk
    c = -2.0 * accel * (0.0 if 0.0 > distance else distance) - final_speed * final_speed
    v = 0.5 * (-b + math.sqrt(b * b - 4.0 * c))
    return final_speed if final_speed > v else v


def _max_speed_in_waypoint(alpha_rad, accel, d_m):
    """:func:`~autopilot.control.traj_math.max_speed_in_waypoint` (``max(x, 0.0)`` as the builtin picks)."""
    x = accel * d_m * math.tan(alpha_rad / 2.0)
    return math.sqrt(0.0 if 0.0 > x else x)


def _clip_acos(d):
    """``max(0.0, min(acos(max(-1.0, min(1.0, d))), pi - eps))`` as the builtins pick."""
    m = 1.0 if 1.0 < d else d
    m = -1.0 if -1.0 > m else m
    alpha = math.acos(m)
    alpha = _PI_EPS if _PI_EPS < alpha else alpha
    return 0.0 if 0.0 > alpha else alpha


def _speed_at_waypoint(s0, s1, t0, t1, n0, n1, exit_speed, acc_rad, traj_p, acc_xy, cruise):
    """:func:`~autopilot.control.traj_math.speed_at_waypoint` on the north/east components."""
    d_next = hypot(t0 - n0, t1 - n1)
    if d_next <= 0.001 or d_next < acc_rad:
        return 0.0
    x, y = t0 - s0, t1 - s1
    n = hypot(x, y)
    ui0, ui1 = (x / n, y / n) if n > _EPS else (0.0, 0.0)
    x, y = t0 - n0, t1 - n1
    n = hypot(x, y)
    uo0, uo1 = (x / n, y / n) if n > _EPS else (0.0, 0.0)
    alpha = _clip_acos(ui0 * uo0 + ui1 * uo1)
    turn = _max_speed_in_waypoint(alpha, traj_p * acc_xy, acc_rad)
    r = turn
    if exit_speed < r:
        r = exit_speed
    if cruise < r:
        r = cruise
    return r


def _z_speed_at_waypoint(r0, r1, r2, p2, t0, t1, t2, n0, n1, n2, jerk, accel, vel_max, acc_rad_z, cruise):
    """:func:`~autopilot.control.traj_math.z_speed_at_waypoint`."""
    dz_out = n2 - t2
    if not abs(t2 - n2) > 0.001:
        return 0.0
    dz_leg = t2 - p2
    if abs(dz_leg) > 0.001 and dz_leg * dz_out < 0.0:
        return 0.0
    d1 = hypot(t0 - r0, t1 - r1)
    out_xy = hypot(n0 - t0, n1 - t1)
    d2 = d1 + out_xy
    x, y = d1, t2 - r2
    n = math.sqrt(x * x + y * y)
    ui0, ui1 = (x / n, y / n) if n > _EPS else (0.0, 0.0)
    x, y = d1 - d2, t2 - n2
    n = math.sqrt(x * x + y * y)
    uo0, uo1 = (x / n, y / n) if n > _EPS else (0.0, 0.0)
    alpha = _clip_acos(ui0 * uo0 + ui1 * uo1)
    m = _max_speed_in_waypoint(alpha, accel, acc_rad_z)
    arrival = vel_max if vel_max < m else m
    dz_out = abs(dz_out)
    leg = _max_speed_from_distance(jerk, accel, dz_out, 0.0)
    if out_xy > _EPS:
        slope = cruise * dz_out / out_xy
        leg = slope if slope < leg else leg
    return leg if leg < arrival else arrival


def _l1_point(w00, w01, w02, w10, w11, w12, px, py, pz, acc_rad, clamp, l1_min):
    """:func:`~autopilot.control.traj_waypoints.l1_point`: returns the point (3 floats)."""
    l0, l1, l2 = w10 - w00, w11 - w01, w12 - w02
    leg_len = math.sqrt(l0 * l0 + l1 * l1 + l2 * l2)
    if leg_len > _EPS:
        u0, u1, u2 = l0 / leg_len, l1 / leg_len, l2 / leg_len
    else:
        u0 = u1 = u2 = 0.0
    along = 0.0 + (px - w00) * u0 + (py - w01) * u1 + (pz - w02) * u2
    if along >= leg_len:
        return w10, w11, w12
    c0, c1, c2 = w00 + u0 * along, w01 + u1 * along, w02 + u2 * along
    cross = dist3(c0, c1, c2, px, py, pz)
    l1d = l1_min if l1_min > acc_rad else acc_rad
    ahead = math.sqrt(l1d * l1d - cross * cross) if l1d > cross else 0.0
    if clamp and along + ahead >= leg_len:
        return w10, w11, w12
    return c0 + ahead * u0, c1 + ahead * u1, c2 + ahead * u2


def _internal_waypoints(p0, p1, p2, w00, w01, w02, w10, w11, w12, w20, w21, w22, acc_rad):
    """:func:`~autopilot.control.traj_waypoints.internal_waypoints`: returns the 9 coordinates flown."""
    lx, ly = w10 - w00, w11 - w01
    n = math.sqrt(lx * lx + ly * ly)
    if n > _EPS:
        ux, uy = lx / n, ly / n
    else:
        ux = uy = 0.0
    if ux == 0.0 and uy == 0.0:
        return w00, w01, w02, w10, w11, w12, w20, w21, w22
    fx, fy = p0 - w00, p1 - w01
    along = fx * ux + fy * uy
    r = along / hypot(lx, ly)
    r = r if r < 1.0 else 1.0
    frac = r if r > 0.0 else 0.0
    cx, cy = w00 + ux * along, w01 + uy * along
    if ux * (w10 - p0) + uy * (w11 - p1) < 0.0:
        return p0, p1, p2, w10, w11, w12, w20, w21, w22
    if along < 0.0 and hypot(fx, fy) > acc_rad:
        return p0, p1, p2, w00, w01, w02, w10, w11, w12
    if hypot(p0 - cx, p1 - cy) > acc_rad:
        return p0, p1, p2, cx, cy, w02 + (w12 - w02) * frac, w10, w11, w12
    return w00, w01, w02, w10, w11, w12, w20, w21, w22


def _is_turning(vx, vy, ref0, ref1, t0, t1, acc_rad):
    """``Trajectory._is_turning``: the reference's velocity is more than ~10 deg off the direction to the target."""
    tx, ty = t0 - ref0, t1 - ref1
    if hypot(vx, vy) <= 0.2 or hypot(tx, ty) <= acc_rad:
        return False
    n = math.sqrt(vx * vx + vy * vy)
    uvx, uvy = (vx / n, vy / n) if n > _EPS else (0.0, 0.0)
    n = math.sqrt(tx * tx + ty * ty)
    utx, uty = (tx / n, ty / n) if n > _EPS else (0.0, 0.0)
    return uvx * utx + uvy * uty < 0.98


def _clamp_xy_z(u0, u1, u2, xy_speed, z_speed):
    """The setpoint ``u * |(xy, z)|`` clamped to the horizontal then the vertical speed (``clamp_norm`` twice)."""
    s = math.sqrt(xy_speed * xy_speed + z_speed * z_speed)
    v0, v1, v2 = u0 * s, u1 * s, u2 * s
    norm = math.sqrt(v0 * v0 + v1 * v1)
    scale = xy_speed / norm if norm > _EPS else 1.0
    if scale < 1.0:
        if xy_speed < 0.5 and norm < 0.5:
            v0, v1 = v0 * scale, v1 * scale
        else:
            v0, v1, v2 = v0 * scale, v1 * scale, v2 * scale
    norm = math.sqrt(v2 * v2)
    scale = z_speed / norm if norm > _EPS else 1.0
    if scale < 1.0:
        if z_speed < 0.5 and norm < 0.5:
            v2 = v2 * scale
        else:
            v0, v1, v2 = v0 * scale, v1 * scale, v2 * scale
    return v0, v1, v2


def velocity_setpoint(q00, q01, q02, q10, q11, q12, q20, q21, q22, single, x0, x1, x2, v0, v1,
                      mj2, ma2, mv2, acc_rad, acc_rad_z, jerk, acc_xy, traj_p, cruise, max_speed_prev):
    """``Trajectory._velocity_setpoint`` for the flown triplet ``q`` (previous, target, next; local NED, m).

    Parameters
    ----------
    q00, q01, q02, q10, q11, q12, q20, q21, q22 : float
        The flown previous waypoint, target and next waypoint, local NED, m.
    single : bool
        Fly straight at the target.
    x0, x1, x2 : float
        The reference position, local NED, m.
    v0, v1 : float
        The reference's north and east velocity, m/s.
    mj2, ma2, mv2 : float
        The down axis's jerk (m/s^3), acceleration (m/s^2) and speed (m/s) limits.
    acc_rad, acc_rad_z : float
        Horizontal and vertical acceptance radii, m.
    jerk, acc_xy, traj_p, cruise : float
        ``TrajLimits`` jerk (m/s^3), horizontal acceleration (m/s^2), turn share, cruise speed (m/s).
    max_speed_prev : float
        The last straight-flight horizontal speed, m/s.

    Returns
    -------
    tuple of 4 float
        The unsmoothed velocity setpoint (NED, m/s) and the new ``_max_speed_prev`` (m/s).
    """
    turning = not single and _is_turning(v0, v1, x0, x1, q10, q11, acc_rad)
    if turning:
        c0, c1, c2 = _l1_point(q00, q01, q02, q10, q11, q12, x0, x1, x2, acc_rad, False, _L1_TURN_MIN_M)
    elif single:
        c0, c1, c2 = q10, q11, q12
    else:
        c0, c1, c2 = _l1_point(q00, q01, q02, q10, q11, q12, x0, x1, x2, acc_rad, True, _L1_LINE_MIN_M)
    if not single:
        lo = q12 if q12 < x2 else x2                    # min(p[2], target[2])
        hi = q12 if q12 > x2 else x2                    # max(p[2], target[2])
        if not (lo <= c2 and c2 <= hi):
            m = c2 if c2 > lo else lo                   # max(min(...), crossing[2])
            c2 = m if m < hi else hi                    # min(max(...), ...)
    d0, d1, d2 = c0 - x0, c1 - x1, c2 - x2
    n = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    if n > _EPS:
        u0, u1, u2 = d0 / n, d1 / n, d2 / n
    else:
        u0 = u1 = u2 = 0.0
    # Trajectory._xy_speed: the last leg (target -> next, a stop), then from the reference to the target
    at_target = _speed_at_waypoint(q10, q11, q20, q21, q20, q21, 0.0, acc_rad, traj_p, acc_xy, cruise)
    speed = _max_speed_from_distance(jerk, acc_xy, hypot(q10 - q20, q11 - q21), at_target)
    speed = speed if speed < cruise else cruise
    at_target = _speed_at_waypoint(x0, x1, q10, q11, q20, q21, speed, acc_rad, traj_p, acc_xy, cruise)
    speed = _max_speed_from_distance(jerk, acc_xy, hypot(x0 - q10, x1 - q11), at_target)
    xy_speed = speed if speed < cruise else cruise
    # Trajectory._max_z_speed
    arrival = _z_speed_at_waypoint(x0, x1, x2, q02, q10, q11, q12, q20, q21, q22, mj2, ma2, mv2, acc_rad_z, cruise)
    m = _max_speed_from_distance(mj2, ma2, abs(q12 - x2), arrival)
    z_speed = m if m < mv2 else mv2
    if turning:
        xy_speed = xy_speed if xy_speed < max_speed_prev else max_speed_prev
    else:
        max_speed_prev = xy_speed
    s0, s1, s2 = _clamp_xy_z(u0, u1, u2, xy_speed, z_speed)
    return s0, s1, s2, max_speed_prev


def traj_step(p0, p1, p2, w00, w01, w02, w10, w11, w12, w20, w21, w22, single, acc_rad, acc_rad_z, jerk, acc_xy,
              traj_p, cruise, err_max, max_speed_prev, a0, v0, x0, mj0, ma0, mv0, a1, v1, x1, mj1, ma1, mv1,
              a2, v2, x2, mj2, ma2, mv2, dt_s):
    """One regular :meth:`Trajectory.update` step: internal waypoints, velocity setpoint, stretch, smoothing.

    Parameters
    ----------
    p0, p1, p2 : float
        Vehicle position, local NED, m.
    w00, w01, w02, w10, w11, w12, w20, w21, w22 : float
        Previous waypoint, target, next waypoint, local NED, m.
    single : bool
        Fly straight at the target (no internal waypoints, no line following).
    acc_rad, acc_rad_z : float
        Horizontal and vertical acceptance radii, m.
    jerk, acc_xy, traj_p, cruise, err_max : float
        ``TrajLimits`` jerk (m/s^3), horizontal acceleration (m/s^2), turn share, cruise speed (m/s), lag (m).
    max_speed_prev : float
        The trajectory's last straight-flight horizontal speed, m/s.
    a0, v0, x0, mj0, ma0, mv0, a1, v1, x1, mj1, ma1, mv1, a2, v2, x2, mj2, ma2, mv2 : float
        Each axis (north, east, down): acceleration (m/s^2), velocity (m/s), position (m), jerk, acceleration
        and velocity limits.
    dt_s : float
        Step, s.

    Returns
    -------
    tuple
        The unsmoothed velocity setpoint (3 floats, NED, m/s), the new ``_max_speed_prev`` (m/s), then
        :func:`~autopilot.control.traj_kernel.integrate_axes`'s 30 values.
    """
    if single:
        q00, q01, q02, q10, q11, q12, q20, q21, q22 = w00, w01, w02, w10, w11, w12, w20, w21, w22
    else:
        q00, q01, q02, q10, q11, q12, q20, q21, q22 = _internal_waypoints(p0, p1, p2, w00, w01, w02, w10, w11, w12,
                                                                          w20, w21, w22, acc_rad)
    s0, s1, s2, max_speed_prev = velocity_setpoint(q00, q01, q02, q10, q11, q12, q20, q21, q22, single, x0, x1, x2,
                                                   v0, v1, mj2, ma2, mv2, acc_rad, acc_rad_z, jerk, acc_xy, traj_p,
                                                   cruise, max_speed_prev)
    # Trajectory._integrate's time stretch
    dx, dy = x0 - p0, x1 - p1
    stretch = 1.0
    if err_max > _EPS and dx * v0 + dy * v1 >= 0.0:
        r = hypot(dx, dy) / err_max
        r = r if r < 1.0 else 1.0
        stretch = 1.0 - (r if r > 0.0 else 0.0)
    (nj, na, nv, nx, n_vs, n_lt, n_d, n_t1, n_t2, n_t3,
     ej, ea, ev, ex, e_vs, e_lt, e_d, e_t1, e_t2, e_t3,
     dj, da, dv, dx_, d_vs, d_lt, d_d, d_t1, d_t2, d_t3) = integrate_axes(
        a0, v0, x0, mj0, ma0, mv0, a1, v1, x1, mj1, ma1, mv1, a2, v2, x2, mj2, ma2, mv2, s0, s1, s2, dt_s, stretch)
    return (s0, s1, s2, max_speed_prev,
            nj, na, nv, nx, n_vs, n_lt, n_d, n_t1, n_t2, n_t3,
            ej, ea, ev, ex, e_vs, e_lt, e_d, e_t1, e_t2, e_t3,
            dj, da, dv, dx_, d_vs, d_lt, d_d, d_t1, d_t2, d_t3)


def kernel(compiled: bool):
    """:func:`traj_step`, numba-compiled (built once per process, cached on disk) or as it is.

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
        return traj_step

    def sig():
        from numba import types
        f8, i8, b1 = types.float64, types.int64, types.boolean
        axis = [f8] * 6 + [i8] + [f8] * 3
        return types.Tuple([f8] * 4 + axis * 3)(*([f8] * 12), b1, *([f8] * 27))
    return lazy_njit(_COMPILED, traj_step, traj_kernel.JITABLE, "trajectory", sig,
                     helpers=(traj_kernel._sgn, traj_kernel._plan, traj_kernel._plan_given_total, traj_kernel._advance,
                              integrate_axes, _max_speed_from_distance, _max_speed_in_waypoint, _clip_acos,
                              _speed_at_waypoint, _z_speed_at_waypoint, _l1_point, _internal_waypoints, _is_turning,
                              _clamp_xy_z, velocity_setpoint),
                     before=exact_hypot.install)
