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

from autopilot.calibration.types import CalibrationKind, CalibrationStatus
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
    """Arm (MAV_CMD_COMPONENT_ARM_DISARM p1=1).

    Attributes
    ----------
    force : bool
        Skip the pre-arm checks (MAVLink p2=21196).
    """
    force: bool = False


@dataclass(frozen=True, slots=True)
class Disarm:
    """Disarm (MAV_CMD_COMPONENT_ARM_DISARM p1=0, or flight termination).

    Attributes
    ----------
    force : bool
        Disarm also in the air (MAVLink p2=21196; flight termination).
    reason : str
        Why, for the pilot's status text ('' = none given).
    """
    force: bool = False
    reason: str = ""


@dataclass(frozen=True, slots=True)
class SetMode:
    """Switch to a flight mode (MAV_CMD_DO_SET_MODE, SET_MODE).

    Attributes
    ----------
    mode : Mode or None
        The target :class:`~autopilot.modes.mode_table.Mode`; None = a mode the link could not map.
    """
    mode: object


@dataclass(frozen=True, slots=True)
class Takeoff:
    """MAV_CMD_NAV_TAKEOFF.

    Attributes
    ----------
    alt_amsl_m : float
        Target altitude above mean sea level, m (NaN: MIS_TAKEOFF_ALT above home).
    """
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
class Orbit:
    """MAV_CMD_DO_ORBIT (NaN fields: not given; see :class:`~autopilot.modes.navigator.orbit.OrbitRequest`).

    Parameters
    ----------
    radius_m : float
        Radius, m; positive clockwise, negative counter-clockwise seen from above.
    speed_m_s : float
        Tangential speed, m/s.
    yaw_behaviour : int
        ORBIT_YAW_BEHAVIOUR (0 front to the centre, 1 initial heading, 2 uncontrolled, 3 tangent, 4 RC;
        -1: keep).
    lat_deg, lon_deg : float
        Centre, WGS-84 deg (NaN: the current position, or the current centre when orbiting).
    alt_amsl_m : float
        Altitude, m AMSL (NaN: keep).
    """
    radius_m: float = NAN
    speed_m_s: float = NAN
    yaw_behaviour: int = -1
    lat_deg: float = NAN
    lon_deg: float = NAN
    alt_amsl_m: float = NAN


@dataclass(frozen=True, slots=True)
class FollowTarget:
    """A FOLLOW_TARGET report for FOLLOW_ME (MAVSDK ``follow_me.set_target_location``).

    Parameters
    ----------
    lat_deg, lon_deg : float
        Target position, WGS-84 deg.
    alt_amsl_m : float
        Target altitude, m AMSL.
    vel_ned_m_s : tuple of 3 float
        Target velocity, NED, m/s (NaN: unknown).
    """
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    vel_ned_m_s: tuple = (NAN, NAN, NAN)


@dataclass(frozen=True, slots=True)
class ChangeSpeed:
    """MAV_CMD_DO_CHANGE_SPEED.

    Attributes
    ----------
    speed_m_s : float
        New ground speed, m/s (<= 0: back to the default cruise speed).
    """
    speed_m_s: float


@dataclass(frozen=True, slots=True)
class SetHome:
    """MAV_CMD_DO_SET_HOME: here, or at a given position.

    Attributes
    ----------
    use_current : bool
        Set home at the vehicle's current position (the coordinates are then ignored).
    lat_deg, lon_deg : float
        New home, WGS-84 degrees (used when ``use_current`` is False).
    alt_amsl_m : float
        New home altitude above mean sea level, m.
    """
    use_current: bool
    lat_deg: float = NAN
    lon_deg: float = NAN
    alt_amsl_m: float = NAN


@dataclass(frozen=True, slots=True)
class MissionStart:
    """MAV_CMD_MISSION_START.

    Attributes
    ----------
    first : int
        Sequence number of the item to start from (-1: the current item).
    """
    first: int = -1


@dataclass(frozen=True, slots=True)
class SetMission:
    """A newly accepted mission plan (from the MAVLink mission protocol) for the navigator.

    Attributes
    ----------
    items : tuple of MissionItem
        The plan, in sequence order (MISSION_ITEM_INT-like values,
        :class:`~autopilot.mavlink.mission_protocol.MissionItem`).
    version : int
        Version of the plan (changes with every accepted upload or clear).
    current_seq : int
        Item to continue at after the upload (0: the first).
    """
    items: tuple
    version: int
    current_seq: int = 0


@dataclass(frozen=True, slots=True)
class SetRally:
    """A newly accepted rally plan (MISSION_TYPE_RALLY) for RTL.

    Attributes
    ----------
    items : tuple of MissionItem
        The rally points (MAV_CMD_NAV_RALLY_POINT items, MISSION_ITEM_INT-like values), in sequence order.
    version : int
        Version of the plan (changes with every accepted upload or clear).
    """
    items: tuple
    version: int


