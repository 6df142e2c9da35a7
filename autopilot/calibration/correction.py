"""The calibration parameters (PX4 names) and the sensor pipeline that applies them before the estimator.

PX4's sensors module corrects each raw sample as ``board_rotation @ ((raw - offset) * scale)``
(``lib/sensor_calibration``): accelerometer offset and per-axis scale (CAL_ACC0_*), gyro offset
(CAL_GYRO0_*), then the board rotation with the level-horizon trim ``SENS_BOARD_X_OFF`` /
``SENS_BOARD_Y_OFF`` / ``SENS_BOARD_Z_OFF`` (deg, roll/pitch/yaw: ``Dcm(Euler(x, y, z))``, sensor
frame -> body FRD).  The magnetometer is an external one (GPS mast): hard-iron offset CAL_MAG0_* only,
no board rotation.  At the defaults (zero offsets, unit scales) :meth:`SensorCorrection.apply` returns
the frame object unchanged, so an uncalibrated vehicle flies bit for bit as before.
"""
from __future__ import annotations

import math

from autopilot.frames import mat_vec, rot_b_to_v
from autopilot.messages import ImuSample, MagSample, SensorFrame
from autopilot.params import INT32, ParamDef

# PX4 SITL's simulated device ids, the defaults of CAL_ACC0_ID / CAL_GYRO0_ID / CAL_MAG0_ID
# (autopilot/system_params.py); a calibration writes them again, as PX4 does
DEVICE_ID_ACCEL = 1310988
DEVICE_ID_GYRO = 1310988
DEVICE_ID_MAG = 197388

_AXES = ("X", "Y", "Z")
PARAMS = (
    tuple(ParamDef(f"CAL_GYRO0_{a}OFF", 0.0, -10.0, 10.0, "rad/s", f"Gyro 0 {a} offset (subtracted from the raw rate)")
          for a in _AXES)
    + tuple(ParamDef(f"CAL_ACC0_{a}OFF", 0.0, -20.0, 20.0, "m/s^2", f"Accelerometer 0 {a} offset")
            for a in _AXES)
    + tuple(ParamDef(f"CAL_ACC0_{a}SCALE", 1.0, 0.1, 3.0, "", f"Accelerometer 0 {a} scale factor")
            for a in _AXES)
    + tuple(ParamDef(f"CAL_MAG0_{a}OFF", 0.0, -5.0, 5.0, "gauss", f"Magnetometer 0 {a} hard-iron offset")
            for a in _AXES)
    + (ParamDef("CAL_MAG_SIDES", 63, 34, 63, "", "Sides to rotate in mag calibration (bitmask: back, front, left, "
                "right, up, down = bits 0..5)", INT32),
       ParamDef("SENS_BOARD_X_OFF", 0.0, -180.0, 180.0, "deg", "Board rotation roll offset (level horizon trim)"),
       ParamDef("SENS_BOARD_Y_OFF", 0.0, -180.0, 180.0, "deg", "Board rotation pitch offset (level horizon trim)"),
       ParamDef("SENS_BOARD_Z_OFF", 0.0, -180.0, 180.0, "deg", "Board rotation yaw offset"))
)


def board_rotation(params) -> tuple:
    """The board rotation of the level trim, sensor frame -> body FRD.

    Parameters
    ----------
    params : ParamStore
        Gives SENS_BOARD_X_OFF / Y_OFF / Z_OFF, deg.

    Returns
    -------
    tuple of 3 tuple of 3 float
        Row-major ``Dcm(Euler(x_off, y_off, z_off))``.
    """
    return rot_b_to_v(math.radians(params["SENS_BOARD_X_OFF"]), math.radians(params["SENS_BOARD_Y_OFF"]),
                      math.radians(params["SENS_BOARD_Z_OFF"]))


class SensorCorrection:
    """Applies the CAL_* / SENS_BOARD_* parameters to raw sensor frames (PX4's sensors module).

    Parameters
    ----------
    params : ParamStore
        The registry; call :meth:`load` after a parameter change.
    """

    def __init__(self, params):
        self.p = params
        self.load(params)

    def load(self, params) -> None:
        """Re-read the calibration parameters.

        Parameters
        ----------
        params : ParamStore
            The registry.
        """
        g = params.get
        self.gyro_off = tuple(g(f"CAL_GYRO0_{a}OFF", 0.0) for a in _AXES)
        self.acc_off = tuple(g(f"CAL_ACC0_{a}OFF", 0.0) for a in _AXES)
        self.acc_scale = tuple(g(f"CAL_ACC0_{a}SCALE", 1.0) for a in _AXES)
        self.mag_off = tuple(g(f"CAL_MAG0_{a}OFF", 0.0) for a in _AXES)
        board = tuple(g(f"SENS_BOARD_{a}_OFF", 0.0) for a in _AXES)
        self.rot = rot_b_to_v(*(math.radians(v) for v in board)) if any(board) else None
        self.imu_identity = (not any(self.gyro_off) and not any(self.acc_off) and self.acc_scale == (1.0, 1.0, 1.0)
                             and self.rot is None)
        self.mag_identity = not any(self.mag_off)

    def imu(self, s: ImuSample) -> ImuSample:
        """A corrected IMU sample: ``R_board ((accel - off) * scale)``, ``R_board (gyro - off)``.

        Parameters
        ----------
        s : ImuSample
            Raw sample, sensor frame (m/s^2, rad/s).

        Returns
        -------
        ImuSample
            Corrected sample, body FRD.
        """
        if self.imu_identity:
            return s
        a, w = s.accel_frd_m_s2, s.gyro_frd_rad_s
        acc = tuple((a[i] - self.acc_off[i]) * self.acc_scale[i] for i in range(3))
        gyr = tuple(w[i] - self.gyro_off[i] for i in range(3))
        if self.rot is not None:
            acc, gyr = mat_vec(self.rot, acc), mat_vec(self.rot, gyr)
        return ImuSample(s.t_us, tuple(acc), tuple(gyr))

    def mag(self, s: MagSample | None) -> MagSample | None:
        """A corrected magnetometer sample (hard-iron offset removed), or None.

        Parameters
        ----------
        s : MagSample or None
            Raw sample, body FRD, gauss.

        Returns
        -------
        MagSample or None
        """
        if s is None or self.mag_identity:
            return s
        b = s.field_frd_gauss
        return MagSample(s.t_us, (b[0] - self.mag_off[0], b[1] - self.mag_off[1], b[2] - self.mag_off[2]))

    def apply(self, frame: SensorFrame) -> SensorFrame:
        """The frame with corrected IMU and magnetometer samples (the same object when nothing is calibrated).

        Parameters
        ----------
        frame : SensorFrame
            Raw samples of one tick.

        Returns
        -------
        SensorFrame
        """
        if self.imu_identity and self.mag_identity:
            return frame
        return SensorFrame(frame.t_us, self.imu(frame.imu), frame.gps, frame.baro, self.mag(frame.mag))


__all__ = ["PARAMS", "SensorCorrection", "board_rotation", "DEVICE_ID_ACCEL", "DEVICE_ID_GYRO", "DEVICE_ID_MAG"]
