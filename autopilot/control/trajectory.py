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
* vertically the same with the climb/descent limits (PX4 ``_getMaxZSpeed``), the speed at the target no
  more than the next leg allows vertically (:func:`~autopilot.control.traj_math.z_speed_at_waypoint`);
* line following: while turning (velocity more than ~10 deg off the direction to the target) the velocity
  points at an L1 point on the line previous -> target (PX4 ``_getCrossingPoint`` / ``_getL1Point``);
* the trajectory's clock slows while the vehicle lags behind it horizontally (``MPC_XY_ERR_MAX``);
* emergency braking (1 g, 1 g/s jerk, to a stop) when the reference starts beyond 1.3x the speed limits.

The output is a TrajectorySetpoint-like triple (position, feed-forward velocity and acceleration).
"""
from __future__ import annotations

import math

from autopilot.control.traj_math import (TrajLimits, braking_distance, max_speed_from_distance,
                                         max_speed_in_waypoint, speed_at_waypoint, xy_speed_from_waypoints)
from autopilot.control import traj_setpoint, traj_state
from autopilot.control.inner_kernel import _DEFAULT as _KDEFAULT, compiled_default, entry_point
from autopilot.control.traj_waypoints import internal_waypoints
from autopilot.control.traj_methods import TrajectoryMethods
from autopilot.control.velocity_smoothing import VelocitySmoothing

__all__ = ["TrajLimits", "Trajectory", "internal_waypoints", "max_speed_from_distance", "max_speed_in_waypoint", "braking_distance",
           "speed_at_waypoint", "xy_speed_from_waypoints"]

_EPS = 1.1920929e-07
_G = 9.80665
_STEP_KERNELS: dict = {}         # traj_setpoint.kernel(compiled)'s entry_point by the flag
_LINE_KERNELS: dict = {}         # traj_state.kernel(compiled)'s entry_point by the flag


class Trajectory(TrajectoryMethods):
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
    #: a rest step on the target object and limits object of the previous rest step, with nothing between them,
    #: returns that step's tuples (it would rewrite the values the axes hold); False rewrites them (the tests compare)
    rest_rewrite_skip = True
    _rest_target = _rest_lim = _rest_out = _lim_in = None   # the last rest step's target, limits and result
    _rest_wps = None        # the last rest step's waypoints when it returned the tuples of the one before
    _rest_hit = False       # the last _rest_step returned the previous one's tuples
    #: plan, synchronise and integrate the axes with the numba-compiled
    #: :func:`~autopilot.control.traj_kernel.integrate_axes` (False: the same function in Python; the same doubles;
    #: None: :func:`~autopilot.control.inner_kernel.compiled_default` at each step)
    compiled = None
    #: the regular step (internal waypoints, velocity setpoint, smoothing) as one
    #: :func:`~autopilot.control.traj_setpoint.traj_step` call (False: the methods; the same doubles)
    fused = True
    #: a line-following step (``single`` False) runs :func:`~autopilot.control.traj_state.line_step` on the state
    #: vector, which then holds the state until something reads the axes (False: the attribute form; the same
    #: doubles, ``tests/unit/test_traj_state.py``)
    state_vector = True
    _st = _st_c = None              # the state vector and its kind (compiled: float64 array; else a list)
    _st_live = False                # the state vector holds the state (the axes objects are behind it)
    _lim_obj = _lim_vec = None      # the TrajLimits object and its limits vector (of _st_c's kind)

    def __init__(self, pos=(0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0)):
        self._axes = [VelocitySmoothing() for _ in range(3)]
        self._unsmoothed = [0.0, 0.0, 0.0]
        self.emergency_braking = False
        self._msp = 0.0
        self._rest_key = None          # (waypoints, limits) of the last step that started and ended at rest
        self._leg_key = None           # (target, next, limits) objects of the cached last-leg speed
        self._leg_speed = 0.0
        self.reset(pos, vel)

    @property
    def axes(self) -> list:
        """The three :class:`VelocitySmoothing` axes (north, east, down), brought up to date from the state vector."""
        self._rest_wps = None           # (the caller may change them)
        if self._st_live:
            self._st_live = False
            traj_state.store(self._st, self._axes, self)
        return self._axes

    @axes.setter
    def axes(self, axes) -> None:
        if self._st_live:
            self.axes
        self._axes = axes

    @property
    def unsmoothed_vel(self) -> list:
        """Last velocity setpoint before smoothing, NED, m/s."""
        if self._st_live:
            self.axes
        return self._unsmoothed

    @unsmoothed_vel.setter
    def unsmoothed_vel(self, v) -> None:
        if self._st_live:
            self.axes
        self._unsmoothed = v

    @property
    def _max_speed_prev(self) -> float:
        """The last straight-flight horizontal speed, m/s."""
        if self._st_live:
            self.axes
        return self._msp

    @_max_speed_prev.setter
    def _max_speed_prev(self, v) -> None:
        if self._st_live:
            self.axes
        self._msp = v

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
        self._rest_target = None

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
        if not single:
            if not force_stop and not self.emergency_braking and self.fused and self.state_vector:
                out = self._line_step(pos_ned_m, waypoints, dt_s, lim)
                if out is not None:
                    return out
        elif (waypoints is self._rest_wps and self._rest_target is not None and lim is self._rest_lim
              and not force_stop and not self.emergency_braking and self.rest_skip and self.rest_rewrite_skip
              and len(pos_ned_m) == 3):
            # the rest step after a rest step that returned its tuples, on the same waypoints and limits objects
            # (nothing between): the emergency check, the constraints and the identity check see the values they
            # saw then and write what the axes hold; only the finiteness of this step's position and dt is new
            p0, p1, p2 = pos_ned_m
            if p0 - p0 == 0.0 and p1 - p1 == 0.0 and p2 - p2 == 0.0 and dt_s - dt_s == 0.0:     # isfinite
                return self._rest_out
        a0, a1, a2 = self.axes
        # _check_emergency(lim) and _set_constraints(lim), inline (the hot path)
        if not self.emergency_braking:
            vz = a2.v
            self.emergency_braking = (vz > 1.3 * lim.vel_dn_m_s or vz < -1.3 * lim.vel_up_m_s
                                      or math.hypot(a0.v, a1.v) > 1.3 * lim.vel_max_xy_m_s)
        elif abs(a2.v) < 0.01 and math.hypot(a0.v, a1.v) <= 0.01:
            self.emergency_braking = False
        jerk, acc_xy, vmax_xy = lim.jerk_m_s3, lim.acc_xy_m_s2, lim.vel_max_xy_m_s
        a0.max_jerk, a0.max_accel, a0.max_vel = jerk, acc_xy, vmax_xy
        a1.max_jerk, a1.max_accel, a1.max_vel = jerk, acc_xy, vmax_xy
        a2.max_jerk = jerk
        if self.unsmoothed_vel[2] < 0.0:
            a2.max_accel, a2.max_vel = lim.acc_up_m_s2, lim.vel_up_m_s
        else:
            a2.max_accel, a2.max_vel = lim.acc_dn_m_s2, lim.vel_dn_m_s
        if self.emergency_braking:
            for ax in self.axes:
                ax.max_accel, ax.max_jerk = _G, _G
        w0, w1, w2 = waypoints
        target, nxt = w1, w2
        if single and not force_stop:
            wt = (waypoints if type(waypoints) is tuple and type(w0) is tuple and type(w1) is tuple
                  and type(w2) is tuple else tuple(map(tuple, waypoints)))
            rest_key = (wt, lim)
        else:
            rest_key = None
        # (the previous rest step's target object, nothing between: its axes sit on it at rest, see _rest_step)
        at_rest = rest_key is not None and not self.emergency_braking and (target is self._rest_target
                                                                           or self._at_rest_on(target))
        if at_rest and self.rest_skip and rest_key == self._rest_key and self._rest_step_is_identity(pos_ned_m, dt_s):
            self._lim_in = lim
            out = self._rest_step(target)
            # (its tuples again, wt immutable: the next such step may skip straight to them, see the top)
            self._rest_wps = waypoints if self._rest_hit and wt is waypoints else None
            return out
        self._rest_target = None                # the axes change below
        if force_stop or self.emergency_braking:
            v_sp = [0.0, 0.0, 0.0]
            self.unsmoothed_vel = v_sp
            self._integrate(pos_ned_m, v_sp, dt_s, lim)
        elif self.fused:
            # _fused_step, inline (the hot path)
            on = self.compiled
            if on is None:          # compiled_default(), its list read here once it is set
                on = _KDEFAULT[0] if _KDEFAULT else compiled_default()
            k = _STEP_KERNELS.get(on)
            if k is None:               # (and the line step's kernel with it: loaded at the first step, not later)
                k = _STEP_KERNELS[on] = entry_point(traj_setpoint.kernel(on))
                _LINE_KERNELS.setdefault(on, entry_point(traj_state.kernel(on)))
                from autopilot.control import outer_step        # (with position control: the flight stack's)
                outer_step._KERNELS.setdefault(on, entry_point(outer_step.kernel(on)))
            i0a, i0v, i0x, i1a, i1v, i1x, i2a, i2v, i2x = a0.a, a0.v, a0.x, a1.a, a1.v, a1.x, a2.a, a2.v, a2.x
            (s0, s1, s2, self._max_speed_prev,
             a0.j, a0.a, a0.v, a0.x, a0._vel_sp, a0._local_time, a0._direction, a0._t1, a0._t2, a0._t3,
             a1.j, a1.a, a1.v, a1.x, a1._vel_sp, a1._local_time, a1._direction, a1._t1, a1._t2, a1._t3,
             a2.j, a2.a, a2.v, a2.x, a2._vel_sp, a2._local_time, a2._direction, a2._t1, a2._t2, a2._t3) = k(
                pos_ned_m[0], pos_ned_m[1], pos_ned_m[2], w0[0], w0[1], w0[2], w1[0], w1[1], w1[2],
                w2[0], w2[1], w2[2], single, lim.acc_rad_xy_m, lim.acc_rad_z_m, jerk, acc_xy,
                lim.traj_p, lim.cruise_xy_m_s, lim.err_max_xy_m, self._max_speed_prev,
                i0a, i0v, i0x, jerk, acc_xy, vmax_xy, i1a, i1v, i1x, jerk, acc_xy, vmax_xy,
                i2a, i2v, i2x, jerk, a2.max_accel, a2.max_vel, dt_s)
            self.unsmoothed_vel = [s0, s1, s2]
            a0._init, a1._init, a2._init = (i0a, i0v, i0x), (i1a, i1v, i1x), (i2a, i2v, i2x)
        else:
            wps = waypoints if single else internal_waypoints(pos_ned_m, waypoints, lim.acc_rad_xy_m)
            v_sp = self._velocity_setpoint(wps, single, lim)
            self.unsmoothed_vel = v_sp
            self._integrate(pos_ned_m, v_sp, dt_s, lim)
        p = (a0.x, a1.x, a2.x)
        if ((nxt if type(nxt) is tuple else tuple(nxt)) == (target if type(target) is tuple else tuple(target))
                and math.dist(p, target) < 0.02 and math.sqrt(a0.v ** 2 + a1.v ** 2 + a2.v ** 2) < 0.05):
            self.reset(target)          # arrived and still: sit exactly on the target
            p = (a0.x, a1.x, a2.x)
            # a step that started at rest on this target and ended here again: the next one with the same
            # waypoints and limits is the identity (see _rest_step)
            self._rest_key = rest_key if at_rest else None
        else:
            self._rest_key = None
        return p, (a0.v, a1.v, a2.v), (a0.a, a1.a, a2.a)

    def _line_step(self, pos_ned_m, waypoints, dt_s: float, lim: TrajLimits):
        """:meth:`update`'s line-following step on the state vector (:func:`~autopilot.control.traj_state.line_step`).

        Returns what :meth:`update` returns, or None when the reference starts braking (nothing was changed: the
        caller's braking step follows).  The state stays in the vector (``_st_live``) until something reads the
        axes, the unsmoothed velocity or ``_max_speed_prev`` (their properties copy it back).
        """
        on = self.compiled
        if on is None:              # compiled_default(), its list read here once it is set
            on = _KDEFAULT[0] if _KDEFAULT else compiled_default()
        st = traj_state.prepare(self, lim, on)
        k = _LINE_KERNELS.get(on)
        if k is None:
            k = _LINE_KERNELS[on] = entry_point(traj_state.kernel(on))
        w0, target, nxt = waypoints
        code, x0, x1, x2, v0, v1, v2, c0, c1, c2 = k(
            st, self._lim_vec, pos_ned_m[0], pos_ned_m[1], pos_ned_m[2], w0[0], w0[1], w0[2],
            target[0], target[1], target[2], nxt[0], nxt[1], nxt[2], dt_s)
        if code == 1:
            return None
        # (code 2: arrived and still, the kernel did reset(target)'s writes; emergency_braking stays False)
        self._st_live = True
        self._rest_target = self._rest_key = None
        return (x0, x1, x2), (v0, v1, v2), (c0, c1, c2)

    # ----------------------------------------------------------------- holding still on the target
    def _at_rest_on(self, target) -> bool:
        """Every axis sits exactly on ``target`` with zero jerk, acceleration and velocity."""
        a0, a1, a2 = self.axes
        return (a0.x == target[0] and a1.x == target[1] and a2.x == target[2]
                and a0.v == 0.0 and a1.v == 0.0 and a2.v == 0.0 and a0.a == 0.0 and a1.a == 0.0 and a2.a == 0.0
                and a0.j == 0.0 and a1.j == 0.0 and a2.j == 0.0)

    def _rest_step_is_identity(self, pos_ned_m, dt_s: float) -> bool:
        """The full step from rest would plan nothing (velocity limits >= 0, finite jerk) and integrate a finite time."""
        a0, a1, a2 = self.axes
        isfinite = math.isfinite
        if not (a0.max_vel >= 0.0 and isfinite(a0.max_jerk) and a1.max_vel >= 0.0 and isfinite(a1.max_jerk)
                and a2.max_vel >= 0.0 and isfinite(a2.max_jerk)):
            return False
        if len(pos_ned_m) == 3:                       # all(...) over the three, written out
            return isfinite(dt_s) and isfinite(pos_ned_m[0]) and isfinite(pos_ned_m[1]) and isfinite(pos_ned_m[2])
        return isfinite(dt_s) and all(isfinite(v) for v in pos_ned_m)

    def _rest_step(self, target):
        """What :meth:`update` computes for a single-target step that starts at rest on the target it held last step.

        The velocity setpoint is zero (the unit vector to the target is zero), every axis plans nothing
        (direction 0), the integration over any finite time keeps the state, and the arrival check resets
        the reference onto the target: only the bookkeeping remains, the same values the full step writes
        (``tests/unit/test_trajectory_rest.py`` compares both).  The next rest step on the same ``target``
        object with the same limits object (:meth:`reset` and every other step of :meth:`update` clear it)
        would write the very values the axes hold again: it returns this step's tuples instead
        (``rest_rewrite_skip``; ``tests/unit/test_trajectory_rest_rewrite.py`` compares both).
        """
        lim = self._lim_in
        if target is self._rest_target and lim is self._rest_lim and self.rest_rewrite_skip:
            self._rest_hit = True
            return self._rest_out               # the axes hold what the lines below would write
        self._rest_hit = False
        for ax, t in zip(self.axes, target):
            mv = ax.max_vel                           # max(-mv, min(mv, 0.0)) as conditionals (the same picks)
            m = 0.0 if 0.0 < mv else mv
            ax._vel_sp = m if m > -mv else -mv
            ax._local_time = 0.0
            ax._direction = 0
            ax._t1 = ax._t2 = ax._t3 = 0.0
            # self.reset(target) per axis, written out: VelocitySmoothing.reset(0.0, 0.0, t)
            ax.j, ax.a, ax.v, ax.x = 0.0, 0.0, 0.0, float(t)
            ax._init = (0.0, 0.0, ax.x)
        self.unsmoothed_vel = [0.0, 0.0, 0.0]     # the rest of reset (zero signs, unsmoothed velocity, braking)
        self.emergency_braking = False
        a0, a1, a2 = self.axes
        out = self._rest_out = (a0.x, a1.x, a2.x), (a0.v, a1.v, a2.v), (a0.a, a1.a, a2.a)
        # (a list could change in between; rest_rewrite_skip False keeps every shortcut off)
        self._rest_target = target if type(target) is tuple and self.rest_rewrite_skip else None
        self._rest_lim = lim
        return out