@dataclass(frozen=True, slots=True)
class SetFence:
    """A newly accepted geofence plan (MAV_MISSION_TYPE_FENCE, from the MAVLink mission protocol).

    Attributes
    ----------
    items : tuple of MissionItem
        The fence items in sequence order (polygon vertices, circles, return point;
        :class:`~autopilot.mavlink.mission_protocol.MissionItem`).
    version : int
        Version of the fence plan (changes with every accepted upload or clear).
    """
    items: tuple
    version: int


@dataclass(frozen=True, slots=True)
class SetMissionCurrent:
    """MISSION_SET_CURRENT / MAV_CMD_DO_SET_MISSION_CURRENT.

    Attributes
    ----------
    seq : int
        Sequence number of the item to continue the mission at.
    """
    seq: int


@dataclass(frozen=True, slots=True)
class StartCalibration:
    """MAV_CMD_PREFLIGHT_CALIBRATION: start a sensor calibration (accepted only while disarmed and idle).

    Attributes
    ----------
    kind : CalibrationKind
        Gyro (p1=1), magnetometer (p2=1), accelerometer (p5=1) or level horizon (p5=2).
    """
    kind: CalibrationKind


@dataclass(frozen=True, slots=True)
class CancelCalibration:
    """MAV_CMD_PREFLIGHT_CALIBRATION with every parameter 0: cancel the running calibration."""


@dataclass(frozen=True, slots=True)
class Reboot:
    """MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN p1=1: restart the flight stack, parameters kept (denied while armed).

    The stack only answers it; the shell that owns the stack rebuilds it after the ACK has gone out.
    """


class CommandResult(NamedTuple):
    """The stack's answer to a command.

    Attributes
    ----------
    result : int
        A MAV_RESULT value (:class:`~autopilot.mav_enums.MavResult`).
    text : str
        A text for the pilot ('' = none), e.g. why a command was denied.
    """
    result: int
    text: str = ""


# ------------------------------------------------------------------------------------------------ status
class SensorSnapshot(NamedTuple):
    """The newest sample of each sensor the stack has received, with its arrival time.

    Attributes
    ----------
    imu : ImuSample or None
        IMU sample of the last tick (None before the first tick).
    gps, baro, mag : GpsSample, BaroSample, MagSample or None
        Newest GPS, barometer and magnetometer samples (None until one arrived).
    gps_t_us, baro_t_us, mag_t_us : int
        Vehicle time each of them arrived, us (a large negative number until one arrived).
    """
    imu: ImuSample | None
    gps: GpsSample | None
    baro: BaroSample | None
    mag: MagSample | None
    gps_t_us: int
    baro_t_us: int
    mag_t_us: int


class SensorHealth(NamedTuple):
    """Present-and-healthy flags from the samples actually received (SYS_STATUS bits).

    Attributes
    ----------
    gyro, accel : bool
        The IMU sample is present and finite (both from the same check).
    mag, baro : bool
        A magnetometer / barometer sample arrived in the last 0.5 s.
    gps : bool
        A GPS sample with a 3D fix (or better) arrived in the last 1 s.
    """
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
    """Navigator progress.

    Attributes
    ----------
    mission_cur : int
        Sequence number of the current mission item.
    mission_state : int
        MISSION_STATE value (:class:`~autopilot.mav_enums.MissionState`).
    mission_count : int
        Number of items in the plan.
    taking_off : bool
        In TAKEOFF mode, or in MISSION mode during the takeoff phase.
    landing : bool
        The navigator's last output is a landing (descending to touchdown).
    mission_version : int
        Version of the plan the navigator flies (-1: none set yet).
    """
    mission_cur: int
    mission_state: int
    mission_count: int
    taking_off: bool
    landing: bool
    mission_version: int


class EstimateVariance(NamedTuple):
    """Diagonal of the estimate's covariance.

    Attributes
    ----------
    pos_ned_m2 : tuple of 3 float
        Position error variances, NED, m^2.
    vel_ned_m2_s2 : tuple of 3 float
        Velocity error variances, NED, m^2/s^2.
    att_rad2 : tuple of 3 float
        Attitude error variances about the NED axes, rad^2.
    """
    pos_ned_m2: tuple
    vel_ned_m2_s2: tuple
    att_rad2: tuple


