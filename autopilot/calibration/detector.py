"""PX4's ``detect_orientation`` (calibration_routines.cpp) as a generator fed one tick at a time.

The accelerometer vector (corrected, body FRD) is smoothed by an exponential moving average (0.5 s);
a max-hold dispersion with decay says whether the vehicle is still.  Still for 1.3 s (lenient, for the
magnetometer: 0.5 s with a 3x larger threshold), the side whose axis carries gravity (within 5 m/s^2)
is the answer.  Texts: "[cal] detected rest position, hold still..." when it becomes still,
"[cal] detected motion, hold still..." when it moves again.
"""
from __future__ import annotations

from autopilot.constants import GRAVITY_M_S2

from .types import CAL_ERROR_SENSOR_MSG, Side

EMA_LEN_S = 0.5
STILL_THR_M_S2 = 0.25
ACCEL_ERR_THR_M_S2 = 5.0
STILL_TIME_US = 1_300_000
STILL_TIME_LENIENT_US = 500_000
TIMEOUT_US = 90_000_000

# (side, axis, sign): the axis that reads +-g on that side
_SIDE_AXES = ((Side.BACK, 0, 1.0), (Side.FRONT, 0, -1.0), (Side.LEFT, 1, 1.0), (Side.RIGHT, 1, -1.0),
              (Side.UP, 2, 1.0), (Side.DOWN, 2, -1.0))


def side_of(accel_frd_m_s2) -> Side | None:
    """The side that is down for a mean specific force, PX4's tolerance (5 m/s^2 per axis).

    Parameters
    ----------
    accel_frd_m_s2 : sequence of 3 float
        Mean specific force, body FRD, m/s^2 (``(0, 0, -g)`` level).

    Returns
    -------
    Side or None
        None when no axis carries gravity within the tolerance.
    """
    for side, axis, sign in _SIDE_AXES:
        if all(abs(accel_frd_m_s2[i] - (sign * GRAVITY_M_S2 if i == axis else 0.0)) < ACCEL_ERR_THR_M_S2
               for i in range(3)):
            return side
    return None


def detect_orientation(cal, lenient: bool):
    """Generator: wait until the vehicle is still, then return the side that is down (None: error).

    Parameters
    ----------
    cal : Calibrator
        Gives ``info`` / ``critical`` for the texts; each ``yield`` receives the next
        :class:`~autopilot.calibration.routines.Tick`.
    lenient : bool
        Magnetometer calibration: shorter still time, larger threshold.

    Returns
    -------
    Side or None
        (as the generator's return value)
    """
    thr2 = (STILL_THR_M_S2 * 3 if lenient else STILL_THR_M_S2) ** 2
    still_time = STILL_TIME_LENIENT_US if lenient else STILL_TIME_US
    ema = [0.0, 0.0, 0.0]
    disp = [0.0, 0.0, 0.0]
    tick = yield
    t_prev = tick.t_us
    t_timeout = tick.t_us + TIMEOUT_US
    t_still = None
    while True:
        tick = yield
        t = tick.t_us
        w = (t - t_prev) * 1e-6 / EMA_LEN_S
        t_prev = t
        a = tick.accel_frd_m_s2
        for i in range(3):
            d = a[i] - ema[i]
            ema[i] += d * w
            d = min(d * d, thr2 * 8.0)
            disp[i] = max(disp[i] * (1.0 - w), d)
        if max(disp) < thr2:
            if t_still is None:
                cal.info("[cal] detected rest position, hold still...")
                t_still = t
                t_timeout = t + TIMEOUT_US
            elif t > t_still + still_time:
                break
        elif max(disp) > thr2 * 4.0 and t_still is not None:
            cal.info("[cal] detected motion, hold still...")
            t_still = None
        if t > t_timeout:
            cal.critical(CAL_ERROR_SENSOR_MSG)
            return None
    side = side_of(ema)
    if side is None:
        cal.critical("ERROR: invalid orientation")
    return side


__all__ = ["detect_orientation", "side_of"]
