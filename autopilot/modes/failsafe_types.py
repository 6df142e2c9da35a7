"""The failsafe state machine's values: condition flags, vehicle state, the decision, mode requirements.

Pure values and two pure functions (PX4 ``failsafe_flags``, ``FailsafeBase::State``, ``modeCanRun``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.modes.failsafe_actions import FailsafeAction, FailsafeReason
from autopilot.modes.mode_table import NEEDS_LOCAL_POSITION, SUPPORTED, Mode

#: PX4's AUTO_LAND needs a local position; DESCEND (flown by this vehicle's LAND mode) does not
_NEEDS_LOCAL = NEEDS_LOCAL_POSITION | {Mode.LAND}


@dataclass(frozen=True, kw_only=True)
class FailsafeFlags:
    """The condition inputs (PX4 ``failsafe_flags``).

    Attributes
    ----------
    gcs_link_lost : bool
        No ground-station heartbeat for ``COM_DL_LOSS_T``.
    manual_control_lost : bool
        No valid sticks for ``COM_RC_LOSS_T`` (True while none ever arrived, as PX4).
    local_position_invalid : bool
        The local position estimate is not usable.
    home_invalid : bool
        No home position (Return cannot run).
    offboard_lost : bool
        Offboard setpoints timed out.
    battery_warning : int
        0 none, 1 low, 2 critical, 3 emergency.
    geofence_breached : bool
        The geofence reports a breach.
    mission_failure : bool
        The navigator cannot fly the mission.
    motor_failure : bool
        The failure detector reports a motor failure (PX4 ``fd_motor_failure``).
    """
    gcs_link_lost: bool = False
    manual_control_lost: bool = True
    local_position_invalid: bool = False
    home_invalid: bool = False
    offboard_lost: bool = True
    battery_warning: int = 0
    geofence_breached: bool = False
    mission_failure: bool = False
    motor_failure: bool = False


@dataclass(frozen=True, kw_only=True)
class FailsafeState:
    """The vehicle state the checks look at (PX4 ``FailsafeBase::State``).

    Attributes
    ----------
    armed : bool
        Motors armed.
    user_mode : Mode
        The mode the user (or the navigator on the user's behalf) selected.
    mission_finished : bool
        The mission has been flown to its end.
    """
    armed: bool
    user_mode: Mode
    mission_finished: bool = False


@dataclass(frozen=True)
class FailsafeResult:
    """What one update decided.

    Attributes
    ----------
    action : FailsafeAction
        The selected action (HOLD during the delay).
    delayed_action : FailsafeAction
        The action that follows the delay (NONE: no delay running).
    cause : FailsafeReason
        Cause of the selected action.
    mode : Mode
        The mode to fly: the action's mode, else the user's mode.
    user_mode : Mode
        The user's mode after this update (a stick takeover selects POSCTL).
    user_takeover : bool
        The pilot has taken over from a failsafe.
    texts : tuple of (int, str)
        STATUSTEXT severity and text for the pilot, in order.
    """
    action: FailsafeAction
    delayed_action: FailsafeAction
    cause: FailsafeReason
    mode: Mode
    user_mode: Mode
    user_takeover: bool
    texts: tuple = ()

    @property
    def in_failsafe(self) -> bool:
        """A failsafe action is being flown (more than a warning)."""
        return self.action > FailsafeAction.WARN


def mode_can_run(flags: FailsafeFlags, mode: Mode) -> bool:
    """Whether ``mode`` can be flown with these conditions (PX4 ``modeCanRun``).

    Parameters
    ----------
    flags : FailsafeFlags
        The conditions.
    mode : Mode
        The mode.

    Returns
    -------
    bool
        False for a mode this vehicle does not fly, a position mode without a local position, Return
        without a home, Offboard without setpoints.
    """
    if mode not in SUPPORTED:
        return False
    if flags.local_position_invalid and mode in _NEEDS_LOCAL:
        return False
    if flags.home_invalid and mode == Mode.RTL:
        return False
    return not (flags.offboard_lost and mode == Mode.OFFBOARD)


def cylinder_breach(pos_ned_m: tuple, home_ned_m: tuple | None, params) -> bool:
    """The ``GF_MAX_HOR_DIST`` / ``GF_MAX_VER_DIST`` cylinder around home is breached.

    Parameters
    ----------
    pos_ned_m : tuple of 3 float
        Position, local NED, m.
    home_ned_m : tuple of 3 float or None
        Home, local NED, m (None: no fence).
    params : mapping of str to float
        ``GF_MAX_HOR_DIST``, ``GF_MAX_VER_DIST`` (m, 0 = off).

    Returns
    -------
    bool
    """
    if home_ned_m is None:
        return False
    hor, ver = params["GF_MAX_HOR_DIST"], params["GF_MAX_VER_DIST"]
    if hor <= 0 and ver <= 0:
        return False
    hd = math.hypot(pos_ned_m[0] - home_ned_m[0], pos_ned_m[1] - home_ned_m[1])
    return (0 < hor < hd) or (0 < ver < home_ned_m[2] - pos_ned_m[2])
