"""RTL: climb, return home at the return altitude, descend, loiter, land (PX4 ``RTL``, direct path)."""
from __future__ import annotations

from enum import Enum

from autopilot.modes.mode_table import Mode
from autopilot.modes.navigator.context import ModeEntry, NavigatorMode, NavOutput, NavTick, hdist


class RtlPhase(Enum):
    """Phases of RTL, in order."""
    CLIMB = "climb"             #: choose the return altitude (one step)
    CLIMB_GO = "climb_go"       #: climb to it where we are
    RETURN = "return"           #: fly home at it
    DESCEND = "descend"         #: descend to RTL_DESCEND_ALT above home
    LOITER = "loiter"           #: wait RTL_LAND_DELAY
    LAND = "land"               #: land at home


class RtlMode(NavigatorMode):
    """RTL.

    Parameters
    ----------
    ctx : NavContext
        The shared navigator context.

    Attributes
    ----------
    rtl_alt : float
        Return altitude above home, m (chosen in CLIMB).
    hold_until_us : int or None
        End of the loiter above home, us.
    """

    def __init__(self, ctx):
        super().__init__(ctx)
        self.rtl_alt = 0.0
        self.hold_until_us: int | None = None

    def on_activation(self, entry: ModeEntry) -> None:
        """Start at CLIMB, no target yet.

        Parameters
        ----------
        entry : ModeEntry
            Unused.
        """
        self.phase = RtlPhase.CLIMB
        self.ctx.target = None
        self.hold_until_us = None

    def on_active(self, out: NavOutput, tick: NavTick) -> None:
        """Run the phase sequence; without a home ask for LAND.

        Far from home (``RTL_MIN_DIST``) the vehicle climbs to ``RTL_RETURN_ALT`` (never descends to it);
        closer it returns at the current altitude (PX4's cone at the home point).

        Parameters
        ----------
        out : NavOutput
            Setpoint; ``switch_to`` LAND without a home.
        tick : NavTick
            This step's inputs.
        """
        p, ctx = self.p, self.ctx
        pos, home, dt_s, t_us = tick.pos_ned_m, tick.home, tick.dt_s, tick.t_us
        if home is None:
            out.switch_to = Mode.LAND
            return
        h = home.ned_m
        ret_alt = p["RTL_RETURN_ALT"]
        cur_alt = h[2] - pos[2]
        far = hdist(pos, h) > p["RTL_MIN_DIST"]
        if self.phase == RtlPhase.CLIMB:
            alt = max(ret_alt, cur_alt) if far else cur_alt
            self.rtl_alt = alt
            ctx.target = (pos[0], pos[1], h[2] - alt)
            self.phase = RtlPhase.CLIMB_GO
        if self.phase == RtlPhase.CLIMB_GO:
            ctx.fly_to(out, dt_s, ctx.target, pos)
            if abs(pos[2] - ctx.target[2]) < 1.0:
                self.phase = RtlPhase.RETURN
                ctx.target = (h[0], h[1], h[2] - self.rtl_alt)
        elif self.phase == RtlPhase.RETURN:
            ctx.face(pos, ctx.target)
            ctx.fly_to(out, dt_s, ctx.target, pos)
            if hdist(pos, ctx.target) < 1.0:
                self.phase = RtlPhase.DESCEND
                ctx.target = (h[0], h[1], h[2] - min(self.rtl_alt, p["RTL_DESCEND_ALT"]))
        elif self.phase == RtlPhase.DESCEND:
            ctx.fly_to(out, dt_s, ctx.target, pos)
            if abs(pos[2] - ctx.target[2]) < 1.0:
                self.phase = RtlPhase.LOITER
                self.hold_until_us = t_us + int(max(p["RTL_LAND_DELAY"], 0.0) * 1e6)
        elif self.phase == RtlPhase.LOITER:
            ctx.fly_to(out, dt_s, ctx.target, pos)
            if p["RTL_LAND_DELAY"] >= 0 and t_us >= self.hold_until_us:
                self.phase = RtlPhase.LAND
                ctx.target = (h[0], h[1], pos[2])
        if self.phase == RtlPhase.LAND:
            ctx.land_step(out, pos, home)
