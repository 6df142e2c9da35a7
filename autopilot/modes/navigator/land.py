"""LAND: descend vertically where the mode was entered (PX4 ``Land``)."""
from __future__ import annotations

from enum import Enum

from autopilot.modes.navigator.context import ModeEntry, NavigatorMode, NavOutput, NavTick


class LandPhase(Enum):
    """Phases of LAND."""
    DESCEND = ""


class LandMode(NavigatorMode):
    """LAND: hold the horizontal position, descend at the land speed until the land detector triggers."""

    def on_activation(self, entry: ModeEntry) -> None:
        """Target: the current position.

        Parameters
        ----------
        entry : ModeEntry
            Uses ``pos_ned_m``.
        """
        pos = entry.pos_ned_m
        self.ctx.target = (pos[0], pos[1], pos[2])
        self.phase = LandPhase.DESCEND

    def on_active(self, out: NavOutput, tick: NavTick) -> None:
        """Descend (see :meth:`NavContext.land_step`).

        Parameters
        ----------
        out : NavOutput
            Setpoint, ``land``.
        tick : NavTick
            This step's inputs.
        """
        self.ctx.land_step(out, tick.pos_ned_m, tick.home)
