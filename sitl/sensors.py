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

import dataclasses
import math
from collections import deque
from dataclasses import replace

from autopilot.frames import alt_from_pressure, ned_to_lla
from autopilot.messages import BaroSample, GpsSample, ImuSample, MagSample

from .environment import Noise
from . import sensor_imu
from .geomag import (MAG_DECLINATION_DEG, MAG_INCLINATION_DEG, MAG_STRENGTH_GAUSS,  # noqa: F401 (re-exported)
                     earth_field_ned, field_ned_gauss)
from .sensor_models import GaussMarkov3, RotorVibration
from .records import builder, replacer
from .sensor_presets import PRESETS, SensorPreset

_baro_sample, _mag_sample, _gps_sample = builder(BaroSample), builder(MagSample), builder(GpsSample)
_GPS_FIX_TYPE, _GPS_SATELLITES = ({f.name: f.default for f in dataclasses.fields(GpsSample)}[k]
                                  for k in ("fix_type", "satellites"))         # their defaults
_gps_restamped = replacer(GpsSample, "t_us")

#: the magnetometer's field is re-evaluated at the true position once the vehicle is this far away, m
MAG_FIELD_REEVAL_M = 1000.0


_BARO_TEMPERATURE_C = {f.name: f.default for f in dataclasses.fields(BaroSample)}["temperature_c"]   # its default, C

#: UTC of simulation time 0 (2026-01-01T00:00:00Z), us since the Unix epoch: the simulated GPS time
SIM_EPOCH_UTC_US = 1_767_225_600_000_000


