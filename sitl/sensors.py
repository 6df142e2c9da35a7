"""Seeded sensor models: IMU (noise + bias random walk), GPS (noise, delay, geodetic), baro, magnetometer.

Presets follow ``shared/design/anchors.md`` Part 1 §2.2 and Part 2 §B.  Discrete noise for a sensor
sampled at rate f: white ``sigma = density * sqrt(f)``; bias random walk per step ``sigma_rw * sqrt(dt)``.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace

from autopilot.frames import ned_to_lla, pressure_from_alt, alt_from_pressure
from autopilot.messages import BaroSample, GpsSample, ImuSample, MagSample

from .environment import Noise


@dataclass(frozen=True, slots=True)
class SensorPreset:
    """Noise, bias, rate and delay figures of one sensor suite (see ``PRESETS``).

    Attributes
    ----------
    name : str
        Preset name (``"px4_gazebo"``, ``"px4_sih"``, ``"ideal"``).
    imu_rate_hz : float
        IMU sample rate, Hz (also the lockstep rate).
    gyro_noise_density : float
        Gyro white-noise density, rad/s/sqrt(Hz).
    accel_noise_density : float
        Accelerometer white-noise density, m/s^2/sqrt(Hz).
    gyro_bias_rw : float
        Gyro bias random walk, rad/s^2/sqrt(Hz).
    accel_bias_rw : float
        Accelerometer bias random walk, m/s^3/sqrt(Hz).
    gyro_bias_init_std : float
        Turn-on gyro bias standard deviation per axis, rad/s.
    accel_bias_init_std : float
        Turn-on accelerometer bias standard deviation per axis, m/s^2.
    gps_rate_hz : float
        GNSS fix rate, Hz.
    gps_delay_s : float
        Receiver latency: a fix is delivered this long after its time of validity, s.
    gps_pos_std_h_m, gps_pos_std_v_m : float
        Horizontal (per axis) and vertical position noise standard deviation, m.
    gps_vel_std_m_s : float
        Velocity noise standard deviation per NED axis, m/s.
    baro_rate_hz : float
        Barometer rate, Hz.
    baro_alt_std_m : float
        Barometric altitude noise standard deviation, m.
    baro_drift_m_s : float
        Barometric altitude drift rate, m/s.
    mag_rate_hz : float
        Magnetometer rate, Hz.
    mag_std_gauss : float
        Magnetometer noise standard deviation per axis, gauss.
    """
    name: str
    imu_rate_hz: float = 250.0
    gyro_noise_density: float = 3.39e-4        # rad/s/sqrt(Hz)
    accel_noise_density: float = 4.0e-3       # m/s^2/sqrt(Hz)
    gyro_bias_rw: float = 3.88e-5             # rad/s^2/sqrt(Hz)
    accel_bias_rw: float = 6.0e-3 / 10        # m/s^3/sqrt(Hz)
    gyro_bias_init_std: float = 0.003         # rad/s (turn-on bias)
    accel_bias_init_std: float = 0.05         # m/s^2
    gps_rate_hz: float = 5.0
    gps_delay_s: float = 0.12
    gps_pos_std_h_m: float = 0.5
    gps_pos_std_v_m: float = 0.7
    gps_vel_std_m_s: float = 0.1
    baro_rate_hz: float = 50.0
    baro_alt_std_m: float = 0.1
    baro_drift_m_s: float = 0.0
    mag_rate_hz: float = 50.0
    mag_std_gauss: float = 0.005


PRESETS = {
    # PX4 Gazebo-classic: ADIS16448 IMU densities, 5 Hz GPS with 120 ms delay, 50 Hz baro and mag
    "px4_gazebo": SensorPreset("px4_gazebo"),
    # PX4 SIH per-sample sigmas with thrust on (noisier), jMAVSim-like GPS
    "px4_sih": SensorPreset("px4_sih", gyro_noise_density=0.03 / math.sqrt(250), accel_noise_density=0.5 / math.sqrt(250),
                            gps_rate_hz=8.0, gps_delay_s=0.2, gps_pos_std_h_m=0.5, gps_pos_std_v_m=1.0,
                            baro_alt_std_m=0.14, mag_std_gauss=0.02),
    # no noise, no delay: for debugging the controllers
    "ideal": SensorPreset("ideal", gyro_noise_density=0.0, accel_noise_density=0.0, gyro_bias_rw=0.0, accel_bias_rw=0.0,
                          gyro_bias_init_std=0.0, accel_bias_init_std=0.0, gps_delay_s=0.0, gps_pos_std_h_m=0.0,
                          gps_pos_std_v_m=0.0, gps_vel_std_m_s=0.0, baro_alt_std_m=0.0, mag_std_gauss=0.0),
}

# Earth magnetic field at home: 0.48 G, inclination 63 deg, declination 3 deg (NED).
MAG_STRENGTH_GAUSS = 0.48
MAG_INCLINATION_DEG = 63.0
MAG_DECLINATION_DEG = 3.0


def earth_field_ned(strength=MAG_STRENGTH_GAUSS, incl_deg=MAG_INCLINATION_DEG, decl_deg=MAG_DECLINATION_DEG):
    """Earth magnetic field vector from strength, inclination and declination.

    Parameters
    ----------
    strength : float
        Field strength, gauss.
    incl_deg : float
        Inclination (dip), deg, positive pointing down.
    decl_deg : float
        Declination, deg, east of true north.

    Returns
    -------
    tuple of 3 float
        Field, NED, gauss.
    """
    i, d = math.radians(incl_deg), math.radians(decl_deg)
    return (strength * math.cos(i) * math.cos(d), strength * math.cos(i) * math.sin(d), strength * math.sin(i))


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

    Attributes
    ----------
    gyro_bias, accel_bias : list of 3 float
        Current biases, FRD, rad/s and m/s^2.
    field_ned : tuple of 3 float
        Earth magnetic field, NED, gauss.
    failures : dict of str to str
        Sensor name (``"gps"``, ``"baro"``, ``"mag"``) -> ``"off"`` or ``"stuck"``.
    gps_offset_ned_m : tuple of 3 float
        Position offset added to GNSS fixes (glitch injection), NED, m.
    offsets : SensorOffsets or None
        Uncalibrated-sensor errors applied to the IMU and magnetometer samples
        (:mod:`sitl.sensor_offsets`); None (the default): none.
    utc_epoch_us : int
        UTC of simulation time 0, us since the Unix epoch (:data:`SIM_EPOCH_UTC_US`): GNSS fixes carry
        ``time_utc_us = utc_epoch_us + t_us`` (a fixed date, so a seed still reproduces a flight).
    """

    def __init__(self, preset: SensorPreset, noise: Noise, home_lla: tuple[float, float, float]):
        self.p = preset
        self.noise = noise
        self.home = home_lla
        self.dt_imu = 1.0 / preset.imu_rate_hz
        self.gyro_bias = [preset.gyro_bias_init_std * noise() for _ in range(3)]
        self.accel_bias = [preset.accel_bias_init_std * noise() for _ in range(3)]
        self.field_ned = earth_field_ned()
        self.gps_period_us = int(1e6 / preset.gps_rate_hz)
        self.baro_period_us = int(1e6 / preset.baro_rate_hz)
        self.mag_period_us = int(1e6 / preset.mag_rate_hz)
        self.gps_delay_us = int(preset.gps_delay_s * 1e6)
        self._next_gps = 0
        self._next_baro = 0
        self._next_mag = 0
        self._gps_queue: deque[GpsSample] = deque()
        self._baro_drift = 0.0
        self.failures: dict[str, str] = {}   # sensor -> "off" | "stuck"
        self._last: dict[str, object] = {}
        self.gps_offset_ned_m = (0.0, 0.0, 0.0)   # glitch injection
        self.offsets = None                        # sitl.sensor_offsets.SensorOffsets: uncalibrated errors (off)
        self.utc_epoch_us = SIM_EPOCH_UTC_US       # GNSS time of t_us = 0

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

    def imu(self, t_us: int, accel_frd, gyro_frd) -> ImuSample:
        """One IMU sample: truth plus bias (random walk) plus white noise.

        Parameters
        ----------
        t_us : int
            Current simulation time, us.
        accel_frd : sequence of 3 float
            True specific force, body FRD, m/s^2.
        gyro_frd : sequence of 3 float
            True body rate, FRD, rad/s.

        Returns
        -------
        ImuSample
        """
        p, dt = self.p, self.dt_imu
        sg = p.gyro_noise_density * math.sqrt(p.imu_rate_hz)
        sa = p.accel_noise_density * math.sqrt(p.imu_rate_hz)
        rwg = p.gyro_bias_rw * math.sqrt(dt)
        rwa = p.accel_bias_rw * math.sqrt(dt)
        gb, ab = self.gyro_bias, self.accel_bias
        # draw order as before: (gyro bias, accel bias) per axis, then accel noise xyz, then gyro noise xyz
        n = self.noise.take(12)
        for i in range(3):
            gb[i] += rwg * n[2 * i]
            ab[i] += rwa * n[2 * i + 1]
        s = ImuSample(t_us,
                      (accel_frd[0] + ab[0] + sa * n[6], accel_frd[1] + ab[1] + sa * n[7], accel_frd[2] + ab[2] + sa * n[8]),
                      (gyro_frd[0] + gb[0] + sg * n[9], gyro_frd[1] + gb[1] + sg * n[10], gyro_frd[2] + gb[2] + sg * n[11]))
        return s if self.offsets is None else self.offsets.imu(s)

    def gps(self, t_us: int, pos_ned, vel_ned) -> GpsSample | None:
        """Sample (at the GPS rate) and deliver the fix whose delay has elapsed, if any.

        Parameters
        ----------
        t_us : int
            Current simulation time, us.
        pos_ned : sequence of 3 float
            True position relative to home, NED, m.
        vel_ned : sequence of 3 float
            True velocity, NED, m/s.

        Returns
        -------
        GpsSample or None
            The delayed fix (``t_us`` = its time of validity), or None.
        """
        p, n = self.p, self.noise
        if t_us >= self._next_gps:
            self._next_gps = t_us + self.gps_period_us
            o = self.gps_offset_ned_m
            lat, lon, alt = ned_to_lla(pos_ned[0] + o[0] + p.gps_pos_std_h_m * n(),
                                       pos_ned[1] + o[1] + p.gps_pos_std_h_m * n(),
                                       pos_ned[2] + o[2] + p.gps_pos_std_v_m * n(), *self.home)
            sv = p.gps_vel_std_m_s
            s = GpsSample(t_us, lat, lon, alt, (vel_ned[0] + sv * n(), vel_ned[1] + sv * n(), vel_ned[2] + sv * n()),
                          eph_m=max(0.3, 1.5 * p.gps_pos_std_h_m), epv_m=max(0.4, 1.5 * p.gps_pos_std_v_m),
                          time_utc_us=self.utc_epoch_us + t_us)
            self._gps_queue.append(s)
        if self._gps_queue and t_us - self._gps_queue[0].t_us >= self.gps_delay_us:
            s = self._gps_queue.popleft()
            return self._apply_failure("gps", s, t_us)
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
            Altitude AMSL with drift and noise and the ISA pressure for it, or None.
        """
        if t_us < self._next_baro:
            return None
        self._next_baro = t_us + self.baro_period_us
        p = self.p
        self._baro_drift += p.baro_drift_m_s * self.baro_period_us * 1e-6
        alt = self.home[2] - pos_ned[2] + self._baro_drift + p.baro_alt_std_m * self.noise()
        s = BaroSample(t_us, pressure_from_alt(alt), alt)
        return self._apply_failure("baro", s, t_us)

    def mag(self, t_us: int, q_wxyz) -> MagSample | None:
        """A magnetometer sample if one is due.

        Parameters
        ----------
        t_us : int
            Current simulation time, us.
        q_wxyz : sequence of 4 float
            True attitude, body FRD -> NED.

        Returns
        -------
        MagSample or None
            Earth field rotated into body FRD plus noise, gauss, or None.
        """
        if t_us < self._next_mag:
            return None
        self._next_mag = t_us + self.mag_period_us
        from autopilot.frames import quat_rotate_inv
        b = quat_rotate_inv(q_wxyz, self.field_ned)
        sm = self.p.mag_std_gauss
        n = self.noise
        s = MagSample(t_us, (b[0] + sm * n(), b[1] + sm * n(), b[2] + sm * n()))
        if self.offsets is not None:
            s = self.offsets.mag(s)
        return self._apply_failure("mag", s, t_us)

    def _apply_failure(self, sensor: str, sample, t_us: int):
        mode = self.failures.get(sensor)
        if mode == "off":
            return None
        if mode == "stuck":
            last = self._last.get(sensor)
            return replace(last, t_us=t_us) if last is not None else None
        self._last[sensor] = sample
        return sample


__all__ = ["PRESETS", "SensorPreset", "Sensors", "earth_field_ned", "alt_from_pressure"]
