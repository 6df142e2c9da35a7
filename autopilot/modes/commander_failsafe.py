"""The commander's failsafe part (mixed into :class:`~autopilot.modes.commander.Commander`).

Feeds the :class:`~autopilot.modes.failsafe.Failsafe` state machine the commander's inputs and flies its
decision: a failsafe's mode (the user's mode stays selected, PX4's user intended mode), the user's mode
when no action is selected, a forced disarm for Disarm / Terminate.
"""
from __future__ import annotations

from autopilot.modes.mode_table import Mode
from autopilot.modes.failsafe import (FailsafeAction, FailsafeFlags, FailsafeReason, FailsafeResult, FailsafeState,
                                      cylinder_breach)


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
        flags = FailsafeFlags(
            gcs_link_lost=inp.gcs_link_lost, manual_control_lost=inp.manual_control_lost,
            local_position_invalid=not inp.local_ok, home_invalid=home is None, offboard_lost=inp.offboard_lost,
            battery_warning=inp.battery_warning, mission_failure=inp.mission_failure,
            geofence_breached=inp.geofence_breached or cylinder_breach(inp.pos_ned_m, home, self.p),
            motor_failure=self.motor_failure_mask != 0)
        state = FailsafeState(armed=self.armed, user_mode=self.user_mode, mission_finished=self.nav.mission_complete)
        updated, self._user_mode_updated = self._user_mode_updated, False
        prev = self._failsafe.result
        prev_action = prev.action if prev is not None else None
        r = self._failsafe.update(t_us, state, flags, updated, inp.sticks_moved)
        for severity, text in r.texts:
            self.events.add(t_us, severity, text)
        self.user_mode = r.user_mode
        if r.action in (FailsafeAction.DISARM, FailsafeAction.TERMINATE) and self.armed:
            why = r.cause.value + (": flight termination" if r.action == FailsafeAction.TERMINATE else "")
            self.disarm(t_us, force=True, reason=why)
            return
        if r.mode != self.mode:
            self._fly(r.mode, t_us)
        elif (r.action is FailsafeAction.HOLD and prev_action is not FailsafeAction.HOLD and self.mode == Mode.HOLD
              and self.nav.goto_active):
            # a goto runs inside HOLD: a failsafe Hold (or the hold delay) that starts brakes and holds where it
            # stops; a goto the user commands afterwards is flown (the user's intent, as in PX4)
            self._fly(Mode.HOLD, t_us)
