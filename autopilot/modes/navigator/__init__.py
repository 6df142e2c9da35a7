"""Navigator: what each auto mode flies (takeoff, hold/goto, land, RTL, mission), as position setpoints.

Pure logic, PX4 ``navigator`` style: one class per navigator mode (:class:`TakeoffMode`,
:class:`HoldMode`, :class:`LandMode`, :class:`RtlMode`, :class:`MissionMode`) with ``on_activation`` /
``on_active`` / ``on_inactivation``, sharing a :class:`NavContext`; :class:`Navigator` dispatches to the
active one.  :meth:`Navigator.update` takes the vehicle's local position/velocity, the home, the local
frame's origin, the time and dt, and returns a :class:`NavOutput` with a trajectory setpoint (position
+ feed-forward velocity and acceleration, NaN = not controlled) and requests for the commander (switch
mode) and the ground station (MISSION_ITEM_REACHED, status texts).
"""
from __future__ import annotations

from autopilot.mav_enums import MissionState
from autopilot.modes.home import Home
from autopilot.modes.mode_table import Mode
from autopilot.modes.navigator.context import (GotoTarget, ModeEntry, NavContext, NavigatorMode, NavOutput,
                                               NavTick)
from autopilot.modes.navigator import follow, orbit
from autopilot.modes.navigator.follow import FollowMode, FollowPhase
from autopilot.modes.navigator.hold import HoldMode, HoldPhase
from autopilot.modes.navigator.land import LandMode, LandPhase
from autopilot.modes.navigator.mission import POSITION_ITEMS, MissionMode, MissionPhase
from autopilot.modes.navigator.orbit import OrbitMode, OrbitPhase, OrbitRequest, OrbitStatus, OrbitYaw
from autopilot.modes.navigator.rtl import RtlMode, RtlPhase
from autopilot.modes.navigator.takeoff import TakeoffMode, TakeoffPhase
from autopilot.params import INT32, ParamDef

_make_tick = NavTick._make
_new_tuple = tuple.__new__
_GOTO, _COMPLETE = HoldPhase.GOTO, MissionState.COMPLETE     # enum members as globals (read every tick)

__all__ = ["PARAMS", "Navigator", "NavOutput", "NavContext", "NavTick", "ModeEntry", "GotoTarget", "Home",
           "NavigatorMode", "TakeoffMode", "HoldMode", "LandMode", "RtlMode", "MissionMode", "TakeoffPhase",
           "HoldPhase", "LandPhase", "RtlPhase", "MissionPhase", "POSITION_ITEMS", "OrbitMode", "OrbitPhase",
           "OrbitRequest", "OrbitStatus", "OrbitYaw", "FollowMode", "FollowPhase"]

PARAMS = (
    ParamDef("MIS_TAKEOFF_ALT", 2.5, 0.0, 1000.0, "m", "Default takeoff altitude above home"),
    ParamDef("MPC_TKO_SPEED", 1.5, 1.0, 5.0, "m/s", "Takeoff climb rate"),
    ParamDef("MPC_TKO_RAMP_T", 3.0, 0.0, 10.0, "s", "Takeoff ramp time"),
    ParamDef("MPC_XY_CRUISE", 5.0, 1.0, 20.0, "m/s", "Default horizontal speed in auto modes"),
    ParamDef("MPC_ACC_HOR", 3.0, 2.0, 15.0, "m/s^2", "Horizontal acceleration in auto modes"),
    ParamDef("MPC_ACC_UP_MAX", 4.0, 2.0, 15.0, "m/s^2", "Maximum upwards acceleration in auto modes"),
    ParamDef("MPC_ACC_DOWN_MAX", 3.0, 2.0, 15.0, "m/s^2", "Maximum downwards acceleration in auto modes"),
    ParamDef("MPC_JERK_AUTO", 4.0, 1.0, 80.0, "m/s^3", "Jerk limit in auto modes"),
    ParamDef("MPC_Z_V_AUTO_UP", 3.0, 0.5, 8.0, "m/s", "Climb speed in auto modes"),
    ParamDef("MPC_Z_V_AUTO_DN", 1.5, 0.5, 4.0, "m/s", "Descent speed in auto modes"),
    ParamDef("MPC_XY_TRAJ_P", 0.5, 0.1, 1.0, "", "Share of MPC_ACC_HOR used for turns at waypoints"),
    ParamDef("MPC_XY_ERR_MAX", 2.0, 0.1, 10.0, "m", "Horizontal lag at which the auto trajectory waits"),
    ParamDef("MPC_LAND_SPEED", 0.7, 0.6, 4.0, "m/s", "Landing descent speed"),
    ParamDef("MPC_LAND_ALT1", 10.0, 0.0, 122.0, "m", "Altitude where the landing slow-down starts"),
    ParamDef("MPC_LAND_ALT2", 5.0, 0.0, 122.0, "m", "Altitude below which the land speed is used"),
    ParamDef("MPC_YAW_MODE", 0, 0, 4, "", "Yaw in auto modes (0: towards the waypoint)", INT32),
    ParamDef("NAV_ACC_RAD", 2.0, 0.05, 200.0, "m", "Default waypoint acceptance radius"),
    ParamDef("NAV_MC_ALT_RAD", 0.8, 0.05, 200.0, "m", "Vertical acceptance radius"),
    ParamDef("RTL_RETURN_ALT", 60.0, 0.0, 150.0, "m", "Return altitude above the destination (home or rally point)"),
    ParamDef("RTL_DESCEND_ALT", 30.0, 2.0, 100.0, "m", "Altitude above the destination RTL descends to before landing"),
    ParamDef("RTL_LAND_DELAY", 0.0, -1.0, 300.0, "s",
             "Hover time above the destination before landing (-1: never land)"),
    ParamDef("RTL_MIN_DIST", 10.0, 0.5, 100.0, "m",
             "Horizontal radius around the destination where the RTL_CONE_ANG cone sets the return altitude"),
    ParamDef("RTL_TYPE", 0, 0, 3, "", "Return type (0: home or closest rally point, direct path)", INT32,
             ((0, "Return to closest safe point (home or rally point) via direct path"),
              (1, "Return to closest rally point, else home, via direct path (mission landing: not supported)"),
              (2, "Mission path return (not supported: returns home via direct path)"),
              (3, "Return via direct path to closest of home and rally points (mission landing: not supported)"))),
    ParamDef("RTL_CONE_ANG", 45, 0, 90, "deg", "Half-angle of the return altitude cone around the destination", INT32,
             ((0, "No cone, always climb to RTL_RETURN_ALT above destination"), (25, "25 degrees half cone angle"),
              (45, "45 degrees half cone angle"), (65, "65 degrees half cone angle"),
              (80, "80 degrees half cone angle"),
              (90, "90 degrees (used as 89: near the destination climb only to 2 x NAV_ACC_RAD)"))),
) + orbit.PARAMS + follow.PARAMS


