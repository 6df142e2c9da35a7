"""Jerk-limited position smoothing for the auto modes (PX4 ``lib/motion_planning/PositionSmoothing``).

Each step :meth:`Trajectory.update` turns the waypoint triplet (previous, target, next) into an unsmoothed
velocity setpoint and smooths it with one :class:`~autopilot.control.velocity_smoothing.VelocitySmoothing`
per axis (jerk ``MPC_JERK_AUTO``, acceleration ``MPC_ACC_HOR`` / ``MPC_ACC_UP_MAX`` / ``MPC_ACC_DOWN_MAX``,
time-synchronised so the axes arrive together):

* the horizontal speed is the largest from which the reference can still slow down to the *speed at the
  target* and stop at the next waypoint (:func:`~autopilot.control.traj_math.xy_speed_from_waypoints`),
  capped at the cruise speed; the speed at the target comes from the turn to the next waypoint
  (:func:`~autopilot.control.traj_math.speed_at_waypoint`): full speed straight on, slower the sharper the
  turn, zero for a reversal or when the target is the last point (a stop);
* vertically the same with the climb/descent limits (PX4 ``_getMaxZSpeed``);
* line following: while turning (velocity more than ~10 deg off the direction to the target) the velocity
  points at an L1 point on the line previous -> target (PX4 ``_getCrossingPoint`` / ``_getL1Point``);
* the trajectory's clock slows while the vehicle lags behind it horizontally (``MPC_XY_ERR_MAX``);
* emergency braking (1 g, 1 g/s jerk, to a stop) when the reference starts beyond 1.3x the speed limits.

The output is a TrajectorySetpoint-like triple (position, feed-forward velocity and acceleration).
"""
from __future__ import annotations

import math

from autopilot.control.traj_math import (TrajLimits, braking_distance, clamp_norm, max_speed_from_distance,
                                         max_speed_in_waypoint, speed_at_waypoint, xy_speed_from_waypoints)
from autopilot.control.velocity_smoothing import VelocitySmoothing, time_synchronization

__all__ = ["TrajLimits", "Trajectory", "max_speed_from_distance", "max_speed_in_waypoint", "braking_distance",
           "speed_at_waypoint", "xy_speed_from_waypoints"]

_EPS = 1.1920929e-07
_G = 9.80665
#: smallest L1 distance while turning, m: the turn stays near the acceptance radius it was asked for
L1_TURN_MIN_M = 1.0
#: smallest L1 distance of the line following on a straight, m
L1_LINE_MIN_M = 3.0


def _unit(v):
    n = math.sqrt(sum(x * x for x in v))
    return [x / n for x in v] if n > _EPS else [0.0] * len(v)


def internal_waypoints(pos_ned_m, waypoints, acc_rad_m: float):
    """The triplet actually flown, from where the vehicle is (PX4 ``FlightTaskAuto::_getCurrentState`` /
    ``_updateInternalWaypoints``).

    * target behind (passed along the leg): straight to the target from here;
    * previous waypoint ahead by more than the acceptance radius: to the previous waypoint first;
    * off the track by more than the acceptance radius: to the closest point of the line (at the line's
      height there), then the target;
    * otherwise the triplet unchanged.

    Parameters
    ----------
    pos_ned_m : sequence of 3 float
        Vehicle position, local NED, m.
    waypoints : sequence of 3 (sequence of 3 float)
        Previous waypoint, target, next waypoint, local NED, m.
    acc_rad_m : float
        Horizontal acceptance radius, m.

    Returns
    -------
    tuple of 3 (tuple of 3 float)
        Previous, target, next to fly.
    """
    prev, target, nxt = (tuple(w) for w in waypoints)
    pos = tuple(pos_ned_m)
    u = _unit([target[0] - prev[0], target[1] - prev[1]])
    if u == [0.0, 0.0]:
        return prev, target, nxt
    to_t = (target[0] - pos[0], target[1] - pos[1])
    from_p = (pos[0] - prev[0], pos[1] - prev[1])
    along = from_p[0] * u[0] + from_p[1] * u[1]
    # the line's own height there (PX4 takes the target's: off the track after a corner the vehicle then
    # headed for the next altitude at once, 1.7 m below a climb-then-descend corner, measured in process)
    frac = max(0.0, min(1.0, along / math.hypot(target[0] - prev[0], target[1] - prev[1])))
    closest = (prev[0] + u[0] * along, prev[1] + u[1] * along, prev[2] + (target[2] - prev[2]) * frac)
    if u[0] * to_t[0] + u[1] * to_t[1] < 0.0:
        return pos, target, nxt
    if along < 0.0 and math.hypot(*from_p) > acc_rad_m:
        return pos, prev, target
    if math.hypot(pos[0] - closest[0], pos[1] - closest[1]) > acc_rad_m:
        return pos, closest, target
    return prev, target, nxt


