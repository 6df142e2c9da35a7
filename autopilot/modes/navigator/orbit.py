"""ORBIT: circle a centre at a radius and tangential speed (PX4 ``FlightTaskOrbit``, MAV_CMD_DO_ORBIT).

PX4 v1.15 runs the orbit as a flight task of the POSCTL sub mode ORBIT (nav_state 21, custom main 3
sub 1).  The command (:class:`OrbitRequest`) sets the radius (its sign the direction: positive
clockwise seen from above), the tangential speed, the yaw behaviour (:class:`OrbitYaw`) and the
centre (NaN: the current position, or the current centre when already orbiting) and altitude (NaN:
keep).  PX4's ``_sanitizeParams``: the radius is clipped to [1 m, ``MC_ORBIT_RAD_MAX``], the speed to
``MPC_XY_VEL_MAX`` and then to the centripetal limit ``v^2 <= MPC_ACC_HOR * r``.

The vehicle first flies (jerk-limited, at ``MPC_XY_CRUISE``) to the closest point of the circle
(:attr:`OrbitPhase.APPROACH`); then (:attr:`OrbitPhase.CIRCLE`) the setpoint runs along the circle:
the angle advances at ``v / r`` and the setpoint is position on the circle, tangential velocity and
centripetal acceleration (:func:`orbit_setpoint`); the speed ramps up at ``MPC_ACC_HOR / 2`` from the
approach's stop.  ORBIT_EXECUTION_STATUS is built from :attr:`OrbitMode.status`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum, IntEnum
from typing import NamedTuple

from autopilot.frames import lla_to_ned, ned_to_lla
from autopilot.modes.navigator.context import ModeEntry, NavigatorMode, NavOutput, NavTick, hdist
from autopilot.params import ParamDef

NAN = float("nan")
RADIUS_MIN_M = 1.0          #: PX4 FlightTaskOrbit ``_radius_min``
DEFAULT_SPEED_M_S = 1.0     #: PX4's tangential speed before a command sets one
ON_CIRCLE_M = 0.5           #: the approach ends this close to the circle point

PARAMS = (
    ParamDef("MC_ORBIT_RAD_MAX", 1000.0, 1.0, 10000.0, "m", "Maximum radius of orbit"),
)


class OrbitYaw(IntEnum):
    """ORBIT_YAW_BEHAVIOUR (MAVLink), as MAV_CMD_DO_ORBIT param3 gives it."""
    HOLD_FRONT_TO_CIRCLE_CENTER = 0
    HOLD_INITIAL_HEADING = 1
    UNCONTROLLED = 2
    HOLD_FRONT_TANGENT_TO_CIRCLE = 3
    RC_CONTROLLED = 4


class OrbitPhase(Enum):
    """Phases of ORBIT."""
    APPROACH = "approach"       #: fly to the closest point of the circle
    CIRCLE = "circle"           #: run along the circle


@dataclass(frozen=True)
class OrbitRequest:
    """A MAV_CMD_DO_ORBIT, decoded (NaN = not given).

    Attributes
    ----------
    radius_m : float
        Radius, m; positive clockwise, negative counter-clockwise (seen from above).
    speed_m_s : float
        Tangential speed, m/s (its sign is ignored: the radius gives the direction).
    yaw : OrbitYaw or None
        Yaw behaviour (None: keep, initially towards the centre).
    lat_deg, lon_deg : float
        Centre, WGS-84, deg (NaN: the current position, or the current centre when orbiting).
    alt_amsl_m : float
        Altitude, m AMSL (NaN: keep the current altitude).
    """
    radius_m: float = NAN
    speed_m_s: float = NAN
    yaw: OrbitYaw | None = None
    lat_deg: float = NAN
    lon_deg: float = NAN
    alt_amsl_m: float = NAN


class OrbitStatus(NamedTuple):
    """What ORBIT_EXECUTION_STATUS reports.

    Attributes
    ----------
    radius_m : float
        Radius, m, signed (positive clockwise).
    lat_deg, lon_deg : float
        Centre, WGS-84, deg.
    alt_amsl_m : float
        Orbit altitude, m AMSL.
    yaw : OrbitYaw
        Yaw behaviour.
    """
    radius_m: float
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    yaw: OrbitYaw


def orbit_setpoint(center_ne_m, radius_m: float, speed_m_s: float, angle_rad: float):
    """The setpoint on a circle at an angle (PX4 ``FlightTaskOrbit::_generate_circle_setpoints``).

    Parameters
    ----------
    center_ne_m : tuple of 2 float
        Centre, local north and east, m.
    radius_m : float
        Radius, m (> 0).
    speed_m_s : float
        Tangential speed, m/s; positive clockwise seen from above (the angle grows).
    angle_rad : float
        Angle of the point from north towards east, rad.

    Returns
    -------
    tuple of 3 tuples of 2 float
        Position (m), velocity (m/s) and acceleration (m/s^2), north and east: the point on the circle,
        the tangential velocity and the centripetal acceleration ``v^2 / r`` towards the centre.
    """
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    pos = (center_ne_m[0] + radius_m * c, center_ne_m[1] + radius_m * s)
    vel = (-s * speed_m_s, c * speed_m_s)
    a = speed_m_s * speed_m_s / radius_m
    return pos, vel, (-a * c, -a * s)


def sanitize(radius_m: float, speed_m_s: float, radius_max_m: float, speed_max_m_s: float, acc_max_m_s2: float):
    """PX4's ``_sanitizeParams``: radius clipped, speed clipped, then limited by the centripetal acceleration.

    Parameters
    ----------
    radius_m : float
        Radius, m (> 0).
    speed_m_s : float
        Tangential speed, m/s, signed (positive clockwise).
    radius_max_m : float
        ``MC_ORBIT_RAD_MAX``, m.
    speed_max_m_s : float
        ``MPC_XY_VEL_MAX``, m/s.
    acc_max_m_s2 : float
        ``MPC_ACC_HOR``, m/s^2.

    Returns
    -------
    tuple of (float, float)
        Radius (m) and signed speed (m/s) with ``v^2 <= a r``.
    """
    r = min(max(radius_m, RADIUS_MIN_M), radius_max_m)
    v = max(-speed_max_m_s, min(speed_max_m_s, speed_m_s))
    if v * v > acc_max_m_s2 * r:
        v = math.copysign(math.sqrt(acc_max_m_s2 * r), v)
    return r, v


class OrbitMode(NavigatorMode):
    """ORBIT (DO_ORBIT).

    Parameters
    ----------
    ctx : NavContext
        The navigator's shared context.
    """

    def __init__(self, ctx):
        super().__init__(ctx)
        self._pending: OrbitRequest | None = None
        self.radius_m = RADIUS_MIN_M
        self.speed_m_s = DEFAULT_SPEED_M_S          # signed: positive clockwise
        self.yaw = OrbitYaw.HOLD_FRONT_TO_CIRCLE_CENTER
        self.center_ne_m: tuple | None = None
        self.z_m = NAN
        self.angle_rad = 0.0
        self._v_now = 0.0
        self._initial_yaw = NAN
        self._active = False
        self._resolved = True
        self._entry: ModeEntry | None = None
        self._origin = None

    def request(self, req: OrbitRequest) -> None:
        """Hand over a DO_ORBIT before the mode is (re-)entered.

        Parameters
        ----------
        req : OrbitRequest
            The command's values.
        """
        self._pending = req

    def on_activation(self, entry: ModeEntry) -> None:
        """Take the pending request (centre and altitude resolved on the first step, which knows the origin).

        Parameters
        ----------
        entry : ModeEntry
            Uses ``pos_ned_m``, ``t_us``.
        """
        self._entry = entry
        self._resolved = False
        self.phase = OrbitPhase.APPROACH
        self.ctx.target = None

    def on_inactivation(self) -> None:
        """Leaving ORBIT: the next entry starts afresh (no centre kept)."""
        self._active = False
        self.center_ne_m = None

    @property
    def status(self) -> OrbitStatus | None:
        """ORBIT_EXECUTION_STATUS values while orbiting (None before the centre is known)."""
        if self.center_ne_m is None or self._origin is None or self.z_m != self.z_m:
            return None
        lat, lon, alt = ned_to_lla(self.center_ne_m[0], self.center_ne_m[1], self.z_m, *self._origin)
        return OrbitStatus(math.copysign(self.radius_m, self.speed_m_s), lat, lon, alt, self.yaw)

    def _resolve(self, tick: NavTick) -> None:
        req, self._pending = self._pending or OrbitRequest(), None
        pos, o = self._entry.pos_ned_m, tick.origin_lla
        self._origin = o
        r = abs(req.radius_m) if req.radius_m == req.radius_m and req.radius_m != 0 else self.radius_m
        v = abs(req.speed_m_s) if req.speed_m_s == req.speed_m_s else abs(self.speed_m_s)
        cw = req.radius_m > 0 if req.radius_m == req.radius_m and req.radius_m != 0 else self.speed_m_s >= 0
        p = self.p
        self.radius_m, self.speed_m_s = sanitize(r, v if cw else -v, p["MC_ORBIT_RAD_MAX"], p["MPC_XY_VEL_MAX"],
                                                 p["MPC_ACC_HOR"])
        if req.yaw is not None:
            self.yaw = req.yaw
        self._initial_yaw = self.ctx.yaw_sp
        if req.lat_deg == req.lat_deg and req.lon_deg == req.lon_deg and o is not None:
            n, e, _ = lla_to_ned(req.lat_deg, req.lon_deg, o[2], *o)
            self.center_ne_m = (n, e)
        elif not self._active or self.center_ne_m is None:
            self.center_ne_m = (pos[0], pos[1])
        if req.alt_amsl_m == req.alt_amsl_m and o is not None:
            self.z_m = o[2] - req.alt_amsl_m
        elif not self._active or self.z_m != self.z_m:
            self.z_m = pos[2]
        self._active = True
        self._resolved = True
        self.phase = OrbitPhase.APPROACH

    def _circle_point(self, pos) -> tuple:
        c, r = self.center_ne_m, self.radius_m
        dn, de = pos[0] - c[0], pos[1] - c[1]
        d = math.hypot(dn, de)
        a = math.atan2(de, dn) if d > 1e-3 else 0.0
        return (c[0] + r * math.cos(a), c[1] + r * math.sin(a), self.z_m), a

    def on_active(self, out: NavOutput, tick: NavTick) -> None:
        """Approach the circle, then run along it.

        Parameters
        ----------
        out : NavOutput
            Setpoint and yaw.
        tick : NavTick
            This step's inputs.
        """
        ctx = self.ctx
        if not self._resolved:
            self._resolve(tick)
        pos = tick.pos_ned_m
        if self.phase == OrbitPhase.APPROACH:
            if ctx.target is None:
                ctx.target, self.angle_rad = self._circle_point(pos)
                if hdist(pos, ctx.target) > 3.0:
                    ctx.yaw_sp = math.atan2(ctx.target[1] - pos[1], ctx.target[0] - pos[0])
            ctx.fly_to(out, tick.dt_s, ctx.target, pos, final_speed=0.0)
            vel = tick.vel_ned_m_s
            on_circle = hdist(pos, ctx.target) < ON_CIRCLE_M and abs(pos[2] - self.z_m) < 1.0
            if on_circle and math.hypot(vel[0], vel[1]) < 0.5:
                self.phase = OrbitPhase.CIRCLE
                self._v_now = 0.0
                if self._initial_yaw != self._initial_yaw:
                    self._initial_yaw = ctx.yaw_sp
            return
        self._circle_step(out, tick)

    def _circle_step(self, out: NavOutput, tick: NavTick) -> None:
        v_goal, r = self.speed_m_s, self.radius_m
        step = 0.5 * self.p["MPC_ACC_HOR"] * tick.dt_s
        self._v_now = max(-abs(v_goal), min(abs(v_goal), self._v_now + math.copysign(step, v_goal)))
        if abs(self._v_now - v_goal) < step:
            self._v_now = v_goal
        self.angle_rad = math.remainder(self.angle_rad + self._v_now / r * tick.dt_s, 2 * math.pi)
        p, v, a = orbit_setpoint(self.center_ne_m, r, self._v_now, self.angle_rad)
        out.pos_sp = (p[0], p[1], self.z_m)
        out.vel_sp = (v[0], v[1], 0.0)
        out.acc_sp = (a[0], a[1], NAN)
        self.ctx.traj.reset(out.pos_sp, out.vel_sp)     # a later mode starts from the orbit's motion
        self.ctx.target = out.pos_sp
        out.yaw_sp = self._yaw_sp()

    def _yaw_sp(self) -> float:
        a, y = self.angle_rad, self.yaw
        if y == OrbitYaw.HOLD_INITIAL_HEADING:
            return self._initial_yaw
        if y in (OrbitYaw.UNCONTROLLED, OrbitYaw.RC_CONTROLLED):
            return NAN
        if y == OrbitYaw.HOLD_FRONT_TANGENT_TO_CIRCLE:
            return math.remainder(a + math.copysign(math.pi / 2, self.speed_m_s), 2 * math.pi)
        return math.remainder(a + math.pi, 2 * math.pi)        # front to the centre
