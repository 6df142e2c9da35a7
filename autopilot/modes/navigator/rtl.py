"""RTL: climb, return to home or a rally point at the return altitude, descend, loiter, land (PX4 ``RTL`` /
``RtlDirect``, v1.15, multicopter).

The destination and the return altitude are chosen once, on the first step after activation (PX4 does it
on activation): :func:`~autopilot.modes.navigator.rtl_destination.choose_destination` (``RTL_TYPE``,
rally points) and :func:`~autopilot.modes.navigator.rtl_destination.return_height_m` (``RTL_RETURN_ALT``,
``RTL_CONE_ANG``, ``RTL_MIN_DIST``, ``NAV_ACC_RAD``).  Then the vehicle climbs where it is (only if below
the return altitude), flies to the destination, descends to ``min(RTL_DESCEND_ALT, return altitude)``
above it, waits ``RTL_LAND_DELAY`` (-1: for ever) and lands there.  Within ``RTL_MIN_DIST`` at the start,
and from the descent on, the heading is the destination's (home: the heading when home was set).
"""
from __future__ import annotations

import math
from enum import Enum

from autopilot.mav_enums import MavCmd
from autopilot.modes.mode_table import Mode
from autopilot.modes.navigator.context import ModeEntry, NavigatorMode, NavOutput, NavTick, hdist
from autopilot.modes.navigator.rtl_destination import RtlDestination, choose_destination, rally_points_ned, \
    return_height_m


class RtlPhase(Enum):
    """Phases of RTL, in order."""
    CLIMB = "climb"             #: choose the destination and the return altitude (one step)
    CLIMB_GO = "climb_go"       #: climb to it where we are
    RETURN = "return"           #: fly to the destination at it
    DESCEND = "descend"         #: descend to RTL_DESCEND_ALT above the destination
    LOITER = "loiter"           #: wait RTL_LAND_DELAY
    LAND = "land"               #: land at the destination


class RtlMode(NavigatorMode):
    """RTL.

    Parameters
    ----------
    ctx : NavContext
        The shared navigator context.
    mission : callable, optional
        Returns the current mission items (for ``RTL_TYPE`` 1-3: is there a mission, a landing pattern?).

    Attributes
    ----------
    rtl_alt : float
        Return altitude above the destination, m (chosen in CLIMB).
    destination : RtlDestination or None
        Where RTL goes (chosen in CLIMB).
    rally : tuple
        The rally plan (MAV_CMD_NAV_RALLY_POINT items, :meth:`set_rally`).
    rally_version : int
        Version of the rally plan (-1: none).
    hold_until_us : int or None
        End of the loiter above the destination, us.
    """

    def __init__(self, ctx, mission=None):
        super().__init__(ctx)
        self.rtl_alt = 0.0
        self.destination: RtlDestination | None = None
        self.rally: tuple = ()
        self.rally_version = -1
        self.hold_until_us: int | None = None
        self._mission = mission if mission is not None else (lambda: ())
        self._close = False

    def set_rally(self, items, version: int) -> None:
        """Replace the rally plan (used from the next RTL activation on).

        Parameters
        ----------
        items : iterable of mission items
            The rally points (MISSION_ITEM_INT-like, MAV_CMD_NAV_RALLY_POINT).
        version : int
            Its version.
        """
        self.rally = tuple(items)
        self.rally_version = version

    def on_activation(self, entry: ModeEntry) -> None:
        """Start at CLIMB, no target yet.

        Parameters
        ----------
        entry : ModeEntry
            Unused.
        """
        self.phase = RtlPhase.CLIMB
        self.ctx.target = None
        self.destination = None
        self.hold_until_us = None

    def _plan(self, out: NavOutput, tick: NavTick) -> None:
        """Choose the destination and the return altitude; set the climb target; say where we go."""
        p, pos, home = self.p, tick.pos_ned_m, tick.home
        items = tuple(self._mission())
        choice = choose_destination(pos, home, rally_points_ned(self.rally, tick.origin_lla, home),
                                    int(p["RTL_TYPE"]), any(it.command == MavCmd.DO_LAND_START for it in items),
                                    bool(items))
        out.texts = [*out.texts, *choice.texts]
        dest = self.destination = choice.destination
        d = dest.pos_ned_m
        dist = hdist(pos, d)
        self._close = dist < p["RTL_MIN_DIST"]
        self.rtl_alt = return_height_m(dist, d[2] - pos[2], p["RTL_RETURN_ALT"], p["RTL_CONE_ANG"],
                                       p["RTL_MIN_DIST"], p["NAV_ACC_RAD"])
        dest_amsl = home.alt_amsl_m + home.ned_m[2] - d[2]
        out.texts = [*out.texts, f"RTL: start return at {math.ceil(dest_amsl + self.rtl_alt)} m "
                                 f"({math.ceil(self.rtl_alt)} m above destination)"]
        self.ctx.target = (pos[0], pos[1], d[2] - self.rtl_alt)
        self.phase = RtlPhase.CLIMB_GO

    def _face_destination(self) -> None:
        """Take the destination's heading, if it has one."""
        yaw = self.destination.yaw_rad
        if yaw == yaw:
            self.ctx.yaw_sp = yaw

    def on_active(self, out: NavOutput, tick: NavTick) -> None:
        """Run the phase sequence; without a home ask for LAND.

        Parameters
        ----------
        out : NavOutput
            Setpoint, texts; ``switch_to`` LAND without a home.
        tick : NavTick
            This step's inputs.
        """
        p, ctx = self.p, self.ctx
        pos, home, dt_s, t_us = tick.pos_ned_m, tick.home, tick.dt_s, tick.t_us
        if home is None:
            out.switch_to = Mode.LAND
            return
        if self.phase == RtlPhase.CLIMB:
            self._plan(out, tick)
        d = self.destination.pos_ned_m
        if self.phase == RtlPhase.CLIMB_GO:
            ctx.fly_to(out, dt_s, ctx.target, pos)
            if abs(pos[2] - ctx.target[2]) < 1.0:
                self.phase = RtlPhase.RETURN
                ctx.target = (d[0], d[1], d[2] - self.rtl_alt)
        elif self.phase == RtlPhase.RETURN:
            if self._close:
                self._face_destination()
            else:
                ctx.face(pos, ctx.target)
            ctx.fly_to(out, dt_s, ctx.target, pos)
            if hdist(pos, ctx.target) < 1.0:
                self.phase = RtlPhase.DESCEND
                ctx.target = (d[0], d[1], d[2] - min(self.rtl_alt, p["RTL_DESCEND_ALT"]))
                self._face_destination()
        elif self.phase == RtlPhase.DESCEND:
            ctx.fly_to(out, dt_s, ctx.target, pos)
            if abs(pos[2] - ctx.target[2]) < 1.0:
                self.phase = RtlPhase.LOITER
                self.hold_until_us = t_us + int(max(p["RTL_LAND_DELAY"], 0.0) * 1e6)
                if p["RTL_LAND_DELAY"] < 0:
                    out.texts = [*out.texts, "RTL: completed, loitering"]
        elif self.phase == RtlPhase.LOITER:
            ctx.fly_to(out, dt_s, ctx.target, pos)
            if p["RTL_LAND_DELAY"] >= 0 and t_us >= self.hold_until_us:
                self.phase = RtlPhase.LAND
                ctx.target = (d[0], d[1], pos[2])
                out.texts = [*out.texts, "RTL: land at destination"]
        if self.phase == RtlPhase.LAND:
            ctx.land_step(out, pos, home)
