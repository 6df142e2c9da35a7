"""HOLD: stop and hold a point (PX4 ``Loiter``), or fly to a reposition target and hold there."""
from __future__ import annotations

import math
from enum import Enum

from autopilot.modes.mode_table import Mode
from autopilot.modes.navigator.context import ModeEntry, NavigatorMode, NavOutput, NavTick


class HoldPhase(Enum):
    """Phases of HOLD."""
    HOLD = ""           #: hold where the vehicle stopped (or at the takeoff altitude)
    GOTO = "goto"       #: fly to a reposition target, hold there


class HoldMode(NavigatorMode):
    """HOLD / reposition."""

    def on_activation(self, entry: ModeEntry) -> None:
        """Choose the hold point.

        A reposition target is flown to (its yaw, if given, becomes the yaw setpoint).  After TAKEOFF in
        the air the takeoff target is held exactly.  Otherwise the cruise override is cleared and the
        vehicle brakes: the hold point is where the horizontal velocity can be killed at ``MPC_ACC_HOR``.

        Parameters
        ----------
        entry : ModeEntry
            Uses ``goto``, ``prev_mode``, ``prev_target_ned_m``, ``landed``, ``pos_ned_m``, ``vel_ned_m_s``.
        """
        ctx = self.ctx
        pos, vel, landed = entry.pos_ned_m, entry.vel_ned_m_s, entry.landed
        self.phase = HoldPhase.HOLD
        goto = entry.goto
        if goto is not None:
            ctx.target = goto[0]
            if goto[1] == goto[1]:
                ctx.yaw_sp = goto[1]
            self.phase = HoldPhase.GOTO
        elif entry.prev_mode == Mode.TAKEOFF and entry.prev_target_ned_m is not None and not landed:
            ctx.target = entry.prev_target_ned_m        # hold exactly the takeoff altitude
            ctx.traj.reset(entry.prev_target_ned_m)
        else:
            ctx.cruise_override = None
            # brake: stop where the current velocity can be killed at MPC_ACC_HOR
            a = self.p["MPC_ACC_HOR"]
            sp = math.hypot(vel[0], vel[1])
            if sp > 0.1 and not landed:
                s = sp * sp / (2 * a)
                ctx.target = (pos[0] + vel[0] / sp * s, pos[1] + vel[1] / sp * s, pos[2])
            else:
                ctx.target = tuple(pos)

    def on_active(self, out: NavOutput, tick: NavTick) -> None:
        """Fly to / hold the target; landed (and not repositioning) the motors idle.

        Parameters
        ----------
        out : NavOutput
            Setpoint, ``idle``.
        tick : NavTick
            This step's inputs.
        """
        ctx = self.ctx
        pos = tick.pos_ned_m
        ctx.fly_to(out, tick.dt_s, ctx.target or tuple(pos), pos, final_speed=0.0)
        if tick.landed and self.phase != HoldPhase.GOTO:
            out.idle = True
