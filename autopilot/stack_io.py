"""The flight stack's typed boundary: what goes in each tick, what commands look like, what comes out.

Everything outside the core (MAVLink link, zenoh bus, logs, the simulator composition, tests) talks to
:class:`~autopilot.flight_stack.FlightStack` through these values only:

* :class:`StackInput` -- once per control tick: the sensor frame, the power reading, the simulator's
  crash report and (only for ``--truth-control`` comparisons) the true state.
* commands (:class:`Arm`, :class:`SetMode`, :class:`Takeoff`, ... :class:`SetMission`) -- handed to
  :meth:`FlightStack.command`, which answers a :class:`CommandResult` (a MAV_RESULT and a text for
  the pilot) at once, as PX4's commander answers a vehicle_command;
* :class:`OffboardSetpoint`, :class:`ManualControl`, :class:`LinkState` -- the
  latest value of each is kept by the stack until replaced;
* :class:`FlightStatus` -- the frozen result of every step (and of every command): mode, arming,
  estimate, setpoints, health inputs, failsafe, mission progress, events.

Status values are ``typing.NamedTuple`` s: immutable, typed and cheap to build at 250 Hz.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

from autopilot.messages import (BaroSample, BatteryStatus, EstimatorStatus, GpsSample, ImuSample, MagSample,
                                SensorFrame, StatusText, TrajectorySetpoint, VehicleState)

NAN = float("nan")


# ------------------------------------------------------------------------------------------------ inputs
@dataclass(frozen=True, slots=True)
class StackInput:
    """What the flight stack receives every control tick.

    Parameters
    ----------
    sensors : SensorFrame
        The IMU sample of this tick and whichever GPS/baro/mag samples arrived (None otherwise).
    voltage_v : float
        Battery voltage, V (NaN: no battery reading this tick).
    current_a : float
        Battery current, A (NaN: none).
    crash_reported : bool
        The simulator reports a crash (ground truth; the stack disarms and reports it).
    truth : VehicleState or None
        The true state, used only when the stack was built with ``truth_control=True``.
    """
    sensors: SensorFrame
    voltage_v: float = NAN
    current_a: float = NAN
    crash_reported: bool = False
    truth: VehicleState | None = None


@dataclass(frozen=True, slots=True)
class OffboardSetpoint:
    """An offboard setpoint (SET_POSITION_TARGET_*, SET_ATTITUDE_TARGET, or fmu/in/trajectory_setpoint).

    Parameters
    ----------
    t_us : int
        Vehicle time of receipt, us.
    traj : TrajectorySetpoint or None
        Position/velocity/acceleration/yaw setpoint, NED (NaN fields not controlled).
    att_q : tuple of 4 float or None
        Attitude setpoint quaternion [w, x, y, z] (body FRD to NED).
    body_rate : tuple of 3 float or None
        Body rate setpoint, FRD, rad/s (used when ``att_q`` is None).
    thrust : float
        Collective thrust, normalised 0..1 (NaN: hover thrust).
    yaw_body_frame : bool
        Yaw given relative to the current heading.
    """
    t_us: int
    traj: TrajectorySetpoint | None = None
    att_q: tuple | None = None
    body_rate: tuple | None = None
    thrust: float = NAN
    yaw_body_frame: bool = False


@dataclass(frozen=True, slots=True)
class ManualControl:
    """MANUAL_CONTROL sticks, normalised.

    Parameters
    ----------
    t_us : int
        Vehicle time the sticks were received, us.
    x, y : float
        Pitch and roll sticks in [-1, 1] (forward, right positive).
    z : float
        Throttle in [0, 1] (0.5 centred).
    r : float
        Yaw stick in [-1, 1] (clockwise positive).
    """
    t_us: int
    x: float
    y: float
    z: float
    r: float


@dataclass(frozen=True, slots=True)
class LinkState:
    """Link liveness as the shell measured it (sim time with a wall-time floor).

    Parameters
    ----------
    gcs_link_lost : bool
        No ground-station heartbeat for COM_DL_LOSS_T.
    offboard_lost : bool
        No offboard setpoint for COM_OF_LOSS_T.
    """
    gcs_link_lost: bool = False
    offboard_lost: bool = True


# ------------------------------------------------------------------------------------------------ commands
@dataclass(frozen=True, slots=True)
class Arm:
    """Arm (MAV_CMD_COMPONENT_ARM_DISARM p1=1); ``force`` skips the pre-arm checks (p2=21196)."""
    force: bool = False


@dataclass(frozen=True, slots=True)
class Disarm:
    """Disarm; ``force`` also in the air (flight termination uses ``reason``)."""
    force: bool = False
    reason: str = ""


@dataclass(frozen=True, slots=True)
class SetMode:
    """Switch to a flight mode (``mode`` a :class:`~autopilot.modes.mode_table.Mode`, None = unknown)."""
    mode: object


@dataclass(frozen=True, slots=True)
class Takeoff:
    """MAV_CMD_NAV_TAKEOFF: ``alt_amsl_m`` target altitude AMSL, m (NaN: MIS_TAKEOFF_ALT above home)."""
    alt_amsl_m: float = NAN


@dataclass(frozen=True, slots=True)
class Land:
    """Switch to LAND."""


@dataclass(frozen=True, slots=True)
class ReturnToLaunch:
    """Switch to RTL."""


@dataclass(frozen=True, slots=True)
class Reposition:
    """MAV_CMD_DO_REPOSITION: NaN fields keep the current value; all NaN = hold here.

    Parameters
    ----------
    lat_deg, lon_deg : float
        Target, WGS-84 degrees.
    alt_amsl_m : float
        Target altitude AMSL, m.
    yaw_rad : float
        Heading at the target, rad (NaN: unchanged).
    speed_m_s : float
        Ground speed, m/s (NaN: cruise).
    """
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    yaw_rad: float = NAN
    speed_m_s: float = NAN


@dataclass(frozen=True, slots=True)
class ChangeSpeed:
    """MAV_CMD_DO_CHANGE_SPEED: ground speed, m/s (<= 0: back to the default)."""
    speed_m_s: float


@dataclass(frozen=True, slots=True)
class SetHome:
    """MAV_CMD_DO_SET_HOME: here (``use_current``) or at the given WGS-84 position / AMSL altitude."""
    use_current: bool
    lat_deg: float = NAN
    lon_deg: float = NAN
    alt_amsl_m: float = NAN


@dataclass(frozen=True, slots=True)
class MissionStart:
    """MAV_CMD_MISSION_START from item ``first`` (-1: the current item)."""
    first: int = -1


@dataclass(frozen=True, slots=True)
class SetMission:
    """A newly accepted mission plan (``items`` MISSION_ITEM_INT-like values) and its version."""
    items: tuple
    version: int
    current_seq: int = 0


@dataclass(frozen=True, slots=True)
class SetMissionCurrent:
    """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT: continue the mission at item ``seq``."""
    seq: int


class CommandResult(NamedTuple):
    """The stack's answer to a command: a MAV_RESULT value and a text for the pilot ('' = none)."""
    result: int
    text: str = ""