class Sensors:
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
        state.pop("_imu_esc_ep", None)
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

    def gps_due(self, t_us: int) -> bool:
        """True if :meth:`gps` samples a new fix at ``t_us`` (then it reads its ``vel_ned``).

        Parameters
        ----------
        t_us : int
            Current simulation time, us.

        Returns
        -------
        bool
        """
        return t_us >= self._next_gps

    def gps(self, t_us: int, pos_ned, vel_ned) -> GpsSample | None:
        """Sample a fix (at the GPS rate) into the receiver's FIFO; deliver the fix whose latency has elapsed.

        Parameters
        ----------
        t_us : int
            Current simulation time, us.
        pos_ned : sequence of 3 float
            True position relative to home, NED, m.
        vel_ned : sequence of 3 float or None
            True velocity, NED, m/s (read only when a fix is due: :meth:`gps_due`).

        Returns
        -------
        GpsSample or None
            The fix delivered now (``t_us`` = now; valid ``gps_delay_s`` earlier), or None.
        """
        p, n = self.p, self.noise
        if t_us >= self._next_gps:
            self._next_gps = t_us + self.gps_period_us
            o = self.gps_offset_ned_m
            e = self._gps_err.step()
            w = n.take(6)
            lat, lon, alt = ned_to_lla(pos_ned[0] + o[0] + e[0] + p.gps_pos_std_h_m * w[0],
                                       pos_ned[1] + o[1] + e[1] + p.gps_pos_std_h_m * w[1],
                                       pos_ned[2] + o[2] + e[2] + p.gps_pos_std_v_m * w[2], *self.home)
            sv, svv = p.gps_vel_std_m_s, p.gps_vel_std_v_m_s
            s = _gps_sample(t_us, lat, lon, alt, (vel_ned[0] + sv * w[3], vel_ned[1] + sv * w[4], vel_ned[2] + svv * w[5]),
                            p.gps_eph_m, p.gps_epv_m, _GPS_FIX_TYPE, _GPS_SATELLITES, self.utc_epoch_us + t_us, sv)
            self._gps_queue.append(s)
        q = self._gps_queue
        if q and t_us - q[0].t_us >= self.gps_delay_us:
            s = q.popleft()
            return self._apply_failure("gps", _gps_restamped(s, t_us), t_us)
        return None

    def baro(self, t_us: int, pos_ned) -> BaroSample | None:
        """A barometer sample if one is due.

        Parameters
        ----------
        t_us : int
            Current simulation time, us.
        pos_ned : sequence of 3 float
            True position relative to home, NED, m.

        Returns
        -------
        BaroSample or None
            Altitude AMSL with drift, correlated offset and noise, and the ISA pressure for it, or None.
        """
        if t_us < self._next_baro:
            return None
        self._next_baro = t_us + self.baro_period_us
        p = self.p
        self._baro_drift += p.baro_drift_m_s * self.baro_period_us * 1e-6
        # self._baro_err.step_take(1), inlined: the step's 3 draws, then the white noise's
        nz = self.noise
        i = nz._i
        if i + 4 <= len(nz._buf):
            nz._i = i + 4
            n0, n1, n2, n3 = nz._buf[i:i + 4]
        else:
            n0, n1, n2, n3 = nz.take(4)
        g = self._baro_err
        e, ph, q = g.value, g._phi, g._q
        e[0] = ph[0] * e[0] + q[0] * n0
        e[1] = ph[1] * e[1] + q[1] * n1
        e[2] = ph[2] * e[2] + q[2] * n2
        self.baro_offset_m = self._baro_drift + e[0]
        alt = self.home[2] - pos_ned[2] + self.baro_offset_m + p.baro_alt_std_m * n3
        # pressure_from_alt(alt), inlined (the same expression)
        s = _baro_sample(t_us, 101325.0 * (1.0 - 2.25577e-5 * alt) ** 5.25588, alt, _BARO_TEMPERATURE_C)
        if not self.failures:                      # _apply_failure's common case, inlined
            self._last["baro"] = s
            return s
        return self._apply_failure("baro", s, t_us)

    def mag(self, t_us: int, q_wxyz, pos_ned=None) -> MagSample | None:
        """A magnetometer sample if one is due: the local field rotated into the body, plus bias and noise.

        Parameters
        ----------
        t_us : int
            Current simulation time, us.
        q_wxyz : sequence of 4 float
            True attitude, body FRD -> NED.
        pos_ned : sequence of 3 float or None
            True position relative to home, NED, m (the field is re-evaluated there once the vehicle is
            ``MAG_FIELD_REEVAL_M`` from where it was last evaluated); None: the field at home.

        Returns
        -------
        MagSample or None
            Field, body FRD, gauss, or None.
        """
        if t_us < self._next_mag:
            return None
        self._next_mag = t_us + self.mag_period_us
        if pos_ned is not None:
            a = self._field_at                     # _update_field's own test, inlined
            dn, de = pos_ned[0] - a[0], pos_ned[1] - a[1]
            if dn * dn + de * de > MAG_FIELD_REEVAL_M * MAG_FIELD_REEVAL_M:
                self._update_field(pos_ned)
        # quat_rotate_inv(q_wxyz, self.field_ned): quat_rotate's arithmetic on the conjugate, inlined
        qw, qx, qy, qz = q_wxyz[0], -q_wxyz[1], -q_wxyz[2], -q_wxyz[3]
        vx, vy, vz = self.field_ned
        tx = 2.0 * (qy * vz - qz * vy)
        ty = 2.0 * (qz * vx - qx * vz)
        tz = 2.0 * (qx * vy - qy * vx)
        # self._mag_rw.step_take(3), inlined: the bias walk's 3 draws, then the white noise's 3
        nz = self.noise
        i = nz._i
        if i + 6 <= len(nz._buf):
            nz._i = i + 6
            n0, n1, n2, w3, w4, w5 = nz._buf[i:i + 6]
        else:
            n0, n1, n2, w3, w4, w5 = nz.take(6)
        g = self._mag_rw
        rw, ph, q = g.value, g._phi, g._q
        rw[0] = ph[0] * rw[0] + q[0] * n0
        rw[1] = ph[1] * rw[1] + q[1] * n1
        rw[2] = ph[2] * rw[2] + q[2] * n2
        mb, b0 = self.mag_bias, self._mag_b0
        mb[0], mb[1], mb[2] = b0[0] + rw[0], b0[1] + rw[1], b0[2] + rw[2]
        sm = self.p.mag_std_gauss
        s = _mag_sample(t_us, (vx + qw * tx + (qy * tz - qz * ty) + mb[0] + sm * w3,
                               vy + qw * ty + (qz * tx - qx * tz) + mb[1] + sm * w4,
                               vz + qw * tz + (qx * ty - qy * tx) + mb[2] + sm * w5))
        if self.offsets is not None:
            s = self.offsets.mag(s)
        if not self.failures:                      # _apply_failure's common case, inlined
            self._last["mag"] = s
            return s
        return self._apply_failure("mag", s, t_us)

    def _update_field(self, pos_ned) -> None:
        a = self._field_at
        dn, de = pos_ned[0] - a[0], pos_ned[1] - a[1]
        if dn * dn + de * de > MAG_FIELD_REEVAL_M * MAG_FIELD_REEVAL_M:
            self._field_at = (pos_ned[0], pos_ned[1])
            self.field_ned = field_ned_gauss(*ned_to_lla(pos_ned[0], pos_ned[1], pos_ned[2], *self.home))

    def _apply_failure(self, sensor: str, sample, t_us: int):
        if not self.failures:                      # the common case: no failure injected
            self._last[sensor] = sample
            return sample
        mode = self.failures.get(sensor)
        if mode == "off":
            return None
        if mode == "stuck":
            last = self._last.get(sensor)
            return replace(last, t_us=t_us) if last is not None else None
        self._last[sensor] = sample
        return sample


__all__ = ["PRESETS", "SensorPreset", "Sensors", "earth_field_ned", "alt_from_pressure"]
