"""Failsafe actions, their options and the ``*_ACT`` parameters that choose them (PX4 ``commander/failsafe``).

Pure values.  :class:`FailsafeAction` is ordered as PX4's ``FailsafeBase::Action``: of all active
actions the largest wins.  Every condition's parameter is decoded into an :class:`ActionOptions`
(action, clearing condition, user-takeover rule, cause) by the functions below, exhaustive over the
parameter ranges, as PX4's ``Failsafe::from*ActParam``.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum, IntEnum

from autopilot.modes.mode_table import Mode
from autopilot.params import INT32, ParamDef

_LINK_LOSS_VALUES = ((0, "Disabled"), (1, "Hold mode"), (2, "Return mode"), (3, "Land mode"),
                     (4, "Reserved (no action)"), (5, "Terminate"), (6, "Disarm"))

PARAMS = (
    ParamDef("COM_OF_LOSS_T", 1.0, 0.0, 60.0, "s", "Offboard setpoint loss time-out"),
    ParamDef("COM_OBL_RC_ACT", 0, 0, 7, "", "Offboard loss action (PX4: position/altitude fallback, then NAV_RCL_ACT "
             "without sticks)", INT32,
             ((0, "Position mode"), (1, "Altitude mode"), (2, "Stabilized (not flown here: Hold)"),
              (3, "Return mode"), (4, "Land mode"), (5, "Hold mode"), (6, "Terminate"), (7, "Disarm"))),
    ParamDef("COM_DL_LOSS_T", 5.0, 1.0, 300.0, "s", "Data-link loss time-out (sim seconds, and at least 1.2 wall s)"),
    ParamDef("NAV_DLL_ACT", 0, 0, 6, "", "Data-link loss action (0 off, 1 Hold, 2 Return, 3 Land, 5 Terminate, 6 Disarm)",
             INT32, _LINK_LOSS_VALUES),
    ParamDef("NAV_RCL_ACT", 2, 0, 6, "", "Manual-control loss action (0 off, 1 Hold, 2 Return, 3 Land, 5 Terminate, "
             "6 Disarm)", INT32, _LINK_LOSS_VALUES),
    ParamDef("COM_DLL_EXCEPT", 0, 0, 7, "", "Data-link loss exceptions (bit 0 Mission, 1 Hold/auto modes, 2 Offboard)",
             INT32),
    ParamDef("COM_FAIL_ACT_T", 1.0, 0.0, 25.0, "s", "Hold delay before a failsafe action (user takeover possible)"),
    ParamDef("COM_LOW_BAT_ACT", 0, 0, 3, "", "Battery failsafe action (critical / emergency level)", INT32,
             ((0, "Warning"), (1, "Return mode (deprecated)"), (2, "Land mode"),
              (3, "Return at critical level, land at emergency level"))),
    ParamDef("COM_POS_FS_ACT", 0, 0, 1, "", "Position loss action when Land cannot run (0 Descend, 1 Terminate)", INT32,
             ((0, "Descend (land without position)"), (1, "Terminate"))),
    ParamDef("GF_ACTION", 2, 0, 5, "", "Geofence breach action (0 none, 1 warn, 2 Hold, 3 Return, 4 Terminate, 5 Land)",
             INT32, ((0, "None"), (1, "Warning"), (2, "Hold mode"), (3, "Return mode"), (4, "Terminate"),
                     (5, "Land mode"))),
    ParamDef("COM_ACT_FAIL_ACT", 0, 0, 4, "", "Motor failure action (0 warning only, 1 Hold, 2 Land, 3 Return, "
             "4 Terminate)", INT32, ((0, "Warning only"), (1, "Hold mode"), (2, "Land mode"), (3, "Return mode"),
                                     (4, "Terminate"))),
    ParamDef("GF_MAX_HOR_DIST", 0.0, 0.0, 10000.0, "m", "Geofence horizontal radius (0 off)"),
    ParamDef("GF_MAX_VER_DIST", 0.0, 0.0, 10000.0, "m", "Geofence altitude above home (0 off)"),
)


class FailsafeAction(IntEnum):
    """A failsafe action; a larger value takes precedence (PX4 ``FailsafeBase::Action``)."""
    NONE = 0
    WARN = 1
    FALLBACK_POSCTL = 2
    FALLBACK_ALTCTL = 3
    FALLBACK_STAB = 4
    HOLD = 5
    RTL = 6
    LAND = 7
    DESCEND = 8        #: land without a position estimate (this vehicle's LAND mode does that)
    DISARM = 9
    TERMINATE = 10     #: flight termination: motors off (a forced disarm here)


class ClearCondition(Enum):
    """When an action ends once its condition has cleared (PX4 ``ClearCondition``)."""
    WHEN_CONDITION_CLEARS = 0
    ON_MODE_CHANGE_OR_DISARM = 1
    ON_DISARM = 2
    NEVER = 3          #: until disarm (PX4: reboot); only flight termination uses it


class UserTakeover(IntEnum):
    """May the pilot interrupt the action (PX4 ``UserTakeoverAllowed``); larger is more restrictive."""
    ALWAYS = 0
    MODE_SWITCH_ONLY = 1
    AUTO = 2           #: COM_FAIL_ACT_T > 0: Hold for the delay first (takeover possible), then act
    NEVER = 3


class FailsafeReason(Enum):
    """The cause of a failsafe; the value is the text the pilot reads."""
    GENERIC = "failsafe"
    MANUAL_CONTROL_LOST = "manual control lost"
    DATA_LINK_LOST = "data link lost"
    BATTERY_LOW = "low battery level"
    BATTERY_CRITICAL = "critical battery level"
    BATTERY_EMERGENCY = "emergency battery level"
    POSITION_LOST = "position lost"
    OFFBOARD_LOST = "offboard lost"
    GEOFENCE = "geofence"
    MISSION_FAILURE = "mission failure"
    MOTOR_FAILURE = "motor failure"


@dataclass(frozen=True)
class ActionOptions:
    """An action and how it behaves (PX4 ``ActionOptions``).

    Attributes
    ----------
    action : FailsafeAction
        The action.
    clear : ClearCondition
        When it ends after its condition cleared.
    takeover : UserTakeover
        Whether the pilot may interrupt it.
    cause : FailsafeReason
        The condition behind it (for the texts and ``FlightStatus.failsafe``).
    """
    action: FailsafeAction = FailsafeAction.NONE
    clear: ClearCondition = ClearCondition.WHEN_CONDITION_CLEARS
    takeover: UserTakeover = UserTakeover.AUTO
    cause: FailsafeReason = FailsafeReason.GENERIC


A, C, U = FailsafeAction, ClearCondition, UserTakeover
_OMC = C.ON_MODE_CHANGE_OR_DISARM
#: the flight mode an action flies (the others keep the user's mode or disarm)
ACTION_MODE = {A.FALLBACK_POSCTL: Mode.POSCTL, A.FALLBACK_ALTCTL: Mode.ALTCTL, A.FALLBACK_STAB: Mode.STABILIZED,
               A.HOLD: Mode.HOLD, A.RTL: Mode.RTL, A.LAND: Mode.LAND, A.DESCEND: Mode.LAND}
#: names of the actions in the pilot's texts (PX4 ``actionStr``)
ACTION_NAMES = {A.NONE: "None", A.WARN: "Warn", A.FALLBACK_POSCTL: "Position", A.FALLBACK_ALTCTL: "Altitude",
                A.FALLBACK_STAB: "Stabilized", A.HOLD: "Hold", A.RTL: "Return", A.LAND: "Land", A.DESCEND: "Descend",
                A.DISARM: "Disarm", A.TERMINATE: "Terminate"}


def link_loss_options(value: int, cause: FailsafeReason) -> ActionOptions:
    """Decode ``NAV_DLL_ACT`` / ``NAV_RCL_ACT`` (PX4 ``fromNavDllOrRclActParam``).

    Parameters
    ----------
    value : int
        0 disabled, 1 Hold, 2 Return, 3 Land, 4 (reserved: none), 5 Terminate, 6 Disarm.
    cause : FailsafeReason
        DATA_LINK_LOST or MANUAL_CONTROL_LOST.

    Returns
    -------
    ActionOptions
        Hold/Return/Land clear on a mode change or disarm; Terminate and Disarm allow no takeover.
    """
    v = int(value)
    if v in (1, 2, 3):
        return ActionOptions((A.HOLD, A.RTL, A.LAND)[v - 1], _OMC, U.AUTO, cause)
    if v == 5:
        return ActionOptions(A.TERMINATE, C.NEVER, U.NEVER, cause)
    if v == 6:
        return ActionOptions(A.DISARM, C.WHEN_CONDITION_CLEARS, U.NEVER, cause)
    return ActionOptions(A.NONE, cause=cause)


def geofence_options(gf_action: int) -> ActionOptions:
    """Decode ``GF_ACTION`` (PX4 ``fromGfActParam``).

    Parameters
    ----------
    gf_action : int
        0 none, 1 warn, 2 Hold, 3 Return, 4 Terminate, 5 Land (others: warn).

    Returns
    -------
    ActionOptions
    """
    g, cause = int(gf_action), FailsafeReason.GEOFENCE
    if g == 0:
        return ActionOptions(A.NONE, cause=cause)
    if g == 2:
        return ActionOptions(A.HOLD, _OMC, U.MODE_SWITCH_ONLY, cause)
    if g == 3:
        return ActionOptions(A.RTL, _OMC, U.AUTO, cause)
    if g == 4:
        return ActionOptions(A.TERMINATE, C.NEVER, U.NEVER, cause)
    if g == 5:
        return ActionOptions(A.LAND, _OMC, U.AUTO, cause)
    return ActionOptions(A.WARN, cause=cause)


def actuator_failure_options(com_act_fail_act: int) -> ActionOptions:
    """Decode ``COM_ACT_FAIL_ACT`` (PX4 ``fromActuatorFailureActParam``).

    Parameters
    ----------
    com_act_fail_act : int
        0 warning only, 1 Hold, 2 Land, 3 Return, 4 Terminate (others: warning).

    Returns
    -------
    ActionOptions
        Hold clears when the condition clears (it does not: the detector latches until disarm); Land and
        Return on a mode change or disarm; Terminate never.
    """
    v, cause = int(com_act_fail_act), FailsafeReason.MOTOR_FAILURE
    if v == 1:
        return ActionOptions(A.HOLD, cause=cause)
    if v == 2:
        return ActionOptions(A.LAND, _OMC, U.AUTO, cause)
    if v == 3:
        return ActionOptions(A.RTL, _OMC, U.AUTO, cause)
    if v == 4:
        return ActionOptions(A.TERMINATE, C.NEVER, U.AUTO, cause)
    return ActionOptions(A.WARN, cause=cause)


_BATTERY_CAUSE = {1: FailsafeReason.BATTERY_LOW, 2: FailsafeReason.BATTERY_CRITICAL,
                  3: FailsafeReason.BATTERY_EMERGENCY}


def battery_options(com_low_bat_act: int, battery_warning: int) -> ActionOptions:
    """Decode ``COM_LOW_BAT_ACT`` for a battery warning level (PX4 ``fromBatteryWarningActParam``).

    Parameters
    ----------
    com_low_bat_act : int
        0 warn, 1 Return, 2 Land, 3 Return at critical / Land at emergency.
    battery_warning : int
        0 none, 1 low, 2 critical, 3 emergency.

    Returns
    -------
    ActionOptions
        NONE for no warning, WARN at the low level; cleared when the level changes.
    """
    w, act = int(battery_warning), int(com_low_bat_act)
    if w not in _BATTERY_CAUSE:
        return ActionOptions(A.NONE)
    cause = _BATTERY_CAUSE[w]
    action = A.WARN
    if w == 2:
        action = {1: A.RTL, 2: A.LAND, 3: A.RTL}.get(act, A.WARN)
    elif w == 3:
        action = {1: A.RTL, 2: A.LAND, 3: A.LAND}.get(act, A.WARN)
    return ActionOptions(action, cause=cause)


def offboard_loss_fallback(com_obl_rc_act: int) -> tuple[FailsafeAction, Mode | None]:
    """Decode ``COM_OBL_RC_ACT`` (PX4 ``fromOffboardLossActParam``).

    Parameters
    ----------
    com_obl_rc_act : int
        0 Position, 1 Altitude, 2 Stabilized, 3 Return, 4 Land, 5 Hold, 6 Terminate, 7 Disarm.

    Returns
    -------
    tuple of (FailsafeAction, Mode or None)
        The action and the mode the later fallback checks look at (None: keep the user's mode).
    """
    table = {1: (A.FALLBACK_ALTCTL, Mode.ALTCTL), 2: (A.FALLBACK_STAB, Mode.STABILIZED), 3: (A.RTL, Mode.RTL),
             4: (A.LAND, Mode.LAND), 5: (A.HOLD, Mode.HOLD), 6: (A.TERMINATE, None), 7: (A.DISARM, None)}
    return table.get(int(com_obl_rc_act), (A.FALLBACK_POSCTL, Mode.POSCTL))


#: COM_DLL_EXCEPT / COM_RCL_EXCEPT bits and the user modes they exempt (PX4 ``isFailsafeIgnored``)
_EXCEPT_MISSION, _EXCEPT_AUTO, _EXCEPT_OFFBOARD = 1, 2, 4
_AUTO_EXEMPT = frozenset({Mode.HOLD, Mode.TAKEOFF, Mode.LAND, Mode.RTL, Mode.FOLLOW_ME, Mode.PRECLAND})


def link_loss_ignored(user_mode: Mode, exception_mask: int) -> bool:
    """Whether a link-loss exception bit exempts the user's mode (PX4 ``isFailsafeIgnored``).

    Parameters
    ----------
    user_mode : Mode
        The mode the user selected.
    exception_mask : int
        ``COM_DLL_EXCEPT`` / ``COM_RCL_EXCEPT``: bit 0 Mission, bit 1 auto modes, bit 2 Offboard.

    Returns
    -------
    bool
    """
    m = int(exception_mask)
    if user_mode == Mode.MISSION:
        return bool(m & _EXCEPT_MISSION)
    if user_mode in _AUTO_EXEMPT:
        return bool(m & _EXCEPT_AUTO)
    if user_mode == Mode.OFFBOARD:
        return bool(m & _EXCEPT_OFFBOARD)
    return False
