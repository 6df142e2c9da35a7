"""Commander: arming and pre-arm checks, flight-mode switching, home; applies land detection and failsafes.

Pure logic (PX4 ``commander``).  Every command method takes the time as an argument and returns a
MAVLink result code (``MAV_RESULT``) plus, when a pilot should read why, a text.  The flight stack calls
:meth:`Commander.update` once per commander pass with an :class:`Inputs`: every ``pos_div``-th control tick
(8 ms, 125 Hz), on the outer loop's ticks, as PX4's commander runs one pass per 10 ms
(``COMMANDER_MONITORING_INTERVAL``) and its land detector at most at the estimator's rate; every timer counts
vehicle time, so the rate moves no threshold (see ``FlightStack._update_commander``).  Commands are handled at
once, on the last pass's inputs.  It applies the navigator's mode-switch requests through
:meth:`Commander.enter_mode`.  Land detection is
:class:`~autopilot.modes.land_detector.LandDetector`, the failsafe checks
:class:`~autopilot.modes.failsafe.Failsafe`; the commander owns the state they change.  The mode rules
come from :mod:`autopilot.modes.mode_table`.
"""
from __future__ import annotations

import math

from autopilot.estimation.ekf_gps_checks import preflight_text
from autopilot.frames import ned_to_lla
from autopilot.messages import SEV_CRITICAL, SEV_INFO, Events
from autopilot.modes import failsafe, failure_detector, land_detector
from autopilot.modes.commander_commands import CommanderCommands
from autopilot.modes.commander_failsafe import CommanderFailsafe
from autopilot.modes.commander_types import (ACCEPTED, DENIED, FAILED, TEMPORARILY_REJECTED,  # noqa: F401
                                             UNSUPPORTED, Inputs)
from autopilot.modes.failsafe import Failsafe
from autopilot.modes.failure_detector import NO_FAILURE, CriticalAction, FailureDetector, critical_failure_action
from autopilot.modes.motor_failure import MotorFailureDetector
from autopilot.modes.home import Home
from autopilot.modes.land_detector import LandDetector, LandDetectorInput, LandEvent
from autopilot.modes.mode_table import (CLIMB_RATE_MANUAL_MODES, HOLD_AFTER_DISARM, MANUAL_CONTROL_MODES,
                                        NEEDS_LOCAL_POSITION, SUPPORTED, TAKEOFF_DETECT_MODES, Mode)
from autopilot.modes.navigator import GotoTarget, Navigator
from autopilot.params import INT32, ParamDef

__all__ = ["Commander", "Inputs", "PARAMS", "ACCEPTED", "TEMPORARILY_REJECTED", "DENIED", "UNSUPPORTED", "FAILED"]

PARAMS = (
    ParamDef("COM_DISARM_LAND", 2.0, -1.0, 20.0, "s", "Time-out for auto disarm after landing"),
    ParamDef("COM_DISARM_PRFLT", 10.0, -1.0, 20.0, "s", "Time-out for auto disarm if no takeoff follows arming"),
    ParamDef("COM_RC_IN_MODE", 1, 0, 4, "", "Manual control input source", INT32,
             ((0, "RC only (none in this simulator)"), (1, "MAVLink joystick (MANUAL_CONTROL) only"),
              (2, "RC and joystick with fallback"), (3, "RC or joystick, keep first"), (4, "Stick input disabled"))),
    ParamDef("COM_RCL_EXCEPT", 0, 0, 31, "", "RC loss exceptions bitmask", INT32),
    ParamDef("COM_ARM_WO_GPS", 0, 0, 1, "", "Allow arming without a global position", INT32),
) + failsafe.PARAMS + land_detector.PARAMS + failure_detector.PARAMS

_tuple_new = tuple.__new__          # a NamedTuple from a tuple of all its fields, in order (as ``_make``, unchecked)
_STAGES = (((False, False), (False, True)), ((True, False), (True, True)))    # [ground_contact][maybe_landed]
_STAGES_LANDED = _STAGES[1][1]
_ACRO, _EV_NONE = Mode.ACRO, LandEvent.NONE        # enum members as globals (read every tick)

#: a crashed vehicle may be armed again (clearing the crash) once it is this upright, rad
UPRIGHT_TILT_RAD = math.radians(30.0)


