"""The commander's failsafe part (mixed into :class:`~autopilot.modes.commander.Commander`).

Feeds the :class:`~autopilot.modes.failsafe.Failsafe` state machine the commander's inputs and flies its
decision: a failsafe's mode (the user's mode stays selected, PX4's user intended mode), the user's mode
when no action is selected, a forced disarm for Disarm / Terminate.
"""
from __future__ import annotations

from autopilot.modes.mode_table import Mode
from autopilot.modes.failsafe import (FailsafeAction, FailsafeFlags, FailsafeReason, FailsafeResult, FailsafeState,
                                      cylinder_breach)


_flags, _state = FailsafeFlags._make, FailsafeState._make
_DISARMING = (FailsafeAction.DISARM, FailsafeAction.TERMINATE)     # enum members as globals (read every tick)
_HOLD_ACTION = FailsafeAction.HOLD


class CommanderFailsafe:
    """Failsafe handling of the commander; reads and writes the commander's attributes."""

    @property
    def failsafe(self) -> FailsafeReason | None:
        """The cause of the failsafe being flown (a geofence warning too), or None."""
        r: FailsafeResult | None = self._failsafe.result
        if r is None or not self.armed:
            return None
        if r.in_failsafe or (r.action == FailsafeAction.WARN and r.cause == FailsafeReason.GEOFENCE):
            return r.cause
        return None

    def _run_failsafe(self, t_us: int) -> None:
        """Update the failsafe state machine with the last inputs and fly its decision.

        A mode action flies its mode (the user's mode stays selected); no action flies the user's mode;
        Disarm and Terminate disarm (forced).  Called every tick and right after a mode selection,
        an arming and a disarming.
        """
        inp = self._last_in
        if inp is None:
            return
        home = self.home.ned_m if self.home is not None else None
        # FailsafeFlags and FailsafeState positionally, in their field order (250 Hz); the keyword form evaluated
        # the same expressions in this order too
        flags = _flags((inp.gcs_link_lost, inp.manual_control_lost, not inp.local_ok, home is None, inp.offboard_lost,
                        inp.battery_warning,
                        inp.geofence_breached or cylinder_breach(inp.pos_ned_m, home, self.p),
                        inp.mission_failure, self.motor_failure_mask != 0))
        state = _state((self.armed, self.user_mode, self.nav.mission_complete))
        updated, self._user_mode_updated = self._user_mode_updated, False
        prev = self._failsafe.result
        prev_action = prev.action if prev is not None else None
        r = self._failsafe.update(t_us, state, flags, updated, inp.sticks_moved)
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
