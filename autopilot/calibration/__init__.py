"""Sensor calibration as PX4's commander runs it (gyro, accelerometer, level horizon, magnetometer).

* :mod:`.types` -- what is calibrated, the six sides, PX4's ``[cal]`` texts, the status;
* :mod:`.correction` -- the CAL_* / SENS_BOARD_* parameters and the sensor pipeline applying them;
* :mod:`.routines` -- the state machine (:class:`~.routines.Calibrator`), fed one tick at a time;
* :mod:`.detector`, :mod:`.routines_mag`, :mod:`.fit` -- side detection, the magnetometer worker, the maths.
"""
from .types import CalibrationKind, CalibrationStatus, Side

__all__ = ["CalibrationKind", "CalibrationStatus", "Side"]
