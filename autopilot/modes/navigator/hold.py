"""HOLD: brake and hold where the vehicle can stop (PX4 ``Loiter``), or fly to a reposition target and hold there."""
from __future__ import annotations

import math
from enum import Enum

from autopilot.control.trajectory import braking_distance
from autopilot.modes.mode_table import Mode
from autopilot.modes.navigator.context import ModeEntry, NavigatorMode, NavOutput, NavTick


class HoldPhase(Enum):
    """Phases of HOLD."""
    HOLD = ""           #: hold where the vehicle stopped (or at the takeoff altitude)
    GOTO = "goto"       #: fly to a reposition target, hold there


_GOTO = HoldPhase.GOTO


class HoldMode(NavigatorMode):
    """HOLD / reposition.

    Attributes
    ----------
    goto_from : tuple of 3 float or None
        Where the current reposition started, local NED, m: the goto follows the line from there.
    """

    goto_from: tuple | None = None
    _goto_yaw: float = float("nan")

    def on_activation(self, entry: ModeEntry) -> None:
        """Choose the hold point.

        A reposition target is flown to along the line from the current position (its yaw, if given,
        becomes the yaw setpoint, else the vehicle faces the target, ``MPC_YAW_MODE`` 0).  After TAKEOFF in
        the air the takeoff target is held exactly, after a mission that reached its waypoint that waypoint
        (PX4 ``get_can_loiter_at_sp``).  Otherwise (HOLD from any mode, also during a goto) the
        cruise override is cleared and the vehicle brakes: the hold point is PX4's braking stop
        (``calculate_breaking_stop``), ``v (v / (2 MPC_ACC_HOR) + 0.6)`` ahead along the course, at the
        current altitude.

        Parameters
        ----------
        entry : ModeEntry
            Uses ``goto``, ``prev_mode``, ``prev_target_ned_m``, ``landed``, ``pos_ned_m``, ``vel_ned_m_s``.
        """
        ctx = self.ctx
        pos, vel, landed = entry.pos_ned_m, entry.vel_ned_m_s, entry.landed
        self.phase = HoldPhase.HOLD
        self.goto_from = None
        goto = entry.goto
        if goto is not None:
            ctx.target = goto[0]
            if goto[1] == goto[1]:
                ctx.yaw_sp = goto[1]
            self.goto_from = tuple(pos)
            self._goto_yaw = goto[1]
            self.phase = HoldPhase.GOTO
        elif entry.prev_mode == Mode.TAKEOFF and entry.prev_target_ned_m is not None and not landed:
            ctx.target = entry.prev_target_ned_m        # hold exactly the takeoff altitude
            ctx.traj.reset(entry.prev_target_ned_m)
        elif (entry.prev_mode == Mode.MISSION and ctx.can_loiter_at_target and entry.prev_target_ned_m is not None
              and not landed):
            ctx.target = entry.prev_target_ned_m        # mission finished at a waypoint: hold on it
        else:
            ctx.cruise_override = None
            ctx.target = self.braking_stop(pos, vel, landed)

    def braking_stop(self, pos, vel, landed: bool) -> tuple:
        """Where the vehicle can stop from its current horizontal velocity (PX4 ``calculate_breaking_stop``).

        Parameters
        ----------
        pos, vel : tuple of 3 float
            Position (m) and velocity (m/s), local NED.
        landed : bool
            On the ground: the current position.

        Returns
        -------
        tuple of 3 float
            Hold point, local NED, m (current altitude).
        """
        p = self.p
        sp = math.hypot(vel[0], vel[1])
        if sp <= 0.1 or landed:
            return tuple(pos)
        jerk = p["MPC_JERK_AUTO"]
        s = braking_distance(sp, jerk, p["MPC_ACC_HOR"], 0.6 * jerk)
        return (pos[0] + vel[0] / sp * s, pos[1] + vel[1] / sp * s, pos[2])

    def on_active(self, out: NavOutput, tick: NavTick) -> None:
        """Fly to / hold the target; landed (and not repositioning) the motors idle.

        Parameters
        ----------
        out : NavOutput
            Setpoint, ``idle``.
        tick : NavTick
            This step's inputs.
        """
        self.step(out, tick.dt_s, tick.pos_ned_m, tick.landed)

    def step(self, out: NavOutput, dt_s: float, pos, landed: bool) -> None:
        """:meth:`on_active` on its arguments (the navigator calls it without building a ``NavTick``).

        ``ctx.face(pos, target)`` while a goto without a yaw flies, then ``ctx.fly_to(out, dt_s, target, pos,
        prev=goto_from)`` (``prev`` None: hold): :meth:`NavContext.fly_to
        <autopilot.modes.navigator.context.NavContext.fly_to>` and :meth:`~autopilot.modes.navigator.context.
        NavContext.face` written out for HOLD's arguments (no speed, radius or acceleration overrides, no next
        waypoint, no forced stop; the distance is not computed), sharing their caches: the same trajectory steps with
        the same arguments.  The line's waypoints tuple is kept while the ``goto_from`` and target tuple objects
        repeat.  With ``ctx.defer_line_step`` a line step is left to the caller in ``out.line_step`` (nothing after
        it here reads the trajectory).

        Parameters
        ----------
        out : NavOutput
            Setpoint, ``idle``.
        dt_s : float
            Step, s.
        pos : tuple of 3 float
            Vehicle position, local NED, m.
        landed : bool
            Land detector state.
        """
        ctx = self.ctx
        target = ctx.target or tuple(pos)
        p = ctx.p
        version = getattr(p, "version", None)
        if self.phase is _GOTO:
            prev = self.goto_from
            if self._goto_yaw != self._goto_yaw:        # ctx.face(pos, target), written out
                ym = ctx._yaw_mode_param
                if version is None or ym[0] != version:
                    ym = (version, p["MPC_YAW_MODE"])
                    ctx._yaw_mode_param = ym if version is not None else (None, 0)
                if ym[1] == 0 and math.hypot(pos[0] - target[0], pos[1] - target[1]) > 3.0:
                    ctx.yaw_sp = math.atan2(target[1] - pos[1], target[0] - pos[0])
        else:
            prev = None
            if landed:
                out.idle = True
        if type(target) is not tuple:
            target = tuple(target)
        if prev is None:
            single = True
            wps = ctx._single_wps
            if wps[1] is not target:
                wps = ctx._single_wps = (target, target, target)
        else:
            single = False
            wps = ctx._line_wps
            if wps[0] is not prev or wps[1] is not target:
                wps = (tuple(prev), target, target)
                ctx._line_wps = wps if wps[0] is prev else (None, None, None)    # (a tuple prev only: immutable)
        lim = ctx.traj_limits()
        if single or not ctx.defer_line_step:
            out.pos_sp, out.vel_sp, out.acc_sp = ctx.traj.update(pos, wps, dt_s, lim, single, False)
        else:                           # the caller runs it (with position control: NavOutput.line_step)
            out.line_step = (pos, wps, dt_s, lim)
        yaw_sp = ctx.yaw_sp
        if yaw_sp == yaw_sp:
            out.yaw_sp = yaw_sp
