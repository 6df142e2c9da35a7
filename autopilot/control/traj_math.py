"""Trajectory maths and limits of the auto modes (PX4 ``lib/mathlib/math/TrajMath.hpp``, ``TrajectoryConstraints.hpp``).

Used by :class:`~autopilot.control.trajectory.Trajectory` (the algorithm is described there): the speed
from which a jerk/acceleration-limited profile still reaches a final speed, the speed through a turn, the
braking distance, and the horizontal speed allowed along a list of waypoints.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

_EPS = 1.1920929e-07


@dataclass(frozen=True)
class TrajLimits:
    """Limits of the auto-mode trajectory (PX4 ``FlightTaskAuto::_updateTrajConstraints``).

    Attributes
    ----------
    cruise_xy_m_s : float
        Horizontal cruise speed (``MPC_XY_CRUISE`` or the DO_CHANGE_SPEED override), m/s.
    vel_max_xy_m_s : float
        Horizontal speed limit per axis (``MPC_XY_VEL_MAX``), m/s.
    vel_up_m_s, vel_dn_m_s : float
        Climb / descent speed limits (``MPC_Z_V_AUTO_UP`` / ``MPC_Z_V_AUTO_DN``), m/s, positive.
    acc_xy_m_s2 : float
        Horizontal acceleration limit (``MPC_ACC_HOR``), m/s^2.
    acc_up_m_s2, acc_dn_m_s2 : float
        Upward / downward acceleration limits (``MPC_ACC_UP_MAX`` / ``MPC_ACC_DOWN_MAX``), m/s^2.
    jerk_m_s3 : float
        Jerk limit (``MPC_JERK_AUTO``), m/s^3.
    acc_rad_xy_m : float
        Horizontal acceptance radius of the target (item param2 or ``NAV_ACC_RAD``), m.
    acc_rad_z_m : float
        Vertical acceptance radius (``NAV_MC_ALT_RAD``), m.
    traj_p : float
        Scale of the centripetal acceleration in turns (``MPC_XY_TRAJ_P``).
    err_max_xy_m : float
        Horizontal lag at which the trajectory stops (``MPC_XY_ERR_MAX``), m (0: no time stretch).
    """
    cruise_xy_m_s: float = 5.0
    vel_max_xy_m_s: float = 12.0
    vel_up_m_s: float = 3.0
    vel_dn_m_s: float = 1.5
    acc_xy_m_s2: float = 3.0
    acc_up_m_s2: float = 4.0
    acc_dn_m_s2: float = 3.0
    jerk_m_s3: float = 4.0
    acc_rad_xy_m: float = 2.0
    acc_rad_z_m: float = 0.8
    traj_p: float = 0.5
    err_max_xy_m: float = 2.0

    @classmethod
    def from_params(cls, p, cruise: float, v_up=None, v_dn=None, acc_rad=None, acc_up=None) -> "TrajLimits":
        """The limits from the parameters (PX4 ``FlightTaskAuto::_updateTrajConstraints``).

        Parameters
        ----------
        p : mapping of str to float
            Parameter store.
        cruise : float
            Horizontal cruise speed, m/s; never above ``MPC_XY_VEL_MAX``.
        v_up, v_dn : float or None
            Climb / descent speed limits, m/s (None: ``MPC_Z_V_AUTO_UP`` / ``MPC_Z_V_AUTO_DN``).
        acc_rad : float or None
            Horizontal acceptance radius of the target, m (None: ``NAV_ACC_RAD``).
        acc_up : float or None
            Upward acceleration limit, m/s^2 (None: ``MPC_ACC_UP_MAX``).

        Returns
        -------
        TrajLimits
            The limits.
        """
        vmax = p["MPC_XY_VEL_MAX"]
        return cls(cruise_xy_m_s=min(cruise, vmax), vel_max_xy_m_s=vmax,
                   vel_up_m_s=v_up if v_up is not None else p["MPC_Z_V_AUTO_UP"],
                   vel_dn_m_s=v_dn if v_dn is not None else p["MPC_Z_V_AUTO_DN"],
                   acc_xy_m_s2=p["MPC_ACC_HOR"],
                   acc_up_m_s2=acc_up if acc_up is not None else p["MPC_ACC_UP_MAX"],
                   acc_dn_m_s2=p["MPC_ACC_DOWN_MAX"], jerk_m_s3=p["MPC_JERK_AUTO"],
                   acc_rad_xy_m=acc_rad if acc_rad is not None else p["NAV_ACC_RAD"],
                   acc_rad_z_m=p["NAV_MC_ALT_RAD"], traj_p=p["MPC_XY_TRAJ_P"], err_max_xy_m=p["MPC_XY_ERR_MAX"])


def takeoff_acc_up(p, alt_rel: float) -> float | None:
    """Upward acceleration limit of a takeoff (PX4 ``_updateTrajConstraints``): below ``MPC_LAND_ALT1``
    ``min(MPC_ACC_UP_MAX, MPC_TKO_SPEED / MPC_TKO_RAMP_T)``, the motor ramp the controller can follow.

    Parameters
    ----------
    p : mapping of str to float
        Parameter store.
    alt_rel : float
        Altitude above home, m.

    Returns
    -------
    float or None
        Limit, m/s^2 (None: ``MPC_ACC_UP_MAX``).
    """
    if alt_rel >= p["MPC_LAND_ALT1"] or p["MPC_TKO_RAMP_T"] <= 0.0:
        return None
    return min(p["MPC_ACC_UP_MAX"], p["MPC_TKO_SPEED"] / p["MPC_TKO_RAMP_T"])


# ----------------------------------------------------------------------------- PX4 TrajMath
def max_speed_from_distance(jerk: float, accel: float, distance: float, final_speed: float) -> float:
    """Largest speed from which a jerk/acceleration-limited profile still slows to ``final_speed`` over ``distance``.

    PX4 ``math::trajectory::computeMaxSpeedFromDistance``: the positive root of
    ``v^2 + (4 a^2 / j) v - (2 a d + v_f^2) = 0``, at least ``final_speed``.

    Parameters
    ----------
    jerk : float
        Jerk limit, m/s^3 (> 0).
    accel : float
        Braking acceleration limit, m/s^2.
    distance : float
        Distance to the target, m (negative treated as 0).
    final_speed : float
        Speed wanted at the target, m/s.

    Returns
    -------
    float
        Maximum current speed, m/s.
    """
    b = 4.0 * accel * accel / jerk
    c = -2.0 * accel * (0.0 if 0.0 > distance else distance) - final_speed * final_speed     # max(distance, 0)
    v = 0.5 * (-b + math.sqrt(b * b - 4.0 * c))
    return final_speed if final_speed > v else v                 # max(v, final_speed)


def max_speed_in_waypoint(alpha_rad: float, accel: float, d_m: float) -> float:
    """Tangential speed on the circle tangent to two legs of length ``d_m`` meeting at angle ``alpha_rad``.

    PX4 ``computeMaxSpeedInWaypoint``: ``sqrt(accel * d * tan(alpha / 2))``; ``alpha`` is the angle between
    the legs (pi: straight on, 0: reversal).

    Parameters
    ----------
    alpha_rad : float
        Angle between the incoming and outgoing legs, rad.
    accel : float
        Centripetal acceleration allowed, m/s^2.
    d_m : float
        Leg length on the circle (the acceptance radius), m.

    Returns
    -------
    float
        Speed, m/s.
    """
    return math.sqrt(max(accel * d_m * math.tan(alpha_rad / 2.0), 0.0))


def braking_distance(speed_m_s: float, jerk: float, accel: float, accel_delay_max: float) -> float:
    """Distance to stop from ``speed_m_s`` (PX4 ``computeBrakingDistanceFromVelocity``).

    ``v (v / (2 a) + a_delay / j)``: constant deceleration ``accel`` after a delay ``a_delay / j`` (the jerk
    ramp).  The navigator calls it with ``a_delay = 0.6 MPC_JERK_AUTO`` (PX4 ``calculate_breaking_stop``).

    Parameters
    ----------
    speed_m_s : float
        Initial speed, m/s.
    jerk : float
        Jerk limit, m/s^3.
    accel : float
        Deceleration, m/s^2.
    accel_delay_max : float
        Acceleration defining the delay, m/s^2.

    Returns
    -------
    float
        Braking distance, m.
    """
    return speed_m_s * (speed_m_s / (2.0 * accel) + accel_delay_max / jerk)


def _unit2(v):
    n = math.hypot(v[0], v[1])
    return (v[0] / n, v[1] / n) if n > _EPS else (0.0, 0.0)


def _unit_sum(v):
    """Unit 2-vector, the norm as ``sqrt`` of the sum of squares in order (not ``hypot``: other roundings)."""
    n = math.sqrt(v[0] * v[0] + v[1] * v[1])
    return (v[0] / n, v[1] / n) if n > _EPS else (0.0, 0.0)


def speed_at_waypoint(start, target, nxt, exit_speed: float, lim: TrajLimits) -> float:
    """Horizontal speed allowed at ``target`` when coming from ``start`` and going on to ``nxt``.

    PX4 ``computeStartXYSpeedFromWaypoints`` (its ``speed_at_target``): the turn speed
    :func:`max_speed_in_waypoint` with ``MPC_XY_TRAJ_P * MPC_ACC_HOR`` and the acceptance radius, no more than
    ``exit_speed`` and the cruise speed; 0 when ``nxt`` is ``target`` (a stop) or within the acceptance radius.

    Parameters
    ----------
    start, target, nxt : sequence of 3 float
        Points, local NED, m (only north/east are used).
    exit_speed : float
        Largest speed allowed when leaving ``target`` (from the legs further on), m/s.
    lim : TrajLimits
        The limits.

    Returns
    -------
    float
        Speed at the target, m/s.
    """
    d_next = math.hypot(target[0] - nxt[0], target[1] - nxt[1])
    if d_next <= 0.001 or d_next < lim.acc_rad_xy_m:
        return 0.0
    u_in = _unit2((target[0] - start[0], target[1] - start[1]))
    u_out = _unit2((target[0] - nxt[0], target[1] - nxt[1]))
    alpha = math.acos(max(-1.0, min(1.0, u_in[0] * u_out[0] + u_in[1] * u_out[1])))
    alpha = max(0.0, min(alpha, math.pi - _EPS))
    turn = max_speed_in_waypoint(alpha, lim.traj_p * lim.acc_xy_m_s2, lim.acc_rad_xy_m)
    return min(turn, exit_speed, lim.cruise_xy_m_s)


def z_speed_at_waypoint(ref_ned_m, prev, target, nxt, jerk: float, accel: float, vel_max: float,
                        lim: TrajLimits) -> float:
    """Vertical speed allowed at ``target`` coming from ``ref_ned_m`` and going on to ``nxt`` (PX4 ``_getMaxZSpeed``).

    PX4 main's turn speed in the (horizontal distance, down) plane (:func:`max_speed_in_waypoint` with
    ``NAV_MC_ALT_RAD``; PX4 v1.15 always stops at the target altitude), no more than the next leg allows at
    its start: 0 when the leg's vertical direction reverses at the target (a climb, then a descent, or the
    reverse), else the speed that still stops at the next altitude and the next leg's slope at cruise speed
    (the coupling of PX4 PR 25519).  The reversal is the leg's (``prev`` -> ``target``), not the reference's
    offset: a reference 0.5 m below a level leg that ends in a descent rejoined it at 0.25 m/s and flew 0.24 m
    below it (closed-loop mission legs).  Only the horizontal speed turns
    through a corner; vertically the next leg starts from its own limit: a takeoff point made the target (the
    vehicle blown behind the first leg) at a vertical-to-horizontal corner let the climb go through it at
    1.8 m/s and on to 1.6 m above a first leg 0.19 m higher (maze rehearsal seed 10).

    Parameters
    ----------
    ref_ned_m : sequence of 3 float
        The trajectory's reference position, local NED, m.
    prev, target, nxt : sequence of 3 float
        Previous waypoint (the leg's start), target and next waypoint, local NED, m.
    jerk, accel, vel_max : float
        Vertical jerk (m/s^3), acceleration (m/s^2) and speed (m/s) limits in the current direction.
    lim : TrajLimits
        The limits (``acc_rad_z_m``, ``cruise_xy_m_s``).

    Returns
    -------
    float
        Vertical speed at the target, m/s (>= 0).
    """
    dz_out = nxt[2] - target[2]
    if not abs(target[2] - nxt[2]) > 0.001:
        return 0.0
    dz_leg = target[2] - prev[2]
    if abs(dz_leg) > 0.001 and dz_leg * dz_out < 0.0:
        return 0.0
    # the path in the (horizontal distance, down) plane
    d1 = math.hypot(target[0] - ref_ned_m[0], target[1] - ref_ned_m[1])
    out_xy = math.hypot(nxt[0] - target[0], nxt[1] - target[1])
    d2 = d1 + out_xy
    u_in = _unit_sum((d1, target[2] - ref_ned_m[2]))
    u_out = _unit_sum((d1 - d2, target[2] - nxt[2]))
    alpha = math.acos(max(-1.0, min(1.0, u_in[0] * u_out[0] + u_in[1] * u_out[1])))
    alpha = max(0.0, min(alpha, math.pi - _EPS))
    arrival = min(max_speed_in_waypoint(alpha, accel, lim.acc_rad_z_m), vel_max)
    # what the next leg allows vertically at its start
    dz_out = abs(dz_out)
    leg = max_speed_from_distance(jerk, accel, dz_out, 0.0)
    if out_xy > _EPS:
        slope = lim.cruise_xy_m_s * dz_out / out_xy
        leg = slope if slope < leg else leg
    return leg if leg < arrival else arrival


def xy_speed_from_waypoints(points, lim: TrajLimits) -> float:
    """Horizontal speed allowed at ``points[0]`` to follow the rest of ``points`` within the limits.

    PX4 ``computeXYSpeedFromWaypoints``: backwards over the legs, each leg's start speed being the speed
    from which its end speed (:func:`speed_at_waypoint`) is still reachable (:func:`max_speed_from_distance`).

    Parameters
    ----------
    points : sequence of (sequence of 3 float)
        The current point then the waypoints, local NED, m; the last one is a stop.
    lim : TrajLimits
        The limits.

    Returns
    -------
    float
        Speed, m/s.
    """
    n = len(points)
    speed = 0.0
    for i in range(n - 2, -1, -1):
        start, target, nxt = points[i], points[i + 1], points[min(i + 2, n - 1)]
        at_target = speed_at_waypoint(start, target, nxt, speed, lim)
        dist = math.hypot(start[0] - target[0], start[1] - target[1])
        speed = min(lim.cruise_xy_m_s,
                    max_speed_from_distance(lim.jerk_m_s3, lim.acc_xy_m_s2, dist, at_target))
    return speed


def clamp_norm(v, idx, max_norm: float, accuracy: float = 0.5):
    """Scale a 3-vector so that its components ``idx`` stay within ``max_norm`` (PX4 ``clampToXYNorm`` /
    ``clampToZNorm``); when both the limit and the norm are below ``accuracy`` only those components shrink.

    Parameters
    ----------
    v : sequence of 3 float
        Vector (e.g. a velocity, NED, m/s).
    idx : tuple of int
        Components measured: (0, 1) horizontal, (2,) vertical.
    max_norm : float
        Limit of their norm.
    accuracy : float
        Below this both ways only the measured components are scaled.

    Returns
    -------
    list of 3 float
        The scaled vector.
    """
    norm = math.sqrt(sum(v[i] * v[i] for i in idx))
    scale = max_norm / norm if norm > _EPS else 1.0
    if scale < 1.0:
        if max_norm < accuracy and norm < accuracy:
            return [v[i] * scale if i in idx else v[i] for i in range(3)]
        return [x * scale for x in v]
    return list(v)