class FlightStatus(NamedTuple):
    """What the flight stack reports after each step (and after each command): one frozen value.

    Telemetry, the zenoh bus, logs and the link read this, never the stack's members.

    Attributes
    ----------
    t_us : int
        Vehicle time of the step, us.
    armed : bool
        Motors armed.
    mode : Mode
        Current flight mode (:class:`~autopilot.modes.mode_table.Mode`).
    mode_version : int
        Number of mode changes since boot (changes whenever ``mode`` is entered anew).
    landed : bool
        The land detector's verdict: on the ground.
    in_takeoff : bool
        The commander's takeoff is in progress.
    took_off : bool
        Has been airborne since the last arming.
    crashed : bool
        A crash was reported (latched).
    failsafe : FailsafeReason or None
        The active failsafe (:class:`~autopilot.modes.failsafe.FailsafeReason`), None when none.
    prearm_ok : bool
        The last pre-arm check passed.
    prearm_reason : str
        Why the pre-arm check failed ('' when it passed).
    t_armed_us : int
        Vehicle time of the last arming, us.
    home : Home or None
        Home position (:class:`~autopilot.modes.home.Home`; WGS-84 deg, AMSL m, local NED m), None
        before it is set.
    home_version : int
        Number of home changes since boot.
    state : VehicleState or None
        The state the stack flies on: the estimate, or the truth with ``truth_control`` (position and
        velocity NED relative to ``origin_lla``, m and m/s; attitude body FRD -> NED); None before the
        first step.
    origin_lla : tuple of 3 float or None
        Local NED frame origin (lat deg, lon deg, alt AMSL m), None before it is known.
    estimator : EstimatorStatus or None
        The estimator's status (flags, test ratios, accuracies in m); None when flying on truth.
    variance : EstimateVariance or None
        Diagonal of the estimate's covariance (NED; m^2, m^2/s^2, rad^2); None on truth or when the
        estimator cannot give it.
    estimator_source : int
        ``source`` of the estimator (0 onboard EKF, 2 external localizer; 0 without an estimator).
    sensors : SensorSnapshot
        Newest sensor samples and their arrival times, us.
    battery : BatteryStatus
        Battery estimate (V, A, remaining fraction, mAh).
    battery_warning : int
        Latched battery warning level: 0 none, 1 low, 2 critical, 3 emergency.
    thrust_norm : float
        Collective thrust command, normalised 0..1.
    att_sp_q : tuple of 4 float
        Attitude setpoint quaternion ``(w, x, y, z)``, body FRD -> NED.
    rate_sp_frd_rad_s : tuple of 3 float
        Body rate setpoint, FRD, rad/s.
    traj_sp : tuple or None
        ``(pos_ned_m, vel_ned_m_s, acc_ned_m_s2, yaw_rad)`` given to the position controller at its last
        step (NED, m, m/s, m/s^2, rad; NaN = not controlled); None before the first.
    motors : tuple of float
        Motor outputs, normalised 0..1, one per rotor in airframe order.
    nav : NavStatus
        Navigator progress (mission item, mission state, takeoff/landing).
    events : tuple of StatusText
        Status texts for the pilot raised since the previous step.
    reached : tuple of int
        Sequence numbers of the mission items reached since the previous step.
    calibration : CalibrationStatus or None
        The running sensor calibration (kind, progress, the side it waits for), None when none runs.
    manual_sticks : tuple of 4 float or None
        The latest MANUAL_CONTROL sticks ``(x, y, z, r)``: pitch and roll in [-1, 1], throttle in
        [0, 1], yaw in [-1, 1] (:class:`ManualControl`); None until sticks were received.
    manual_t_us : int
        Vehicle time the latest sticks were received, us (-1: never).
    geofence_breached : bool
        The geofence is breached or a breach is predicted, and ``GF_ACTION`` is not 0 (SYS_STATUS health).
    manual : ManualControlStatus or None
        Stick input (:class:`~autopilot.control.manual_input.ManualControlStatus`: expected, present, lost, the
        sticks flown on).
    orbit : OrbitStatus or None
        ORBIT's radius (m, signed), centre (WGS-84 deg, m AMSL) and yaw behaviour while orbiting
        (:class:`~autopilot.modes.navigator.orbit.OrbitStatus`), None otherwise.
    hover_thrust : HoverThrustStatus or None
        PX4's ``hover_thrust_estimate`` (:class:`~autopilot.control.hover_thrust.HoverThrustStatus`): estimate,
        variance, innovation, validity; NaN fields while not estimating.
    motor_failure_mask : int
        Motors the failure detector reports failed (bit i = rotor index i, 0-based; PX4
        ``failure_detector_status.motor_failure_mask``); 0 = none.
    ground_contact, maybe_landed : bool
        The land detector's first two stages (PX4 ``vehicle_land_detected``): flying with ground contact (the stack
        then cuts the thrust to ``MPC_THR_MIN``), and maybe landed; both also true while ``landed``.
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
    calibration: CalibrationStatus | None = None
    manual_sticks: tuple | None = None    # latest MANUAL_CONTROL (x, y, z, r)
    manual_t_us: int = -1
    geofence_breached: bool = False
    manual: object = None         # autopilot.control.manual_input ManualControlStatus
    orbit: object = None          # autopilot.modes.navigator OrbitStatus while orbiting
    hover_thrust: object = None   # autopilot.control.hover_thrust HoverThrustStatus (PX4 hover_thrust_estimate)
    motor_failure_mask: int = 0   # failed motors, bit i = rotor index i
    ground_contact: bool = False  # land detector stage 1 (or landed)
    maybe_landed: bool = False    # land detector stage 2 (or landed)


__all__ = ["StackInput", "OffboardSetpoint", "ManualControl", "LinkState", "Arm", "Disarm", "SetMode", "Takeoff", "Land",
           "ReturnToLaunch", "Reposition", "ChangeSpeed", "SetHome", "MissionStart", "SetMission", "SetRally", "SetFence",
           "SetMissionCurrent", "StartCalibration", "CancelCalibration", "Reboot", "CommandResult", "SensorSnapshot", "SensorHealth", "sensor_health", "NavStatus",
           "EstimateVariance", "FlightStatus", "StatusText"]
