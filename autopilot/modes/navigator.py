"""Navigator: what each auto mode flies (takeoff, hold/goto, land, RTL, mission), as position setpoints.

Pure logic: :meth:`Navigator.update` takes the vehicle's local position/velocity, the home, the time
and dt, and returns a :class:`NavOutput` with a trajectory setpoint (position + feed-forward velocity and
acceleration, NaN = not controlled) and requests for the commander (switch mode, disarm) and the ground
station (MISSION_ITEM_REACHED, MISSION_CURRENT changes, status texts).

Mission items are MISSION_ITEM_INT-like objects (``seq, frame, command, param1..4, x, y, z``); global
positions are converted to the local NED frame through the ``to_local`` function the caller passes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from autopilot.control.trajectory import Trajectory
from autopilot.modes.mode_table import Mode
from autopilot.params import INT32, ParamDef

NAN = float("nan")

PARAMS = (
    ParamDef("MIS_TAKEOFF_ALT", 2.5, 0.0, 1000.0, "m", "Default takeoff altitude above home"),
    ParamDef("MPC_TKO_SPEED", 1.5, 1.0, 5.0, "m/s", "Takeoff climb rate"),
    ParamDef("MPC_TKO_RAMP_T", 3.0, 0.0, 10.0, "s", "Takeoff ramp time"),
    ParamDef("MPC_XY_CRUISE", 5.0, 1.0, 20.0, "m/s", "Default horizontal speed in auto modes"),
    ParamDef("MPC_ACC_HOR", 3.0, 2.0, 15.0, "m/s^2", "Horizontal acceleration in auto modes"),
    ParamDef("MPC_ACC_UP_MAX", 4.0, 2.0, 15.0, "m/s^2", "Maximum upwards acceleration in auto modes"),
    ParamDef("MPC_ACC_DOWN_MAX", 3.0, 2.0, 15.0, "m/s^2", "Maximum downwards acceleration in auto modes"),
    ParamDef("MPC_JERK_AUTO", 4.0, 1.0, 80.0, "m/s^3", "Jerk limit in auto modes"),
    ParamDef("MPC_LAND_SPEED", 0.7, 0.6, 4.0, "m/s", "Landing descent speed"),
    ParamDef("MPC_LAND_ALT1", 10.0, 0.0, 122.0, "m", "Altitude where the landing slow-down starts"),
    ParamDef("MPC_LAND_ALT2", 5.0, 0.0, 122.0, "m", "Altitude below which the land speed is used"),
    ParamDef("MPC_YAW_MODE", 0, 0, 4, "", "Yaw in auto modes (0: towards the waypoint)", INT32),
    ParamDef("NAV_ACC_RAD", 2.0, 0.05, 200.0, "m", "Default waypoint acceptance radius"),
    ParamDef("NAV_MC_ALT_RAD", 0.8, 0.05, 200.0, "m", "Vertical acceptance radius"),
    ParamDef("RTL_RETURN_ALT", 60.0, 0.0, 150.0, "m", "Return altitude above home"),
    ParamDef("RTL_DESCEND_ALT", 30.0, 2.0, 100.0, "m", "Altitude above home where RTL descends before landing"),
    ParamDef("RTL_LAND_DELAY", 0.0, -1.0, 300.0, "s", "Hover time above home before landing (-1: never land)"),
    ParamDef("RTL_MIN_DIST", 10.0, 0.5, 100.0, "m", "Below this distance from home RTL does not climb"),
    ParamDef("RTL_TYPE", 0, 0, 6, "", "Return type (0: home via direct path)", INT32),
    ParamDef("MIS_YAW_TMT", -1.0, -1.0, 20.0, "s", "Yaw acceptance timeout at waypoints"),
)

# MAV_CMD ids the navigator executes
WAYPOINT, LOITER_UNLIM, LOITER_TURNS, LOITER_TIME, RETURN_TO_LAUNCH, LAND, TAKEOFF = 16, 17, 18, 19, 20, 21, 22
NAV_DELAY, DO_JUMP, DO_CHANGE_SPEED, DO_SET_HOME, DO_LAND_START = 93, 177, 178, 179, 189
POSITION_ITEMS = {WAYPOINT, LOITER_UNLIM, LOITER_TURNS, LOITER_TIME, LAND, TAKEOFF}

# MISSION_STATE
NO_MISSION, NOT_STARTED, ACTIVE, PAUSED, COMPLETE = 1, 2, 3, 4, 5


@dataclass
class NavOutput:
    pos_sp: tuple = (NAN, NAN, NAN)
    vel_sp: tuple = (NAN, NAN, NAN)
    acc_sp: tuple = (NAN, NAN, NAN)
    yaw_sp: float = NAN
    yaw_rate_sp: float = NAN
    vel_limit_up: float | None = None
    vel_limit_dn: float | None = None
    land: bool = False                   # descending to land: the land detector may trigger
    idle: bool = False                   # on the ground: keep the motors at idle, no control
    switch_to: Mode | None = None
    reached: list = field(default_factory=list)
    texts: list = field(default_factory=list)


@dataclass
class Home:
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    ned_m: tuple
    yaw_rad: float = 0.0


def _dist(a, b):
    return math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2)


def _hdist(a, b):
    return math.hypot(a[0] - b[0], a[1] - b[1])


class Navigator:
    def __init__(self, params):
        self.p = params
        self.traj = Trajectory()
        self.mode: Mode | None = None
        self.target = None               # NED target of the current leg
        self.yaw_sp = NAN
        self.cruise_override = None       # DO_CHANGE_SPEED / goto speed (m/s)
        self.phase = ""
        self.timer_start_us = 0
        self.hold_until_us = None
        # mission
        self.mission: tuple = ()
        self.mission_version = -1
        self.mission_cur = 0
        self.mission_state = NO_MISSION
        self.mission_reached_seq = -1
        self.jump_counts: dict[int, int] = {}
        self.takeoff_alt_rel = None       # takeoff target above home
        self.final_after_mission: Mode | None = None

    # ----------------------------------------------------------------- mission plan management
    def set_mission(self, items, version: int) -> None:
        self.mission = tuple(items)
        self.mission_version = version
        self.mission_cur = 0
        self.jump_counts = {}
        self.mission_state = NOT_STARTED if self.mission else NO_MISSION
        self.mission_reached_seq = -1

    def set_current(self, seq: int) -> bool:
        if not (0 <= seq < len(self.mission)):
            return False
        self.mission_cur = seq
        if self.mission_state == COMPLETE:
            self.mission_state = PAUSED
        self._mission_leg_started = False
        return True

    # ----------------------------------------------------------------- mode entry
    def enter(self, mode: Mode, pos, vel, yaw: float, landed: bool, t_us: int, home: Home | None,
              goto=None, takeoff_alt_rel: float | None = None) -> None:
        """Called by the commander on every mode change (and on a goto/takeoff re-target)."""
        p = self.p
        prev_mode, prev_target = self.mode, self.target
        self.mode = mode
        self.phase = ""
        self.yaw_sp = yaw
        self.hold_until_us = None
        if not landed:
            self.traj.reset(pos, vel)
        else:
            self.traj.reset(pos)
        if mode == Mode.HOLD:
            if goto is not None:
                self.target = goto[0]
                if goto[1] == goto[1]:
                    self.yaw_sp = goto[1]
                self.phase = "goto"
            elif prev_mode == Mode.TAKEOFF and prev_target is not None and not landed:
                self.target = prev_target        # hold exactly the takeoff altitude
                self.traj.reset(prev_target)
            else:
                self.cruise_override = None
                # brake: stop where the current velocity can be killed at MPC_ACC_HOR
                a = p["MPC_ACC_HOR"]
                sp = math.hypot(vel[0], vel[1])
                if sp > 0.1 and not landed:
                    s = sp * sp / (2 * a)
                    self.target = (pos[0] + vel[0] / sp * s, pos[1] + vel[1] / sp * s, pos[2])
                else:
                    self.target = tuple(pos)
        elif mode == Mode.TAKEOFF:
            alt = takeoff_alt_rel if takeoff_alt_rel is not None else p["MIS_TAKEOFF_ALT"]
            self.takeoff_alt_rel = alt
            hz = home.ned_m[2] if home else pos[2]
            self.target = (pos[0], pos[1], hz - alt)
            self.phase = "climb"
        elif mode == Mode.LAND:
            self.target = (pos[0], pos[1], pos[2])
        elif mode == Mode.RTL:
            self.phase = "climb"
            self.target = None
        elif mode == Mode.MISSION:
            if self.mission_state == COMPLETE:
                self.mission_cur = 0
                self.mission_reached_seq = -1
                self.jump_counts = {}
            if self.mission:
                self.mission_state = ACTIVE
            self._mission_leg_started = False
            self.phase = "takeoff" if landed else ""
            self.target = None
        self.timer_start_us = t_us

    def leave_mission(self) -> None:
        if self.mission_state == ACTIVE:
            self.mission_state = PAUSED

    # ----------------------------------------------------------------- per-tick
    def update(self, t_us: int, dt_s: float, pos, vel, yaw: float, landed: bool, home: Home | None,
               to_local) -> NavOutput:
        m = self.mode
        out = NavOutput()
        if m == Mode.TAKEOFF:
            self._takeoff(out, t_us, dt_s, pos, landed)
        elif m == Mode.HOLD:
            self._fly_to(out, dt_s, self.target or tuple(pos), pos, final_speed=0.0)
            if landed and self.phase != "goto":
                out.idle = True
        elif m == Mode.LAND:
            self._land(out, dt_s, pos, home)
        elif m == Mode.RTL:
            self._rtl(out, t_us, dt_s, pos, home)
        elif m == Mode.MISSION:
            self._mission(out, t_us, dt_s, pos, vel, landed, home, to_local)
        return out

    # ----------------------------------------------------------------- helpers
    def _cruise(self) -> float:
        return self.cruise_override if self.cruise_override else self.p["MPC_XY_CRUISE"]

    def _fly_to(self, out: NavOutput, dt_s, target, pos, final_speed=0.0, v_up=None, v_dn=None, cruise=None):
        p = self.p
        ps, vs, acs = self.traj.step(target, dt_s, cruise or self._cruise(),
                                     v_up if v_up is not None else p["MPC_Z_VEL_MAX_UP"],
                                     v_dn if v_dn is not None else p["MPC_Z_VEL_MAX_DN"],
                                     p["MPC_ACC_HOR"], min(p["MPC_ACC_UP_MAX"], p["MPC_ACC_DOWN_MAX"]),
                                     p["MPC_JERK_AUTO"], final_speed)
        out.pos_sp, out.vel_sp, out.acc_sp = ps, vs, acs
        # yaw: towards the waypoint while far from it (MPC_YAW_MODE 0), else keep
        if self.yaw_sp == self.yaw_sp:
            out.yaw_sp = self.yaw_sp
        return _dist(pos, target)

    def _face(self, pos, target) -> None:
        if self.p["MPC_YAW_MODE"] == 0 and _hdist(pos, target) > 3.0:
            self.yaw_sp = math.atan2(target[1] - pos[1], target[0] - pos[0])

    def _takeoff(self, out, t_us, dt_s, pos, landed):
        p = self.p
        tgt = self.target
        ramp = p["MPC_TKO_RAMP_T"]
        frac = min(1.0, (t_us - self.timer_start_us) * 1e-6 / ramp) if ramp > 0 else 1.0
        v_up = max(0.3, p["MPC_TKO_SPEED"] * frac)
        self._fly_to(out, dt_s, tgt, pos, v_up=v_up)
        if abs(pos[2] - tgt[2]) < min(p["NAV_MC_ALT_RAD"], 0.3) and self.traj.pos[2] == tgt[2]:
            out.switch_to = Mode.HOLD
            out.texts.append("Takeoff complete")

    def land_speed(self, alt_rel: float) -> float:
        p = self.p
        a1, a2 = p["MPC_LAND_ALT1"], p["MPC_LAND_ALT2"]
        slow, fast = p["MPC_LAND_SPEED"], p["MPC_Z_VEL_MAX_DN"]
        if alt_rel >= a1:
            return fast
        if alt_rel <= a2 or a1 <= a2:
            return slow
        return slow + (fast - slow) * (alt_rel - a2) / (a1 - a2)

    def _land(self, out, dt_s, pos, home):
        alt_rel = (home.ned_m[2] if home else 0.0) - pos[2]
        vd = self.land_speed(alt_rel)
        x, y = self.target[0], self.target[1]
        # horizontal hold, vertical velocity only (the land detector watches the descent)
        self.traj.reset((x, y, pos[2]))
        out.pos_sp = (x, y, NAN)
        out.vel_sp = (0.0, 0.0, vd)
        out.acc_sp = (NAN, NAN, NAN)
        out.yaw_sp = self.yaw_sp
        out.land = True

    def _rtl(self, out, t_us, dt_s, pos, home):
        p = self.p
        if home is None:
            out.switch_to = Mode.LAND
            return
        h = home.ned_m
        ret_alt = p["RTL_RETURN_ALT"]
        cur_alt = h[2] - pos[2]
        far = _hdist(pos, h) > p["RTL_MIN_DIST"]
        if self.phase == "climb":
            # far from home: climb to RTL_RETURN_ALT (never descend to it); within RTL_MIN_DIST return at
            # the current altitude (PX4's cone at the home point)
            alt = max(ret_alt, cur_alt) if far else cur_alt
            self.rtl_alt = alt
            self.target = (pos[0], pos[1], h[2] - alt)
            self.phase = "climb_go"
        if self.phase == "climb_go":
            self._fly_to(out, dt_s, self.target, pos)
            if abs(pos[2] - self.target[2]) < 1.0:
                self.phase = "return"
                self.target = (h[0], h[1], h[2] - self.rtl_alt)
        elif self.phase == "return":
            self._face(pos, self.target)
            self._fly_to(out, dt_s, self.target, pos)
            if _hdist(pos, self.target) < 1.0:
                self.phase = "descend"
                self.target = (h[0], h[1], h[2] - min(self.rtl_alt, p["RTL_DESCEND_ALT"]))
        elif self.phase == "descend":
            self._fly_to(out, dt_s, self.target, pos)
            if abs(pos[2] - self.target[2]) < 1.0:
                self.phase = "loiter"
                self.hold_until_us = t_us + int(max(p["RTL_LAND_DELAY"], 0.0) * 1e6)
        elif self.phase == "loiter":
            self._fly_to(out, dt_s, self.target, pos)
            if p["RTL_LAND_DELAY"] >= 0 and t_us >= self.hold_until_us:
                self.phase = "land"
                self.target = (h[0], h[1], pos[2])
        if self.phase == "land":
            self._land(out, dt_s, pos, home)

    # ----------------------------------------------------------------- mission
    def _mission(self, out, t_us, dt_s, pos, vel, landed, home, to_local):
        p = self.p
        items = self.mission
        if not items or self.mission_state == COMPLETE:
            self._fly_to(out, dt_s, self.target or tuple(pos), pos)
            if landed:
                out.idle = True
            return
        if self.phase == "takeoff":
            # implicit takeoff: climb vertically to the first position item's altitude (or MIS_TAKEOFF_ALT)
            if self.target is None:
                alt = p["MIS_TAKEOFF_ALT"]
                for it in items[self.mission_cur:]:
                    if it.command in POSITION_ITEMS and it.command != LAND:
                        loc = to_local(it)
                        if loc is not None and home is not None:
                            alt = max(alt, home.ned_m[2] - loc[2])
                        break
                hz = home.ned_m[2] if home else pos[2]
                self.target = (pos[0], pos[1], hz - alt)
                self.timer_start_us = t_us
            frac = min(1.0, (t_us - self.timer_start_us) * 1e-6 / max(p["MPC_TKO_RAMP_T"], 1e-3))
            self._fly_to(out, dt_s, self.target, pos, v_up=max(0.3, p["MPC_TKO_SPEED"] * frac))
            if abs(pos[2] - self.target[2]) < p["NAV_MC_ALT_RAD"]:
                self.phase = ""
                if items[self.mission_cur].command == TAKEOFF:
                    self._reached(out, self.mission_cur, t_us)
                    self._advance(out, t_us)
                self._mission_leg_started = False
            return
        # skip / execute non-position items immediately
        guard = 0
        while self.mission_state == ACTIVE and guard < len(items) + 5:
            guard += 1
            it = items[self.mission_cur]
            c = it.command
            if c in POSITION_ITEMS or c in (RETURN_TO_LAUNCH, NAV_DELAY):
                break
            if c == DO_CHANGE_SPEED:
                if it.param2 == it.param2 and it.param2 > 0:
                    self.cruise_override = float(it.param2)
            elif c == DO_JUMP:
                tgt, rep = int(it.param1), int(it.param2)
                done = self.jump_counts.get(it.seq, 0)
                if 0 <= tgt < len(items) and (rep < 0 or done < rep):
                    self.jump_counts[it.seq] = done + 1
                    self._reached(out, self.mission_cur, t_us)
                    self.mission_cur = tgt
                    self._mission_leg_started = False
                    continue
            self._reached(out, self.mission_cur, t_us)
            if not self._advance(out, t_us):
                return
        if self.mission_state != ACTIVE:
            self._fly_to(out, dt_s, self.target or tuple(pos), pos)
            return
        it = items[self.mission_cur]
        c = it.command
        if c == RETURN_TO_LAUNCH:
            self._reached(out, self.mission_cur, t_us)
            self.mission_state = COMPLETE
            out.switch_to = Mode.RTL
            return
        if c == NAV_DELAY:
            if not self._mission_leg_started:
                self._mission_leg_started = True
                self.hold_until_us = t_us + int(max(it.param1, 0.0) * 1e6)
                self.target = self.target or tuple(pos)
            self._fly_to(out, dt_s, self.target, pos)
            if t_us >= self.hold_until_us:
                self._reached(out, self.mission_cur, t_us)
                self._advance(out, t_us)
            return
        # position items
        if not self._mission_leg_started:
            self._mission_leg_started = True
            self.hold_until_us = None
            loc = to_local(it)
            if loc is None:     # no position: stay where we are
                loc = tuple(pos)
            if c == TAKEOFF:
                loc = (pos[0], pos[1], loc[2]) if landed or _hdist(pos, loc) < 1.0 else loc
            self.target = loc
            self.leg_yaw = it.param4 if c in (WAYPOINT, TAKEOFF) else NAN
            self.leg_is_land = c == LAND
        tgt = self.target
        if self.leg_is_land:
            if self.phase != "land" and _hdist(pos, tgt) > 1.0:
                self._face(pos, tgt)
                self._fly_to(out, dt_s, (tgt[0], tgt[1], pos[2] if pos[2] < tgt[2] else tgt[2]), pos)
                return
            self.phase = "land"
            self.target = (tgt[0], tgt[1], tgt[2])
            self._land(out, dt_s, pos, home)
            if landed:
                self._reached(out, self.mission_cur, t_us)
                self.mission_state = COMPLETE
                self.phase = ""
            return
        # acceptance radius (param2; MAVSDK sets 3 m fly-through / 1 m stop) and hold time (param1)
        hold_s = it.param1 if c in (WAYPOINT, LOITER_TIME) and it.param1 == it.param1 else 0.0
        if c == LOITER_TIME:
            acc_rad = p["NAV_ACC_RAD"]
        else:
            acc_rad = it.param2 if c == WAYPOINT and it.param2 == it.param2 and it.param2 > 0 else p["NAV_ACC_RAD"]
        fly_through = c == WAYPOINT and hold_s <= 0.0
        nxt = self._next_position(self.mission_cur, to_local) if fly_through else None
        final_speed = 0.0
        if nxt is not None:
            a = (tgt[0] - pos[0], tgt[1] - pos[1])
            b = (nxt[0] - tgt[0], nxt[1] - tgt[1])
            na, nb = math.hypot(*a), math.hypot(*b)
            if na > 1e-3 and nb > 1e-3:
                cosang = (a[0] * b[0] + a[1] * b[1]) / (na * nb)
                final_speed = min(self._cruise(), math.sqrt(p["MPC_ACC_HOR"] * acc_rad)) * max(0.0, 0.5 * (1 + cosang))
        if self.leg_yaw == self.leg_yaw:
            self.yaw_sp = math.radians(self.leg_yaw)
        else:
            self._face(pos, tgt)
        self._fly_to(out, dt_s, tgt, pos, final_speed=final_speed)
        if self.hold_until_us is None:
            if _hdist(pos, tgt) <= acc_rad and abs(pos[2] - tgt[2]) <= max(p["NAV_MC_ALT_RAD"], 0.8):
                self._reached(out, self.mission_cur, t_us)
                self.hold_until_us = t_us + int(max(hold_s, 0.0) * 1e6)
                if c == LOITER_UNLIM:
                    self.hold_until_us = 2 ** 62
        if self.hold_until_us is not None and t_us >= self.hold_until_us:
            if fly_through and nxt is not None:
                # keep the reference moving: do not reset the trajectory
                pass
            self._advance(out, t_us)

    def _next_position(self, seq, to_local):
        for it in self.mission[seq + 1:]:
            if it.command in POSITION_ITEMS:
                return to_local(it)
            if it.command in (RETURN_TO_LAUNCH, NAV_DELAY, DO_JUMP):
                return None
        return None

    def _reached(self, out: NavOutput, seq: int, t_us: int) -> None:
        if seq != self.mission_reached_seq or True:
            out.reached.append(seq)
            self.mission_reached_seq = seq

    def _advance(self, out: NavOutput, t_us: int) -> bool:
        """Next item; False when the mission has ended (state COMPLETE, switch to HOLD)."""
        self._mission_leg_started = False
        self.hold_until_us = None
        if self.mission_cur + 1 >= len(self.mission):
            self.mission_state = COMPLETE
            out.switch_to = Mode.HOLD
            out.texts.append("Mission finished")
            return False
        self.mission_cur += 1
        return True