class Trajectory:
    """Reference generator for auto modes (see the module docstring).

    Parameters
    ----------
    pos : sequence of 3 float
        Initial reference position, local NED, m.
    vel : sequence of 3 float
        Initial reference velocity, NED, m/s.

    Attributes
    ----------
    axes : list of 3 VelocitySmoothing
        North, east and down.
    unsmoothed_vel : list of 3 float
        Last velocity setpoint before smoothing, NED, m/s.
    emergency_braking : bool
        Braking at 1 g because the reference started far beyond the speed limits.
    """

    #: skip the computation of a step that provably keeps the reference at rest on its target (see _rest_step);
    #: False computes every step in full (the tests compare)
    rest_skip = True

    def __init__(self, pos=(0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0)):
        self.axes = [VelocitySmoothing() for _ in range(3)]
        self.unsmoothed_vel = [0.0, 0.0, 0.0]
        self.emergency_braking = False
        self._max_speed_prev = 0.0
        self._rest_key = None          # (waypoints, limits) of the last step that started and ended at rest
        self.reset(pos, vel)

    @property
    def pos(self) -> list:
        """Reference position, local NED, m."""
        return [a.x for a in self.axes]

    @property
    def vel(self) -> list:
        """Reference velocity, NED, m/s."""
        return [a.v for a in self.axes]

    @property
    def acc(self) -> list:
        """Reference acceleration, NED, m/s^2."""
        return [a.a for a in self.axes]

    def reset(self, pos, vel=(0.0, 0.0, 0.0), acc=(0.0, 0.0, 0.0)) -> None:
        """Restart the reference at a given state.

        Parameters
        ----------
        pos : sequence of 3 float
            Reference position, local NED, m.
        vel : sequence of 3 float
            Reference velocity, NED, m/s.
        acc : sequence of 3 float
            Reference acceleration, NED, m/s^2.
        """
        for i, ax in enumerate(self.axes):
            ax.reset(acc[i], vel[i], pos[i])
        self.unsmoothed_vel = [0.0, 0.0, 0.0]
        self.emergency_braking = False

    # ----------------------------------------------------------------- main entry
    def update(self, pos_ned_m, waypoints, dt_s: float, lim: TrajLimits, single: bool = False,
               force_stop: bool = False):
        """Advance the reference one step.

        Parameters
        ----------
        pos_ned_m : sequence of 3 float
            Vehicle position, local NED, m (for the time stretch).
        waypoints : sequence of 3 (sequence of 3 float)
            Previous waypoint, target, next waypoint, local NED, m.  ``next == target`` stops at the target.
        dt_s : float
            Step, s.
        lim : TrajLimits
            Speed, acceleration and jerk limits, acceptance radii.
        single : bool
            Fly straight at the target (no line following), PX4's single-waypoint call.
        force_stop : bool
            Brake to a stop within the limits, wherever that is.

        Returns
        -------
        pos : tuple of 3 float
            Reference position, local NED, m.
        vel : tuple of 3 float
            Reference (feed-forward) velocity, NED, m/s.
        acc : tuple of 3 float
            Reference (feed-forward) acceleration, NED, m/s^2.
        """
        self._check_emergency(lim)
        self._set_constraints(lim)
        rest_key = (tuple(map(tuple, waypoints)), lim) if single and not force_stop else None
        at_rest = rest_key is not None and not self.emergency_braking and self._at_rest_on(waypoints[1])
        if at_rest and self.rest_skip and rest_key == self._rest_key and self._rest_step_is_identity(pos_ned_m, dt_s):
            return self._rest_step(waypoints[1])
        if force_stop or self.emergency_braking:
            v_sp = [0.0, 0.0, 0.0]
        else:
            wps = waypoints if single else internal_waypoints(pos_ned_m, waypoints, lim.acc_rad_xy_m)
            v_sp = self._velocity_setpoint(wps, single, lim)
        self.unsmoothed_vel = v_sp
        self._integrate(pos_ned_m, v_sp, dt_s, lim)
        target, nxt = waypoints[1], waypoints[2]
        a0, a1, a2 = self.axes
        p = (a0.x, a1.x, a2.x)
        if (tuple(nxt) == tuple(target) and math.dist(p, target) < 0.02
                and math.sqrt(a0.v ** 2 + a1.v ** 2 + a2.v ** 2) < 0.05):
            self.reset(target)          # arrived and still: sit exactly on the target
            p = (a0.x, a1.x, a2.x)
            # a step that started at rest on this target and ended here again: the next one with the same
            # waypoints and limits is the identity (see _rest_step)
            self._rest_key = rest_key if at_rest else None
        else:
            self._rest_key = None
        return p, (a0.v, a1.v, a2.v), (a0.a, a1.a, a2.a)

    # ----------------------------------------------------------------- holding still on the target
    def _at_rest_on(self, target) -> bool:
        """Every axis sits exactly on ``target`` with zero jerk, acceleration and velocity."""
        a0, a1, a2 = self.axes
        return (a0.x == target[0] and a1.x == target[1] and a2.x == target[2]
                and a0.v == 0.0 and a1.v == 0.0 and a2.v == 0.0 and a0.a == 0.0 and a1.a == 0.0 and a2.a == 0.0
                and a0.j == 0.0 and a1.j == 0.0 and a2.j == 0.0)

    def _rest_step_is_identity(self, pos_ned_m, dt_s: float) -> bool:
        """The full step from rest would plan nothing (velocity limits >= 0, finite jerk) and integrate a finite time."""
        for ax in self.axes:
            if not (ax.max_vel >= 0.0 and math.isfinite(ax.max_jerk)):
                return False
        return math.isfinite(dt_s) and all(math.isfinite(v) for v in pos_ned_m)

    def _rest_step(self, target):
        """What :meth:`update` computes for a single-target step that starts at rest on the target it held last step.

        The velocity setpoint is zero (the unit vector to the target is zero), every axis plans nothing
        (direction 0), the integration over any finite time keeps the state, and the arrival check resets
        the reference onto the target: only the bookkeeping remains, the same values the full step writes
        (``tests/unit/test_trajectory_rest.py`` compares both).
        """
        for ax in self.axes:
            ax._vel_sp = max(-ax.max_vel, min(ax.max_vel, 0.0))
            ax._local_time = 0.0
            ax._direction = 0
            ax._t1 = ax._t2 = ax._t3 = 0.0
        self.reset(target)              # as the arrival check does (zero signs, unsmoothed velocity, braking)
        a0, a1, a2 = self.axes
        return (a0.x, a1.x, a2.x), (a0.v, a1.v, a2.v), (a0.a, a1.a, a2.a)

    # ----------------------------------------------------------------- constraints
    def _check_emergency(self, lim: TrajLimits) -> None:
        """PX4 ``_checkEmergencyBraking``: on beyond 1.3x the limits, off when stopped."""
        a0, a1, a2 = self.axes
        vx, vy, vz = a0.v, a1.v, a2.v
        if not self.emergency_braking:
            self.emergency_braking = (vz > 1.3 * lim.vel_dn_m_s or vz < -1.3 * lim.vel_up_m_s
                                      or math.hypot(vx, vy) > 1.3 * lim.vel_max_xy_m_s)
        elif abs(vz) < 0.01 and math.hypot(vx, vy) <= 0.01:
            self.emergency_braking = False

    def _set_constraints(self, lim: TrajLimits) -> None:
        """PX4 ``_updateTrajConstraints``: vertical limits by the direction of the last unsmoothed setpoint."""
        x, y, z = self.axes
        x.max_jerk, x.max_accel, x.max_vel = lim.jerk_m_s3, lim.acc_xy_m_s2, lim.vel_max_xy_m_s
        y.max_jerk, y.max_accel, y.max_vel = lim.jerk_m_s3, lim.acc_xy_m_s2, lim.vel_max_xy_m_s
        z.max_jerk = lim.jerk_m_s3
        if self.unsmoothed_vel[2] < 0.0:
            z.max_accel, z.max_vel = lim.acc_up_m_s2, lim.vel_up_m_s
        else:
            z.max_accel, z.max_vel = lim.acc_dn_m_s2, lim.vel_dn_m_s
        if self.emergency_braking:
            for ax in self.axes:
                ax.max_accel, ax.max_jerk = _G, _G

    # ----------------------------------------------------------------- velocity setpoint
    def _is_turning(self, target, lim: TrajLimits) -> bool:
        """The reference's velocity is more than ~10 deg off the direction to the target (and not near it)."""
        p, v = self.pos, self.vel
        to_t = (target[0] - p[0], target[1] - p[1])
        if math.hypot(v[0], v[1]) <= 0.2 or math.hypot(*to_t) <= lim.acc_rad_xy_m:
            return False
        u_v, u_t = _unit(v[:2]), _unit(to_t)
        return u_v[0] * u_t[0] + u_v[1] * u_t[1] < 0.98

    def _l1_point(self, waypoints, lim: TrajLimits, clamp: bool = False, l1_min_m: float = L1_TURN_MIN_M):
        """Point on the line previous -> target, ``max(acceptance radius, l1_min_m)`` from the reference (PX4 L1,
        whose minimum is 5 m: with a smaller acceptance radius the turn then rejoined the next leg well beyond
        it, 0.97 m inside a 90 deg corner 3 m after a 3 m radius, measured in process); with ``clamp`` never
        beyond the target."""
        prev, target = waypoints[0], waypoints[1]
        p = self.pos
        leg = [target[i] - prev[i] for i in range(3)]
        leg_len = math.sqrt(sum(x * x for x in leg))
        u = [x / leg_len for x in leg] if leg_len > _EPS else [0.0, 0.0, 0.0]
        along = sum((p[i] - prev[i]) * u[i] for i in range(3))
        if along >= leg_len:
            return tuple(target)
        closest = [prev[i] + u[i] * along for i in range(3)]
        cross = math.dist(closest, p)
        l1 = max(lim.acc_rad_xy_m, l1_min_m)
        ahead = math.sqrt(l1 * l1 - cross * cross) if l1 > cross else 0.0
        if clamp and along + ahead >= leg_len:
            return tuple(target)
        return tuple(closest[i] + ahead * u[i] for i in range(3))

    def _max_z_speed(self, waypoints, lim: TrajLimits) -> float:
        """PX4 ``_getMaxZSpeed``: stop at (or turn through) the target altitude within the vertical limits."""
        z = self.axes[2]
        p = self.pos
        target, nxt = waypoints[1], waypoints[2]
        arrival = 0.0
        if abs(target[2] - nxt[2]) > 0.001:
            # the path in the (horizontal distance, down) plane
            d1 = math.hypot(target[0] - p[0], target[1] - p[1])
            d2 = d1 + math.hypot(nxt[0] - target[0], nxt[1] - target[1])
            u_in = _unit([d1, target[2] - p[2]])
            u_out = _unit([d1 - d2, target[2] - nxt[2]])
            alpha = math.acos(max(-1.0, min(1.0, u_in[0] * u_out[0] + u_in[1] * u_out[1])))
            alpha = max(0.0, min(alpha, math.pi - _EPS))
            arrival = min(max_speed_in_waypoint(alpha, z.max_accel, lim.acc_rad_z_m), z.max_vel)
        return min(z.max_vel, max_speed_from_distance(z.max_jerk, z.max_accel, abs(target[2] - p[2]), arrival))

    def _velocity_setpoint(self, waypoints, single: bool, lim: TrajLimits):
        """PX4 ``_generateVelocitySetpoint`` (3-D position target)."""
        target = waypoints[1]
        p = self.pos
        turning = not single and self._is_turning(target, lim)
        if turning:
            crossing = self._l1_point(waypoints, lim)
        else:
            # line following on the straight too (PX4 aims at the target there): after a corner cut, or a
            # takeoff accepted NAV_MC_ALT_RAD short of its altitude, the whole leg was flown on the line from
            # the cut to the target (0.9 m above a 1:3 climb, 0.8 m beside a level leg after a 90 deg turn with
            # a 5 m acceptance radius, measured in process); the L1 point brings the reference back onto it
            crossing = target if single else self._l1_point(waypoints, lim, clamp=True, l1_min_m=L1_LINE_MIN_M)
        if not single and not min(p[2], target[2]) <= crossing[2] <= max(p[2], target[2]):
            # vertically aim no further than the target altitude, never away from it (PX4 aims at it): a reference
            # at the target altitude but off the line (a goto taken over from the takeoff climb, whose momentum
            # carried it above the line from 9.5 to 10 m) had z_speed 0 and its whole velocity scaled to 0 with it
            crossing = (crossing[0], crossing[1], min(max(p[2], target[2]), max(min(p[2], target[2]), crossing[2])))
        u = _unit([crossing[i] - p[i] for i in range(3)])
        xy_speed = xy_speed_from_waypoints((tuple(p), waypoints[1], waypoints[2]), lim)
        z_speed = self._max_z_speed(waypoints, lim)
        if turning:
            xy_speed = min(self._max_speed_prev, xy_speed)
        else:
            self._max_speed_prev = xy_speed
        s = math.sqrt(xy_speed * xy_speed + z_speed * z_speed)
        v = clamp_norm([x * s for x in u], (0, 1), xy_speed)
        return clamp_norm(v, (2,), z_speed)

    # ----------------------------------------------------------------- smoothing
    def _integrate(self, pos_ned_m, v_sp, dt_s: float, lim: TrajLimits) -> None:
        """PX4 ``_generateTrajectory``: plan each axis, synchronise, integrate (xy clock stretched by the lag)."""
        p, v = self.pos, self.vel
        dx, dy = p[0] - pos_ned_m[0], p[1] - pos_ned_m[1]
        stretch = 1.0
        if lim.err_max_xy_m > _EPS and dx * v[0] + dy * v[1] >= 0.0:
            stretch = 1.0 - max(0.0, min(1.0, math.hypot(dx, dy) / lim.err_max_xy_m))
        a0, a1, a2 = axes = self.axes
        a0.update_durations(v_sp[0])
        a1.update_durations(v_sp[1])
        a2.update_durations(v_sp[2])
        time_synchronization(axes)
        a0.update_traj(dt_s, stretch)
        a1.update_traj(dt_s, stretch)
        a2.update_traj(dt_s, 1.0)
