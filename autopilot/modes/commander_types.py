"""The commander's input record and its result codes (shared by the commander and its command handlers)."""
from __future__ import annotations

from typing import NamedTuple

from autopilot.mav_enums import MavResult

# MAV_RESULT codes the command methods return (plain ints: they go straight into COMMAND_ACK)
ACCEPTED, TEMPORARILY_REJECTED, DENIED, UNSUPPORTED, FAILED = (
    int(MavResult.ACCEPTED), int(MavResult.TEMPORARILY_REJECTED), int(MavResult.DENIED), int(MavResult.UNSUPPORTED),
    int(MavResult.FAILED))
NAN = float("nan")


class Inputs(NamedTuple):
    """What the commander looks at each pass (build it with keywords; a NamedTuple: cheap at 125 Hz).

    Attributes
    ----------
    pos_ned_m, vel_ned_m_s : tuple of 3 float
        Position (m) and velocity (m/s), local NED.
    rate_frd_rad_s : tuple of 3 float
        Body rates, FRD, rad/s.
    yaw_rad : float
        Heading, rad.
    thrust_norm : float
        Collective thrust commanded last tick, normalised [0, 1].
    hover_thrust : float
        Hover thrust (``MPC_THR_HOVER``), normalised [0, 1].
    local_ok, global_ok, attitude_ok : bool
        Local position, global position and attitude estimates valid.
    estimator_converged : bool
        The estimator has converged.
    sensors_ok : bool
        Sensors healthy (an IMU sample has arrived).
    origin_lla : tuple of 3 float or None
        Local frame origin: lat deg, lon deg, alt AMSL m.
    battery_warning : int
        0 none, 1 low, 2 critical, 3 emergency.
    gcs_link_lost : bool
        Ground-station link timed out.
    offboard_lost : bool
        Offboard setpoints timed out.
    crashed : bool
        The simulator reports a crash (ground truth, kept for reports; the commander does not act on it:
        crashes are detected by :mod:`~autopilot.modes.failure_detector` from the estimate).
    goto_active : bool
        The navigator is flying a reposition target (HOLD goto): a takeoff may be detected.
    geofence : GeofenceStatus or None
        This tick's geofence check (:class:`~autopilot.modes.geofence.GeofenceStatus`), None: not checked.
    tilt_rad : float
        Angle between the body z axis and the vertical, rad (a crashed vehicle may re-arm once upright).
    manual_control_lost : bool
        No valid sticks for ``COM_RC_LOSS_T`` (True while none ever arrived, as PX4; the manual-control
        input sets it).
    sticks_moved : bool
        The pilot moved the sticks (a takeover request during a failsafe).
    geofence_breached : bool
        The geofence reports a breach (the ``GF_MAX_*`` cylinder is checked by the commander itself).
    mission_failure : bool
        The navigator cannot continue the mission (Return).
    manual_loss_failsafe : bool
        The stick loss counts for the failsafe (armed, and the sticks were present since arming).
    throttle_stick : float
        Throttle stick, [0, 1] (NaN: no sticks).
    roll_rad, pitch_rad : float
        Estimated ZYX Euler roll and pitch, rad (the failure detector's input).
    gps_check_fail_flags : int
        The estimator's failing GNSS quality checks (``EstimatorStatus.gps_check_fail_flags``); 0: none.
    esc : EscSample or None
        ESC telemetry received this tick (rotor speeds rad/s, currents A), the motor failure detector's input.
    motor_cmd : tuple of float
        The stack's normalised motor commands of the previous tick, [0, 1] (the detector's other input).
    hover_thrust_valid : bool
        The hover-thrust estimate is valid (the land detector's low-thrust test widens, as PX4's).
    """
    pos_ned_m: tuple
    vel_ned_m_s: tuple
    rate_frd_rad_s: tuple
    yaw_rad: float
    thrust_norm: float
    hover_thrust: float
    local_ok: bool
    global_ok: bool
    attitude_ok: bool
    estimator_converged: bool
    sensors_ok: bool
    origin_lla: tuple | None
    battery_warning: int = 0
    gcs_link_lost: bool = False
    offboard_lost: bool = True
    crashed: bool = False
    goto_active: bool = False
    geofence: object = None       # autopilot.modes.geofence GeofenceStatus
    tilt_rad: float = 0.0
    manual_control_lost: bool = True
    sticks_moved: bool = False
    geofence_breached: bool = False
    mission_failure: bool = False
    manual_loss_failsafe: bool = False
    throttle_stick: float = NAN
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    gps_check_fail_flags: int = 0
    esc: object = None            # autopilot.messages EscSample
    motor_cmd: tuple = ()
    hover_thrust_valid: bool = False
