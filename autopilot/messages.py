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

# MAV_SEVERITY values for Events (plain ints, written once in autopilot.mav_enums), re-exported for the core
from autopilot.mav_enums import (SEV_ALERT, SEV_CRITICAL, SEV_DEBUG, SEV_EMERGENCY, SEV_ERROR,  # noqa: F401
                                 SEV_INFO, SEV_NOTICE, SEV_WARNING)

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

NAN = float("nan")


@dataclass(frozen=True, slots=True)
class ImuSample:
    """One IMU sample: specific force and angular rate in the FRD body frame."""
    t_us: int
    accel_frd_m_s2: Vec3
    gyro_frd_rad_s: Vec3


@dataclass(frozen=True, slots=True)
class GpsSample:
    """A GNSS fix (already delayed by the receiver latency; ``t_us`` is the time of validity)."""
    t_us: int
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    vel_ned_m_s: Vec3
    eph_m: float
    epv_m: float
    fix_type: int = 3
    satellites: int = 12


@dataclass(frozen=True, slots=True)
class BaroSample:
    t_us: int
    pressure_pa: float
    alt_amsl_m: float
    temperature_c: float = 20.0


@dataclass(frozen=True, slots=True)
class MagSample:
    """Magnetic field in the FRD body frame, gauss."""
    t_us: int
    field_frd_gauss: Vec3


@dataclass(frozen=True, slots=True)
class SensorFrame:
    """Everything the sensors produced since the previous control tick (None = no new sample)."""
    t_us: int
    imu: ImuSample
    gps: GpsSample | None = None
    baro: BaroSample | None = None
    mag: MagSample | None = None


@dataclass(frozen=True, slots=True)
class VehicleState:
    """Kinematic state of the vehicle: the simulator's ground truth or the estimator's output."""
    t_us: int
    pos_ned_m: Vec3
    vel_ned_m_s: Vec3
    q_wxyz: Quat
    rate_frd_rad_s: Vec3
    accel_ned_m_s2: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class GroundTruth:
    """What only the simulator knows: full state plus the geodetic position (HIL_STATE_QUATERNION)."""
    state: VehicleState
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    on_ground: bool
    crashed: bool = False
    crash_reason: str = ""


@dataclass(frozen=True, slots=True)
class ActuatorOutputs:
    """Normalised rotor commands in [0, 1] (thrust-linear: 1 = the rotor's maximum thrust)."""
    t_us: int
    motors: tuple[float, ...]
    armed: bool


@dataclass(frozen=True, slots=True)
class TrajectorySetpoint:
    """PX4 TrajectorySetpoint: NaN fields are not controlled."""
    t_us: int
    pos_ned_m: Vec3 = (NAN, NAN, NAN)
    vel_ned_m_s: Vec3 = (NAN, NAN, NAN)
    accel_ned_m_s2: Vec3 = (NAN, NAN, NAN)
    yaw_rad: float = NAN
    yaw_rate_rad_s: float = NAN


@dataclass(frozen=True, slots=True)
class AttitudeSetpoint:
    t_us: int
    q_wxyz: Quat
    thrust_norm: float
    yaw_rate_ff_rad_s: float = 0.0


@dataclass(frozen=True, slots=True)
class EstimatorStatus:
    """Mirror of MAVLink ESTIMATOR_STATUS plus validity flags used by the commander."""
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


@dataclass(frozen=True, slots=True)
class BatteryStatus:
    t_us: int
    voltage_v: float
    current_a: float
    remaining: float  # 0..1
    consumed_mah: float
    cell_count: int


@dataclass(frozen=True, slots=True)
class StatusText:
    """A message for the pilot (MAVLink STATUSTEXT).  severity uses MAV_SEVERITY values."""
    t_us: int
    severity: int
    text: str


@dataclass(slots=True)
class Events:
    """Mutable collector for pilot-facing events raised during one step (drained by the shell)."""
    texts: list[StatusText] = field(default_factory=list)

    def add(self, t_us: int, severity: int, text: str) -> None:
        self.texts.append(StatusText(t_us, severity, text))

    def drain(self) -> list[StatusText]:
        out, self.texts = self.texts, []
        return out


@dataclass(frozen=True, slots=True)
class RotorGeometry:
    """One rotor as control allocation sees it (PX4's CA_ROTORn_PX/PY/KM): FRD position, spin, thrust."""
    x_m: float
    y_m: float
    spin: int            # +1 counter-clockwise seen from above (positive FRD yaw moment), -1 clockwise
    k_m_m: float         # yaw moment per newton of thrust
    thrust_max_n: float


@dataclass(frozen=True, slots=True)
class AirframeGeometry:
    """What the flight stack is told about the airframe at boot (the airframe file's CA_* part)."""
    name: str
    mav_type: int
    mass_kg: float
    inertia_kg_m2: Vec3
    rotors: tuple[RotorGeometry, ...]