class Navigator:
    """Dispatcher over the navigator modes.

    Parameters
    ----------
    params : mapping of str to float
        Parameter store (read live).

    Attributes
    ----------
    mode : Mode or None
        The mode last entered (:meth:`enter`); modes without a navigator class fly nothing here.
    ctx : NavContext
        The shared context.
    takeoff, hold, land, rtl, mission_mode, orbit, follow : NavigatorMode
        The mode objects.
    """

    def __init__(self, params):
        self.p = params
        self.ctx = NavContext(params)
        self.mode: Mode | None = None
        self.takeoff = TakeoffMode(self.ctx)
        self.hold = HoldMode(self.ctx)
        self.land = LandMode(self.ctx)
        self.rtl = RtlMode(self.ctx, lambda: self.mission_mode.mission)
        self.mission_mode = MissionMode(self.ctx)
        self.orbit = OrbitMode(self.ctx)
        self.follow = FollowMode(self.ctx)
        self._modes: dict[Mode, NavigatorMode] = {Mode.TAKEOFF: self.takeoff, Mode.HOLD: self.hold,
                                                  Mode.LAND: self.land, Mode.RTL: self.rtl,
                                                  Mode.MISSION: self.mission_mode}
        self._modes[Mode.ORBIT] = self.orbit
        self._modes[Mode.FOLLOW_ME] = self.follow
        self._active: NavigatorMode | None = None

    # ----------------------------------------------------------------- read-outs
    @property
    def phase(self):
        """Phase of the active mode (its own enum), None outside the navigator modes."""
        return self._active.phase if self._active is not None else None

    @property
    def goto_active(self) -> bool:
        """True while HOLD flies a reposition target."""
        return self._active is self.hold and self.hold.phase == _GOTO

    @property
    def target(self) -> tuple | None:
        """Target of the current leg, local NED, m."""
        return self.ctx.target

    @property
    def orbit_status(self) -> OrbitStatus | None:
        """ORBIT_EXECUTION_STATUS values while ORBIT is active (None otherwise)."""
        return self.orbit.status if self._active is self.orbit else None

    @property
    def yaw_sp(self) -> float:
        """Yaw setpoint, rad (NaN: keep the heading)."""
        return self.ctx.yaw_sp

    @property
    def cruise_override(self) -> float | None:
        """Horizontal speed override, m/s (None: ``MPC_XY_CRUISE``)."""
        return self.ctx.cruise_override

    def set_cruise_speed(self, speed_m_s: float | None) -> None:
        """Set or clear (None) the horizontal speed override (DO_CHANGE_SPEED, reposition speed).

        Parameters
        ----------
        speed_m_s : float or None
            Horizontal speed, m/s.
        """
        self.ctx.cruise_override = speed_m_s

    # ----------------------------------------------------------------- mission plan (MissionMode)
    @property
    def mission(self) -> tuple:
        """The mission items."""
        return self.mission_mode.mission

    @property
    def mission_version(self) -> int:
        """Version of the uploaded plan (-1: none)."""
        return self.mission_mode.mission_version

    @property
    def mission_cur(self) -> int:
        """Current mission item."""
        return self.mission_mode.mission_cur

    @property
    def mission_state(self) -> MissionState:
        """MISSION_CURRENT.mission_state."""
        return self.mission_mode.mission_state

    @property
    def has_mission(self) -> bool:
        """A plan with at least one item is loaded."""
        return bool(self.mission_mode.mission)

    @property
    def mission_complete(self) -> bool:
        """The mission has been flown to its end."""
        return self.mission_mode.mission_state == _COMPLETE

    def set_mission(self, items, version: int) -> None:
        """Replace the mission plan (see :meth:`MissionMode.set_mission`).

        Parameters
        ----------
        items : iterable of mission items
            The plan.
        version : int
            Its version.
        """
        self.mission_mode.set_mission(items, version)

    def set_current(self, seq: int) -> bool:
        """Make ``seq`` the current mission item (see :meth:`MissionMode.set_current`).

        Parameters
        ----------
        seq : int
            Item index.

        Returns
        -------
        bool
            False if there is no such item.
        """
        return self.mission_mode.set_current(seq)

    def set_rally(self, items, version: int) -> None:
        """Replace the rally plan RTL chooses from (see :meth:`RtlMode.set_rally`).

        Parameters
        ----------
        items : iterable of mission items
            The rally points (MAV_CMD_NAV_RALLY_POINT).
        version : int
            Its version.
        """
        self.rtl.set_rally(items, version)

    def leave_mission(self) -> None:
        """The commander leaves MISSION: an active mission pauses."""
        self.mission_mode.on_inactivation()

    # ----------------------------------------------------------------- mode entry
    def enter(self, mode: Mode, pos, vel, yaw: float, landed: bool, t_us: int, home: Home | None,
              goto: GotoTarget | None = None, takeoff_alt_rel: float | None = None) -> None:
        """Called by the commander on every mode entry (and on a goto/takeoff re-target).

        Resets the yaw setpoint to the current heading and the trajectory to the current state (at rest
        when landed), then activates the mode's class.

        Parameters
        ----------
        mode : Mode
            The mode entered.
        pos, vel : tuple of 3 float
            Position (m) and velocity (m/s), local NED.
        yaw : float
            Heading, rad.
        landed : bool
            Land detector state.
        t_us : int
            Time, us.
        home : Home or None
            Home.
        goto : GotoTarget or None
            Reposition target (HOLD).
        takeoff_alt_rel : float or None
            Takeoff altitude above home, m (TAKEOFF).
        """
        ctx = self.ctx
        prev_mode, prev_target = self.mode, ctx.target
        self.mode = mode
        ctx.yaw_sp = yaw
        if not landed:
            ctx.traj.reset(pos, vel)
        else:
            ctx.traj.reset(pos)
        if self._active is not None and self._active is not self._modes.get(mode) and mode != prev_mode:
            if self._active in (self.orbit, self.follow):
                self._active.on_inactivation()
        self._active = self._modes.get(mode)
        if self._active is not None:
            self._active.on_activation(ModeEntry(t_us, pos, vel, landed, home, prev_mode, prev_target, goto,
                                                 takeoff_alt_rel))
        if mode == Mode.MISSION and not self.has_mission and ctx.target is None:
            ctx.target = tuple(pos)         # PX4: MISSION without a mission is accepted and holds here

    # ----------------------------------------------------------------- per-tick
    def update(self, t_us: int, dt_s: float, pos, vel, yaw: float, landed: bool, home: Home | None,
               origin_lla: tuple | None) -> NavOutput:
        """One navigator step of the active mode.

        Parameters
        ----------
        t_us : int
            Time, us.
        dt_s : float
            Step, s.
        pos, vel : tuple of 3 float
            Position (m) and velocity (m/s), local NED.
        yaw : float
            Heading, rad (unused).
        landed : bool
            Land detector state.
        home : Home or None
            Home.
        origin_lla : tuple of 3 float or None
            Local frame origin (lat deg, lon deg, alt AMSL m), to place mission items.

        Returns
        -------
        NavOutput
            Setpoint and requests (empty outside the navigator modes).
        """
        out = NavOutput()
        active = self._active
        if active is self.hold:
            active.step(out, dt_s, pos, landed)             # its on_active without the NavTick
        elif active is not None:
            active.on_active(out, _new_tuple(NavTick, (t_us, dt_s, pos, vel, landed, home, origin_lla)))   # NavTick._make
        return out

    def finish_line_step(self, out: NavOutput) -> None:
        """Run the trajectory step :meth:`update` left in ``out.line_step`` (if any) as it would have run it.

        For a caller that sets ``ctx.defer_line_step`` and then needs the setpoint without position control in the
        same call (a mode switch, the motors idling, a yaw-rate setpoint, or emergency braking): ``out.pos_sp``,
        ``vel_sp`` and ``acc_sp`` get ``Trajectory.update``'s result, ``out.line_step`` is cleared.

        Parameters
        ----------
        out : NavOutput
            This step's output (written).
        """
        line = out.line_step
        if line is not None:
            out.line_step = None
            out.pos_sp, out.vel_sp, out.acc_sp = self.ctx.traj.update(line[0], line[1], line[2], line[3], False, False)
