"""TAKEOFF: climb vertically to the takeoff altitude above home, ramping the climb rate up."""
from __future__ import annotations

from enum import Enum

from autopilot.control.traj_math import takeoff_acc_up
from autopilot.modes.mode_table import Mode
from autopilot.modes.navigator.context import ModeEntry, NavigatorMode, NavOutput, NavTick


class TakeoffPhase(Enum):
    """Phases of TAKEOFF."""
    CLIMB = "climb"


class TakeoffMode(NavigatorMode):
    """TAKEOFF (PX4 ``Takeoff``): climb to ``MIS_TAKEOFF_ALT`` (or the requested altitude), then HOLD.

    Parameters
    ----------
    ctx : NavContext
        The shared navigator context.

    Attributes
    ----------
    takeoff_alt_rel : float or None
        Target altitude above home of the current takeoff, m.
    timer_start_us : int
        Activation time (start of the climb-rate ramp), us.
    """

    def __init__(self, ctx):
        super().__init__(ctx)
        self.takeoff_alt_rel: float | None = None
        self.timer_start_us = 0

    def on_activation(self, entry: ModeEntry) -> None:
        """Target: straight above the current position, at the takeoff altitude above home.

        Parameters
        ----------
        entry : ModeEntry
            Uses ``pos_ned_m``, ``home``, ``takeoff_alt_rel_m`` (None: ``MIS_TAKEOFF_ALT``), ``t_us``.
        """
        pos, home = entry.pos_ned_m, entry.home
        alt = entry.takeoff_alt_rel_m if entry.takeoff_alt_rel_m is not None else self.p["MIS_TAKEOFF_ALT"]
        self.takeoff_alt_rel = alt
        hz = home.ned_m[2] if home else pos[2]
        self.ctx.target = (pos[0], pos[1], hz - alt)
        self.phase = TakeoffPhase.CLIMB
        self.timer_start_us = entry.t_us

    def on_active(self, out: NavOutput, tick: NavTick) -> None:
        """Climb (rate ramped over ``MPC_TKO_RAMP_T`` to ``MPC_TKO_SPEED``); at the altitude ask for HOLD.

        Parameters
        ----------
        out : NavOutput
            Setpoint; ``switch_to`` HOLD and "Takeoff complete" when done.
        tick : NavTick
            This step's inputs.
        """
        p, ctx = self.p, self.ctx
        pos = tick.pos_ned_m
        tgt = ctx.target
        ramp = p["MPC_TKO_RAMP_T"]
        frac = min(1.0, (tick.t_us - self.timer_start_us) * 1e-6 / ramp) if ramp > 0 else 1.0
        v_up = max(0.3, p["MPC_TKO_SPEED"] * frac)
        alt_rel = (tick.home.ned_m[2] if tick.home else 0.0) - pos[2]
        ctx.fly_to(out, tick.dt_s, tgt, pos, v_up=v_up, acc_up=takeoff_acc_up(p, alt_rel))
        if abs(pos[2] - tgt[2]) < min(p["NAV_MC_ALT_RAD"], 0.3) and ctx.traj.pos[2] == tgt[2]:
            out.switch_to = Mode.HOLD
            out.texts = [*out.texts, "Takeoff complete"]
