"""Seeded sensor models with PX4-Gazebo-like error processes: IMU (noise, bias random walk, rotor
vibration), GNSS (correlated error + noise, receiver delay buffer), barometer (noise + drift),
magnetometer (the true location's field from :mod:`sitl.geomag`, turn-on bias + bias random walk).

Presets follow ``shared/design/anchors.md`` Part 1 §2.2 and Part 2 §B and PX4-SITL_gazebo-classic's
plugins (``gazebo_gps_plugin``, ``gazebo_barometer_plugin``, ``gazebo_magnetometer_plugin``,
``gazebo_imu_plugin``); the error processes are in :mod:`sitl.sensor_models`.  Discrete noise for a
sensor sampled at rate f: white ``sigma = density * sqrt(f)``; bias random walk per step
``sigma_rw * sqrt(dt)``.

GNSS as a receiver delivers it: a fix is computed at its time of validity ``t_v`` and handed over
``gps_delay_s`` later (a real FIFO of pending fixes), stamped with the *delivery* time; its
``time_utc_us`` is the UTC of ``t_v``.  The error is a Gauss-Markov position error (stationary sigma
``gps_rw_std_*``, Gazebo's 60 s correlation time) plus white noise; the reported ``eph``/``epv`` are the
1-sigma of that total per axis (how PX4's EKF2 uses them: ``max(eph, EKF2_GPS_P_NOISE)`` per horizontal
axis) and ``sacc`` the 1-sigma of the horizontal velocity noise.
"""
from __future__ import annotations

import math
from collections import deque

from autopilot.frames import alt_from_pressure
from autopilot.messages import GpsSample, ImuSample

from .environment import Noise
from . import sensor_imu
from .geomag import (MAG_DECLINATION_DEG, MAG_INCLINATION_DEG, MAG_STRENGTH_GAUSS,  # noqa: F401 (re-exported)
                     earth_field_ned, field_ned_gauss)
from .sensor_models import GaussMarkov3, RotorVibration
from .sensors_aux import MAG_FIELD_REEVAL_M, AuxSensors  # noqa: F401 (re-exported)
from .sensor_presets import PRESETS, SensorPreset

#: UTC of simulation time 0 (2026-01-01T00:00:00Z), us since the Unix epoch: the simulated GPS time
SIM_EPOCH_UTC_US = 1_767_225_600_000_000


