"""MISSION: fly the uploaded plan item by item (PX4 ``Mission``), with an implicit takeoff from the ground.

Mission items are MISSION_ITEM_INT-like objects (``seq, frame, command, param1..4, x, y, z``); their
positions are placed in the local NED frame by :func:`~autopilot.modes.mission_geometry.item_to_local_ned`.
"""
from __future__ import annotations

import math
from enum import Enum

from autopilot.control.traj_math import takeoff_acc_up
from autopilot.mav_enums import MavCmd, MissionState
from autopilot.modes.mission_geometry import item_to_local_ned
from autopilot.modes.mode_table import Mode
from autopilot.modes.navigator.context import NAN, ModeEntry, NavigatorMode, NavOutput, NavTick, hdist

#: items with a position the vehicle flies to
POSITION_ITEMS = frozenset({MavCmd.NAV_WAYPOINT, MavCmd.NAV_LOITER_UNLIM, MavCmd.NAV_LOITER_TURNS,
                            MavCmd.NAV_LOITER_TIME, MavCmd.NAV_LAND, MavCmd.NAV_TAKEOFF})


class MissionPhase(Enum):
    """Phases of MISSION."""
    ITEM = ""               #: executing the current item
    TAKEOFF = "takeoff"     #: implicit vertical takeoff (the mission was started on the ground)
    LAND = "land"           #: descending on a NAV_LAND item


