"""What the simulated world of one vehicle is built from: :class:`SimConfig` (re-exported by :mod:`sitl.lockstep`).

Moved verbatim out of :mod:`sitl.lockstep` to keep each file short; ``from sitl.lockstep import SimConfig`` still works.
"""
from __future__ import annotations

from dataclasses import dataclass

from .environment import WindConfig


@dataclass(frozen=True)
class SimConfig:
    """What the simulated world is built from (one vehicle).

    Attributes
    ----------
    airframe : str
        A shipped airframe name (``autopilot/airframes/<name>.toml``) or a path to an airframe file.
    home_lla : tuple of 3 float
        Home (lat deg, lon deg, WGS-84; alt AMSL m): the origin of the simulator's local NED frame.
    seed : int
        Seed of the random generator behind sensor noise and wind gusts (same seed, same flight).
    sensor_preset : str
        A key of :data:`sitl.sensors.PRESETS` (``"px4_gazebo"``, ``"px4_sih"``, ``"ideal"``).
    wind : WindConfig
        Mean wind (NED, m/s) and gusts.
    physics_hz : int
        Physics integration rate, Hz (a multiple of ``control_hz``).
    control_hz : int
        Control rate, Hz: one :meth:`Simulation.sample_sensors` / :meth:`Simulation.actuate` /
        :meth:`Simulation.advance` cycle per control period.
    spawn_ned_m : tuple of 3 float
        Initial position, local NED about home, m.
    spawn_yaw_rad : float
        Initial heading, rad, clockwise from north (level, at rest, rotors stopped).
    vehicle_radius_m : float
        Radius of the sphere around the vehicle's centre that may not touch an obstacle, m.
    sensor_offsets : bool
        Uncalibrated sensors: gyro/accel/mag offsets, accel scale, IMU tilt fixed per seed
        (:mod:`sitl.sensor_offsets`); off by default (calibrated sensors, as before).
    """
    airframe: str = "hexa_x"
    home_lla: tuple[float, float, float] = (47.397742, 8.545594, 488.0)
    seed: int = 1
    sensor_preset: str = "px4_gazebo"
    wind: WindConfig = WindConfig()
    physics_hz: int = 1000
    control_hz: int = 250
    spawn_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    spawn_yaw_rad: float = 0.0
    vehicle_radius_m: float = 0.3
    sensor_offsets: bool = False


__all__ = ["SimConfig"]
