"""Flight modes: ONE table for the commander, the MAVLink side and the bus.

Each :class:`Mode` has one row in :data:`MODE_TABLE` (a :class:`ModeInfo`): its PX4 custom-mode
encoding (``custom_mode = main << 16 | sub << 24``, PX4 ``px4_custom_mode.h``), the PX4
``vehicle_status.nav_state`` it is published as, a display name (as QGroundControl shows it), and the
properties the commander's transition rules read (can this vehicle fly it, is it an AUTO mode, does
switching to it need a local position estimate, may a takeoff be detected in it).  The sets and the
encoding functions below are derived from the table; nothing else spells a mode number.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum


class Mode(IntEnum):
    """Flight modes (the numbering is internal; MAVLink sees :func:`custom_mode`)."""
    MANUAL = 1
    ALTCTL = 2
    POSCTL = 3
    READY = 4
    TAKEOFF = 5
    HOLD = 6
    MISSION = 7
    RTL = 8
    LAND = 9
    OFFBOARD = 10
    STABILIZED = 11
    ACRO = 12
    FOLLOW_ME = 13
    RTGS = 14
    PRECLAND = 15
    ORBIT = 16


@dataclass(frozen=True)
class ModeInfo:
    """One row of the mode table.

    Attributes
    ----------
    main, sub : int
        PX4 custom main mode and (AUTO) sub mode.
    nav_state : int
        PX4 ``vehicle_status.nav_state`` published on the bus.
    display_name : str
        Name a ground station shows.
    supported : bool
        This vehicle can fly (and arm in) the mode; the others are refused.
    auto : bool
        An AUTO mode (MAV_MODE_FLAG_AUTO_ENABLED in the heartbeat).
    needs_local_position : bool
        Switching to the mode is denied without a valid local position estimate.
    takeoff_detect : bool
        While armed and landed in this mode the land detector may detect a takeoff.
    """
    main: int
    sub: int
    nav_state: int
    display_name: str
    supported: bool = False
    auto: bool = False
    needs_local_position: bool = False
    takeoff_detect: bool = False


MODE_TABLE: dict[Mode, ModeInfo] = {
    # ModeInfo(main, sub, nav_state, display_name, supported, auto, needs_local_position, takeoff_detect)
    Mode.MANUAL: ModeInfo(1, 0, 0, "Manual", True, False, False, True),          # a multicopter flies it as STABILIZED
    Mode.ALTCTL: ModeInfo(2, 0, 1, "Altitude", True, False, False, True),
    Mode.POSCTL: ModeInfo(3, 0, 2, "Position", True, False, True, True),
    Mode.ORBIT: ModeInfo(3, 1, 21, "Orbit", True, False, True, False),       # POSCTL sub mode ORBIT (DO_ORBIT)
    Mode.READY: ModeInfo(4, 1, 4, "Ready", False, True, True, False),
    Mode.TAKEOFF: ModeInfo(4, 2, 17, "Takeoff", True, True, True, True),
    Mode.HOLD: ModeInfo(4, 3, 4, "Hold", True, True, True, False),
    Mode.MISSION: ModeInfo(4, 4, 3, "Mission", True, True, True, True),
    Mode.RTL: ModeInfo(4, 5, 5, "Return", True, True, True, False),
    Mode.LAND: ModeInfo(4, 6, 18, "Land", True, True, False, False),
    Mode.RTGS: ModeInfo(4, 7, 5, "Return to GCS", False, True, True, False),
    Mode.FOLLOW_ME: ModeInfo(4, 8, 19, "Follow Me", True, True, True, False),
    Mode.PRECLAND: ModeInfo(4, 9, 20, "Precision Land", False, True, True, False),
    Mode.ACRO: ModeInfo(5, 0, 10, "Acro", True, False, False, True),
    Mode.OFFBOARD: ModeInfo(6, 0, 14, "Offboard", True, False, True, True),
    Mode.STABILIZED: ModeInfo(7, 0, 15, "Stabilized", True, False, False, True),
}

#: Mode -> (PX4 main mode, sub mode)
PX4_MODES: dict[Mode, tuple[int, int]] = {m: (i.main, i.sub) for m, i in MODE_TABLE.items()}
_BY_MAIN_SUB = {v: k for k, v in PX4_MODES.items()}

#: modes this vehicle can fly (the rest are refused with DENIED / UNSUPPORTED)
SUPPORTED = frozenset(m for m, i in MODE_TABLE.items() if i.supported)
#: AUTO modes (PX4 main mode 4)
AUTO_MODES = frozenset(m for m, i in MODE_TABLE.items() if i.auto)
#: switching to these needs a valid local position estimate
NEEDS_LOCAL_POSITION = frozenset(m for m, i in MODE_TABLE.items() if i.needs_local_position)
#: armed and landed in these, the land detector may detect a takeoff
TAKEOFF_DETECT_MODES = frozenset(m for m, i in MODE_TABLE.items() if i.takeoff_detect)
#: modes flown from the sticks (PX4 ``mode_req_manual_control``): no stick input -> cannot be entered or armed in
MANUAL_CONTROL_MODES = frozenset({Mode.MANUAL, Mode.ALTCTL, Mode.POSCTL, Mode.STABILIZED, Mode.ACRO})
#: manual modes with climb-rate control (arming needs the throttle at or below centre; the others need it low)
CLIMB_RATE_MANUAL_MODES = frozenset({Mode.ALTCTL, Mode.POSCTL})
#: disarming in these returns the vehicle to HOLD (a finished mission does too)
HOLD_AFTER_DISARM = frozenset({Mode.LAND, Mode.RTL, Mode.TAKEOFF})


def custom_mode(mode: Mode) -> int:
    """PX4 custom mode of a flight mode.

    Parameters
    ----------
    mode : Mode
        Flight mode.

    Returns
    -------
    int
        ``main << 16 | sub << 24`` (HEARTBEAT.custom_mode).
    """
    main, sub = PX4_MODES[mode]
    return (main << 16) | (sub << 24)


def mode_from_custom(custom: int) -> Mode | None:
    """Flight mode of a PX4 custom mode (SET_MODE.custom_mode).

    Parameters
    ----------
    custom : int
        ``main << 16 | sub << 24``.

    Returns
    -------
    Mode or None
        The mode, or None when the encoding names no mode.
    """
    main = (int(custom) >> 16) & 0xFF
    sub = (int(custom) >> 24) & 0xFF
    return mode_from_main_sub(main, sub)


def mode_from_main_sub(main: int, sub: int) -> Mode | None:
    """Flight mode of a PX4 main/sub mode pair (DO_SET_MODE param2/param3).

    Parameters
    ----------
    main : int
        PX4 main mode.
    sub : int
        PX4 sub mode (read for AUTO only; AUTO with sub 0 is LOITER, i.e. HOLD, as in PX4).

    Returns
    -------
    Mode or None
        The mode, or None when the pair names no mode.
    """
    if main == 4 and sub == 0:
        sub = 3          # AUTO without a sub mode: PX4 treats it as LOITER
    if main != 4 and (main, sub) not in _BY_MAIN_SUB:
        sub = 0          # only AUTO and POSCTL (ORBIT) have sub modes
    return _BY_MAIN_SUB.get((main, sub))


def nav_state(mode: Mode) -> int:
    """PX4 ``vehicle_status.nav_state`` of a flight mode (what the bus publishes).

    Parameters
    ----------
    mode : Mode
        Flight mode.

    Returns
    -------
    int
        The nav_state value.
    """
    return MODE_TABLE[mode].nav_state


def display_name(mode: Mode) -> str:
    """Name a ground station shows for a flight mode.

    Parameters
    ----------
    mode : Mode
        Flight mode.

    Returns
    -------
    str
        E.g. ``"Return"`` for :attr:`Mode.RTL`.
    """
    return MODE_TABLE[mode].display_name
