"""The commander's failsafe part (mixed into :class:`~autopilot.modes.commander.Commander`).

Feeds the :class:`~autopilot.modes.failsafe.Failsafe` state machine the commander's inputs and flies its
decision: a failsafe's mode (the user's mode stays selected, PX4's user intended mode), the user's mode
when no action is selected, a forced disarm for Disarm / Terminate.
"""
from __future__ import annotations

from autopilot.mav_enums import MissionState
from autopilot.modes.mode_table import Mode
from autopilot.modes.failsafe import (FailsafeAction, FailsafeFlags, FailsafeReason, FailsafeResult, FailsafeState,
                                      cylinder_breach)


_tuple_new = tuple.__new__          # a NamedTuple from a tuple of all its fields, in order (as ``_make``, unchecked)
_DISARMING = (FailsafeAction.DISARM, FailsafeAction.TERMINATE)     # enum members as globals (read every tick)
_HOLD_ACTION = FailsafeAction.HOLD
_WARN, _GEOFENCE = FailsafeAction.WARN, FailsafeReason.GEOFENCE
_COMPLETE = MissionState.COMPLETE           # (Navigator.mission_complete's test)


class CommanderFailsafe:
    """Failsafe handling of the commander; reads and writes the commander's attributes."""

    _gf_max_version = None        # registry version of ``_gf_max_off`` (None: read at every update)
    _gf_max_off = False           # GF_MAX_HOR_DIST and GF_MAX_VER_DIST both off (<= 0): no home cylinder
    _fs_inputs = None             # the inputs of the last failsafe update when it left the machine at a fixed point
    #: with the inputs of a fixed point again, take ``Failsafe.repeat`` (what ``Failsafe.update`` would do) without
    #: building the records; False builds them and updates every time (tests/unit/test_commander_fast.py compares)
    fast_repeat = True

    @property
    def failsafe(self) -> FailsafeReason | None:
        """The cause of the failsafe being flown (a geofence warning too), or None."""
        r: FailsafeResult | None = self._failsafe.result
        if r is None or not self.armed:
            return None
        # (FailsafeResult.in_failsafe written out, the enum members as globals)
        if r.action > _WARN or (r.action == _WARN and r.cause == _GEOFENCE):
            return r.cause
        return None

    def _run_failsafe(self, t_us: int) -> None:
        """Update the failsafe state machine with the last inputs and fly its decision.

        A mode action flies its mode (the user's mode stays selected); no action flies the user's mode;
        Disarm and Terminate disarm (forced).  Called every commander pass and right after a mode selection,
        an arming and a disarming.
        """
        inp = self._last_in
        if inp is None:
            return
        home = self.home
        if home is not None:
            home = home.ned_m
        # cylinder_breach is False without a home or with both GF_MAX_* limits off (read once per registry version)
        p = self.p
        try:
            version = p.version
        except AttributeError:          # (a plain mapping: read at every update)
            version = None
        if version is None or version != self._gf_max_version:
            self._gf_max_version = version
            self._gf_max_off = p["GF_MAX_HOR_DIST"] <= 0 and p["GF_MAX_VER_DIST"] <= 0      # (as cylinder_breach)
        updated, self._user_mode_updated = self._user_mode_updated, False
        fs = self._failsafe
        prev = fs.result
        mask = self.motor_failure_mask
        r = None
        if (home is None or self._gf_max_off) and version is not None and self.fast_repeat:
            # without a home cylinder to test, the records below are functions of these values: equal to those of a
            # fixed point, Failsafe.update would return its result unchanged (Failsafe.repeat)
            # (the same fifteen values as before, the Inputs fields by two slices: Inputs[12:15] is battery_warning,
            # gcs_link_lost, offboard_lost; Inputs[19:23] manual_control_lost, sticks_moved, geofence_breached,
            # mission_failure; tests/unit/test_commander_fast.py checks the slices' field names)
            # (nav.mission_complete and fs.repeat written out: one call layer each less per pass)
            raw = (inp[12:15], inp[19:23], inp.local_ok, home is None, mask != 0, self.armed,
                   self.user_mode, self.nav.mission_mode.mission_state == _COMPLETE, updated, version)
            if raw == self._fs_inputs:
                fs._last_t_us = t_us            # Failsafe.repeat(t_us): the clock noted, the result unchanged
                r = fs.result
        else:
            raw = None
        if r is None:
            # FailsafeFlags and FailsafeState positionally, in their field order (250 Hz); the keyword form evaluated
            # the same expressions in this order too
            flags = _tuple_new(FailsafeFlags, (
                inp.gcs_link_lost, inp.manual_control_lost, not inp.local_ok, home is None, inp.offboard_lost,
                inp.battery_warning,
                inp.geofence_breached or (home is not None and not self._gf_max_off
                                          and cylinder_breach(inp.pos_ned_m, home, p)),
                inp.mission_failure, mask != 0))
            state = _tuple_new(FailsafeState, (self.armed, self.user_mode, self.nav.mission_complete))
            r = fs.update(t_us, state, flags, updated, inp.sticks_moved)
            self._fs_inputs = raw if raw is not None and fs.at_fixed_point() else None
        prev_action = prev.action if prev is not None else None
        if r.texts:
            for severity, text in r.texts:
                self.events.add(t_us, severity, text)
        self.user_mode = r.user_mode
        if r.action in _DISARMING and self.armed:
            why = r.cause.value + (": flight termination" if r.action == FailsafeAction.TERMINATE else "")
            self.disarm(t_us, force=True, reason=why)
            return
        if r.mode != self.mode:
            self._fly(r.mode, t_us)
        elif (r.action is _HOLD_ACTION and prev_action is not _HOLD_ACTION and self.mode == Mode.HOLD
              and self.nav.goto_active):
            # a goto runs inside HOLD: a failsafe Hold (or the hold delay) that starts brakes and holds where it
            # stops; a goto the user commands afterwards is flown (the user's intent, as in PX4)
            self._fly(Mode.HOLD, t_us)
