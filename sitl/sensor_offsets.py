"""Uncalibrated-sensor errors that calibration corrects: gyro offset, accelerometer offset and scale,
magnetometer hard iron, and the IMU's mounting tilt (off unless ``SimConfig.sensor_offsets`` /
``python -m sitl --sensor-offsets``).

Drawn once per seed from their own generator (``numpy.random.default_rng([seed, 0xCA1])``), so turning
them on does not change the noise stream, and turning them off (the default) leaves every sample bit
for bit as before.  Magnitudes (uniform, per axis) are those of an uncalibrated consumer MEMS IMU and
a compass near the power wiring:

==================  ======================  =========================================================
gyro offset         +-0.02 rad/s            added to the gyro (on top of the preset's turn-on bias)
accel offset        +-0.3 m/s^2             ``raw = gain * f_sensor + offset``
accel gain          1 +- 0.03               (CAL_ACC0_*SCALE = 1 / gain)
mag hard iron       +-0.15 gauss            added to the field (external compass: no tilt)
IMU mounting tilt   +-1.5 deg roll, pitch   ``f_sensor = R_mount^T f_body`` (SENS_BOARD_X/Y_OFF)
==================  ======================  =========================================================
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from autopilot.frames import mat_t, mat_vec, rot_b_to_v
from autopilot.messages import ImuSample, MagSample


@dataclass(frozen=True)
class SensorOffsets:
    """Fixed sensor errors applied on top of the noise model.

    Attributes
    ----------
    gyro_offset_rad_s : tuple of 3 float
        Gyro offset, sensor frame, rad/s.
    accel_offset_m_s2 : tuple of 3 float
        Accelerometer offset, sensor frame, m/s^2.
    accel_gain : tuple of 3 float
        Accelerometer gain per sensor axis (1 = exact).
    mag_offset_gauss : tuple of 3 float
        Hard-iron offset, body FRD, gauss.
    mount_roll_rad, mount_pitch_rad : float
        Mounting tilt of the IMU (sensor frame -> body ``Dcm(Euler(roll, pitch, 0))``), rad.
    """
    gyro_offset_rad_s: tuple
    accel_offset_m_s2: tuple
    accel_gain: tuple
    mag_offset_gauss: tuple
    mount_roll_rad: float
    mount_pitch_rad: float

    def __post_init__(self):
        object.__setattr__(self, "_to_sensor", mat_t(rot_b_to_v(self.mount_roll_rad, self.mount_pitch_rad, 0.0)))

    def imu(self, s: ImuSample) -> ImuSample:
        """The sample a miscalibrated, tilted IMU gives for the ideal one.

        Parameters
        ----------
        s : ImuSample
            Ideal sample (truth + noise + bias), body FRD.

        Returns
        -------
        ImuSample
            Sensor-frame sample with gain, offsets and tilt.
        """
        a = mat_vec(self._to_sensor, s.accel_frd_m_s2)
        w = mat_vec(self._to_sensor, s.gyro_frd_rad_s)
        ao, ag, go = self.accel_offset_m_s2, self.accel_gain, self.gyro_offset_rad_s
        return ImuSample(s.t_us, tuple(ag[i] * a[i] + ao[i] for i in range(3)), tuple(w[i] + go[i] for i in range(3)))

    def mag(self, s: MagSample | None) -> MagSample | None:
        """The sample with the hard-iron offset, or None.

        Parameters
        ----------
        s : MagSample or None
            Ideal sample, body FRD, gauss.

        Returns
        -------
        MagSample or None
        """
        if s is None:
            return None
        b, o = s.field_frd_gauss, self.mag_offset_gauss
        return MagSample(s.t_us, (b[0] + o[0], b[1] + o[1], b[2] + o[2]))


def make_sensor_offsets(seed: int) -> SensorOffsets:
    """The sensor errors of vehicle ``seed`` (fixed per seed; see the module table).

    Parameters
    ----------
    seed : int
        The simulation seed.

    Returns
    -------
    SensorOffsets
    """
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, 0xCA1])

    def u(scale):
        return tuple(float(v) for v in rng.uniform(-scale, scale, 3))
    tilt = math.radians(1.5)
    return SensorOffsets(u(0.02), u(0.3), tuple(1.0 + v for v in u(0.03)), u(0.15),
                         float(rng.uniform(-tilt, tilt)), float(rng.uniform(-tilt, tilt)))


__all__ = ["SensorOffsets", "make_sensor_offsets"]
