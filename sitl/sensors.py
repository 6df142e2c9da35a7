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
    i, d = math.radians(incl_deg), math.radians(decl_deg)
    return (strength * math.cos(i) * math.cos(d), strength * math.cos(i) * math.sin(d), strength * math.sin(i))


class Sensors:
    """Produces sensor samples from the true state.  Failure injection: off / stuck per sensor."""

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

    def inject(self, sensor: str, mode: str | None) -> None:
        if mode is None or mode == "ok":
            self.failures.pop(sensor, None)
        else:
            self.failures[sensor] = mode

    def imu(self, t_us: int, accel_frd, gyro_frd) -> ImuSample:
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
        return ImuSample(t_us,
                         (accel_frd[0] + ab[0] + sa * n[6], accel_frd[1] + ab[1] + sa * n[7], accel_frd[2] + ab[2] + sa * n[8]),
                         (gyro_frd[0] + gb[0] + sg * n[9], gyro_frd[1] + gb[1] + sg * n[10], gyro_frd[2] + gb[2] + sg * n[11]))

    def gps(self, t_us: int, pos_ned, vel_ned) -> GpsSample | None:
        """Sample (at the GPS rate) and deliver the fix whose delay has elapsed, if any."""
        p, n = self.p, self.noise
        if t_us >= self._next_gps:
            self._next_gps = t_us + self.gps_period_us
            o = self.gps_offset_ned_m
            lat, lon, alt = ned_to_lla(pos_ned[0] + o[0] + p.gps_pos_std_h_m * n(),
                                       pos_ned[1] + o[1] + p.gps_pos_std_h_m * n(),
                                       pos_ned[2] + o[2] + p.gps_pos_std_v_m * n(), *self.home)
            sv = p.gps_vel_std_m_s
            s = GpsSample(t_us, lat, lon, alt, (vel_ned[0] + sv * n(), vel_ned[1] + sv * n(), vel_ned[2] + sv * n()),
                          eph_m=max(0.3, 1.5 * p.gps_pos_std_h_m), epv_m=max(0.4, 1.5 * p.gps_pos_std_v_m))
            self._gps_queue.append(s)
        if self._gps_queue and t_us - self._gps_queue[0].t_us >= self.gps_delay_us:
            s = self._gps_queue.popleft()
            return self._apply_failure("gps", s, t_us)
        return None

    def baro(self, t_us: int, pos_ned) -> BaroSample | None:
        if t_us < self._next_baro:
            return None
        self._next_baro = t_us + self.baro_period_us
        p = self.p
        self._baro_drift += p.baro_drift_m_s * self.baro_period_us * 1e-6
        alt = self.home[2] - pos_ned[2] + self._baro_drift + p.baro_alt_std_m * self.noise()
        s = BaroSample(t_us, pressure_from_alt(alt), alt)
        return self._apply_failure("baro", s, t_us)

    def mag(self, t_us: int, q_wxyz) -> MagSample | None:
        if t_us < self._next_mag:
            return None
        self._next_mag = t_us + self.mag_period_us
        from autopilot.frames import quat_rotate_inv
        b = quat_rotate_inv(q_wxyz, self.field_ned)
        sm = self.p.mag_std_gauss
        n = self.noise
        s = MagSample(t_us, (b[0] + sm * n(), b[1] + sm * n(), b[2] + sm * n()))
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