# ------------------------------------------------------------------------------------------------ status
class SensorSnapshot(NamedTuple):
    """The newest sample of each sensor the stack has received, with its arrival time (us)."""
    imu: ImuSample | None
    gps: GpsSample | None
    baro: BaroSample | None
    mag: MagSample | None
    gps_t_us: int
    baro_t_us: int
    mag_t_us: int


class SensorHealth(NamedTuple):
    """Present-and-healthy flags from the samples actually received (SYS_STATUS bits)."""
    gyro: bool
    accel: bool
    mag: bool
    baro: bool
    gps: bool


def sensor_health(s: SensorSnapshot, t_us: int) -> SensorHealth:
    """Sensor health at time ``t_us`` (us): fresh samples (mag/baro 0.5 s, GPS 1 s with a 3D fix), a finite IMU.

    Parameters
    ----------
    s : SensorSnapshot
        The newest samples and their arrival times.
    t_us : int
        The time the health is judged at, us.

    Returns
    -------
    SensorHealth
    """
    imu = s.imu
    imu_ok = imu is not None and all(v == v and abs(v) < 1e3 for v in imu.accel_frd_m_s2 + imu.gyro_frd_rad_s)
    return SensorHealth(imu_ok, imu_ok, t_us - s.mag_t_us < 500_000, t_us - s.baro_t_us < 500_000,
                        t_us - s.gps_t_us < 1_000_000 and s.gps is not None and s.gps.fix_type >= 3)


class NavStatus(NamedTuple):
    """Navigator progress: mission item, MISSION_STATE, plan length, takeoff/landing phases."""
    mission_cur: int
    mission_state: int
    mission_count: int
    taking_off: bool
    landing: bool
    mission_version: int


class EstimateVariance(NamedTuple):
    """Diagonal of the estimate's covariance: position (m^2), velocity (m^2/s^2), attitude (rad^2), NED."""
    pos_ned_m2: tuple
    vel_ned_m2_s2: tuple
    att_rad2: tuple


class FlightStatus(NamedTuple):
    """What the flight stack reports after each step (and after each command): one frozen value.

    Telemetry, the zenoh bus, logs and the link read this, never the stack's members.
    """
    t_us: int
    armed: bool
    mode: object                  # autopilot.modes Mode
    mode_version: int
    landed: bool
    in_takeoff: bool
    took_off: bool
    crashed: bool
    failsafe: object              # the active failsafe (falsy when none)
    prearm_ok: bool
    prearm_reason: str
    t_armed_us: int
    home: object                  # autopilot.modes Home, or None
    home_version: int
    state: VehicleState | None    # the estimate the stack flies on (truth with --truth-control)
    origin_lla: tuple | None      # local NED frame origin (lat deg, lon deg, alt AMSL m)
    estimator: EstimatorStatus | None    # None when flying on truth
    variance: EstimateVariance | None
    estimator_source: int
    sensors: SensorSnapshot
    battery: BatteryStatus
    battery_warning: int
    thrust_norm: float
    att_sp_q: tuple
    rate_sp_frd_rad_s: tuple
    traj_sp: tuple | None         # (pos_ned_m, vel_ned_m_s, acc_ned_m_s2, yaw_rad) of the last position step
    motors: tuple
    nav: NavStatus
    events: tuple                 # StatusText raised since the previous status
    reached: tuple                # mission items reached since the previous status (seq)


__all__ = ["StackInput", "OffboardSetpoint", "ManualControl", "LinkState", "Arm", "Disarm", "SetMode", "Takeoff", "Land",
           "ReturnToLaunch", "Reposition", "ChangeSpeed", "SetHome", "MissionStart", "SetMission",
           "SetMissionCurrent", "CommandResult", "SensorSnapshot", "SensorHealth", "sensor_health", "NavStatus",
           "EstimateVariance", "FlightStatus", "StatusText"]
