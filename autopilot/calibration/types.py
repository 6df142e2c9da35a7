"""Vocabulary of sensor calibration: what is calibrated, the six sides, PX4's ``[cal]`` texts, the status.

PX4's commander announces calibration on STATUSTEXT with the ``[cal]`` protocol of its
``calibration_messages.h`` (QGroundControl's Sensors page and MAVSDK's ``calibration`` plugin parse
it); the format strings here are those, byte for byte.  The sides are PX4's ``detect_orientation``
results, named as PX4 names them to the user: "back" is tail down (nose up), "front" nose down, "left"
left side down, "right" right side down, "up" upside down, "down" right side up (level).
"""
from __future__ import annotations

from enum import Enum, IntEnum
from typing import NamedTuple


class CalibrationKind(Enum):
    """What a MAV_CMD_PREFLIGHT_CALIBRATION asks for (PX4 commander's parameter decoding).

    The value is the sensor name PX4 puts in its ``[cal]`` texts.
    """
    GYRO = "gyro"           # param1 = 1
    MAG = "mag"             # param2 = 1
    ACCEL = "accel"         # param5 = 1
    LEVEL = "level"         # param5 = 2


class Side(IntEnum):
    """PX4's ``detect_orientation_return``: which side of the vehicle is down (index = PX4's enum value)."""
    BACK = 0        # tail down: specific force +x (g, 0, 0)
    FRONT = 1       # nose down: (-g, 0, 0)
    LEFT = 2        # left side down: (0, g, 0)
    RIGHT = 3       # right side down: (0, -g, 0)
    UP = 4          # upside down: (0, 0, g)
    DOWN = 5        # right side up (level): (0, 0, -g)

    @property
    def label(self) -> str:
        """PX4's name of the side in the ``[cal]`` texts (``detect_orientation_str``)."""
        return _LABELS[self]


_LABELS = {Side.BACK: "back", Side.FRONT: "front", Side.LEFT: "left", Side.RIGHT: "right", Side.UP: "up",
           Side.DOWN: "down"}

# calibration_messages.h
CAL_QGC_STARTED_MSG = "[cal] calibration started: 2 %s"
CAL_QGC_DONE_MSG = "[cal] calibration done: %s"
CAL_QGC_FAILED_MSG = "[cal] calibration failed: %s"
CAL_QGC_CANCELLED_MSG = "[cal] calibration cancelled"
CAL_QGC_PROGRESS_MSG = "[cal] progress <%u>"
CAL_QGC_ORIENTATION_DETECTED_MSG = "[cal] %s orientation detected"
CAL_QGC_SIDE_DONE_MSG = "[cal] %s side done, rotate to a different side"
CAL_ERROR_SENSOR_MSG = "[cal] calibration failed: reading sensor"


class CalibrationStatus(NamedTuple):
    """The calibration state machine's state, as the flight stack reports it (``FlightStatus.calibration``).

    Attributes
    ----------
    kind : CalibrationKind
        What is being calibrated.
    progress_pct : int
        Last progress reported, percent (0..100).
    pending : tuple of Side
        Sides still to be measured (accel and mag), in PX4's order; () for gyro and level.
    pose_request : Side or None
        The side the state machine waits for (the first pending one: the user, or the simulator shell,
        puts the vehicle on it); ``Side.DOWN`` (level) for gyro and level calibration.
    rotate : bool
        The state machine waits for the vehicle to be rotated about the vertical axis (magnetometer,
        after the side was detected).
    """
    kind: CalibrationKind
    progress_pct: int
    pending: tuple
    pose_request: Side | None
    rotate: bool


__all__ = ["CalibrationKind", "Side", "CalibrationStatus", "CAL_QGC_STARTED_MSG", "CAL_QGC_DONE_MSG",
           "CAL_QGC_FAILED_MSG", "CAL_QGC_CANCELLED_MSG", "CAL_QGC_PROGRESS_MSG", "CAL_QGC_ORIENTATION_DETECTED_MSG",
           "CAL_QGC_SIDE_DONE_MSG", "CAL_ERROR_SENSOR_MSG"]
