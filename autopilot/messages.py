"""Typed messages shared by the flight stack, the shell and the simulator (the vehicle's "HAL").

Every message is a small frozen dataclass with a ``t_us`` timestamp (simulation time, microseconds)
and units/frames in its field names.  Frames: NED world, FRD body, quaternions ``[w, x, y, z]``
rotating FRD body vectors into NED (``v_ned = R(q) v_frd``), as in PX4.  NaN in a setpoint means
"not controlled", as in PX4's TrajectorySetpoint and in MAVLink.

These types are what the simulator hands the autopilot (sensor samples), what the autopilot hands
the simulator (actuator outputs), and what the zenoh bus carries.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

# MAV_SEVERITY values for Events (plain ints, written once in autopilot.mav_enums), re-exported for the core
from autopilot.mav_enums import (SEV_ALERT, SEV_CRITICAL, SEV_DEBUG, SEV_EMERGENCY, SEV_ERROR,  # noqa: F401
                                 SEV_INFO, SEV_NOTICE, SEV_WARNING)

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

NAN = float("nan")


@dataclass(frozen=True, slots=True)
class ImuSample:
    """One IMU sample: specific force and angular rate in the FRD body frame.

    Attributes
    ----------
    t_us : int
        Sample time, simulation time, us.
    accel_frd_m_s2 : tuple of 3 float
        Specific force (acceleration minus gravity; about ``(0, 0, -9.81)`` at rest), body FRD, m/s^2.
    gyro_frd_rad_s : tuple of 3 float
        Angular rate of the body relative to NED, body FRD, rad/s.
    """
    t_us: int
    accel_frd_m_s2: Vec3
    gyro_frd_rad_s: Vec3


@dataclass(frozen=True, slots=True)
class GpsSample:
    """A GNSS fix as a receiver delivers it: ``t_us`` is when it arrived (its time of validity is earlier by
    the receiver latency, which the estimator takes from ``EKF2_GPS_DELAY``, as PX4's EKF2 does).

    Attributes
    ----------
    t_us : int
        Time the fix was delivered, simulation time, us.
    lat_deg, lon_deg : float
        Latitude and longitude, WGS-84, deg.
    alt_amsl_m : float
        Altitude above mean sea level, m.
    vel_ned_m_s : tuple of 3 float
        Velocity, NED, m/s.
    eph_m, epv_m : float
        Horizontal and vertical position accuracy reported by the receiver (PX4 ``eph``/``epv``), m.
    fix_type : int
        MAVLink ``GPS_FIX_TYPE`` (3 = 3D fix; the estimator needs >= 3).
    satellites : int
        Number of satellites used.
    time_utc_us : int
        UTC of the fix (its time of validity), us since the Unix epoch, as the receiver reports it
        (GPS time); 0 = unknown.
    sacc_m_s : float
        Speed accuracy reported by the receiver (PX4 ``s_variance_m_s``, u-blox sAcc), m/s; 0 = unknown.
    """
    t_us: int
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    vel_ned_m_s: Vec3
    eph_m: float
    epv_m: float
    fix_type: int = 3
    satellites: int = 12
    time_utc_us: int = 0
    sacc_m_s: float = 0.0


@dataclass(frozen=True, slots=True)
class BaroSample:
    """One barometer sample.

    Attributes
    ----------
    t_us : int
        Sample time, simulation time, us.
    pressure_pa : float
        Static pressure, Pa.
    alt_amsl_m : float
        Pressure altitude (ISA, :func:`autopilot.frames.alt_from_pressure`), m above mean sea level.
    temperature_c : float
        Air temperature, degrees Celsius.
    """
    t_us: int
    pressure_pa: float
    alt_amsl_m: float
    temperature_c: float = 20.0


@dataclass(frozen=True, slots=True)
class MagSample:
    """Magnetic field in the FRD body frame, gauss.

    Attributes
    ----------
    t_us : int
        Sample time, simulation time, us.
    field_frd_gauss : tuple of 3 float
        Measured magnetic field, body FRD, gauss.
    """
    t_us: int
    field_frd_gauss: Vec3


@dataclass(frozen=True, slots=True)
class EscSample:
    """ESC telemetry of every rotor (PX4 ``esc_status``: speed and current per ESC).

    Attributes
    ----------
    t_us : int
        Sample time, simulation time, us.
    omega_rad_s : tuple of float
        Measured rotor speed per rotor, rad/s, airframe rotor order.
    current_a : tuple of float
        Measured ESC input current per rotor, A, airframe rotor order.
    """
    t_us: int
    omega_rad_s: tuple
    current_a: tuple


@dataclass(frozen=True, slots=True)
class SensorFrame:
    """Everything the sensors produced since the previous control tick (None = no new sample).

    Attributes
    ----------
    t_us : int
        Tick time (the IMU sample's time), simulation time, us.
    imu : ImuSample
        The IMU sample of this tick (always present: it drives the loop, PX4 lockstep).
    gps : GpsSample or None
        New GNSS fix, if one arrived.
    baro : BaroSample or None
        New barometer sample, if one arrived.
    mag : MagSample or None
        New magnetometer sample, if one arrived.
    esc : EscSample or None
        New ESC telemetry (rotor speeds and currents), if it arrived.
    """
    t_us: int
    imu: ImuSample
    gps: GpsSample | None = None
    baro: BaroSample | None = None
    mag: MagSample | None = None
    esc: EscSample | None = None


@dataclass(frozen=True, slots=True)
class VehicleState:
    """Kinematic state of the vehicle: the simulator's ground truth or the estimator's output.

    Attributes
    ----------
    t_us : int
        Time of validity, simulation time, us.
    pos_ned_m : tuple of 3 float
        Position relative to the local origin (home/EKF origin), NED, m.
    vel_ned_m_s : tuple of 3 float
        Velocity, NED, m/s.
    q_wxyz : tuple of 4 float
        Attitude quaternion ``(w, x, y, z)``, body FRD -> NED.
    rate_frd_rad_s : tuple of 3 float
        Angular rate, body FRD, rad/s.
    accel_ned_m_s2 : tuple of 3 float
        Kinematic acceleration (gravity not included), NED, m/s^2.
    """
    t_us: int
    pos_ned_m: Vec3
    vel_ned_m_s: Vec3
    q_wxyz: Quat
    rate_frd_rad_s: Vec3
    accel_ned_m_s2: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class GroundTruth:
    """What only the simulator knows: full state plus the geodetic position (HIL_STATE_QUATERNION).

    Attributes
    ----------
    state : VehicleState
        True kinematic state (local NED about the simulator's home).
    lat_deg, lon_deg : float
        True latitude and longitude, WGS-84, deg.
    alt_amsl_m : float
        True altitude above mean sea level, m.
    on_ground : bool
        True while the vehicle rests on the ground (contact model active).
    crashed : bool
        True once the simulator declared a crash (the vehicle is then frozen).
    crash_reason : str
        Human-readable cause of the crash, empty if none.
    """
    state: VehicleState
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    on_ground: bool
    crashed: bool = False
    crash_reason: str = ""


@dataclass(frozen=True, slots=True)
class ActuatorOutputs:
    """Normalised rotor commands in [0, 1] (thrust-linear: 1 = the rotor's maximum thrust).

    Attributes
    ----------
    t_us : int
        Time the commands were computed, simulation time, us.
    motors : tuple of float
        One command per rotor, in the airframe's rotor order, each in [0, 1] (fraction of the
        rotor's ``thrust_max_n``).
    armed : bool
        False: the motors are stopped whatever ``motors`` says.
    """
    t_us: int
    motors: tuple[float, ...]
    armed: bool


@dataclass(frozen=True, slots=True)
class TrajectorySetpoint:
    """PX4 TrajectorySetpoint: NaN fields are not controlled.

    Attributes
    ----------
    t_us : int
        Time the setpoint was produced, simulation time, us.
    pos_ned_m : tuple of 3 float
        Position setpoint, local NED, m (NaN per axis = not controlled).
    vel_ned_m_s : tuple of 3 float
        Velocity setpoint or feed-forward, NED, m/s (NaN = not controlled).
    accel_ned_m_s2 : tuple of 3 float
        Acceleration feed-forward, NED, m/s^2 (NaN = none).
    yaw_rad : float
        Yaw setpoint, rad, clockwise from north (NaN = not controlled).
    yaw_rate_rad_s : float
        Yaw-rate setpoint or feed-forward, rad/s (NaN = none).
    """
    t_us: int
    pos_ned_m: Vec3 = (NAN, NAN, NAN)
    vel_ned_m_s: Vec3 = (NAN, NAN, NAN)
    accel_ned_m_s2: Vec3 = (NAN, NAN, NAN)
    yaw_rad: float = NAN
    yaw_rate_rad_s: float = NAN


@dataclass(frozen=True, slots=True)
class AttitudeSetpoint:
    """Attitude and collective thrust for the attitude controller (PX4 vehicle_attitude_setpoint).

    Attributes
    ----------
    t_us : int
        Time the setpoint was produced, simulation time, us.
    q_wxyz : tuple of 4 float
        Desired attitude ``(w, x, y, z)``, body FRD -> NED.
    thrust_norm : float
        Collective thrust, normalised: 0 = none, 1 = all rotors at maximum thrust.
    yaw_rate_ff_rad_s : float
        Yaw-rate feed-forward, rad/s.
    """
    t_us: int
    q_wxyz: Quat
    thrust_norm: float
    yaw_rate_ff_rad_s: float = 0.0


@dataclass(frozen=True, slots=True)
class EstimatorStatus:
    """Mirror of MAVLink ESTIMATOR_STATUS plus validity flags used by the commander.

    Attributes
    ----------
    t_us : int
        Time of the status, simulation time, us.
    flags : int
        MAVLink ``ESTIMATOR_STATUS_FLAGS`` bitmask (``FLAG_*`` in :mod:`autopilot.estimation.ekf`).
    vel_ratio, pos_horiz_ratio, pos_vert_ratio, mag_ratio : float
        Innovation test ratios of the last velocity, horizontal position, height and magnetometer
        fusions (dimensionless; above 1 = the measurement was rejected).
    pos_horiz_accuracy_m, pos_vert_accuracy_m : float
        Estimated horizontal and vertical position accuracy (1-sigma), m.
    attitude_valid : bool
        The attitude estimate may be used.
    local_position_valid : bool
        Horizontal and vertical local position may be used (position modes allowed).
    global_position_valid : bool
        Local position valid and the geodetic origin is set (missions allowed).
    converged : bool
        Filter converged (aligned, aided, accurate): the commander's preflight condition.
    diverged : bool
        The filter detected divergence and was (or must be) reset.
    gps_rejected_count : int
        Number of GNSS fixes rejected by the innovation gate since boot.
    bad_samples : int
        Number of malformed (non-finite or out-of-range) sensor samples rejected since boot.
    innovations : EkfInnovations or None
        Innovations, their variances and test ratios of the last fusion of each aiding source (PX4's
        ``estimator_innovations``); None when the estimator does not report them.
    gps_check_fail_flags : int
        GNSS quality checks failing on the last fix, as selected by ``EKF2_GPS_CHECK`` (PX4
        ``estimator_status.gps_check_fail_flags`` bits, :class:`autopilot.estimation.ekf_gps_checks.GpsCheckFail`);
        0 = passing or no fix yet.
    gps_drift_m_s : tuple of 3 float
        PX4's at-rest GNSS drift figures: horizontal and vertical position drift rate, filtered horizontal
        speed, m/s (NaN while moving or unknown).
    """
    t_us: int
    flags: int
    vel_ratio: float
    pos_horiz_ratio: float
    pos_vert_ratio: float
    mag_ratio: float
    pos_horiz_accuracy_m: float
    pos_vert_accuracy_m: float
    attitude_valid: bool
    local_position_valid: bool
    global_position_valid: bool
    converged: bool
    diverged: bool = False
    gps_rejected_count: int = 0
    bad_samples: int = 0
    innovations: EkfInnovations | None = None
    gps_check_fail_flags: int = 0
    gps_drift_m_s: tuple = (float("nan"), float("nan"), float("nan"))


@dataclass(frozen=True, slots=True)
class EkfInnovations:
    """Innovations (measurement minus prediction) of the EKF's last fusion of each source, PX4-style.

    A source never fused yet has NaN.  Test ratios are squared, as PX4's (innovation^2 / (gate^2 *
    innovation variance); above 1 = rejected).

    Attributes
    ----------
    gps_vel_ned_m_s, gps_vel_var_m2_s2, gps_vel_ratio : tuple of 3 float
        GNSS velocity innovation (NED, m/s), its variance (m^2/s^2) and test ratio, per axis.
    gps_pos_ne_m, gps_pos_var_m2, gps_pos_ratio : tuple of 2 float
        GNSS horizontal position innovation (north, east, m), variance (m^2) and test ratio.
    gps_hgt_m, gps_hgt_var_m2, gps_hgt_ratio : float
        GNSS height innovation (down, m), variance (m^2) and test ratio.
    baro_hgt_m, baro_hgt_var_m2, baro_hgt_ratio : float
        Barometric height innovation (down, m), variance (m^2) and test ratio.
    heading_rad, heading_var_rad2, heading_ratio : float
        Magnetic heading innovation (rad), variance (rad^2) and test ratio.
    """
    gps_vel_ned_m_s: Vec3 = (NAN, NAN, NAN)
    gps_vel_var_m2_s2: Vec3 = (NAN, NAN, NAN)
    gps_vel_ratio: Vec3 = (NAN, NAN, NAN)
    gps_pos_ne_m: tuple[float, float] = (NAN, NAN)
    gps_pos_var_m2: tuple[float, float] = (NAN, NAN)
    gps_pos_ratio: tuple[float, float] = (NAN, NAN)
    gps_hgt_m: float = NAN
    gps_hgt_var_m2: float = NAN
    gps_hgt_ratio: float = NAN
    baro_hgt_m: float = NAN
    baro_hgt_var_m2: float = NAN
    baro_hgt_ratio: float = NAN
    heading_rad: float = NAN
    heading_var_rad2: float = NAN
    heading_ratio: float = NAN


class BatteryStatus(NamedTuple):
    """Battery state from the battery monitor (PX4 battery_status, MAVLink BATTERY_STATUS/SYS_STATUS).

    A NamedTuple (the battery monitor builds one every control tick: ``tuple.__new__`` costs a fraction of a
    frozen dataclass's construction): immutable, equal, hashing, pickling and printing field by field as the
    frozen dataclass it was (``_replace`` for a changed copy).

    Attributes
    ----------
    t_us : int
        Time of the estimate, simulation time, us.
    voltage_v : float
        Pack voltage, V.
    current_a : float
        Pack current (positive = discharging), A.
    remaining : float
        State of charge, fraction in [0, 1].
    consumed_mah : float
        Charge drawn since boot, mAh.
    cell_count : int
        Number of cells in series (``BAT1_N_CELLS``).
    """
    t_us: int
    voltage_v: float
    current_a: float
    remaining: float  # 0..1
    consumed_mah: float
    cell_count: int


@dataclass(frozen=True, slots=True)
class StatusText:
    """A message for the pilot (MAVLink STATUSTEXT).  severity uses MAV_SEVERITY values.

    Attributes
    ----------
    t_us : int
        Time the event was raised, simulation time, us.
    severity : int
        ``MAV_SEVERITY`` (0 emergency .. 7 debug; the ``SEV_*`` constants here).
    text : str
        The message (MAVLink truncates at 50 characters).
    """
    t_us: int
    severity: int
    text: str


@dataclass(slots=True)
class Events:
    """Mutable collector for pilot-facing events raised during one step (drained by the shell).

    Attributes
    ----------
    texts : list of StatusText
        Events raised since the last :meth:`drain`, oldest first.
    """
    texts: list[StatusText] = field(default_factory=list)

    def add(self, t_us: int, severity: int, text: str) -> None:
        """Record one event.

        Parameters
        ----------
        t_us : int
            Time of the event, simulation time, us.
        severity : int
            ``MAV_SEVERITY`` value (``SEV_*``).
        text : str
            The message for the pilot.
        """
        self.texts.append(StatusText(t_us, severity, text))

    def drain(self) -> list[StatusText]:
        """Take the recorded events and start a new, empty list.

        Returns
        -------
        list of StatusText
            The events recorded since the previous drain, oldest first.
        """
        out, self.texts = self.texts, []
        return out


@dataclass(frozen=True, slots=True)
class RotorGeometry:
    """One rotor as control allocation sees it (PX4's CA_ROTORn_PX/PY/KM): FRD position, spin, thrust.

    Attributes
    ----------
    x_m, y_m : float
        Rotor position relative to the centre of mass, body FRD (x forward, y right), m.
    spin : int
        +1 counter-clockwise seen from above (positive FRD yaw moment), -1 clockwise.
    k_m_m : float
        Yaw moment per newton of thrust (PX4 ``CA_ROTORn_KM``), m (N m per N).
    thrust_max_n : float
        Thrust at full command, N (PX4 ``CA_ROTORn_CT``).
    z_m : float
        Rotor position along the body FRD z axis (down), m (PX4 ``CA_ROTORn_PZ``).
    axis : tuple of 3 float
        Thrust direction, body FRD (PX4 ``CA_ROTORn_AX/AY/AZ``; only the direction counts), default up (0, 0, -1).
    """
    x_m: float
    y_m: float
    spin: int            # +1 counter-clockwise seen from above (positive FRD yaw moment), -1 clockwise
    k_m_m: float         # yaw moment per newton of thrust
    thrust_max_n: float
    z_m: float = 0.0
    axis: Vec3 = (0.0, 0.0, -1.0)


@dataclass(frozen=True, slots=True)
class AirframeGeometry:
    """What the flight stack is told about the airframe at boot (the airframe file's CA_* part).

    Attributes
    ----------
    name : str
        Airframe name (e.g. ``"hexa_x"``).
    mav_type : int
        MAVLink ``MAV_TYPE`` reported in HEARTBEAT (13 = hexarotor).
    mass_kg : float
        Vehicle mass, kg.
    inertia_kg_m2 : tuple of 3 float
        Principal moments of inertia ``(Ixx, Iyy, Izz)`` about the body FRD axes, kg m^2.
    rotors : tuple of RotorGeometry
        The rotors, in output (motor index) order.
    params : tuple of (str, float) pairs
        The airframe file's ``[params]`` table: parameter defaults the flight stack boots with (PX4's
        ``param set-default`` lines of an airframe file, e.g. ``THR_MDL_FAC``); a value the user set wins.
    """
    name: str
    mav_type: int
    mass_kg: float
    inertia_kg_m2: Vec3
    rotors: tuple[RotorGeometry, ...]
    params: tuple[tuple[str, float], ...] = ()
