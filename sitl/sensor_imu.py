"""The compiled path of :meth:`sitl.sensors.Sensors.imu` when the IMU has rotor vibration: one call of
:func:`sitl.sensor_kernel.imu_vib_sample` per sample instead of the per-axis Python arithmetic and a second
kernel call for the vibration.  The same draws from the noise stream in the same order and the same arithmetic
in the same order: the samples are bit for bit those of the Python path (tests/unit/test_sensor_kernel.py).
"""
from __future__ import annotations

import numpy as np

from autopilot.messages import ImuSample

from . import sensor_kernel


def warm_up(vibration) -> None:
    """Compile (or load) the IMU kernel now, not at the first sample: one call on scratch arrays, rotors at rest
    (no draw from any noise stream, no state changed).

    Parameters
    ----------
    vibration : RotorVibration
        The IMU's (compiled) rotor vibration (:class:`sitl.sensor_models.RotorVibration`).
    """
    scratch = tuple(a.copy() for a in vibration._args)
    sensor_kernel.compiled(sensor_kernel.imu_vib_sample)(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, (0.0,) * vibration.n,
                                                         np.zeros(12), 0, np.zeros(5), np.zeros(6), *scratch,
                                                         np.zeros(6))


def imu_compiled(sensors, t_us: int, accel_frd, gyro_frd, rotor_rad_s, c) -> ImuSample:
    """:meth:`sitl.sensors.Sensors.imu` with its vibration, in one compiled call.

    On the first call the biases move into a float array (``sensors.gyro_bias`` / ``accel_bias`` become views
    of it); the noise coefficients are packed once per ``c``.

    Parameters
    ----------
    sensors : Sensors
        The sensor set (its preset, noise stream, biases, vibration and offsets).
    t_us : int
        Current simulation time, us.
    accel_frd : sequence of 3 float
        True specific force, body FRD, m/s^2.
    gyro_frd : sequence of 3 float
        True body rate, FRD, rad/s.
    rotor_rad_s : sequence of float
        Rotor speeds over the last sample interval, rad/s.
    c : tuple
        ``Sensors._imu_coeffs``: (preset, dt s, gyro sigma rad/s, accel sigma m/s^2, gyro and accel bias walk
        per sample).

    Returns
    -------
    ImuSample
    """
    s = sensors
    k = s._imu_kernel
    if k is None or s._imu_key is not c:
        if k is None:
            s._imu_B = np.array(list(s.gyro_bias) + list(s.accel_bias), dtype=np.float64)
            s.gyro_bias, s.accel_bias = s._imu_B[0:3], s._imu_B[3:6]
            s._imu_out = np.zeros(6)
            k = s._imu_kernel = sensor_kernel.compiled(sensor_kernel.imu_vib_sample)
        s._imu_C = np.array([c[2], c[3], c[4], c[5], c[1]])
        s._imu_key = c
    nz, ni = s.noise.take_array(12)
    out = s._imu_out
    k(accel_frd[0], accel_frd[1], accel_frd[2], gyro_frd[0], gyro_frd[1], gyro_frd[2], tuple(rotor_rad_s),
      nz, ni, s._imu_C, s._imu_B, *s.vibration._args, out)
    v = out.tolist()
    sample = ImuSample(t_us, (v[0], v[1], v[2]), (v[3], v[4], v[5]))
    return sample if s.offsets is None else s.offsets.imu(sample)


__all__ = ["imu_compiled", "warm_up"]
