"""The trajectory's step as methods (``Trajectory.fused = False``, the braking step and the tests' reference).

:class:`TrajectoryMethods` holds :class:`~autopilot.control.trajectory.Trajectory`'s velocity setpoint (PX4
``_generateVelocitySetpoint`` with its helpers) and smoothing (``_generateTrajectory``) as methods on the axes'
attributes; :func:`~autopilot.control.traj_setpoint.traj_step` and :func:`~autopilot.control.traj_state.line_step`
are the same expressions as one kernel call (moved here verbatim from ``trajectory.py``, session 8).
"""
from __future__ import annotations

import math

from autopilot.control import traj_kernel
from autopilot.control.inner_kernel import compiled_default
from autopilot.control.traj_setpoint import _clamp_xy_z, _is_turning
from autopilot.control.traj_math import TrajLimits, max_speed_from_distance, speed_at_waypoint, z_speed_at_waypoint
from autopilot.control.traj_waypoints import L1_LINE_MIN_M, l1_point

_EPS = 1.1920929e-07


class TrajectoryMethods:
    """The velocity setpoint and smoothing of :class:`~autopilot.control.trajectory.Trajectory` as methods (a mixin:
    the class provides ``axes``, ``compiled`` and ``_max_speed_prev``, ``_leg_key``, ``_leg_speed``)."""

    # ----------------------------------------------------------------- velocity setpoint
    def _is_turning(self, target, lim: TrajLimits) -> bool:
        """The reference's velocity is more than ~10 deg off the direction to the target (and not near it)."""
        a0, a1 = self.axes[0], self.axes[1]
        return _is_turning(a0.v, a1.v, a0.x, a1.x, target[0], target[1], lim.acc_rad_xy_m)   # (the kernel's helper)

    def _max_z_speed(self, waypoints, lim: TrajLimits) -> float:
        """PX4 ``_getMaxZSpeed``: stop at (or turn through, :func:`~autopilot.control.traj_math.z_speed_at_waypoint`)
        the target altitude within the vertical limits."""
        a0, a1, z = self.axes
        pz = z.x
        target = waypoints[1]
        arrival = z_speed_at_waypoint((a0.x, a1.x, pz), waypoints[0], target, waypoints[2], z.max_jerk, z.max_accel,
                                      z.max_vel, lim)
        return min(z.max_vel, max_speed_from_distance(z.max_jerk, z.max_accel, abs(target[2] - pz), arrival))

    def _xy_speed(self, p, waypoints, lim: TrajLimits) -> float:
        """``xy_speed_from_waypoints((p, target, next), lim)``; the last leg's speed (target -> next, a stop) is
        reused while the same target, next and limits objects come in (immutable: the same values)."""
        target, nxt = waypoints[1], waypoints[2]
        key = self._leg_key
        if key is not None and key[0] is target and key[1] is nxt and key[2] is lim:
            speed = self._leg_speed
        else:
            at_target = speed_at_waypoint(target, nxt, nxt, 0.0, lim)
            dist = math.hypot(target[0] - nxt[0], target[1] - nxt[1])
            speed = max_speed_from_distance(lim.jerk_m_s3, lim.acc_xy_m_s2, dist, at_target)
            cruise = lim.cruise_xy_m_s
            speed = speed if speed < cruise else cruise                # min(cruise, ...)
            if type(target) is tuple and type(nxt) is tuple:
                self._leg_key, self._leg_speed = (target, nxt, lim), speed
        at_target = speed_at_waypoint(p, target, nxt, speed, lim)
        dist = math.hypot(p[0] - target[0], p[1] - target[1])
        speed = max_speed_from_distance(lim.jerk_m_s3, lim.acc_xy_m_s2, dist, at_target)
        cruise = lim.cruise_xy_m_s
        return speed if speed < cruise else cruise

    def _velocity_setpoint(self, waypoints, single: bool, lim: TrajLimits):
        """PX4 ``_generateVelocitySetpoint`` (3-D position target)."""
        target = waypoints[1]
        a0, a1, a2 = self.axes
        p = (a0.x, a1.x, a2.x)
        turning = not single and self._is_turning(target, lim)
        if turning:
            crossing = l1_point(waypoints, p, lim.acc_rad_xy_m)
        else:
            # line following on the straight too (PX4 aims at the target there): after a corner cut, or a
            # takeoff accepted NAV_MC_ALT_RAD short of its altitude, the whole leg was flown on the line from
            # the cut to the target (0.9 m above a 1:3 climb, 0.8 m beside a level leg after a 90 deg turn with
            # a 5 m acceptance radius, measured in process); the L1 point brings the reference back onto it
            crossing = target if single else l1_point(waypoints, p, lim.acc_rad_xy_m, True, L1_LINE_MIN_M)
        if not single and not min(p[2], target[2]) <= crossing[2] <= max(p[2], target[2]):
            # vertically aim no further than the target altitude, never away from it (PX4 aims at it): a reference
            # at the target altitude but off the line (a goto taken over from the takeoff climb, whose momentum
            # carried it above the line from 9.5 to 10 m) had z_speed 0 and its whole velocity scaled to 0 with it
            crossing = (crossing[0], crossing[1], min(max(p[2], target[2]), max(min(p[2], target[2]), crossing[2])))
        d0, d1, d2 = crossing[0] - p[0], crossing[1] - p[1], crossing[2] - p[2]
        n = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)                # _unit
        if n > _EPS:
            u0, u1, u2 = d0 / n, d1 / n, d2 / n
        else:
            u0 = u1 = u2 = 0.0
        xy_speed = self._xy_speed(p, waypoints, lim)
        z_speed = self._max_z_speed(waypoints, lim)
        if turning:
            prev_max = self._max_speed_prev
            xy_speed = xy_speed if xy_speed < prev_max else prev_max  # min(prev, xy_speed)
        else:
            self._max_speed_prev = xy_speed
        # clamp_norm(v, (0, 1), xy_speed), then clamp_norm(v, (2,), z_speed): the kernel's own helper
        v0, v1, v2 = _clamp_xy_z(u0, u1, u2, xy_speed, z_speed)
        return [v0, v1, v2]

    # ----------------------------------------------------------------- smoothing
    def _integrate(self, pos_ned_m, v_sp, dt_s: float, lim: TrajLimits) -> None:
        """PX4 ``_generateTrajectory``: plan each axis, synchronise, integrate (xy clock stretched by the lag).

        The axes' ``update_durations``, :func:`~autopilot.control.velocity_smoothing.time_synchronization` and
        ``update_traj`` are :func:`~autopilot.control.traj_kernel.integrate_axes` (one call for the three axes).
        """
        a0, a1, a2 = self.axes
        init = (a0.a, a0.v, a0.x), (a1.a, a1.v, a1.x), (a2.a, a2.v, a2.x)     # each axis's plan starts here
        dx, dy = a0.x - pos_ned_m[0], a1.x - pos_ned_m[1]
        stretch = 1.0
        err_max = lim.err_max_xy_m
        if err_max > _EPS and dx * a0.v + dy * a1.v >= 0.0:
            r = math.hypot(dx, dy) / err_max
            r = r if r < 1.0 else 1.0
            stretch = 1.0 - (r if r > 0.0 else 0.0)
        (a0.j, a0.a, a0.v, a0.x, a0._vel_sp, a0._local_time, a0._direction, a0._t1, a0._t2, a0._t3,
         a1.j, a1.a, a1.v, a1.x, a1._vel_sp, a1._local_time, a1._direction, a1._t1, a1._t2, a1._t3,
         a2.j, a2.a, a2.v, a2.x, a2._vel_sp, a2._local_time, a2._direction, a2._t1, a2._t2, a2._t3) = \
            traj_kernel.kernel(compiled_default() if self.compiled is None else self.compiled)(
                a0.a, a0.v, a0.x, a0.max_jerk, a0.max_accel, a0.max_vel,
                a1.a, a1.v, a1.x, a1.max_jerk, a1.max_accel, a1.max_vel,
                a2.a, a2.v, a2.x, a2.max_jerk, a2.max_accel, a2.max_vel, v_sp[0], v_sp[1], v_sp[2], dt_s, stretch)
        a0._init, a1._init, a2._init = init