class MissionMode(NavigatorMode):
    """MISSION, and the mission plan it flies.

    Parameters
    ----------
    ctx : NavContext
        The shared navigator context.

    Attributes
    ----------
    mission : tuple
        The items.
    mission_version : int
        Version of the uploaded plan (-1: none).
    mission_cur : int
        Current item.
    mission_state : MissionState
        MISSION_CURRENT.mission_state.
    mission_reached_seq : int
        Last item reported reached.
    jump_counts : dict of int to int
        DO_JUMP repetitions done, by item seq.
    hold_until_us : int or None
        End of the hold at the current item, us (None: not reached yet).
    timer_start_us : int
        Start of the implicit takeoff's climb-rate ramp, us.
    """
    phase = MissionPhase.ITEM

    def __init__(self, ctx):
        super().__init__(ctx)
        self.mission: tuple = ()
        self.mission_version = -1
        self.mission_cur = 0
        self.mission_state = MissionState.NO_MISSION
        self.mission_reached_seq = -1
        self.jump_counts: dict[int, int] = {}
        self.hold_until_us: int | None = None
        self.timer_start_us = 0
        self._leg_started = False
        self._leg_yaw_deg = NAN
        self._leg_is_land = False
        self._leg_from: tuple | None = None

    # ----------------------------------------------------------------- plan management
    def set_mission(self, items, version: int) -> None:
        """Replace the plan.

        Parameters
        ----------
        items : iterable of mission items
            The plan.
        version : int
            Its version.
        """
        self.mission = tuple(items)
        self.mission_version = version
        self.mission_cur = 0
        self.jump_counts = {}
        self.mission_state = MissionState.NOT_STARTED if self.mission else MissionState.NO_MISSION
        self.mission_reached_seq = -1

    def set_current(self, seq: int) -> bool:
        """Make ``seq`` the current item (a COMPLETE mission becomes PAUSED).

        Parameters
        ----------
        seq : int
            Item index.

        Returns
        -------
        bool
            False if there is no such item.
        """
        if not (0 <= seq < len(self.mission)):
            return False
        self.mission_cur = seq
        if self.mission_state == MissionState.COMPLETE:
            self.mission_state = MissionState.PAUSED
        self._leg_started = False
        return True

    # ----------------------------------------------------------------- mode hooks
    def on_activation(self, entry: ModeEntry) -> None:
        """Start (a COMPLETE mission restarts from item 0) or resume; on the ground begin with a takeoff.

        Parameters
        ----------
        entry : ModeEntry
            Uses ``landed`` and ``t_us``.
        """
        if self.mission_state == MissionState.COMPLETE:
            self.mission_cur = 0
            self.mission_reached_seq = -1
            self.jump_counts = {}
        if self.mission:
            self.mission_state = MissionState.ACTIVE
        self._leg_started = False
        self.phase = MissionPhase.TAKEOFF if entry.landed else MissionPhase.ITEM
        self.ctx.target = None
        self.ctx.can_loiter_at_target = False
        self.hold_until_us = None
        self.timer_start_us = entry.t_us

    def on_inactivation(self) -> None:
        """Leaving MISSION pauses an active mission."""
        if self.mission_state == MissionState.ACTIVE:
            self.mission_state = MissionState.PAUSED

    def on_active(self, out: NavOutput, tick: NavTick) -> None:
        """One step of the mission.

        Parameters
        ----------
        out : NavOutput
            Setpoint, reached items, texts, ``switch_to`` (RTL on a RETURN_TO_LAUNCH item, HOLD at the end).
        tick : NavTick
            This step's inputs.
        """
        ctx = self.ctx
        pos = tick.pos_ned_m
        items = self.mission
        if not items or self.mission_state == MissionState.COMPLETE:
            ctx.fly_to(out, tick.dt_s, ctx.target or tuple(pos), pos)
            if tick.landed:
                out.idle = True
            return
        if self.phase == MissionPhase.TAKEOFF:
            self._takeoff_climb(out, tick)
            return
        if not self._run_non_position_items(out, tick.t_us):
            return
        if self.mission_state != MissionState.ACTIVE:
            ctx.fly_to(out, tick.dt_s, ctx.target or tuple(pos), pos)
            return
        it = items[self.mission_cur]
        c = it.command
        if c == MavCmd.NAV_RETURN_TO_LAUNCH:
            self._reached(out, self.mission_cur)
            self.mission_state = MissionState.COMPLETE
            out.switch_to = Mode.RTL
            return
        if c == MavCmd.NAV_DELAY:
            self._delay(out, tick, it)
            return
        self._position_item(out, tick, it)

    # ----------------------------------------------------------------- steps
    def _takeoff_climb(self, out: NavOutput, tick: NavTick) -> None:
        """Climb vertically to the first position item's altitude (or MIS_TAKEOFF_ALT)."""
        p, ctx = self.p, self.ctx
        pos, home, t_us = tick.pos_ned_m, tick.home, tick.t_us
        items = self.mission
        if ctx.target is None:
            alt = p["MIS_TAKEOFF_ALT"]
            for it in items[self.mission_cur:]:
                if it.command in POSITION_ITEMS and it.command != MavCmd.NAV_LAND:
                    loc = item_to_local_ned(it, tick.origin_lla, home)
                    if loc is not None and home is not None:
                        alt = max(alt, home.ned_m[2] - loc[2])
                    break
            hz = home.ned_m[2] if home else pos[2]
            ctx.target = (pos[0], pos[1], hz - alt)
            self.timer_start_us = t_us
        frac = min(1.0, (t_us - self.timer_start_us) * 1e-6 / max(p["MPC_TKO_RAMP_T"], 1e-3))
        alt_rel = (home.ned_m[2] if home else 0.0) - pos[2]
        ctx.fly_to(out, tick.dt_s, ctx.target, pos, v_up=max(0.3, p["MPC_TKO_SPEED"] * frac),
                   acc_up=takeoff_acc_up(p, alt_rel))
        if abs(pos[2] - ctx.target[2]) < p["NAV_MC_ALT_RAD"]:
            self.phase = MissionPhase.ITEM
            if items[self.mission_cur].command == MavCmd.NAV_TAKEOFF:
                self._reached(out, self.mission_cur)
                self._advance(out)
            self._leg_started = False

    def _run_non_position_items(self, out: NavOutput, t_us: int) -> bool:
        """Execute (DO_CHANGE_SPEED, DO_JUMP) or skip the items without a position; False if the mission ended."""
        items = self.mission
        guard = 0
        while self.mission_state == MissionState.ACTIVE and guard < len(items) + 5:
            guard += 1
            it = items[self.mission_cur]
            c = it.command
            if c in POSITION_ITEMS or c in (MavCmd.NAV_RETURN_TO_LAUNCH, MavCmd.NAV_DELAY):
                break
            if c == MavCmd.DO_CHANGE_SPEED:
                if it.param2 == it.param2 and it.param2 > 0:
                    self.ctx.cruise_override = float(it.param2)
                elif it.param2 == it.param2:            # 0 / -1: back to MPC_XY_CRUISE
                    self.ctx.cruise_override = None
            elif c == MavCmd.DO_JUMP:
                tgt, rep = int(it.param1), int(it.param2)
                done = self.jump_counts.get(it.seq, 0)
                if 0 <= tgt < len(items) and (rep < 0 or done < rep):
                    self.jump_counts[it.seq] = done + 1
                    self._reached(out, self.mission_cur)
                    self.mission_cur = tgt
                    self._leg_started = False
                    continue
            self._reached(out, self.mission_cur)
            if not self._advance(out):
                return False
        return True

    def _delay(self, out: NavOutput, tick: NavTick, it) -> None:
        """NAV_DELAY: hold where we are for param1 seconds."""
        ctx = self.ctx
        if not self._leg_started:
            self._leg_started = True
            self.hold_until_us = tick.t_us + int(max(it.param1, 0.0) * 1e6)
            ctx.target = ctx.target or tuple(tick.pos_ned_m)
        ctx.fly_to(out, tick.dt_s, ctx.target, tick.pos_ned_m)
        if tick.t_us >= self.hold_until_us:
            self._reached(out, self.mission_cur)
            self._advance(out)

    def _position_item(self, out: NavOutput, tick: NavTick, it) -> None:
        """Fly to a position item; accept it (param2 radius), hold (param1) and go on, or land on NAV_LAND.

        The reference follows the line from the previous waypoint.  Fly-through waypoints (no hold) are
        passed at the speed the turn to the next one allows (PX4 position smoothing: full cruise speed
        straight on, slower the sharper the turn, zero for a reversal); a hold time, the last item or a
        non-waypoint item stops there.
        """
        p, ctx = self.p, self.ctx
        pos, t_us = tick.pos_ned_m, tick.t_us
        c = it.command
        if not self._leg_started:
            self._leg_started = True
            self.hold_until_us = None
            loc = item_to_local_ned(it, tick.origin_lla, tick.home)
            if loc is None:     # no position: stay where we are
                loc = tuple(pos)
            if c == MavCmd.NAV_TAKEOFF:
                loc = (pos[0], pos[1], loc[2]) if tick.landed or hdist(pos, loc) < 1.0 else loc
            self._leg_from = ctx.target if ctx.target is not None else tuple(pos)
            ctx.target = loc
            ctx.can_loiter_at_target = False
            self._leg_yaw_deg = it.param4 if c in (MavCmd.NAV_WAYPOINT, MavCmd.NAV_TAKEOFF) else NAN
            self._leg_is_land = c == MavCmd.NAV_LAND
        tgt = ctx.target
        if self._leg_is_land:
            self._land_item(out, tick)
            return
        # acceptance radius (param2; MAVSDK sets 3 m fly-through / 1 m stop) and hold time (param1)
        hold_s = it.param1 if c in (MavCmd.NAV_WAYPOINT, MavCmd.NAV_LOITER_TIME) and it.param1 == it.param1 else 0.0
        if c == MavCmd.NAV_LOITER_TIME:
            acc_rad = p["NAV_ACC_RAD"]
        else:
            acc_rad = (it.param2 if c == MavCmd.NAV_WAYPOINT and it.param2 == it.param2 and it.param2 > 0
                       else p["NAV_ACC_RAD"])
        # PX4 triplet: the line from the previous waypoint, and the next one for a fly-through (else a stop)
        fly_through = c == MavCmd.NAV_WAYPOINT and hold_s <= 0.0
        nxt = self._next_position(self.mission_cur, tick) if fly_through else None
        if self._leg_yaw_deg == self._leg_yaw_deg:
            ctx.yaw_sp = math.radians(self._leg_yaw_deg)
        else:
            ctx.face(pos, tgt)
        ctx.fly_to(out, tick.dt_s, tgt, pos, prev=self._leg_from, nxt=nxt, acc_rad=acc_rad)
        if self.hold_until_us is None:
            if hdist(pos, tgt) <= acc_rad and abs(pos[2] - tgt[2]) <= max(p["NAV_MC_ALT_RAD"], 0.8):
                self._reached(out, self.mission_cur)
                ctx.can_loiter_at_target = True
                self.hold_until_us = t_us + int(max(hold_s, 0.0) * 1e6)
                if c == MavCmd.NAV_LOITER_UNLIM:
                    self.hold_until_us = 2 ** 62
        if self.hold_until_us is not None and t_us >= self.hold_until_us:
            # fly-through: the reference keeps moving (the trajectory is not reset)
            self._advance(out)

    def _land_item(self, out: NavOutput, tick: NavTick) -> None:
        """NAV_LAND: fly over the point (never descending on the way), then land; landed completes the mission."""
        ctx = self.ctx
        pos = tick.pos_ned_m
        tgt = ctx.target
        if self.phase != MissionPhase.LAND and hdist(pos, tgt) > 1.0:
            ctx.face(pos, tgt)
            ctx.fly_to(out, tick.dt_s, (tgt[0], tgt[1], pos[2] if pos[2] < tgt[2] else tgt[2]), pos)
            return
        self.phase = MissionPhase.LAND
        ctx.target = (tgt[0], tgt[1], tgt[2])
        ctx.land_step(out, pos, tick.home)
        if tick.landed:
            self._reached(out, self.mission_cur)
            self.mission_state = MissionState.COMPLETE
            self.phase = MissionPhase.ITEM

    def _next_position(self, seq: int, tick: NavTick):
        """Local NED position of the next position item after ``seq`` (None past an RTL, delay or jump)."""
        for it in self.mission[seq + 1:]:
            if it.command in POSITION_ITEMS:
                return item_to_local_ned(it, tick.origin_lla, tick.home)
            if it.command in (MavCmd.NAV_RETURN_TO_LAUNCH, MavCmd.NAV_DELAY, MavCmd.DO_JUMP):
                return None
        return None

    def _reached(self, out: NavOutput, seq: int) -> None:
        out.reached = [*out.reached, seq]
        self.mission_reached_seq = seq

    def _advance(self, out: NavOutput) -> bool:
        """Next item; False when the mission has ended (state COMPLETE, switch to HOLD)."""
        self._leg_started = False
        self.hold_until_us = None
        if self.mission_cur + 1 >= len(self.mission):
            self.mission_state = MissionState.COMPLETE
            out.switch_to = Mode.HOLD
            out.texts = [*out.texts, "Mission finished"]
            return False
        self.mission_cur += 1
        return True
