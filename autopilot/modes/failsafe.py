"""The failsafe state machine (PX4 ``commander/failsafe``: ``framework.cpp`` and ``failsafe.cpp``).

Pure logic: condition flags, the user's mode and the time in; the action to fly, the mode it flies and
the texts for the pilot out.  Each condition (manual-control loss, data-link loss, mission failure,
geofence, battery levels, the mode fallback for position / offboard loss) adds an action while it is
failing; an action ends by its :class:`~autopilot.modes.failsafe_actions.ClearCondition` (when the
condition clears, or once cleared at a mode change or disarm).  Of the active actions the most severe
wins; a delayable one is preceded by ``COM_FAIL_ACT_T`` of Hold during which the pilot may take over
with a mode switch.  Disarmed, no action is selected, so nothing stays latched after landing.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

from autopilot.mav_enums import SEV_ALERT, SEV_CRITICAL, SEV_EMERGENCY, SEV_INFO, SEV_WARNING
from autopilot.modes.failsafe_actions import (ACTION_MODE, ACTION_NAMES, PARAMS, ActionOptions,  # noqa: F401
                                              ClearCondition, FailsafeAction, FailsafeReason, UserTakeover,
                                              actuator_failure_options, battery_options, geofence_options, link_loss_ignored,
                                              link_loss_options, offboard_loss_fallback)
from autopilot.modes.failsafe_types import (FailsafeFlags, FailsafeResult, FailsafeState,  # noqa: F401
                                            cylinder_breach, mode_can_run)
from autopilot.modes.mode_table import Mode

A, C, U, R = FailsafeAction, ClearCondition, UserTakeover, FailsafeReason
_MANUAL_FALLBACKS = frozenset({A.FALLBACK_POSCTL, A.FALLBACK_ALTCTL, A.FALLBACK_STAB})
_TAKEOVER_ACTIONS = frozenset({A.HOLD, A.RTL, A.LAND, A.DESCEND})
_NOT_DELAYED = frozenset({A.NONE, A.WARN, A.DISARM, A.TERMINATE, A.HOLD})


@dataclass
class _Active:
    opts: ActionOptions
    state_failure: bool = True
    activated: bool = True


class Failsafe:
    """The failsafe state machine (PX4 ``Failsafe`` over ``FailsafeBase``).

    Parameters
    ----------
    params : mapping of str to float
        Parameter store, read at each update (``*_ACT``, ``COM_FAIL_ACT_T``, ``COM_*_EXCEPT``,
        ``COM_RC_IN_MODE``, ``COM_POS_FS_ACT``).

    Attributes
    ----------
    result : FailsafeResult or None
        The last update's decision.
    """

    #: skip the checks at a fixed point (see :meth:`update`); False runs every update in full (the tests compare)
    steady_skip = True

    def __init__(self, params):
        self.p = params
        self._actions: dict[str, _Active] = {}
        self._last_flags = FailsafeFlags()
        self._last_t_us: int | None = None
        self._last_armed = False
        self._last_user_mode: Mode | None = None
        self._selected = A.NONE
        self._takeover = False
        self._pending_cause: FailsafeReason | None = None
        self._fail_act_t = self._param("COM_FAIL_ACT_T", 0.0)
        self._start_delay_us = int(self._fail_act_t * 1e6)
        self._delay_us = 0
        self._battery_at_arming = 0
        self._rc_lost_at_arming = False
        self._battery_last = {1: False, 2: False, 3: False}
        self._fallback_last = False
        self._mission_links_last = False
        self._texts: list = []
        self.result: FailsafeResult | None = None
        self._steady_key = None           # the inputs of the last update, when it left the state unchanged

    def _param(self, name: str, default: float) -> float:
        p = self.p
        return p[name] if name in p else default

    # ----------------------------------------------------------------- the action table
    def _check(self, caller: str, last: bool, cur: bool, opts: ActionOptions) -> bool:
        """Add, refresh or release the action of one condition (PX4 ``checkFailsafe``)."""
        if cur:
            a = self._actions.get(caller)
            if a is not None:
                a.state_failure = a.activated = True
                if a.opts.action != opts.action:     # (an equal copy otherwise: skipped, nothing reads identity)
                    a.opts = replace(a.opts, action=opts.action)
                return True
            if opts.takeover == U.AUTO:
                if self._param("COM_FAIL_ACT_T", 0.0) > 0.1:
                    if opts.action != A.WARN and self._delay_us == 0:
                        self._delay_us = self._start_delay_us
                    opts = replace(opts, takeover=U.ALWAYS)
                else:
                    opts = replace(opts, takeover=U.MODE_SWITCH_ONLY)
            self._actions[caller] = _Active(opts)
            if opts.action != A.NONE:
                self._pending_cause = opts.cause
            if opts.action >= A.HOLD:
                self._takeover = False
        elif last and caller in self._actions:
            self._release(caller)
        return cur

    def _release(self, caller: str) -> None:
        a = self._actions[caller]
        if a.opts.clear == C.WHEN_CONDITION_CLEARS:
            del self._actions[caller]
        else:
            a.state_failure = False

    def _remove_cleared(self, clear: ClearCondition) -> None:
        for k in [k for k, a in self._actions.items() if not a.state_failure and a.opts.clear == clear]:
            del self._actions[k]

    def _remove_non_activated(self) -> None:
        for k in list(self._actions):
            a = self._actions[k]
            if not a.activated:
                self._release(k)
            if k in self._actions:
                self._actions[k].activated = False

    # ----------------------------------------------------------------- the conditions
    def _check_conditions(self, state: FailsafeState, f: FailsafeFlags) -> None:
        """PX4 ``Failsafe::checkStateAndMode`` for this vehicle's conditions."""
        last, um, p = self._last_flags, state.user_mode, self._param
        if state.armed and not self._last_armed:
            self._battery_at_arming = f.battery_warning
            self._rc_lost_at_arming = f.manual_control_lost
        elif not state.armed:
            self._rc_lost_at_arming = f.manual_control_lost
        if not f.manual_control_lost:
            self._rc_lost_at_arming = False
        rc_in_mode = int(p("COM_RC_IN_MODE", 4))
        rcl_ignored = link_loss_ignored(um, p("COM_RCL_EXCEPT", 0)) or self._rc_lost_at_arming
        if rc_in_mode != 4 and not rcl_ignored:
            self._check("manual_control", last.manual_control_lost, f.manual_control_lost,
                        link_loss_options(p("NAV_RCL_ACT", 0), R.MANUAL_CONTROL_LOST))
        dll_act = int(p("NAV_DLL_ACT", 0))
        dll_ignored = (link_loss_ignored(um, p("COM_DLL_EXCEPT", 0)) or um in (Mode.LAND, Mode.PRECLAND)
                       or not state.armed)
        if dll_act != 0 and not dll_ignored:
            self._check("gcs", last.gcs_link_lost, f.gcs_link_lost, link_loss_options(dll_act, R.DATA_LINK_LOST))
        if um == Mode.MISSION:
            self._check("mission", last.mission_failure, f.mission_failure,
                        ActionOptions(A.RTL, cause=R.MISSION_FAILURE))
            if ((rc_in_mode == 4 or link_loss_ignored(um, p("COM_RCL_EXCEPT", 0))) and dll_act == 0
                    and state.mission_finished):
                # both command links gone after the mission: return rather than lose the vehicle
                self._mission_links_last = self._check("mission_links", self._mission_links_last, f.gcs_link_lost,
                                                       ActionOptions(A.RTL, cause=R.DATA_LINK_LOST))
        self._check("geofence", last.geofence_breached, f.geofence_breached,
                    geofence_options(p("GF_ACTION", 0)))
        self._check("motor", last.motor_failure, f.motor_failure, actuator_failure_options(p("COM_ACT_FAIL_ACT", 0)))
        bat = int(p("COM_LOW_BAT_ACT", 0)) if f.battery_warning > self._battery_at_arming else 0
        w = f.battery_warning
        if w in self._battery_last:
            self._battery_last[w] = self._check(f"battery_{w}", self._battery_last[w], True, battery_options(bat, w))
        fallback, cause = self._mode_fallback(f, um)
        self._fallback_last = self._check("mode_fallback", self._fallback_last, fallback != A.NONE,
                                          ActionOptions(fallback, takeover=U.ALWAYS, cause=cause))

    def _mode_fallback(self, f: FailsafeFlags, user_mode: Mode) -> tuple[FailsafeAction, FailsafeReason]:
        """PX4 ``Failsafe::checkModeFallback``: the action when the user's mode cannot run."""
        action, mode, cause = A.NONE, user_mode, R.GENERIC
        if f.offboard_lost and mode == Mode.OFFBOARD:
            action, m = offboard_loss_fallback(self._param("COM_OBL_RC_ACT", 0))
            cause = R.OFFBOARD_LOST
            if action in (A.DISARM, A.TERMINATE):
                return action, cause
            mode = m if m is not None else mode
        if mode == Mode.POSCTL and not mode_can_run(f, mode):
            action, mode, cause = A.FALLBACK_ALTCTL, Mode.ALTCTL, R.POSITION_LOST
        if mode == Mode.ALTCTL and not mode_can_run(f, mode):
            action, mode = A.FALLBACK_STAB, Mode.STABILIZED
        if f.manual_control_lost and action in _MANUAL_FALLBACKS:
            action = link_loss_options(self._param("NAV_RCL_ACT", 0), cause).action
        if not mode_can_run(f, mode):
            action = A.RTL
            cause = R.POSITION_LOST if f.local_position_invalid else cause
        return action, cause

    # ----------------------------------------------------------------- selection
    def _select(self, state: FailsafeState, f: FailsafeFlags, mode_updated: bool, sticks: bool) -> FailsafeResult:
        """PX4 ``FailsafeBase::getSelectedAction`` (without deferral)."""
        um = state.user_mode
        if not state.armed:
            return FailsafeResult(A.NONE, A.NONE, R.GENERIC, um, um, False)
        action, cause, allow = A.NONE, R.GENERIC, U.ALWAYS
        for a in self._actions.values():
            if a.opts.action == A.NONE:
                continue
            allow = max(allow, a.opts.takeover)
            if a.opts.action > action:
                action, cause = a.opts.action, a.opts.cause
        delayed = A.NONE
        if self._delay_us > 0 and not self._takeover and allow <= U.MODE_SWITCH_ONLY and action not in _NOT_DELAYED:
            delayed, action, allow = action, A.HOLD, U.MODE_SWITCH_ONLY
        want_switch = mode_updated and self._selected > A.WARN
        allowed = ((allow == U.ALWAYS and (self._takeover or want_switch or sticks))
                   or (allow == U.MODE_SWITCH_ONLY and (self._takeover or want_switch)))
        takeover = False
        if action in _TAKEOVER_ACTIONS and allowed:
            if not self._takeover:
                if sticks:
                    um = Mode.POSCTL
                self._texts.append((SEV_INFO, "Pilot took over" + (" using sticks" if sticks else "")))
            action, takeover, delayed = A.WARN, True, A.NONE
            fb, fb_cause = self._mode_fallback(f, um)
            if fb > action:
                action, cause = fb, fb_cause
        action = self._runnable(action, f)
        # already landing / returning: a Return is only a warning
        if um in (Mode.LAND, Mode.RTL) and A.RTL in (action, delayed) and mode_can_run(f, um):
            action, delayed = A.WARN, A.NONE
        return FailsafeResult(action, delayed, cause, ACTION_MODE.get(action, um), um, takeover)

    def _runnable(self, action: FailsafeAction, f: FailsafeFlags) -> FailsafeAction:
        """The action, or the next more severe one that can run (PX4's fall-through chain)."""
        chain = (A.FALLBACK_POSCTL, A.FALLBACK_ALTCTL, A.FALLBACK_STAB, A.HOLD, A.RTL, A.LAND)
        if action not in chain and action != A.DESCEND:
            return action
        if action in chain:
            for a in chain[chain.index(action):]:
                if mode_can_run(f, ACTION_MODE[a]):
                    return a
        return A.DESCEND if int(self._param("COM_POS_FS_ACT", 0)) != 1 else A.TERMINATE

    # ----------------------------------------------------------------- delay and texts
    def _update_start_delay(self, dt_us: int, delay_active: bool) -> None:
        """The delay shortens while it runs and grows back at a quarter of the rate (PX4)."""
        if delay_active:
            self._start_delay_us = max(0, self._start_delay_us - dt_us)
        else:
            self._start_delay_us = min(int(self._param("COM_FAIL_ACT_T", 0.0) * 1e6), self._start_delay_us + dt_us // 4)

    def _notify(self, action: FailsafeAction, delayed: FailsafeAction, cause: FailsafeReason) -> None:
        """The pilot's texts for a new or escalated failsafe (PX4 ``notifyUser``)."""
        delay_s = (self._delay_us + 500_000) // 1_000_000
        if action == A.HOLD and delayed != A.NONE:
            self._texts.append((SEV_CRITICAL, f"Failsafe activated: entering Hold for {delay_s} seconds"))
            self._texts.append((SEV_WARNING, f"{cause.value.capitalize()}: {ACTION_NAMES[delayed]} in {delay_s} seconds"))
        elif action == A.WARN:
            text = {R.BATTERY_LOW: (SEV_WARNING, "Low battery level, return advised"),
                    R.BATTERY_CRITICAL: (SEV_CRITICAL, "Critical battery level, land now"),
                    R.BATTERY_EMERGENCY: (SEV_EMERGENCY, "Emergency battery level, land immediately")}.get(cause)
            self._texts.append(text or (SEV_WARNING, f"Failsafe warning: {cause.value}"))
        else:
            why = "" if cause == R.GENERIC else f" ({cause.value})"
            self._texts.append((SEV_ALERT if action >= A.DISARM else SEV_CRITICAL,
                                f"Failsafe activated: {ACTION_NAMES[action]}{why}"))

    # ----------------------------------------------------------------- update
    def update(self, t_us: int, state: FailsafeState, flags: FailsafeFlags, user_mode_updated: bool = False,
               sticks_takeover: bool = False) -> FailsafeResult:
        """One update of the state machine (PX4 ``FailsafeBase::update``).

        Parameters
        ----------
        t_us : int
            Time, us (the hold delay counts down in it).
        state : FailsafeState
            Armed, the user's mode, mission finished.
        flags : FailsafeFlags
            The conditions.
        user_mode_updated : bool
            The user selected a mode since the last update (also the same one): a takeover request.
        sticks_takeover : bool
            The sticks moved (a takeover request where sticks are allowed to take over).

        Returns
        -------
        FailsafeResult

        Notes
        -----
        An update that leaves the machine's state as it found it (no texts, no delay counting) is a fixed
        point: the next update with equal inputs (state, flags, requests, parameter version) returns the
        same decision without running the checks again (bit for bit what the full update would return;
        ``tests/unit/test_failsafe_steady.py`` compares both paths).
        """
        version = getattr(self.p, "version", None)
        key = (state, flags, user_mode_updated, sticks_takeover, version)
        if self.steady_skip and version is not None and key == self._steady_key:
            self._last_t_us = t_us        # a fixed point, the same inputs again: the same decision, no texts
            return self.result
        before = self._signature()
        res = self._update(t_us, state, flags, user_mode_updated, sticks_takeover)
        # the clock only enters through the hold delay and its start value: both must sit at a bound dt cannot move
        delay_bound = 0 if res.delayed_action != A.NONE else int(self._fail_act_t * 1e6)
        steady = (not res.texts and self._delay_us == 0 and self._start_delay_us == delay_bound
                  and self._signature() == before)
        self._steady_key = key if steady else None
        return res

    def at_fixed_point(self) -> bool:
        """The last update left the machine at a fixed point that :meth:`update` skips to (see its Notes).

        Returns
        -------
        bool
            True when an update with the same inputs (and a registry with a version) would return
            :attr:`result` again without running the checks; False when skipping is off.
        """
        return self.steady_skip and self._steady_key is not None

    def repeat(self, t_us: int) -> FailsafeResult:
        """What :meth:`update` does for the inputs of the last update when :meth:`at_fixed_point` holds.

        Parameters
        ----------
        t_us : int
            Time, us.

        Returns
        -------
        FailsafeResult
            :attr:`result` (the same object; no texts).
        """
        self._last_t_us = t_us
        return self.result

    def _signature(self) -> tuple:
        """Everything an update reads of the machine's own state except the clock (for the fixed-point test)."""
        return (tuple((k, a.opts, a.state_failure, a.activated) for k, a in self._actions.items()),
                self._last_flags, self._last_armed, self._last_user_mode, self._selected, self._takeover,
                self._pending_cause, self._fail_act_t, self._start_delay_us, self._delay_us, self._battery_at_arming,
                self._rc_lost_at_arming, tuple(self._battery_last.items()), self._fallback_last,
                self._mission_links_last, self.result)

    def _update(self, t_us: int, state: FailsafeState, flags: FailsafeFlags, user_mode_updated: bool,
                sticks_takeover: bool) -> FailsafeResult:
        """The full update (see :meth:`update`, which skips it at a fixed point)."""
        if self._last_t_us is None:
            self._last_t_us = t_us
        dt = max(0, t_us - self._last_t_us)
        if self._param("COM_FAIL_ACT_T", 0.0) != self._fail_act_t:
            self._fail_act_t = self._param("COM_FAIL_ACT_T", 0.0)
            self._start_delay_us = int(self._fail_act_t * 1e6)
        if state.armed != self._last_armed:
            self._remove_cleared(C.ON_DISARM)
            self._remove_cleared(C.ON_MODE_CHANGE_OR_DISARM)
            self._remove_cleared(C.NEVER)     # nothing stays latched over a disarm (PX4: termination until reboot)
            self._takeover = False
        user_mode_updated = user_mode_updated or self._last_user_mode != state.user_mode
        if user_mode_updated or self._takeover:
            self._remove_cleared(C.ON_MODE_CHANGE_OR_DISARM)
        self._delay_us = max(0, self._delay_us - dt)
        self._link_texts(flags)
        self._check_conditions(state, flags)
        self._remove_non_activated()
        if self._selected > A.HOLD or not mode_can_run(flags, Mode.HOLD) or self._takeover:
            self._delay_us = 0
        res = self._select(state, flags, user_mode_updated, sticks_takeover)
        self._update_start_delay(dt, res.delayed_action != A.NONE)
        if res.action > self._selected:
            self._notify(res.action, res.delayed_action, res.cause)
        elif self._pending_cause is not None and state.armed:    # disarmed: nothing is selected nor said (PX4)
            self._notify(A.WARN, A.NONE, self._pending_cause)
        self._pending_cause = None
        if self._texts:
            res = FailsafeResult(res.action, res.delayed_action, res.cause, res.mode, res.user_mode, res.user_takeover,
                                 tuple(self._texts))
            self._texts.clear()
        self._last_user_mode = res.user_mode
        self._takeover = res.user_takeover
        self._selected = res.action
        self._last_t_us = t_us
        self._last_flags = flags
        self._last_armed = state.armed
        self.result = res
        return res

    def _link_texts(self, f: FailsafeFlags) -> None:
        """PX4 commander's data-link texts on the loss and the regain of the ground-station link."""
        if f.gcs_link_lost and not self._last_flags.gcs_link_lost:
            self._texts.append((SEV_CRITICAL, "Connection to ground station lost"))
        elif self._last_flags.gcs_link_lost and not f.gcs_link_lost:
            self._texts.append((SEV_INFO, "Data link regained"))
