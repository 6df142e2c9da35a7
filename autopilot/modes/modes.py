"""Flight modes and their PX4 custom-mode encoding (``custom_mode = main << 16 | sub << 24``)."""
from __future__ import annotations

from enum import IntEnum


class Mode(IntEnum):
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


# Mode -> (PX4 main mode, sub mode)
PX4_MODES = {
    Mode.MANUAL: (1, 0),
    Mode.ALTCTL: (2, 0),
    Mode.POSCTL: (3, 0),
    Mode.READY: (4, 1),
    Mode.TAKEOFF: (4, 2),
    Mode.HOLD: (4, 3),
    Mode.MISSION: (4, 4),
    Mode.RTL: (4, 5),
    Mode.LAND: (4, 6),
    Mode.RTGS: (4, 7),
    Mode.FOLLOW_ME: (4, 8),
    Mode.PRECLAND: (4, 9),
    Mode.ACRO: (5, 0),
    Mode.OFFBOARD: (6, 0),
    Mode.STABILIZED: (7, 0),
}
_BY_MAIN_SUB = {v: k for k, v in PX4_MODES.items()}

# modes this vehicle can fly (the rest are refused with DENIED / UNSUPPORTED)
SUPPORTED = frozenset({Mode.POSCTL, Mode.ALTCTL, Mode.TAKEOFF, Mode.HOLD, Mode.MISSION, Mode.RTL, Mode.LAND,
                       Mode.OFFBOARD})
AUTO_MODES = frozenset({Mode.TAKEOFF, Mode.HOLD, Mode.MISSION, Mode.RTL, Mode.LAND, Mode.READY, Mode.RTGS,
                        Mode.FOLLOW_ME, Mode.PRECLAND})


def custom_mode(mode: Mode) -> int:
    main, sub = PX4_MODES[mode]
    return (main << 16) | (sub << 24)


def mode_from_custom(custom: int) -> Mode | None:
    main = (int(custom) >> 16) & 0xFF
    sub = (int(custom) >> 24) & 0xFF
    return mode_from_main_sub(main, sub)


def mode_from_main_sub(main: int, sub: int) -> Mode | None:
    if main == 4 and sub == 0:
        sub = 3          # AUTO without a sub mode: PX4 treats it as LOITER
    if main != 4:
        sub = 0
    return _BY_MAIN_SUB.get((main, sub))