class Sensors(AuxSensors):
    """Produces sensor samples from the true state.  Failure injection: off / stuck per sensor.

    Each sensor keeps its own schedule (``t_us`` of the next sample); call :meth:`imu` every
    lockstep tick and the others every tick too (they return None when no sample is due).  All
    randomness comes from the injected ``noise`` stream, in a fixed draw order, so a seed
    reproduces the samples bit for bit.

    Parameters
    ----------
    preset : SensorPreset
        Noise, rates and delays.
    noise : Noise
        Standard-normal source (seeded by the caller).
    home_lla : tuple of 3 float
        Local origin: latitude deg, longitude deg, altitude m AMSL.
    rotor_spins : sequence of int or None
        Spin direction per rotor (+1 counter-clockwise seen from above): enables the rotor vibration of
        the IMU (:class:`~sitl.sensor_models.RotorVibration`); None: no vibration.
    rotor_speed_max_rad_s : float
        The rotor speed at which the preset's vibration amplitudes apply, rad/s.

    Attributes
    ----------
    gyro_bias, accel_bias : list of 3 float
        Current biases, FRD, rad/s and m/s^2 (views into a float array once the compiled IMU path runs).
    mag_bias : list of 3 float
        Current magnetometer bias, body FRD, gauss.
    gps_error_ned_m : list of 3 float
        Current correlated GNSS position error, NED, m (the white noise comes on top).
    baro_offset_m : float
        Current barometric altitude error without the white noise (drift + correlated offset), m.
    field_ned : tuple of 3 float
        Earth magnetic field at the vehicle (:mod:`sitl.geomag`), NED, gauss.
    failures : dict of str to str
        Sensor name (``"gps"``, ``"baro"``, ``"mag"``) -> ``"off"`` or ``"stuck"``.
    gps_offset_ned_m : tuple of 3 float
        Position offset added to GNSS fixes (glitch injection), NED, m.
    offsets : SensorOffsets or None
        Uncalibrated-sensor errors applied to the IMU and magnetometer samples
        (:mod:`sitl.sensor_offsets`); None (the default): none.
    utc_epoch_us : int
        UTC of simulation time 0, us since the Unix epoch (:data:`SIM_EPOCH_UTC_US`): GNSS fixes carry
        ``time_utc_us = utc_epoch_us + t_valid_us`` (a fixed date, so a seed still reproduces a flight).
    """

    def __init__(self, preset: SensorPreset, noise: Noise, home_lla: tuple[float, float, float],
                 rotor_spins=None, rotor_speed_max_rad_s: float = 1000.0):
        p = self.p = preset
        self.noise = noise
        self.home = home_lla
        self.dt_imu = 1.0 / preset.imu_rate_hz
        self._imu_coeffs = (None, None)            # (preset, dt, gyro / accel noise sigma, bias walk steps)
        self.gyro_bias = [preset.gyro_bias_init_std * noise() for _ in range(3)]
        self.accel_bias = [preset.accel_bias_init_std * noise() for _ in range(3)]
        self._imu_kernel = self._imu_key = None    # the compiled IMU path (with vibration): built at first use
        self.gps_period_us = int(1e6 / preset.gps_rate_hz)
        self.baro_period_us = int(1e6 / preset.baro_rate_hz)
        self.mag_period_us = int(1e6 / preset.mag_rate_hz)
        self.gps_delay_us = int(round(preset.gps_delay_s * 1e6))
        self._gps_err = GaussMarkov3((p.gps_rw_std_h_m, p.gps_rw_std_h_m, p.gps_rw_std_v_m), p.gps_rw_tau_s,
                                     self.gps_period_us * 1e-6, noise)
        self.gps_error_ned_m = self._gps_err.value
        self._baro_err = GaussMarkov3((p.baro_rw_std_m, 0.0, 0.0), p.baro_rw_tau_s, self.baro_period_us * 1e-6, noise)
        mag_sigma = p.mag_bias_rw_gauss * math.sqrt(p.mag_bias_tau_s / 2.0)     # stationary sigma of Gazebo's bias
        self._mag_rw = GaussMarkov3((mag_sigma,) * 3, p.mag_bias_tau_s, self.mag_period_us * 1e-6, noise, start="zero")
        self._mag_b0 = tuple(p.mag_bias_init_std_gauss * noise() for _ in range(3))
        self.mag_bias = [self._mag_b0[i] for i in range(3)]
        self.vibration = None
        if rotor_spins is not None and (any(p.vib_accel_m_s2) or any(p.vib_gyro_rad_s)):
            self.vibration = RotorVibration(rotor_spins, rotor_speed_max_rad_s, p.vib_accel_m_s2, p.vib_gyro_rad_s, noise)
            if self.vibration.compiled:
                sensor_imu.setup(self)
        self._field_at = (0.0, 0.0)               # where (N, E about home, m) the field was last evaluated
        self.field_ned = field_ned_gauss(*home_lla)
        self._next_gps = 0
        self._next_baro = 0
        self._next_mag = 0
        self._next_aux = 0                        # no GPS, baro or mag event before this time, us (sitl.sim_sensing)
        self._gps_queue: deque[GpsSample] = deque()
        self._baro_drift = 0.0
        self.baro_offset_m = self._baro_err.value[0]
        self.failures: dict[str, str] = {}   # sensor -> "off" | "stuck"
        self._last: dict[str, object] = {}
        self.gps_offset_ned_m = (0.0, 0.0, 0.0)   # glitch injection
        self.offsets = None                        # sitl.sensor_offsets.SensorOffsets: uncalibrated errors (off)
        self.utc_epoch_us = SIM_EPOCH_UTC_US       # GNSS time of t_us = 0

    def __getstate__(self) -> dict:
        """Pickle without the fused kernel's entry point (rebuilt by ``__setstate__`` with the views)."""
        state = self.__dict__.copy()
        state.pop("_imu_tuples_ep", None)
        return state

    def __setstate__(self, state: dict) -> None:
        """Restore a pickled sensor set; remake the views of its packed arrays (a pickled view is a copy)."""
        self.__dict__.update(state)
        if "_imu_F" in state:
            sensor_imu.views(self)

    def inject(self, sensor: str, mode: str | None) -> None:
        """Set or clear a sensor failure.

        Parameters
        ----------
        sensor : str
            ``"gps"``, ``"baro"`` or ``"mag"``.
        mode : str or None
            ``"off"`` (no samples), ``"stuck"`` (the last good sample repeated with new timestamps),
            ``"ok"`` or None to clear.
        """
        if mode is None or mode == "ok":
            self.failures.pop(sensor, None)
        else:
            self.failures[sensor] = mode

    def imu_coeffs(self) -> tuple:
        """The IMU's noise coefficients for the current preset and interval (computed once per preset and interval).

        Returns
        -------
        tuple
            ``(preset, dt s, gyro white-noise sigma rad/s, accel white-noise sigma m/s^2, gyro bias walk per
            sample rad/s, accel bias walk per sample m/s^2)``.
        """
        p, dt = self.p, self.dt_imu
        c = self._imu_coeffs
        if c[0] is not p or c[1] != dt:            # per preset and interval (the same expressions, kept)
            c = self._imu_coeffs = (p, dt, p.gyro_noise_density * math.sqrt(p.imu_rate_hz),
                                    p.accel_noise_density * math.sqrt(p.imu_rate_hz),
                                    p.gyro_bias_rw * math.sqrt(dt), p.accel_bias_rw * math.sqrt(dt))
        return c

    def imu(self, t_us: int, accel_frd, gyro_frd, rotor_rad_s=None) -> ImuSample:
        """One IMU sample: truth plus bias (random walk) plus white noise plus rotor vibration.

        Parameters
        ----------
        t_us : int
            Current simulation time, us.
        accel_frd : sequence of 3 float
            True specific force, body FRD, m/s^2.
        gyro_frd : sequence of 3 float
            True body rate, FRD, rad/s.
        rotor_rad_s : sequence of float or None
            Rotor speeds over the last sample interval, rad/s (vibration; None: none).

        Returns
        -------
        ImuSample
        """
        c = self.imu_coeffs()
        sg, sa, rwg, rwa = c[2], c[3], c[4], c[5]
        vib = self.vibration
        if vib is not None and vib.compiled and rotor_rad_s is not None:
            return sensor_imu.imu_compiled(self, t_us, accel_frd, gyro_frd, rotor_rad_s, c)
        gb, ab = self.gyro_bias, self.accel_bias
        # draw order: (gyro bias, accel bias) per axis, then accel noise xyz, then gyro noise xyz
        n = self.noise.take(12)
        gb[0] += rwg * n[0]
        ab[0] += rwa * n[1]
        gb[1] += rwg * n[2]
        ab[1] += rwa * n[3]
        gb[2] += rwg * n[4]
        ab[2] += rwa * n[5]
        ax, ay, az = accel_frd[0] + ab[0] + sa * n[6], accel_frd[1] + ab[1] + sa * n[7], accel_frd[2] + ab[2] + sa * n[8]
        gx, gy, gz = gyro_frd[0] + gb[0] + sg * n[9], gyro_frd[1] + gb[1] + sg * n[10], gyro_frd[2] + gb[2] + sg * n[11]
        if self.vibration is not None and rotor_rad_s is not None:
            va, vg = self.vibration.sample(c[1], rotor_rad_s)
            ax, ay, az = ax + va[0], ay + va[1], az + va[2]
            gx, gy, gz = gx + vg[0], gy + vg[1], gz + vg[2]
        s = ImuSample(t_us, (ax, ay, az), (gx, gy, gz))
        return s if self.offsets is None else self.offsets.imu(s)


__all__ = ["PRESETS", "SensorPreset", "Sensors", "earth_field_ned", "alt_from_pressure"]
