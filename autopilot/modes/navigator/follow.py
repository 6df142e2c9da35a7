"""FOLLOW_ME: follow a moving target fed by FOLLOW_TARGET (PX4 ``FlightTaskAutoFollowTarget``, AUTO sub mode 8).

The ground station (MAVSDK ``follow_me``) sends FOLLOW_TARGET with the target's position (WGS-84,
AMSL) and, when it knows it, its velocity (NED).  :class:`FollowMode` keeps a filtered estimate of the
target (:func:`filter_target`: the previous estimate carried forward by the target's velocity, blended
with the new measurement, ``FLW_TGT_RS`` the weight of the old estimate, PX4's responsiveness) and
flies to the follow point :func:`follow_point`: ``FLW_TGT_DST`` from the target in the direction of the
target's course turned by ``FLW_TGT_FA`` (180 deg: behind), at ``FLW_TGT_HT`` above home
(``FLW_TGT_ALT_M`` 0 and 1) or above the target (2, 3-D tracking).  The follow angle turns about the
target at most at ``FLW_TGT_MAX_VEL`` (orbital speed).  Far from the follow point the vehicle flies
the jerk-limited trajectory; near it the setpoint is the follow point with the target's velocity as
feed-forward.  The vehicle faces the target.  Without a target for :data:`TARGET_TIMEOUT_US` it holds.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from autopilot.control.traj_math import braking_distance
from autopilot.frames import lla_to_ned
from autopilot.modes.navigator.context import ModeEntry, NavigatorMode, NavOutput, NavTick, hdist
from autopilot.params import INT32, ParamDef

NAN = float("nan")
TARGET_TIMEOUT_US = 3_000_000       #: no FOLLOW_TARGET for this long: hold (no extrapolation)
EXTRAPOLATE_MAX_S = 2.0             #: the estimate is carried forward by the velocity at most this long
TRACK_ENTER_M, TRACK_LEAVE_M = 3.0, 8.0

PARAMS = (
    ParamDef("FLW_TGT_HT", 8.0, 8.0, 500.0, "m", "Follow target height"),
    ParamDef("FLW_TGT_DST", 8.0, 1.0, 100.0, "m", "Distance to follow target from"),
    ParamDef("FLW_TGT_FA", 180.0, -180.0, 180.0, "deg", "Follow angle relative to the target's heading"),
    ParamDef("FLW_TGT_ALT_M", 0, 0, 2, "", "Altitude control mode (0: 2D, 1: 2D + terrain, 2: 3D)", INT32,
             values=((0, "2D tracking"), (1, "2D tracking with terrain following"), (2, "3D tracking"))),
    ParamDef("FLW_TGT_MAX_VEL", 5.0, 0.0, 20.0, "m/s", "Maximum tangential velocity setting for generating "
             "the follow orbit trajectory"),
    ParamDef("FLW_TGT_RS", 0.1, 0.0, 1.0, "", "Responsiveness to target movement in the target estimator"),
)


@dataclass(frozen=True)
class TargetReport:
    """One FOLLOW_TARGET, in the local frame.

    Attributes
    ----------
    t_us : int
        Vehicle time of receipt, us.
    pos_ned_m : tuple of 3 float
        Target position, local NED, m.
    vel_ned_m_s : tuple of 3 float
        Target velocity, NED, m/s (NaN: unknown).
    """
    t_us: int
    pos_ned_m: tuple
    vel_ned_m_s: tuple


class FollowPhase(Enum):
    """Phases of FOLLOW_ME."""
    WAIT = "wait"           #: no target yet (or lost): hold
    APPROACH = "approach"   #: fly to the follow point
    TRACK = "track"         #: on the follow point, moving with the target


def filter_target(est_pos, est_vel, est_t_us: int, rep: TargetReport, responsiveness: float):
    """Blend a new target report into the estimate (PX4's FLW_TGT_RS filter, carried forward by the velocity).

    Parameters
    ----------
    est_pos, est_vel : tuple of 3 float or None
        Previous estimate: position (m) and velocity (m/s), local NED; None: no estimate yet.
    est_t_us : int
        Time of the previous estimate, us.
    rep : TargetReport
        The new report.
    responsiveness : float
        ``FLW_TGT_RS`` in [0, 1]: the weight of the previous estimate (0: take the report as it is).

    Returns
    -------
    tuple of (tuple, tuple)
        New position (m) and velocity (m/s), local NED, at ``rep.t_us``.
    """
    meas_vel_ok = all(v == v for v in rep.vel_ned_m_s)
    if est_pos is None:
        return tuple(rep.pos_ned_m), (tuple(rep.vel_ned_m_s) if meas_vel_ok else (0.0, 0.0, 0.0))
    dt = min(max((rep.t_us - est_t_us) * 1e-6, 0.0), EXTRAPOLATE_MAX_S)
    pred = tuple(p + v * dt for p, v in zip(est_pos, est_vel))
    w = min(max(responsiveness, 0.0), 1.0)
    pos = tuple(w * a + (1.0 - w) * b for a, b in zip(pred, rep.pos_ned_m))
    if meas_vel_ok:
        vel = tuple(w * a + (1.0 - w) * b for a, b in zip(est_vel, rep.vel_ned_m_s))
    elif dt > 0:
        fd = tuple((b - a) / dt for a, b in zip(est_pos, rep.pos_ned_m))
        vel = tuple(w * a + (1.0 - w) * b for a, b in zip(est_vel, fd))
    else:
        vel = tuple(est_vel)
    return pos, vel


def follow_point(target_ned_m, bearing_rad: float, distance_m: float, z_m: float) -> tuple:
    """The point ``distance_m`` from the target along a bearing, at a height.

    Parameters
    ----------
    target_ned_m : tuple of 3 float
        Target, local NED, m.
    bearing_rad : float
        Direction from the target to the follow point, rad from north towards east.
    distance_m : float
        Horizontal distance, m.
    z_m : float
        Down coordinate of the point, local NED, m.

    Returns
    -------
    tuple of 3 float
        The follow point, local NED, m.
    """
    return (target_ned_m[0] + distance_m * math.cos(bearing_rad),
            target_ned_m[1] + distance_m * math.sin(bearing_rad), z_m)


class FollowMode(NavigatorMode):
    """FOLLOW_ME (FOLLOW_TARGET).

    Parameters
    ----------
    ctx : NavContext
        The navigator's shared context.
    """

    def __init__(self, ctx):
        super().__init__(ctx)
        self.phase = FollowPhase.WAIT
        self._est_pos = None
        self._est_vel = (0.0, 0.0, 0.0)
        self._est_t_us = 0
        self._course = NAN           # the target's course, rad
        self._bearing = NAN          # target -> follow point, rad (slewed)
        self._hold = None

    def set_target(self, t_us: int, lat_deg: float, lon_deg: float, alt_amsl_m: float, vel_ned_m_s, origin_lla) -> None:
        """Take a FOLLOW_TARGET report (kept also outside FOLLOW_ME: the estimate is ready on entry).

        Parameters
        ----------
        t_us : int
            Vehicle time of receipt, us.
        lat_deg, lon_deg : float
            Target position, WGS-84, deg.
        alt_amsl_m : float
            Target altitude, m AMSL.
        vel_ned_m_s : tuple of 3 float
            Target velocity, NED, m/s (NaN: unknown).
        origin_lla : tuple of 3 float or None
            The local frame's origin; None: the report is dropped.
        """
        if origin_lla is None:
            return
        rep = TargetReport(t_us, lla_to_ned(lat_deg, lon_deg, alt_amsl_m, *origin_lla), tuple(vel_ned_m_s))
        if self._est_pos is not None and t_us - self._est_t_us > TARGET_TIMEOUT_US:
            self._est_pos = None
        self._est_pos, self._est_vel = filter_target(self._est_pos, self._est_vel, self._est_t_us, rep,
                                                     self.p["FLW_TGT_RS"])
        self._est_t_us = t_us
        if math.hypot(self._est_vel[0], self._est_vel[1]) > 0.5:
            self._course = math.atan2(self._est_vel[1], self._est_vel[0])

    def on_activation(self, entry: ModeEntry) -> None:
        """Hold here until a target is known; the follow angle starts from the current bearing to the target.

        Parameters
        ----------
        entry : ModeEntry
            Uses ``pos_ned_m``.
        """
        self.phase = FollowPhase.WAIT
        self._bearing = NAN
        self._hold = tuple(entry.pos_ned_m)
        self.ctx.target = self._hold

    def target_now(self, t_us: int):
        """The target estimate carried forward to ``t_us`` (None: no target, or lost).

        Parameters
        ----------
        t_us : int
            Time, us.

        Returns
        -------
        tuple of (tuple, tuple) or None
            Position (m) and velocity (m/s), local NED.
        """
        if self._est_pos is None or t_us - self._est_t_us > TARGET_TIMEOUT_US:
            return None
        dt = min(max((t_us - self._est_t_us) * 1e-6, 0.0), EXTRAPOLATE_MAX_S)
        return tuple(p + v * dt for p, v in zip(self._est_pos, self._est_vel)), self._est_vel

    def _goal_bearing(self, pos, tgt) -> float:
        fa = math.radians(self.p["FLW_TGT_FA"])
        if self._course == self._course:
            return self._course + fa
        return math.atan2(pos[1] - tgt[1], pos[0] - tgt[0])       # no course yet: stay on this side

    def _slew_bearing(self, goal: float, dt_s: float, dist_m: float) -> float:
        if self._bearing != self._bearing:
            return goal
        step = self.p["FLW_TGT_MAX_VEL"] / max(dist_m, 1.0) * dt_s
        err = math.remainder(goal - self._bearing, 2 * math.pi)
        return math.remainder(self._bearing + max(-step, min(step, err)), 2 * math.pi)

    def _lead_point(self, goal, tv, speed_m_s: float):
        """The next waypoint of the approach: ahead of the follow point along the target's course.

        The trajectory passes a waypoint at the speed from which it can still stop at the next one
        (:func:`~autopilot.control.traj_math.xy_speed_from_waypoints`); the lead point is the braking
        distance ``v (v / (2 a) + 2 a / j)`` ahead, so the follow point is passed at the target's speed
        (``MPC_XY_CRUISE`` at most) instead of the vehicle stopping on it and lagging behind a moving target.

        Parameters
        ----------
        goal : tuple of 3 float
            Follow point, local NED, m.
        tv : tuple of 3 float
            Target velocity, NED, m/s.
        speed_m_s : float
            Target horizontal speed, m/s.

        Returns
        -------
        tuple of 3 float or None
            Lead point, local NED, m (None, a stop on the follow point, for a target standing still).
        """
        p = self.p
        v = min(speed_m_s, p["MPC_XY_CRUISE"])
        if v < 0.1:
            return None
        a, j = p["MPC_ACC_HOR"], p["MPC_JERK_AUTO"]
        lead = max(braking_distance(v, j, a, 2.0 * a), 1.01 * p["NAV_ACC_RAD"])
        return (goal[0] + tv[0] / speed_m_s * lead, goal[1] + tv[1] / speed_m_s * lead, goal[2])

    def on_active(self, out: NavOutput, tick: NavTick) -> None:
        """Fly to / with the follow point; hold without a target.

        Parameters
        ----------
        out : NavOutput
            Setpoint and yaw.
        tick : NavTick
            This step's inputs.
        """
        ctx, p, pos = self.ctx, self.p, tick.pos_ned_m
        now = self.target_now(tick.t_us)
        if now is None:
            if self.phase != FollowPhase.WAIT:
                self._hold = ctx.target or tuple(pos)
                self.phase = FollowPhase.WAIT
            ctx.fly_to(out, tick.dt_s, self._hold, pos)
            return
        tgt, tv = now
        dist = p["FLW_TGT_DST"]
        self._bearing = self._slew_bearing(self._goal_bearing(pos, tgt), tick.dt_s, dist)
        home_z = tick.home.ned_m[2] if tick.home is not None else 0.0
        z = (tgt[2] if p["FLW_TGT_ALT_M"] == 2 else home_z) - p["FLW_TGT_HT"]
        goal = follow_point(tgt, self._bearing, dist, z)
        if hdist(pos, tgt) > 1.0:
            ctx.yaw_sp = math.atan2(tgt[1] - pos[1], tgt[0] - pos[0])
        gap = hdist(pos, goal)
        if self.phase != FollowPhase.TRACK and gap < TRACK_ENTER_M:
            self.phase = FollowPhase.TRACK
        elif self.phase == FollowPhase.TRACK and gap > TRACK_LEAVE_M:
            self.phase = FollowPhase.APPROACH
        elif self.phase == FollowPhase.WAIT:
            self.phase = FollowPhase.APPROACH
        ctx.target = goal
        if self.phase == FollowPhase.APPROACH:
            speed = math.hypot(tv[0], tv[1])
            ctx.fly_to(out, tick.dt_s, goal, pos, prev=tuple(pos), nxt=self._lead_point(goal, tv, speed),
                       cruise=max(p["MPC_XY_CRUISE"], speed + 1.0))
            return
        vel = (tv[0], tv[1], tv[2] if p["FLW_TGT_ALT_M"] == 2 else 0.0)
        out.pos_sp, out.vel_sp, out.acc_sp = goal, vel, (NAN, NAN, NAN)
        ctx.traj.reset(goal, vel)
        out.yaw_sp = ctx.yaw_sp