class Commander(CommanderCommands, CommanderFailsafe):
    """Arming, modes, home, land detection and failsafes.

    Parameters
    ----------
    params : mapping of str to float
        Parameter store (read live).
    navigator : Navigator
        Notified on every mode entry; asked whether a mission is loaded / complete when a command
        needs it (the plan may change between ticks).

    Attributes
    ----------
    armed, landed, crashed, took_off : bool
        Vehicle state.
    mode : Mode
        The flight mode flown (a failsafe's mode, else ``user_mode``); ``mode_version`` counts the changes.
    user_mode : Mode
        The mode the user selected (PX4's user intended mode): flown again once a failsafe ends.
    home : Home or None
        Home; ``home_version`` counts the changes.
    prearm_ok : bool
        Last pre-arm check result, ``prearm_reason`` its text.
    events : Events
        Status texts for the pilot (drained by the stack).
    """

    def __init__(self, params, navigator: Navigator):
        self.p = params
        self.nav = navigator
        self.events = Events()
        self.armed = False
        self.mode = Mode.HOLD
        self.user_mode = Mode.HOLD
        self._user_mode_updated = False
        self._crash_reported = False       # the crash input's last value (a crash latches on its rising edge)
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
        self.crashed = False
        self.mode_version = 0
        self._failure_detector = FailureDetector(params)
        self._fd_reported = False
        self._motor_fd = MotorFailureDetector(params)
        self.motor_failure_mask = 0          # failed motors (bit i = rotor index i), from the ESC telemetry

    def _offboard_streaming(self, offboard_streaming: bool | None) -> bool:
        if offboard_streaming is not None:
            return offboard_streaming
        return not (self._last_in is None or self._last_in.offboard_lost)

    # ----------------------------------------------------------------- pre-arm
    def prearm_check(self, inp: Inputs) -> tuple[bool, str]:
        """Pre-arm checks.

        Parameters
        ----------
        inp : Inputs
            The vehicle now.

        Returns
        -------
        tuple of (bool, str)
            Passed, and the reason when not.
        """
        if self.crashed and inp.tilt_rad > UPRIGHT_TILT_RAD:
            return False, "vehicle crashed"
        if not inp.sensors_ok:
            return False, "sensors not healthy"
        if inp.gps_check_fail_flags and not self.p["COM_ARM_WO_GPS"]:
            return False, preflight_text(inp.gps_check_fail_flags)      # PX4 estimatorCheck: GNSS quality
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
        if inp.geofence is not None and inp.geofence.breached and int(self.p["GF_ACTION"]) != 0:
            return False, inp.geofence.prearm_reason
        if inp.gcs_link_lost and int(self.p["NAV_DLL_ACT"]) != 0:
            return False, "no connection to the ground control station"
        if self.mode in MANUAL_CONTROL_MODES and inp.manual_control_lost:
            return False, "no manual control input"
        return True, ""

    def update_geofence(self, status) -> None:
        """A geofence check between ticks (a new fence plan): the pre-arm state and the next command use it.

        Parameters
        ----------
        status : GeofenceStatus
            The check (:class:`~autopilot.modes.geofence.GeofenceStatus`).
        """
        if self._last_in is not None:
            self._last_in = self._last_in._replace(geofence=status, geofence_breached=status.triggered)
            self.prearm_ok, self.prearm_reason = self.prearm_check(self._last_in)

    # ----------------------------------------------------------------- commands
    def arm(self, t_us: int, force: bool = False, *, offboard_streaming: bool | None = None) -> tuple[int, str]:
        """Arm (sets home here; re-enters TAKEOFF / MISSION if selected).

        Parameters
        ----------
        t_us : int
            Time, us.
        force : bool
            Skip the pre-arm and mode checks.
        offboard_streaming : bool or None
            Offboard setpoints are arriving right now (None: as of the last tick's inputs).

        Returns
        -------
        tuple of (int, str)
            MAV_RESULT and the text for the pilot.
        """
        if self.armed:
            return ACCEPTED, ""
        inp = self._last_in
        if inp is None:
            return TEMPORARILY_REJECTED, "Arming denied: not ready"
        if not force:
            ok, why = self.prearm_check(inp)
            if not ok:
                return DENIED, f"Arming denied: {why}"
            if self.mode == Mode.OFFBOARD and not self._offboard_streaming(offboard_streaming):
                return DENIED, "Arming denied: no offboard setpoints"
            if self.mode == Mode.MISSION and not self.nav.has_mission:
                return DENIED, "Arming denied: no mission"
            if self.mode not in SUPPORTED:
                return DENIED, f"Arming denied: mode {self.mode.name} not armable"
            why = self._manual_arming_check(inp)
            if why:
                return DENIED, why
        self.armed = True
        self.t_armed_us = t_us
        self.took_off = False
        self.crashed = False                 # armed again upright: the crash is over
        self._set_home_here(inp, t_us)
        self.events.add(t_us, SEV_INFO, "Armed")
        if self.user_mode == Mode.TAKEOFF:
            self.enter_mode(Mode.TAKEOFF, t_us, takeoff_alt_rel=self._takeoff_pending_alt)
        elif self.user_mode == Mode.MISSION:
            self.enter_mode(Mode.MISSION, t_us)
        self._run_failsafe(t_us)
        return ACCEPTED, ""

    @property
    def ground_contact(self) -> bool:
        """Flying (armed, not landed) with the land detector's ground contact on: PX4's position controller then
        cuts the thrust to ``MPC_THR_MIN`` with the attitude level (``flying_but_ground_contact``)."""
        return self.armed and not self.landed and self._land_detector.ground_contact

    @property
    def land_stages(self) -> tuple:
        """``(ground_contact, maybe_landed)`` as PX4's ``vehicle_land_detected`` reports them: both true while
        landed (or disarmed), else the land detector's first two stages."""
        if self.landed or not self.armed:
            return _STAGES_LANDED
        ld = self._land_detector
        return _STAGES[ld.ground_contact][ld.maybe_landed]

    def disarm(self, t_us: int, force: bool = False, reason: str = "") -> tuple[int, str]:
        """Disarm (on the ground unless forced); an ended auto mode returns to HOLD.

        Parameters
        ----------
        t_us : int
            Time, us.
        force : bool
            Disarm in the air too.
        reason : str
            Appended to the "Disarmed" text.

        Returns
        -------
        tuple of (int, str)
            MAV_RESULT and the text for the pilot.
        """
        if not self.armed:
            return ACCEPTED, ""
        if not force and not self.landed:
            return DENIED, "Disarming denied: not landed"
        self.armed = False
        self.in_takeoff = False
        self.events.add(t_us, SEV_INFO, "Disarmed" + (f" ({reason})" if reason else ""))
        um = self.user_mode
        if um in HOLD_AFTER_DISARM or (um == Mode.MISSION and self.nav.mission_complete):
            self.user_mode = Mode.HOLD
        self._run_failsafe(t_us)              # disarmed: no action, the user's mode is flown
        return ACCEPTED, ""

    def set_mode(self, mode: Mode | None, t_us: int, *, offboard_streaming: bool | None = None) -> tuple[int, str]:
        """Switch flight mode (the rules of :mod:`~autopilot.modes.mode_table`).

        Parameters
        ----------
        mode : Mode or None
            Requested mode (None: the request named no mode).
        t_us : int
            Time, us.
        offboard_streaming : bool or None
            Offboard setpoints are arriving right now (None: as of the last tick's inputs).

        Returns
        -------
        tuple of (int, str)
            MAV_RESULT and the text for the pilot.
        """
        if mode is None:
            return UNSUPPORTED, "Unknown mode"
        if mode not in SUPPORTED:
            return DENIED, f"Mode {mode.name} not supported"
        inp = self._last_in
        if mode == self.mode and mode == self.user_mode:
            if mode == Mode.HOLD and self.nav.goto_active:     # Hold during a goto: brake and hold here
                self.enter_mode(Mode.HOLD, t_us)
            return ACCEPTED, ""
        if mode in NEEDS_LOCAL_POSITION and (inp is None or not inp.local_ok):
            return DENIED, f"{mode.name} denied: no position estimate"
        if mode in MANUAL_CONTROL_MODES and (inp is None or inp.manual_control_lost):
            return DENIED, f"{mode.name} denied: no manual control input"
        if mode == Mode.OFFBOARD and not self._offboard_streaming(offboard_streaming):
            return TEMPORARILY_REJECTED, "Offboard denied: no setpoints"
        if mode == Mode.RTL and self.home is None:
            return DENIED, "Return denied: no home position"
        self.enter_mode(mode, t_us)
        return ACCEPTED, ""

    def enter_mode(self, mode: Mode, t_us: int, goto: GotoTarget | None = None,
                   takeoff_alt_rel: float | None = None) -> None:
        """Select a mode as the user's mode without the checks of :meth:`set_mode` (commands, the navigator).

        Flown at once unless a failsafe is being flown that the selection cannot take over (PX4: a mode
        switch during a failsafe is a user takeover where the action allows one).

        Parameters
        ----------
        mode : Mode
            The mode.
        t_us : int
            Time, us.
        goto : GotoTarget or None
            Reposition target (HOLD).
        takeoff_alt_rel : float or None
            Takeoff altitude above home, m (TAKEOFF; None: ``MIS_TAKEOFF_ALT``).
        """
        self.user_mode = mode
        self._user_mode_updated = True
        r = self._failsafe.result
        if self.armed and r is not None and r.in_failsafe:
            self._run_failsafe(t_us)
            if self.mode != mode:
                return                         # the failsafe keeps flying its mode
        self._fly(mode, t_us, goto, takeoff_alt_rel)

    def _fly(self, mode: Mode, t_us: int, goto: GotoTarget | None = None,
             takeoff_alt_rel: float | None = None) -> None:
        """Fly a mode (the user's or a failsafe's).

        Leaving MISSION pauses the mission; the navigator is notified (once the commander has inputs),
        also when the mode does not change (a re-target).

        Parameters
        ----------
        mode : Mode
            The mode.
        t_us : int
            Time, us.
        goto : GotoTarget or None
            Reposition target (HOLD).
        takeoff_alt_rel : float or None
            Takeoff altitude above home, m (TAKEOFF; None: ``MIS_TAKEOFF_ALT``).
        """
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

    # ----------------------------------------------------------------- internals
    def _manual_arming_check(self, inp: Inputs) -> str:
        """PX4's arming rules of the stick-flown modes: sticks present, throttle low (at or below centre with
        climb-rate control); '' when they pass (or the mode is not stick-flown)."""
        if self.mode not in MANUAL_CONTROL_MODES:
            return ""
        if inp.manual_control_lost:
            return "Arming denied: no manual control input"
        z = inp.throttle_stick
        if self.mode in CLIMB_RATE_MANUAL_MODES:
            return "Arming denied: throttle above center" if z > 0.6 else ""
        return "Arming denied: high throttle" if not z < 0.1 else ""

    def _set_home_here(self, inp: Inputs, t_us: int) -> None:
        if inp.origin_lla is None:
            return
        n, e, d = inp.pos_ned_m
        lat, lon, alt = ned_to_lla(n, e, d, *inp.origin_lla)
        self.home = Home(lat, lon, alt, (n, e, d), inp.yaw_rad)
        self.home_version += 1

    def _land_event(self, t_us: int, ev: LandEvent) -> None:
        """Apply a takeoff or landing the land detector reported."""
        if ev == LandEvent.TAKEOFF:
            self.landed = False
            self.took_off = True
            self.events.add(t_us, SEV_INFO, "Takeoff detected")
        elif ev == LandEvent.LANDED:
            self.landed = True
            self.t_landed_us = t_us
            self.events.add(t_us, SEV_INFO, "Landing detected")

    def _critical_failure(self, t_us: int, flags) -> None:
        """PX4's failure detector flagged a critical roll or pitch while armed (not reported yet): disarm (lockdown
        right after arming), terminate (CBRK_FLIGHTTERM not set) or warn, as PX4 v1.15's failsafe does.  The
        simulator's crash report (``Inputs.crashed``) is ground truth for the report only: not read here."""
        self._fd_reported = True
        action = critical_failure_action(self.p, t_us, self.t_armed_us)
        axis = "roll" if flags.roll else "pitch"
        if action == CriticalAction.WARN:
            self.events.add(t_us, SEV_CRITICAL, f"Critical failure detected ({axis}): flight termination disabled")
            return
        self.crashed = True
        if action == CriticalAction.DISARM:
            self.events.add(t_us, SEV_CRITICAL, "Critical failure detected: lockdown")
            self.disarm(t_us, force=True, reason=f"failure detector: {axis}")
        else:
            self.events.add(t_us, SEV_CRITICAL, "Critical failure detected: terminate flight")
            self.disarm(t_us, force=True, reason=f"failure detector: {axis}: flight termination")

    # ----------------------------------------------------------------- per tick
    def update(self, t_us: int, inp: Inputs, descending: bool) -> None:
        """One commander pass (125 Hz): pre-arm state, crash, first home, land detection, auto-disarm, failsafes.

        Parameters
        ----------
        t_us : int
            Time, us.
        inp : Inputs
            The vehicle now (kept for the commands until the next pass).
        descending : bool
            The vehicle is trying to descend (landing, or low thrust): the land detector may trigger.
        """
        self._last_in = inp
        if (not self.crashed and inp.sensors_ok and not inp.gps_check_fail_flags and inp.attitude_ok
                and inp.estimator_converged and inp.local_ok and inp.global_ok and inp.battery_warning < 2
                and (inp.geofence is None or not inp.geofence.breached) and not inp.gcs_link_lost
                and (not inp.manual_control_lost or self.mode not in MANUAL_CONTROL_MODES)):
            # every pre-arm check passes whatever the parameters (prearm_check's tests, their passing sides; any
            # other case takes the call): its result without the call
            self.prearm_ok, self.prearm_reason = True, ""
        else:
            self.prearm_ok, self.prearm_reason = self.prearm_check(inp)
        # failure detection: motors (ESC telemetry against the commands), then the attitude; a critical one acts
        mfd = self._motor_fd
        self.motor_failure_mask = mask = mfd.update(t_us, self.armed, inp.esc, inp.motor_cmd)
        if (mask or mfd._reported) and mfd.newly_failed():
            self.events.add(t_us, SEV_CRITICAL, "Motor failure detected")
        fd = self._failure_detector
        lim = fd._limits
        if (fd.idle and self.mode != _ACRO and abs(inp.roll_rad) <= lim[0] and abs(inp.pitch_rad) <= lim[1]
                and fd._limits_version is not None and fd._limits_version == self.p.version
                and fd.idle_skip):
            # both angles within their limits, both hysteresis cleared: FailureDetector.update would return
            # NO_FAILURE and change nothing (a NaN angle fails the test and takes the call)
            self._fd_reported = False
        else:
            flags = fd.update(t_us, inp.roll_rad, inp.pitch_rad, self.mode != _ACRO)
            if flags is NO_FAILURE:
                self._fd_reported = False
            elif self.armed and not self._fd_reported:
                self._critical_failure(t_us, flags)
        if not self.armed:
            home = self.home
            self.landed = True if inp.pos_ned_m[2] > (home.ned_m[2] - 0.3 if home else -0.3) else self.landed
            # first home as soon as the global position is valid (PX4 HomePosition::update, "first time"): never
            # after the pre-arm checks pass, so a client that arms on is_armable already has HOME_POSITION
            if home is None and inp.global_ok and inp.origin_lla is not None and inp.estimator_converged:
                self._set_home_here(inp, t_us)
            self._run_failsafe(t_us)
            return
        was_landed = self.landed
        # land detection (LandDetectorInput positionally, in its field order; tests/unit/test_commander_fast.py)
        ld = self._land_detector
        if descending or was_landed or ld.active or not ld.flight_skip:
            home = self.home
            ev = ld.update(t_us, was_landed, _tuple_new(LandDetectorInput, (
                inp.pos_ned_m, inp.vel_ned_m_s, inp.rate_frd_rad_s, inp.thrust_norm, inp.hover_thrust, descending,
                home.ned_m if home is not None else None,
                self.mode in TAKEOFF_DETECT_MODES or inp.goto_active, inp.hover_thrust_valid)))
            if ev is not _EV_NONE:
                self._land_event(t_us, ev)
        else:
            # flying without a descent wish, no stage active: LandDetector.update would only clear its stages and
            # return NONE
            ld.clear()
        # auto-disarm
        if self.landed:
            p = self.p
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
            self._run_failsafe(t_us)      # in the air (landed and armed, the checks wait for the takeoff)
