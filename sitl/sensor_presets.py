"""Sensor presets: the noise, bias, vibration, rate and delay figures of a simulated sensor suite.

``PRESETS`` is what ``python -m sitl --sensors`` and ``SimConfig.sensor_preset`` choose from; the models
that use the figures are :class:`sitl.sensors.Sensors` and :mod:`sitl.sensor_models`.  Sources:
``shared/design/anchors.md`` Part 1 §2.2 and Part 2 §B, PX4-SITL_gazebo-classic's GPS, barometer,
magnetometer and IMU plugins, PX4's ``sensor_gps_sim`` and SIH.
"""
from __future__ import annotations

import math
from dataclasses import dataclass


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
    vib_accel_m_s2 : tuple of 2 float
        Rotor vibration amplitude per rotor at the airframe's maximum rotor speed (in the rotor plane,
        axial), m/s^2; it scales with the rotor speed squared.
    vib_gyro_rad_s : tuple of 2 float
        Rotor vibration amplitude of the angular rate (roll/pitch, yaw) per rotor at maximum speed, rad/s.
    gps_rate_hz : float
        GNSS fix rate, Hz.
    gps_delay_s : float
        Receiver latency: a fix is delivered this long after its time of validity, s.
    gps_pos_std_h_m, gps_pos_std_v_m : float
        White position noise, horizontal (per axis) and vertical standard deviation, m.
    gps_rw_std_h_m, gps_rw_std_v_m : float
        Correlated (Gauss-Markov) position error, stationary standard deviation per horizontal axis and
        vertical, m.
    gps_rw_tau_s : float
        Correlation time of that error, s (Gazebo: 60 s).
    gps_vel_std_m_s, gps_vel_std_v_m_s : float
        Velocity noise standard deviation per horizontal axis and vertical, m/s.
    baro_rate_hz : float
        Barometer rate, Hz.
    baro_alt_std_m : float
        Barometric altitude white noise standard deviation, m (1 Pa is about 0.085 m).
    baro_drift_m_s : float
        Deterministic barometric altitude drift rate, m/s (Gazebo ``baroDriftPaPerSec``).
    baro_rw_std_m, baro_rw_tau_s : float
        Correlated barometric offset (thermal drift): stationary standard deviation, m, and correlation
        time, s.
    mag_rate_hz : float
        Magnetometer rate, Hz.
    mag_std_gauss : float
        Magnetometer noise standard deviation per axis, gauss.
    mag_bias_init_std_gauss : float
        Turn-on (residual hard-iron) bias standard deviation per axis, gauss.
    mag_bias_rw_gauss : float
        Bias random walk (Gazebo ``randomWalk``), gauss/sqrt(s).
    mag_bias_tau_s : float
        Bias correlation time (Gazebo ``biasCorrelationTime``), s.
    """
    name: str
    imu_rate_hz: float = 250.0
    gyro_noise_density: float = 3.39e-4        # rad/s/sqrt(Hz)
    accel_noise_density: float = 4.0e-3       # m/s^2/sqrt(Hz)
    gyro_bias_rw: float = 3.88e-5             # rad/s^2/sqrt(Hz)
    accel_bias_rw: float = 6.0e-3 / 10        # m/s^3/sqrt(Hz)
    gyro_bias_init_std: float = 0.003         # rad/s (turn-on bias)
    accel_bias_init_std: float = 0.05         # m/s^2
    vib_accel_m_s2: tuple = (0.5, 0.3)
    vib_gyro_rad_s: tuple = (0.01, 0.005)
    gps_rate_hz: float = 5.0
    gps_delay_s: float = 0.12
    gps_pos_std_h_m: float = 0.05
    gps_pos_std_v_m: float = 0.1
    gps_rw_std_h_m: float = 0.1               # a decimetre-level single-frequency receiver with SBAS: sized so
    gps_rw_std_v_m: float = 0.2               # PX4's own truth-judged tolerances (0.3 m goto) hold, as in Gazebo
    gps_rw_tau_s: float = 60.0
    gps_vel_std_m_s: float = 0.05
    gps_vel_std_v_m_s: float = 0.08
    baro_rate_hz: float = 50.0
    baro_alt_std_m: float = 0.085
    baro_drift_m_s: float = 0.0
    baro_rw_std_m: float = 0.15               # thermal offset over minutes
    baro_rw_tau_s: float = 300.0
    mag_rate_hz: float = 50.0
    mag_std_gauss: float = 4e-4 * math.sqrt(50.0)
    mag_bias_init_std_gauss: float = 0.005
    mag_bias_rw_gauss: float = 6.4e-6
    mag_bias_tau_s: float = 600.0

    @property
    def gps_eph_m(self) -> float:
        """1-sigma horizontal position error per axis the receiver reports (correlated + white), m."""
        return math.hypot(self.gps_rw_std_h_m, self.gps_pos_std_h_m)

    @property
    def gps_epv_m(self) -> float:
        """1-sigma vertical position error the receiver reports (correlated + white), m."""
        return math.hypot(self.gps_rw_std_v_m, self.gps_pos_std_v_m)


PRESETS = {
    # PX4 Gazebo-classic: ADIS16448 IMU densities, 5 Hz GPS with 120 ms delay and a 60 s correlated error,
    # 50 Hz baro (1 Pa) and mag (Gazebo's noise density and bias random walk)
    "px4_gazebo": SensorPreset("px4_gazebo"),
    # PX4 SIH per-sample sigmas with thrust on (noisier; they stand for the vibration), GNSS as PX4's
    # sensor_gps_sim (8 Hz, white noise only), jMAVSim's 200 ms latency
    "px4_sih": SensorPreset("px4_sih", gyro_noise_density=0.03 / math.sqrt(250), accel_noise_density=0.5 / math.sqrt(250),
                            vib_accel_m_s2=(0.0, 0.0), vib_gyro_rad_s=(0.0, 0.0),
                            gps_rate_hz=8.0, gps_delay_s=0.2, gps_pos_std_h_m=0.2, gps_pos_std_v_m=0.3,
                            gps_rw_std_h_m=0.0, gps_rw_std_v_m=0.0, gps_vel_std_m_s=0.06, gps_vel_std_v_m_s=0.158,
                            baro_alt_std_m=0.14, baro_rw_std_m=0.0, mag_std_gauss=0.02, mag_bias_init_std_gauss=0.0,
                            mag_bias_rw_gauss=0.0),
    # no noise, no bias, no vibration, no delay: for debugging the controllers
    "ideal": SensorPreset("ideal", gyro_noise_density=0.0, accel_noise_density=0.0, gyro_bias_rw=0.0, accel_bias_rw=0.0,
                          gyro_bias_init_std=0.0, accel_bias_init_std=0.0, vib_accel_m_s2=(0.0, 0.0),
                          vib_gyro_rad_s=(0.0, 0.0), gps_delay_s=0.0, gps_pos_std_h_m=0.0, gps_pos_std_v_m=0.0,
                          gps_rw_std_h_m=0.0, gps_rw_std_v_m=0.0, gps_vel_std_m_s=0.0, gps_vel_std_v_m_s=0.0,
                          baro_alt_std_m=0.0, baro_rw_std_m=0.0, mag_std_gauss=0.0, mag_bias_init_std_gauss=0.0,
                          mag_bias_rw_gauss=0.0),
}
