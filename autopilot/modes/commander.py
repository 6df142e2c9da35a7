"""Commander: arming and pre-arm checks, flight-mode switching, land detection, failsafes, home.

Pure logic (PX4 ``commander`` + ``land_detector`` in one small class).  Every public method takes the
time as an argument and returns a MAVLink result code (``MAV_RESULT``) plus, when a pilot should read
why, a text.  The flight stack calls :meth:`Commander.update` once per control tick.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.frames import lla_to_ned, ned_to_lla
from autopilot.messages import SEV_CRITICAL, SEV_INFO, SEV_NOTICE, SEV_WARNING, Events
from autopilot.modes import failsafe, land_detector
from autopilot.modes.failsafe import ACTION_MODE, Failsafe, FailsafeAction, FailsafeConditions, FailsafeDecision, FailsafeReason
from autopilot.modes.land_detector import LandDetector, LandDetectorInput, LandEvent
from autopilot.modes.mode_table import AUTO_MODES, SUPPORTED, TAKEOFF_DETECT_MODES, Mode
from autopilot.modes.navigator import COMPLETE, Home, Navigator
from autopilot.params import INT32, ParamDef

ACCEPTED, TEMPORARILY_REJECTED, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4
NAN = float("nan")

PARAMS = (
    ParamDef("COM_DISARM_LAND", 2.0, -1.0, 20.0, "s", "Time-out for auto disarm after landing"),
    ParamDef("COM_DISARM_PRFLT", 10.0, -1.0, 20.0, "s", "Time-out for auto disarm if no takeoff follows arming"),
    ParamDef("COM_RC_IN_MODE", 4, 0, 4, "", "RC input mode (4: no RC)", INT32),
    ParamDef("COM_RCL_EXCEPT", 0, 0, 31, "", "RC loss exceptions bitmask", INT32),
    ParamDef("COM_ARM_WO_GPS", 0, 0, 1, "", "Allow arming without a global position", INT32),
) + failsafe.PARAMS + land_detector.PARAMS


@dataclass
class Inputs:
    """What the commander looks at each tick."""
    pos_ned_m: tuple
    vel_ned_m_s: tuple
    rate_frd_rad_s: tuple
    yaw_rad: float
    thrust_norm: float
    hover_thrust: float
    local_ok: bool
    global_ok: bool
    attitude_ok: bool
    estimator_converged: bool
    sensors_ok: bool
    origin: tuple | None
    battery_warning: int = 0
    gcs_link_lost: bool = False
    offboard_lost: bool = True
    crashed: bool = False


class Commander:
    def __init__(self, params, navigator: Navigator):
        self.p = params
        self.nav = navigator
        self.events = Events()
        self.armed = False
        self.mode = Mode.HOLD
        self.landed = True
        self.in_takeoff = False
        self.home: Home | None = None
        self.home_version = 0
        self.t_armed_us = 0
        self.t_landed_us = 0
        self.took_off = False
        self._land_detector = LandDetector(params)
        self._takeoff_pending_alt = None   # QGC: NAV_TAKEOFF while disarmed
        self._failsafe = Failsafe(params)
        self._last_in: Inputs | None = None
        self.prearm_ok = False
        self.prearm_reason = "initialising"
        self.goto_speed = None
        self.crashed = False
        self.mode_version = 0
        self._global_ok_since_us = None
        # offboard setpoint liveness at the moment of a decision (the stack's flag, which the receive path
        # refreshes as setpoints arrive): a DO_SET_MODE right behind the first setpoint must see it
        self.offboard_streaming = lambda: not (self._last_in is None or self._last_in.offboard_lost)

    @property
    def failsafe(self) -> FailsafeReason | None:
        """The active failsafe, or None."""
        return self._failsafe.reason

    # ----------------------------------------------------------------- pre-arm
    def prearm_check(self, inp: Inputs) -> tuple[bool, str]:
        if self.crashed:
            return False, "vehicle crashed"
        if not inp.sensors_ok:
            return False, "sensors not healthy"
        if not inp.attitude_ok:
            return False, "attitude estimate not valid"
        if not inp.estimator_converged:
            return False, "estimator not converged"
        if not inp.local_ok:
            return False, "local position not valid"
        if not inp.global_ok and not self.p["COM_ARM_WO_GPS"]:
            return False, "no global position"
        if inp.battery_warning >= 2:
            return False, "battery critical"
        if self.failsafe is not None:
            return False, f"failsafe active ({self.failsafe.value})"
        return True, ""

    # ----------------------------------------------------------------- commands
    def arm(self, t_us: int, force: bool = False) -> tuple[int, str]:
        if self.armed:
            return ACCEPTED, ""
        inp = self._last_in
        if inp is None:
            return TEMPORARILY_REJECTED, "Arming denied: not ready"
        if not force:
            ok, why = self.prearm_check(inp)
            if not ok:
                return DENIED, f"Arming denied: {why}"
            if self.mode == Mode.OFFBOARD and not self.offboard_streaming():
                return DENIED, "Arming denied: no offboard setpoints"
            if self.mode == Mode.MISSION and not self.nav.mission:
                return DENIED, "Arming denied: no mission"
            if self.mode not in SUPPORTED:
                return DENIED, f"Arming denied: mode {self.mode.name} not armable"
        self.armed = True
        self.t_armed_us = t_us
        self.took_off = False
        self._failsafe.reset_on_arm()
        self._set_home_here(inp, t_us)
        self.events.add(t_us, SEV_INFO, "Armed")
        if self.mode == Mode.TAKEOFF:
            self._enter(Mode.TAKEOFF, t_us, takeoff_alt_rel=self._takeoff_pending_alt)
        elif self.mode == Mode.MISSION:
            self._enter(Mode.MISSION, t_us)
        return ACCEPTED, ""

    def disarm(self, t_us: int, force: bool = False, reason: str = "") -> tuple[int, str]:
        if not self.armed:
            return ACCEPTED, ""
        if not force and not self.landed:
            return DENIED, "Disarming denied: not landed"
        self.armed = False
        self.in_takeoff = False
        self.events.add(t_us, SEV_INFO, "Disarmed" + (f" ({reason})" if reason else ""))
        if self.mode in (Mode.LAND, Mode.RTL, Mode.TAKEOFF) or (self.mode == Mode.MISSION and self.nav.mission_state == COMPLETE):
            self._enter(Mode.HOLD, t_us)
        return ACCEPTED, ""

    def set_mode(self, mode: Mode | None, t_us: int) -> tuple[int, str]:
        if mode is None:
            return UNSUPPORTED, "Unknown mode"
        if mode not in SUPPORTED:
            return DENIED, f"Mode {mode.name} not supported"
        inp = self._last_in
        if mode == self.mode:
            return ACCEPTED, ""
        if mode in AUTO_MODES or mode in (Mode.POSCTL, Mode.OFFBOARD):
            if inp is None or not inp.local_ok:
                if mode != Mode.LAND:
                    return DENIED, f"{mode.name} denied: no position estimate"
        if mode == Mode.OFFBOARD and not self.offboard_streaming():
            return TEMPORARILY_REJECTED, "Offboard denied: no setpoints"
        if mode == Mode.MISSION and not self.nav.mission:
            return DENIED, "Mission denied: no mission"
        if mode == Mode.TAKEOFF and self.armed and not self.landed:
            pass
        if mode in (Mode.LAND, Mode.RTL) and self.landed and not self.armed:
            # nothing to do on the ground: PX4 accepts the switch
            pass
        if mode == Mode.RTL and self.home is None:
            return DENIED, "Return denied: no home position"
        self._enter(mode, t_us)
        return ACCEPTED, ""

    def takeoff(self, t_us: int, alt_amsl_m: float = NAN) -> tuple[int, str]:
        """MAV_CMD_NAV_TAKEOFF: p7 AMSL (NaN -> MIS_TAKEOFF_ALT). A finite p7 far below home is relative."""
        inp = self._last_in
        if inp is None or not inp.local_ok:
            return DENIED, "Takeoff denied: no position estimate"
        alt_rel = None
        if alt_amsl_m == alt_amsl_m:
            home_alt = self.home.alt_amsl_m if self.home else (inp.origin[2] if inp.origin else 0.0)
            alt_rel = alt_amsl_m - home_alt
            if alt_amsl_m < home_alt - 100.0:          # MAVProxy / generic MAVSDK send a relative altitude
                alt_rel = alt_amsl_m
            if not (0.0 < alt_rel <= 1000.0):
                return DENIED, f"Takeoff denied: altitude {alt_rel:.1f} m above home"
        if not self.armed:
            # QGroundControl sends NAV_TAKEOFF first and arms after the ACK
            self._takeoff_pending_alt = alt_rel
            self._enter(Mode.TAKEOFF, t_us, takeoff_alt_rel=alt_rel)
            return ACCEPTED, ""
        if not self.landed and self.mode not in (Mode.TAKEOFF, Mode.HOLD):
            return TEMPORARILY_REJECTED, "Takeoff denied: already flying"
        self._enter(Mode.TAKEOFF, t_us, takeoff_alt_rel=alt_rel)
        return ACCEPTED, ""

    def land(self, t_us: int) -> tuple[int, str]:
        return self.set_mode(Mode.LAND, t_us)

    def rtl(self, t_us: int) -> tuple[int, str]:
        return self.set_mode(Mode.RTL, t_us)

    def reposition(self, t_us: int, lat_deg: float, lon_deg: float, alt_amsl_m: float, yaw_rad: float,
                   speed_m_s: float = NAN) -> tuple[int, str]:
        """DO_REPOSITION: NaN lat/lon/alt keep the current value; all NaN = pause (Hold here)."""
        inp = self._last_in
        if inp is None or not inp.global_ok or inp.origin is None:
            return DENIED, "Reposition denied: no global position"
        if not self.armed or self.landed:
            return TEMPORARILY_REJECTED, "Reposition denied: not flying"
        pos = inp.pos_ned_m
        if lat_deg != lat_deg and lon_deg != lon_deg and alt_amsl_m != alt_amsl_m:
            self._enter(Mode.HOLD, t_us)
            return ACCEPTED, ""
        for v, lo, hi in ((lat_deg, -90, 90), (lon_deg, -180, 180)):
            if v == v and not (lo <= v <= hi):
                return DENIED, "Reposition denied: invalid coordinates"
        o = inp.origin
        n, e, d = pos
        if lat_deg == lat_deg and lon_deg == lon_deg:
            n, e, _ = lla_to_ned(lat_deg, lon_deg, o[2], *o)
        if alt_amsl_m == alt_amsl_m:
            d = -(alt_amsl_m - o[2])
        target = (n, e, d)
        if speed_m_s == speed_m_s and speed_m_s > 0:
            self.nav.cruise_override = speed_m_s
        self._enter(Mode.HOLD, t_us, goto=(target, yaw_rad))
        return ACCEPTED, ""

    def change_speed(self, t_us: int, speed_m_s: float) -> tuple[int, str]:
        if not (speed_m_s == speed_m_s) or speed_m_s > 30:
            return DENIED, "Speed change denied"
        if speed_m_s <= 0:            # -1: back to the default
            self.nav.cruise_override = None
        else:
            self.nav.cruise_override = speed_m_s
        return ACCEPTED, ""

    def set_home(self, t_us: int, use_current: bool, lat_deg=NAN, lon_deg=NAN, alt_amsl_m=NAN) -> tuple[int, str]:
        inp = self._last_in
        if inp is None or inp.origin is None:
            return TEMPORARILY_REJECTED, "Set home denied: no position"
        if use_current:
            self._set_home_here(inp, t_us)
            return ACCEPTED, ""
        if not (lat_deg == lat_deg and lon_deg == lon_deg and alt_amsl_m == alt_amsl_m) or abs(lat_deg) > 90 or abs(lon_deg) > 180:
            return DENIED, "Set home denied: invalid position"
        ned = lla_to_ned(lat_deg, lon_deg, alt_amsl_m, *inp.origin)
        self.home = Home(lat_deg, lon_deg, alt_amsl_m, ned, inp.yaw_rad)
        self.home_version += 1
        return ACCEPTED, ""

    def mission_start(self, t_us: int, first: int = -1) -> tuple[int, str]:
        if not self.nav.mission:
            return DENIED, "Mission denied: no mission"
        if first >= 0:
            self.nav.set_current(first)
        return self.set_mode(Mode.MISSION, t_us)

    # ----------------------------------------------------------------- internals
    def _set_home_here(self, inp: Inputs, t_us: int) -> None:
        if inp.origin is None:
            return
        n, e, d = inp.pos_ned_m
        lat, lon, alt = ned_to_lla(n, e, d, *inp.origin)
        self.home = Home(lat, lon, alt, (n, e, d), inp.yaw_rad)
        self.home_version += 1

    def _enter(self, mode: Mode, t_us: int, goto=None, takeoff_alt_rel=None) -> None:
        if self.mode == Mode.MISSION and mode != Mode.MISSION:
            self.nav.leave_mission()
        changed = mode != self.mode
        self.mode = mode
        inp = self._last_in
        if inp is not None:
            self.nav.enter(mode, inp.pos_ned_m, inp.vel_ned_m_s, inp.yaw_rad, self.landed, t_us, self.home,
                           goto=goto, takeoff_alt_rel=takeoff_alt_rel)
        if changed:
            self.mode_version += 1
            self.events.add(t_us, SEV_INFO, f"Mode: {mode.name}")

    # ----------------------------------------------------------------- land detector
    def _land_detect(self, t_us: int, inp: Inputs, descending: bool) -> None:
        ev = self._land_detector.update(t_us, self.landed, LandDetectorInput(
            pos_ned_m=inp.pos_ned_m, vel_ned_m_s=inp.vel_ned_m_s, rate_frd_rad_s=inp.rate_frd_rad_s,
            thrust_norm=inp.thrust_norm, hover_thrust=inp.hover_thrust, descending=descending,
            home_ned_m=self.home.ned_m if self.home else None,
            takeoff_allowed=self.armed and (self.mode in TAKEOFF_DETECT_MODES or self.nav.phase == "goto")))
        if ev == LandEvent.TAKEOFF:
            self.landed = False
            self.took_off = True
            self.events.add(t_us, SEV_INFO, "Takeoff detected")
        elif ev == LandEvent.LANDED:
            self.landed = True
            self.t_landed_us = t_us
            self.events.add(t_us, SEV_INFO, "Landing detected")

    # ----------------------------------------------------------------- per tick
    def update(self, t_us: int, inp: Inputs, descending: bool) -> None:
        p = self.p
        self._last_in = inp
        self.prearm_ok, self.prearm_reason = self.prearm_check(inp)
        if inp.crashed and not self.crashed:
            self.crashed = True
            self.events.add(t_us, SEV_CRITICAL, "Crash detected: motors stopped")
            if self.armed:
                self.armed = False
                self.events.add(t_us, SEV_INFO, "Disarmed (crash)")
        if not self.armed:
            self.landed = True if inp.pos_ned_m[2] > (self.home.ned_m[2] - 0.3 if self.home else -0.3) else self.landed
            # first home once the global position has been good for a while (the estimate has settled)
            if inp.global_ok and inp.origin is not None and inp.estimator_converged:
                if self._global_ok_since_us is None:
                    self._global_ok_since_us = t_us
                if self.home is None and t_us - self._global_ok_since_us >= 3_000_000:
                    self._set_home_here(inp, t_us)
            else:
                self._global_ok_since_us = None
            return
        was_landed = self.landed
        self._land_detect(t_us, inp, descending)
        # auto-disarm
        if self.landed:
            if not self.took_off:
                lim = p["COM_DISARM_PRFLT"]
                if lim > 0 and t_us - self.t_armed_us > lim * 1e6 and self.mode not in (Mode.TAKEOFF, Mode.MISSION):
                    self.disarm(t_us, reason="no takeoff")
                    return
            else:
                lim = p["COM_DISARM_LAND"]
                if not was_landed:
                    self.t_landed_us = t_us
                if lim >= 0 and t_us - self.t_landed_us >= lim * 1e6:
                    self.disarm(t_us, reason="landed")
                    return
        else:
            self._failsafes(t_us, inp)

    def _failsafes(self, t_us: int, inp: Inputs) -> None:
        decisions = self._failsafe.update(t_us, FailsafeConditions(
            mode=self.mode, local_position_valid=inp.local_ok, offboard_lost=inp.offboard_lost,
            gcs_link_lost=inp.gcs_link_lost, battery_warning=inp.battery_warning, pos_ned_m=inp.pos_ned_m,
            home_ned_m=self.home.ned_m if self.home is not None else None))
        for d in decisions:
            self._apply_failsafe(t_us, d)

    def _apply_failsafe(self, t_us: int, d: FailsafeDecision) -> None:
        self.events.add(t_us, d.severity, d.text)
        if d.action == FailsafeAction.DISARM:
            self.disarm(t_us, force=True, reason=d.reason.value)
        elif d.action == FailsafeAction.TERMINATE:
            self.disarm(t_us, force=True, reason=f"{d.reason.value}: flight termination")
        elif d.action in ACTION_MODE:
            action = ACTION_MODE[d.action]
            if self.mode != action:
                if action == Mode.RTL and self.home is None:
                    action = Mode.LAND
                self._enter(action, t_us)
