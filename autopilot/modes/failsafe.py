"""Failsafes: which condition asks for which action (PX4 ``commander/failsafe``, reduced).

Pure logic.  The ``*_ACT`` parameters are decoded into a :class:`FailsafeAction` by the small
functions below (exhaustive over their parameter ranges), and :class:`Failsafe` runs the checks once
per tick (position loss, offboard loss, data-link loss, battery, geofence, in this order) and returns
the :class:`FailsafeDecision` list that the commander applies in order (status text first, then the
action).  :class:`Failsafe` owns the active failsafe reason and the once-per-loss bookkeeping.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from autopilot.mav_enums import SEV_NOTICE, SEV_WARNING
from autopilot.modes.mode_table import MANUAL_CONTROL_MODES, Mode
from autopilot.params import INT32, ParamDef

PARAMS = (
    ParamDef("COM_OF_LOSS_T", 1.0, 0.0, 60.0, "s", "Offboard setpoint loss time-out"),
    ParamDef("COM_OBL_RC_ACT", 0, 0, 7, "", "Offboard loss action (0/5 Hold, 3 Return, 4 Land)", INT32,
             ((0, "Position mode (flies Hold)"), (1, "Altitude mode (flies Hold)"), (2, "Manual (flies Hold)"),
              (3, "Return mode"), (4, "Land mode"), (5, "Hold mode"), (6, "Terminate"), (7, "Disarm"))),
    ParamDef("COM_DL_LOSS_T", 5.0, 1.0, 300.0, "s", "Data-link loss time-out (sim seconds, and at least 1.2 wall s)"),
    ParamDef("NAV_DLL_ACT", 0, 0, 6, "", "Data-link loss action (0 off, 1 Hold, 2 Return, 3 Land, 5 Terminate, 6 Disarm)", INT32,
             ((0, "Disabled"), (1, "Hold mode"), (2, "Return mode"), (3, "Land mode"), (4, "Reserved (no action)"),
              (5, "Terminate"), (6, "Disarm"))),
    ParamDef("NAV_RCL_ACT", 2, 0, 6, "", "Manual control loss action (0 off, 1 Hold, 2 Return, 3 Land, 5 Terminate, 6 Disarm)",
             INT32, ((0, "Disabled"), (1, "Hold mode"), (2, "Return mode"), (3, "Land mode"), (4, "Reserved (no action)"),
                     (5, "Terminate"), (6, "Disarm"))),
    ParamDef("COM_FAIL_ACT_T", 1.0, 0.0, 25.0, "s", "Hold delay before a failsafe action"),
    ParamDef("COM_LOW_BAT_ACT", 0, 0, 3, "", "Low battery action (0 warn, 2 Land, 3 Return/Land)", INT32,
             ((0, "Warning"), (1, "Warning (as 0)"), (2, "Land mode"),
              (3, "Return at critical level, land at emergency level"))),
    ParamDef("COM_POS_FS_ACT", 0, 0, 1, "", "Position loss action in auto modes (0 descend)", INT32,
             ((0, "Descend and land"), (1, "Descend and land (as 0)"))),
    ParamDef("GF_ACTION", 2, 0, 5, "", "Geofence breach action (0 none, 1 warn, 2 Hold, 3 Return, 5 Land)", INT32,
             ((0, "None"), (1, "Warning"), (2, "Hold mode"), (3, "Return mode"), (4, "Terminate"), (5, "Land mode"))),
    ParamDef("GF_MAX_HOR_DIST", 0.0, 0.0, 10000.0, "m", "Geofence horizontal radius (0 off)"),
    ParamDef("GF_MAX_VER_DIST", 0.0, 0.0, 10000.0, "m", "Geofence altitude above home (0 off)"),
)


class FailsafeAction(Enum):
    """What a failsafe asks the commander to do."""
    NONE = 0
    WARN = 1          #: tell the pilot, mark the failsafe active, do nothing else
    HOLD = 2
    RTL = 3           #: LAND when there is no home
    LAND = 4
    TERMINATE = 5     #: flight termination: motors off (a forced disarm here)
    DISARM = 6


class FailsafeReason(Enum):
    """Why a failsafe is active; the value is the text the pilot reads ("Failsafe: data link lost")."""
    POSITION_LOST = "position lost"
    OFFBOARD_LOST = "offboard lost"
    DATA_LINK_LOST = "data link lost"
    BATTERY = "battery"
    GEOFENCE = "geofence"
    MANUAL_CONTROL_LOST = "manual control lost"


#: actions that are a mode switch, and their mode
ACTION_MODE = {FailsafeAction.HOLD: Mode.HOLD, FailsafeAction.RTL: Mode.RTL, FailsafeAction.LAND: Mode.LAND}

_OFFBOARD_LOSS = {3: FailsafeAction.RTL, 4: FailsafeAction.LAND, 6: FailsafeAction.TERMINATE, 7: FailsafeAction.DISARM}
_DATA_LINK_LOSS = {1: FailsafeAction.HOLD, 2: FailsafeAction.RTL, 3: FailsafeAction.LAND, 5: FailsafeAction.TERMINATE,
                   6: FailsafeAction.DISARM}
_GEOFENCE = {0: FailsafeAction.NONE, 1: FailsafeAction.WARN, 2: FailsafeAction.HOLD, 3: FailsafeAction.RTL,
             4: FailsafeAction.TERMINATE, 5: FailsafeAction.LAND}
_BATTERY_NAMES = {1: "low", 2: "critical", 3: "emergency"}


def offboard_loss_action(com_obl_rc_act: int) -> FailsafeAction:
    """Decode ``COM_OBL_RC_ACT``.

    Parameters
    ----------
    com_obl_rc_act : int
        0..7: 3 Return, 4 Land, 6 Terminate, 7 Disarm; every other value Hold.

    Returns
    -------
    FailsafeAction
    """
    return _OFFBOARD_LOSS.get(int(com_obl_rc_act), FailsafeAction.HOLD)


def data_link_loss_action(nav_dll_act: int) -> FailsafeAction:
    """Decode ``NAV_DLL_ACT``.

    Parameters
    ----------
    nav_dll_act : int
        0 disabled, 1 Hold, 2 Return, 3 Land, 4 (reserved: no action), 5 Terminate, 6 Disarm.

    Returns
    -------
    FailsafeAction
        NONE for 0 and 4 (only 0 disables the check: 4 still counts as a triggered loss).
    """
    return _DATA_LINK_LOSS.get(int(nav_dll_act), FailsafeAction.NONE)


def low_battery_action(com_low_bat_act: int, battery_warning: int) -> FailsafeAction:
    """Decode ``COM_LOW_BAT_ACT`` for a battery warning level.

    Parameters
    ----------
    com_low_bat_act : int
        0 warn, 1 (warn), 2 Land, 3 Return at critical / Land at emergency.
    battery_warning : int
        0 none, 1 low, 2 critical, 3 emergency.

    Returns
    -------
    FailsafeAction
        NONE below critical or for 0/1 (the warning text is sent regardless).
    """
    act, w = int(com_low_bat_act), int(battery_warning)
    if act == 2 and w >= 2:
        return FailsafeAction.LAND
    if act == 3 and w >= 2:
        return FailsafeAction.RTL if w == 2 else FailsafeAction.LAND
    return FailsafeAction.NONE


def geofence_action(gf_action: int) -> FailsafeAction:
    """Decode ``GF_ACTION``.

    Parameters
    ----------
    gf_action : int
        0 none, 1 warn, 2 Hold, 3 Return, 4 Terminate, 5 Land.

    Returns
    -------
    FailsafeAction
    """
    return _GEOFENCE.get(int(gf_action), FailsafeAction.NONE)


def manual_loss_excepted(com_rcl_except: int, mode: Mode) -> bool:
    """``COM_RCL_EXCEPT``: the stick-loss failsafe is ignored in this mode.

    Parameters
    ----------
    com_rcl_except : int
        Bitmask: bit 0 Mission, bit 1 Hold (and Takeoff), bit 2 Offboard.
    mode : Mode
        Current flight mode.

    Returns
    -------
    bool
    """
    bits = int(com_rcl_except)
    return bool((mode == Mode.MISSION and bits & 1) or (mode in (Mode.HOLD, Mode.TAKEOFF) and bits & 2)
                or (mode == Mode.OFFBOARD and bits & 4))


@dataclass(frozen=True, kw_only=True)
class FailsafeConditions:
    """What the failsafe checks look at (armed and in the air).

    Attributes
    ----------
    mode : Mode
        Current flight mode.
    local_position_valid : bool
        The local position estimate is usable.
    offboard_lost : bool
        Offboard setpoints have timed out.
    gcs_link_lost : bool
        The ground-station link has timed out.
    battery_warning : int
        0 none, 1 low, 2 critical, 3 emergency.
    pos_ned_m : tuple of 3 float
        Position, local NED, m.
    home_ned_m : tuple of 3 float or None
        Home, local NED, m (None: no home; geofence off, RTL becomes LAND).
    manual_control_lost : bool
        The sticks ``COM_RC_IN_MODE`` expects have timed out (``COM_RC_LOSS_T``) after being present while armed.
    """
    mode: Mode
    local_position_valid: bool
    offboard_lost: bool
    gcs_link_lost: bool
    battery_warning: int
    pos_ned_m: tuple
    home_ned_m: tuple | None
    manual_control_lost: bool = False


@dataclass(frozen=True)
class FailsafeDecision:
    """One thing for the commander to do: send ``text`` at ``severity``, then carry out ``action``.

    Attributes
    ----------
    action : FailsafeAction
        NONE or WARN for a text only.
    reason : FailsafeReason
        The condition behind it.
    severity : int
        STATUSTEXT severity (MAV_SEVERITY).
    text : str
        Status text, e.g. ``"Failsafe: data link lost"``.
    """
    action: FailsafeAction
    reason: FailsafeReason
    severity: int
    text: str


def _mode_after_offboard_loss(action: FailsafeAction, home_valid: bool) -> Mode:
    """The mode the commander is in after applying an offboard-loss action (it was in OFFBOARD).

    A mode action switches (RTL without a home lands); a disarm or termination leaves OFFBOARD as it is.
    """
    mode = ACTION_MODE.get(action)
    if mode is None:
        return Mode.OFFBOARD
    if mode == Mode.RTL and not home_valid:
        return Mode.LAND
    return mode


class Failsafe:
    """The failsafe checks and their state.

    Parameters
    ----------
    params : mapping of str to float
        Parameter store (the ``*_ACT`` and ``GF_*`` values are read at each update).

    Attributes
    ----------
    reason : FailsafeReason or None
        The active failsafe (None: none).  An offboard loss acts but leaves it None.
    dll_triggered : bool
        The data-link loss action has been taken for the current loss (it triggers once per loss).
    battery_warned : int
        Highest battery warning level already announced (never lowered).
    """

    def __init__(self, params):
        self.p = params
        self.reason: FailsafeReason | None = None
        self.dll_triggered = False
        self.battery_warned = 0

    def reset_on_arm(self) -> None:
        """Arming clears the active failsafe and the data-link trigger (not the battery level)."""
        self.reason = None
        self.dll_triggered = False

    def _act(self, reason: FailsafeReason, action: FailsafeAction) -> FailsafeDecision | None:
        if action == FailsafeAction.NONE or self.reason == reason:
            return None
        self.reason = reason
        return FailsafeDecision(action, reason, SEV_WARNING, f"Failsafe: {reason.value}")

    def update(self, t_us: int, cond: FailsafeConditions) -> list[FailsafeDecision]:
        """Run the checks of one tick.

        Parameters
        ----------
        t_us : int
            Time, us (unused: the checks have no time-outs of their own).
        cond : FailsafeConditions
            This tick's conditions.

        Returns
        -------
        list of FailsafeDecision
            In the order they must be applied.  A position loss outside LAND ends the checks.
        """
        p = self.p
        out: list[FailsafeDecision] = []

        def add(d: FailsafeDecision | None) -> None:
            if d is not None:
                out.append(d)
        # position loss in a position-controlled mode: land (descend)
        if not cond.local_position_valid and cond.mode != Mode.LAND:
            add(self._act(FailsafeReason.POSITION_LOST, FailsafeAction.LAND))
            return out
        mode = cond.mode
        # offboard loss: acts every tick while lost, and leaves no active failsafe behind
        if cond.mode == Mode.OFFBOARD and cond.offboard_lost:
            action = offboard_loss_action(p["COM_OBL_RC_ACT"])
            self.reason = None
            add(self._act(FailsafeReason.OFFBOARD_LOST, action))
            self.reason = None
            mode = _mode_after_offboard_loss(action, cond.home_ned_m is not None)
        # manual control (stick) loss: NAV_RCL_ACT once per loss, unless COM_RCL_EXCEPT exempts the mode; a
        # stick-flown mode cannot run without sticks, so "disabled" there still returns (PX4's mode fallback)
        if cond.manual_control_lost:
            if not manual_loss_excepted(p["COM_RCL_EXCEPT"], mode):
                action = data_link_loss_action(p["NAV_RCL_ACT"])
                if action == FailsafeAction.NONE and mode in MANUAL_CONTROL_MODES:
                    action = FailsafeAction.RTL
                add(self._act(FailsafeReason.MANUAL_CONTROL_LOST, action))
        elif self.reason == FailsafeReason.MANUAL_CONTROL_LOST:
            self.reason = None
        # data-link loss: once per loss
        if cond.gcs_link_lost:
            act = int(p["NAV_DLL_ACT"])
            if act and not self.dll_triggered:
                self.dll_triggered = True
                action = data_link_loss_action(act)
                if not (mode == Mode.LAND or (mode == Mode.RTL and action != FailsafeAction.LAND)):
                    add(self._act(FailsafeReason.DATA_LINK_LOST, action))
        else:
            if self.dll_triggered:
                add(FailsafeDecision(FailsafeAction.NONE, FailsafeReason.DATA_LINK_LOST, SEV_NOTICE,
                                     "Data link regained"))
            self.dll_triggered = False
            if self.reason == FailsafeReason.DATA_LINK_LOST:
                self.reason = None
        # battery: each new warning level once
        w = cond.battery_warning
        if w > self.battery_warned:
            self.battery_warned = w
            add(FailsafeDecision(FailsafeAction.NONE, FailsafeReason.BATTERY, SEV_WARNING,
                                 f"Battery {_BATTERY_NAMES.get(w, '')}"))
            add(self._act(FailsafeReason.BATTERY, low_battery_action(p["COM_LOW_BAT_ACT"], w)))
        # geofence around home
        h = cond.home_ned_m
        if h is not None and (p["GF_MAX_HOR_DIST"] > 0 or p["GF_MAX_VER_DIST"] > 0):
            pos = cond.pos_ned_m
            hd = math.hypot(pos[0] - h[0], pos[1] - h[1])
            vd = h[2] - pos[2]
            breach = (0 < p["GF_MAX_HOR_DIST"] < hd) or (0 < p["GF_MAX_VER_DIST"] < vd)
            if breach and self.reason != FailsafeReason.GEOFENCE:
                action = geofence_action(p["GF_ACTION"])
                if action == FailsafeAction.WARN:
                    add(FailsafeDecision(action, FailsafeReason.GEOFENCE, SEV_WARNING, "Geofence breached"))
                    self.reason = FailsafeReason.GEOFENCE
                else:
                    add(self._act(FailsafeReason.GEOFENCE, action))
        return out
