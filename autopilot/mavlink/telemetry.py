"""Telemetry: MAVLink messages built from the flight stack's status (pure functions of the status and time).

Every builder takes the flight stack's frozen :class:`~autopilot.stack_io.FlightStatus` (the
estimate, mode and arming, home, setpoints, motor outputs, sensor samples), the simulation time
``t_us`` and, for the messages that carry ground truth (HIL_STATE_QUATERNION), the simulator's
:class:`~autopilot.messages.GroundTruth`.
"""
from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink

from autopilot.frames import ned_to_lla, quat_to_euler
from autopilot.modes.failsafe import FailsafeReason
from autopilot.modes.mode_table import AUTO_MODES, Mode, custom_mode
from autopilot.mav_enums import MissionState
from autopilot.mavlink.fast_messages import F
from autopilot.mavlink.telemetry_memo import last_built, last_value
from autopilot.mavlink.telemetry_px4 import (attitude_target, orbit_execution_status,  # noqa: F401
                                             position_target_global_int, position_target_local_ned, system_time,
                                             timesync_request)
from autopilot.stack_io import FlightStatus, sensor_health

M = mavlink

_euler = last_value(quat_to_euler)       # ATTITUDE, GLOBAL_POSITION_INT and VFR_HUD of one status: one conversion

# SYS_STATUS sensor bits
S_GYRO, S_ACCEL, S_MAG, S_BARO, S_GPS = 0x1, 0x2, 0x4, 0x8, 0x20
S_MOTORS, S_AHRS, S_BATTERY, S_PREARM = 0x8000, 0x200000, 0x2000000, 0x10000000
S_GEOFENCE = 0x100000
S_RATE_CTRL, S_ATT_CTRL, S_XY_CTRL, S_Z_CTRL = 0x400, 0x800, 0x4000, 0x2000
# SYS_STATUS: present = enabled, and the health bits that are always set (battery, the four control loops)
_SYS_PRESENT = (S_GYRO | S_ACCEL | S_MAG | S_BARO | S_GPS | S_AHRS | S_BATTERY | S_PREARM | S_MOTORS
                | S_RATE_CTRL | S_ATT_CTRL | S_XY_CTRL | S_Z_CTRL | S_GEOFENCE)
_SYS_HEALTH_ALWAYS = S_BATTERY | S_RATE_CTRL | S_ATT_CTRL | S_XY_CTRL | S_Z_CTRL
_FS_GEOFENCE = FailsafeReason.GEOFENCE

CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
                | M.MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | M.MAV_PROTOCOL_CAPABILITY_FTP
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)

FLIGHT_SW_VERSION = (1 << 24) | (16 << 16) | (0 << 8) | 255      # "1.16.0 release", PX4 layout


def time_boot_ms(t_us: int) -> int:
    """MAVLink ``time_boot_ms`` of a vehicle time: milliseconds since boot, wrapped to uint32.

    Parameters
    ----------
    t_us : int
        Vehicle (simulation) time since boot, us.

    Returns
    -------
    int
        ``t_us // 1000`` modulo 2**32, ms.
    """
    return (t_us // 1000) & 0xFFFFFFFF


def heartbeat(status: FlightStatus, t_us: int, mav_type: int):
    """HEARTBEAT (#0): PX4 custom mode, armed/auto/guided flags, MAV_STATE from arming, crash and failsafe.

    Reads ``armed`` (MAV_MODE_FLAG_SAFETY_ARMED), ``mode`` (``custom_mode`` in the PX4 layout; auto
    modes add AUTO|GUIDED|STABILIZE, OFFBOARD GUIDED|STABILIZE, the others STABILIZE|MANUAL_INPUT) and
    ``crashed``/``failsafe``/``armed`` for ``system_status`` (CRITICAL, else ACTIVE when armed, else
    STANDBY).  Autopilot MAV_AUTOPILOT_PX4, mavlink_version 3.

    Parameters
    ----------
    status : FlightStatus
        The stack's status.
    t_us : int
        Vehicle time, us (unused: HEARTBEAT carries no time).
    mav_type : int
        MAV_TYPE of the airframe (e.g. MAV_TYPE_HEXAROTOR).
    """
    cmd = status
    base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if cmd.armed:
        base |= M.MAV_MODE_FLAG_SAFETY_ARMED
    mode = cmd.mode
    if mode in AUTO_MODES:
        base |= M.MAV_MODE_FLAG_AUTO_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
    elif mode == Mode.OFFBOARD:
        base |= M.MAV_MODE_FLAG_GUIDED_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
    elif mode == Mode.ORBIT:         # PX4: NAVIGATION_STATE_ORBIT
        base |= (M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
                 | M.MAV_MODE_FLAG_GUIDED_ENABLED)
    else:
        base |= M.MAV_MODE_FLAG_STABILIZE_ENABLED | M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    if cmd.crashed or cmd.failsafe:
        status = M.MAV_STATE_CRITICAL
    elif cmd.armed:
        status = M.MAV_STATE_ACTIVE
    else:
        status = M.MAV_STATE_STANDBY
    return F.MAVLink_heartbeat_message(mav_type, M.MAV_AUTOPILOT_PX4, base, custom_mode(mode), status, 3)


def sys_status(status: FlightStatus, t_us: int):
    """SYS_STATUS (#1): sensor present/enabled/health bits from the samples received, estimator validity, battery.

    Present = enabled = gyro, accel, mag, baro, GPS, AHRS, battery, pre-arm, motors, the four control
    loops and geofence.  Health: gyro/accel/mag/baro from :func:`~autopilot.stack_io.sensor_health` of
    ``sensors`` at ``t_us``; GPS also needs ``estimator.global_position_valid``, AHRS
    ``estimator.attitude_valid`` (both taken as valid when flying on truth); pre-arm from ``prearm_ok``;
    geofence unless ``failsafe`` is the geofence failsafe or ``geofence_breached``; motor outputs unless
    ``motor_failure_mask`` is set; battery and control loops always.
    Battery from ``battery``: ``voltage_battery`` mV, ``current_battery`` cA (10 mA), ``battery_remaining``
    percent; ``load`` 250 (25.0 %, d%).

    Parameters
    ----------
    status : FlightStatus
        The stack's status.
    t_us : int
        Vehicle (simulation) time, us, the time sensor freshness is judged at.
    """
    sens = status.sensors
    imu = sens.imu
    if imu is None:
        h_imu = False
    else:
        a, w = imu.accel_frd_m_s2, imu.gyro_frd_rad_s
        if type(a) is tuple and type(w) is tuple and len(a) == 3 and len(w) == 3:
            # = sensor_health's finite-IMU check (all(v == v and abs(v) < 1e3 for v in a + w)), written out
            a0, a1, a2 = a
            w0, w1, w2 = w
            h_imu = (a0 == a0 and abs(a0) < 1e3 and a1 == a1 and abs(a1) < 1e3 and a2 == a2 and abs(a2) < 1e3
                     and w0 == w0 and abs(w0) < 1e3 and w1 == w1 and abs(w1) < 1e3 and w2 == w2 and abs(w2) < 1e3)
        else:
            h_imu = sensor_health(sens, t_us).gyro
    present = enabled = _SYS_PRESENT
    health = _SYS_HEALTH_ALWAYS
    if not status.motor_failure_mask:
        health |= S_MOTORS                  # motor outputs unhealthy once the failure detector flags a motor
    est = status.estimator
    if status.failsafe is not _FS_GEOFENCE and not status.geofence_breached:
        health |= S_GEOFENCE
    if h_imu:                               # sensor_health's fields, written out (gyro = accel = the IMU's)
        health |= S_GYRO | S_ACCEL
    if t_us - sens.mag_t_us < 500_000:
        health |= S_MAG
    if t_us - sens.baro_t_us < 500_000:
        health |= S_BARO
    glob_ok = est.global_position_valid if est is not None else True
    att_ok = est.attitude_valid if est is not None else True
    gps = sens.gps
    if t_us - sens.gps_t_us < 1_000_000 and gps is not None and gps.fix_type >= 3 and glob_ok:
        health |= S_GPS
    if att_ok:
        health |= S_AHRS
    if status.prearm_ok:
        health |= S_PREARM
    b = status.battery
    return _SYS_STATUS(present, enabled, health, 250,
                       int(b.voltage_v * 1000) & 0xFFFF, int(b.current_a * 100),
                       int(round(b.remaining * 100)), 0, 0, 0, 0, 0, 0, 0, 0, 0)


def extended_sys_state(status: FlightStatus, t_us: int = 0):
    """EXTENDED_SYS_STATE (#245): landed state (on ground, taking off, in air, landing).

    MAV_LANDED_STATE_ON_GROUND when ``landed``; TAKEOFF when ``nav.taking_off``; LANDING when
    ``nav.landing`` in LAND, RTL or MISSION; IN_AIR otherwise.  ``vtol_state`` UNDEFINED.

    Parameters
    ----------
    status : FlightStatus
        The stack's status.
    t_us : int
        Vehicle (simulation) time, us (unused).
    """
    if status.landed:
        ls = M.MAV_LANDED_STATE_ON_GROUND
    elif status.nav.taking_off:
        ls = M.MAV_LANDED_STATE_TAKEOFF
    elif status.nav.landing and status.mode in (Mode.LAND, Mode.RTL, Mode.MISSION):
        ls = M.MAV_LANDED_STATE_LANDING
    else:
        ls = M.MAV_LANDED_STATE_IN_AIR
    return F.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, ls)


def attitude(status: FlightStatus, t_us: int):
    """ATTITUDE (#30): ZYX Euler angles and body rates of the state flown on.

    Reads ``state.q_wxyz`` (roll, pitch, yaw, rad; body FRD -> NED, yaw clockwise from north) and
    ``state.rate_frd_rad_s`` (rollspeed, pitchspeed, yawspeed, rad/s, body FRD).

    Parameters
    ----------
    status : FlightStatus
        The stack's status, ``state`` not None.
    t_us : int
        Vehicle (simulation) time, us (sent as ``time_boot_ms``, ms).
    """
    st = status.state
    r, p, y = _euler(st.q_wxyz)
    w = st.rate_frd_rad_s
    return _ATTITUDE((t_us // 1000) & 0xFFFFFFFF, r, p, y, w[0], w[1], w[2])


def attitude_quaternion(status: FlightStatus, t_us: int):
    """ATTITUDE_QUATERNION (#31): attitude quaternion and body rates of the state flown on.

    Reads ``state.q_wxyz`` (q1..q4 = w, x, y, z; body FRD -> NED) and ``state.rate_frd_rad_s``
    (rad/s, body FRD); ``repr_offset_q`` all zero (no offset).

    Parameters
    ----------
    status : FlightStatus
        The stack's status, ``state`` not None.
    t_us : int
        Vehicle (simulation) time, us (sent as ``time_boot_ms``, ms).
    """
    st = status.state
    q, w = st.q_wxyz, st.rate_frd_rad_s
    return _ATTITUDE_Q((t_us // 1000) & 0xFFFFFFFF, q[0], q[1], q[2], q[3], w[0], w[1], w[2], [0.0, 0.0, 0.0, 0.0])


@last_value
def _global(status):
    o = status.origin_lla
    if o is None:
        return None
    p = status.state.pos_ned_m
    return ned_to_lla(p[0], p[1], p[2], *o)


def global_position_int(status: FlightStatus, t_us: int):
    """GLOBAL_POSITION_INT (#33): the state flown on, as a geodetic position.

    Reads ``state`` and ``origin_lla`` (``state.pos_ned_m`` converted to WGS-84 about the origin) and
    ``home``.  Wire: ``lat``/``lon`` degE7, ``alt`` mm AMSL, ``relative_alt`` mm above home (above the
    origin before home is set), ``vx``/``vy``/``vz`` NED cm/s (clamped to int16), ``hdg`` yaw in cdeg
    0..35999.  None (nothing sent, as PX4) until the global position is valid: the origin known and the
    estimator's ``global_position_valid`` (always valid when flying on truth with an origin).

    Parameters
    ----------
    status : FlightStatus
        The stack's status, ``state`` not None.
    t_us : int
        Vehicle (simulation) time, us (sent as ``time_boot_ms``, ms).
    """
    g = _global(status)
    st = status.state
    v = st.vel_ned_m_s
    hdg = round(math.degrees(_euler(st.q_wxyz)[2]) % 360 * 100) % 36000      # (round() of a float is an int)
    est = status.estimator
    if g is None or (est is not None and not est.global_position_valid):
        return None
    lat, lon, alt = g
    home = status.home
    rel = alt - (home.alt_amsl_m if home else status.origin_lla[2])
    lat_e7, lon_e7, alt_mm, rel_mm = round(lat * 1e7), round(lon * 1e7), round(alt * 1000), round(rel * 1000)
    vn, ve, vd = round(v[0] * 100), round(v[1] * 100), round(v[2] * 100)      # _i16, written out
    vn = -32767 if vn < -32767 else (32767 if vn > 32767 else vn)
    ve = -32767 if ve < -32767 else (32767 if ve > 32767 else ve)
    vd = -32767 if vd < -32767 else (32767 if vd > 32767 else vd)
    return _GLOBAL_POSITION_INT((t_us // 1000) & 0xFFFFFFFF, lat_e7, lon_e7, alt_mm, rel_mm, vn, ve, vd, hdg)


def _i16(v: float) -> int:
    return int(max(-32767, min(32767, round(v))))


def local_position_ned(status: FlightStatus, t_us: int):
    """LOCAL_POSITION_NED (#32): position and velocity of the state flown on.

    Reads ``state.pos_ned_m`` (``x``, ``y``, ``z``, m, NED relative to ``origin_lla``, see
    GPS_GLOBAL_ORIGIN) and ``state.vel_ned_m_s`` (``vx``, ``vy``, ``vz``, m/s, NED).

    Parameters
    ----------
    status : FlightStatus
        The stack's status, ``state`` not None.
    t_us : int
        Vehicle (simulation) time, us (sent as ``time_boot_ms``, ms).
    """
    st = status.state
    p, v = st.pos_ned_m, st.vel_ned_m_s
    return _LOCAL_POSITION_NED((t_us // 1000) & 0xFFFFFFFF, p[0], p[1], p[2], v[0], v[1], v[2])


def gps_raw_int(status: FlightStatus, t_us: int):
    """GPS_RAW_INT (#24): the newest GPS sample as the receiver gave it.

    Reads ``sensors.gps`` and ``sensors.gps_t_us``.  Wire: ``time_usec`` the sample's time, us;
    ``fix_type``; ``lat``/``lon`` degE7; ``alt`` and ``alt_ellipsoid`` mm AMSL (no geoid separation);
    ``eph``/``epv`` the accuracies in cm; ``vel`` horizontal ground speed cm/s; ``cog`` course over
    ground cdeg 0..35999 (from the NED velocity); ``satellites_visible``; ``h_acc``/``v_acc`` mm;
    ``vel_acc`` 100 mm/s; ``hdg_acc`` and ``yaw`` 0 (no GPS heading).  No sample, or none for more than
    2 s: ``time_usec`` = ``t_us``, ``fix_type`` 1 (no fix), zero position, 65535 (unknown) for
    ``eph``/``epv``/``vel``/``cog``.

    Parameters
    ----------
    status : FlightStatus
        The stack's status.
    t_us : int
        Vehicle (simulation) time, us, the time staleness is judged at.
    """
    g = status.sensors.gps
    if g is None or t_us - status.sensors.gps_t_us > 2_000_000:
        return F.MAVLink_gps_raw_int_message(t_us, 1, 0, 0, 0, 65535, 65535, 65535, 65535, 0, 0, 0, 0, 0, 0, 0)
    v = g.vel_ned_m_s
    vel = math.hypot(v[0], v[1])
    cog = round(math.degrees(math.atan2(v[1], v[0])) % 360 * 100) % 36000      # (round() of a float is an int)
    alt_mm = round(g.alt_amsl_m * 1000)
    eph, epv = g.eph_m, g.epv_m
    return _GPS_RAW_INT(g.t_us, g.fix_type, round(g.lat_deg * 1e7), round(g.lon_deg * 1e7), alt_mm, int(eph * 100),
                        int(epv * 100), int(vel * 100), cog, g.satellites, alt_mm, int(eph * 1000), int(epv * 1000),
                        100, 0, 0)


def vfr_hud(status: FlightStatus, t_us: int):
    """VFR_HUD (#74): speeds, heading, throttle, altitude, climb rate of the state flown on.

    Reads ``state``, ``origin_lla`` and ``thrust_norm``.  Wire: ``airspeed`` and ``groundspeed`` both
    the horizontal speed, m/s (no wind estimate); ``heading`` yaw, whole deg 0..359; ``throttle``
    ``thrust_norm`` in percent; ``alt`` m AMSL (0 before the origin is known); ``climb`` m/s, up positive.

    Parameters
    ----------
    status : FlightStatus
        The stack's status, ``state`` not None.
    t_us : int
        Vehicle (simulation) time, us (unused: VFR_HUD carries no time).
    """
    st = status.state
    v = st.vel_ned_m_s
    g = _global(status)
    hdg = round(math.degrees(_euler(st.q_wxyz)[2])) % 360
    speed = math.hypot(v[0], v[1])
    return _VFR_HUD(speed, speed, hdg, round(status.thrust_norm * 100), g[2] if g else 0.0, -v[2])


def altitude(status: FlightStatus, t_us: int):
    """ALTITUDE (#141): altitudes of the state flown on, m.

    Reads ``state``, ``origin_lla`` and ``home``.  Wire: ``altitude_monotonic`` and ``altitude_amsl``
    m AMSL (0 before the origin is known); ``altitude_local`` m up from the local origin
    (``-state.pos_ned_m[2]``); ``altitude_relative`` and ``bottom_clearance`` m above home (0 before home
    is set); ``altitude_terrain`` NaN (unknown).

    Parameters
    ----------
    status : FlightStatus
        The stack's status, ``state`` not None.
    t_us : int
        Vehicle (simulation) time, us (sent as ``time_usec``).
    """
    g = _global(status)
    amsl = g[2] if g else 0.0
    home = status.home
    rel = amsl - (home.alt_amsl_m if home else amsl)
    local = -status.state.pos_ned_m[2]
    return _ALTITUDE(t_us, amsl, amsl, local, rel, math.nan, rel)


def battery_status(status: FlightStatus, t_us: int):
    """BATTERY_STATUS (#147): the battery estimate and warning level.

    Reads ``battery`` and ``battery_warning``.  Wire: ``id`` 0, function ALL, type LIPO,
    ``temperature`` 2500 cdegC (25 C); ``voltages`` the pack voltage split evenly over
    ``battery.cell_count`` cells, mV per cell (unused of the 10 slots 65535); ``current_battery`` cA;
    ``current_consumed`` mAh; ``energy_consumed`` -1 (unknown); ``battery_remaining`` percent;
    ``time_remaining`` 0; ``charge_state`` 1 + ``battery_warning`` (MAV_BATTERY_CHARGE_STATE OK, LOW,
    CRITICAL, EMERGENCY).

    Parameters
    ----------
    status : FlightStatus
        The stack's status.
    t_us : int
        Vehicle (simulation) time, us (unused).
    """
    b = status.battery
    cells = max(1, b.cell_count)
    cell_mv = int(b.voltage_v / cells * 1000)
    volts = [cell_mv] * min(cells, 10) + [65535] * (10 - min(cells, 10))
    return F.MAVLink_battery_status_message(0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 2500, volts,
                                            int(b.current_a * 100), int(b.consumed_mah), -1,
                                            int(round(b.remaining * 100)), 0, 1 + status.battery_warning,
                                            [0, 0, 0, 0], 0, 0)


def home_position(status: FlightStatus, t_us: int):
    """HOME_POSITION (#242): the home position, or None before home is set.

    Reads ``home``.  Wire: ``latitude``/``longitude`` degE7, ``altitude`` mm AMSL; ``x``, ``y``, ``z``
    ``home.ned_m`` (m, local NED about the origin); ``q`` identity; approach vector 0.

    Parameters
    ----------
    status : FlightStatus
        The stack's status.
    t_us : int
        Vehicle (simulation) time, us (sent as ``time_usec``).
    """
    h = status.home
    if h is None:
        return None
    return F.MAVLink_home_position_message(int(round(h.lat_deg * 1e7)), int(round(h.lon_deg * 1e7)),
                                           int(round(h.alt_amsl_m * 1000)), h.ned_m[0], h.ned_m[1], h.ned_m[2],
                                           [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, t_us)


def servo_output_raw(status: FlightStatus, t_us: int):
    """SERVO_OUTPUT_RAW (#36): motor outputs as PWM, us.

    Reads ``motors`` (normalised 0..1) and ``armed``.  Wire: ``port`` 0; servo1..16 = 1000 + 1000 *
    output us when armed, 900 us disarmed, 0 for channels without a motor.

    Parameters
    ----------
    status : FlightStatus
        The stack's status.
    t_us : int
        Vehicle (simulation) time, us (sent as ``time_usec`` truncated to uint32).
    """
    motors = status.motors[:16]
    pwm = [int(1000 + 1000 * m) for m in motors] if status.armed else [900] * len(motors)
    if len(pwm) < 16:
        pwm += [0] * (16 - len(pwm))
    return _SERVO_OUTPUT_RAW(t_us & 0xFFFFFFFF, 0, *pwm)


def actuator_output_status(status: FlightStatus, t_us: int):
    """ACTUATOR_OUTPUT_STATUS (#375): motor outputs, normalised.

    Reads ``motors``.  Wire: ``active`` the number of motors (at most 32); ``actuator`` the outputs
    0..1 in rotor order, zero-padded to 32.

    Parameters
    ----------
    status : FlightStatus
        The stack's status.
    t_us : int
        Vehicle (simulation) time, us (sent as ``time_usec``).
    """
    vals = [float(m) for m in status.motors[:32]]
    n = len(vals)
    return F.MAVLink_actuator_output_status_message(t_us, n, vals + [0.0] * (32 - n))


def hil_state_quaternion(truth, t_us: int):
    """HIL_STATE_QUATERNION (#115): the simulator's ground truth (not the estimate), or None.

    Reads ``truth.state`` and ``truth.lat_deg``/``lon_deg``/``alt_amsl_m``.  Wire:
    ``attitude_quaternion`` (w, x, y, z; body FRD -> NED); body rates rad/s, FRD; ``lat``/``lon``
    degE7; ``alt`` mm AMSL; ``vx``/``vy``/``vz`` NED cm/s (clamped to int16); ``ind_airspeed`` and
    ``true_airspeed`` the horizontal speed, cm/s; accelerations 0.

    Parameters
    ----------
    truth : GroundTruth or None
        The simulator's :class:`~autopilot.messages.GroundTruth`; None (none available): no message.
    t_us : int
        Vehicle (simulation) time, us (sent as ``time_usec``).
    """
    if truth is None:
        return None
    st = truth.state
    q, w, v = st.q_wxyz, st.rate_frd_rad_s, st.vel_ned_m_s
    return F.MAVLink_hil_state_quaternion_message(t_us, list(q), w[0], w[1], w[2], int(round(truth.lat_deg * 1e7)),
                                                  int(round(truth.lon_deg * 1e7)), int(round(truth.alt_amsl_m * 1000)),
                                                  _i16(v[0] * 100), _i16(v[1] * 100), _i16(v[2] * 100),
                                                  int(math.hypot(v[0], v[1]) * 100), int(math.hypot(v[0], v[1]) * 100),
                                                  0, 0, 0)


def estimator_status(status: FlightStatus, t_us: int):
    """ESTIMATOR_STATUS (#230): estimator flags, innovation test ratios and accuracies.

    Reads ``estimator``: ``flags`` (ESTIMATOR_STATUS_FLAGS), velocity / horizontal position / height /
    magnetometer test ratios (dimensionless), ``pos_horiz_accuracy``/``pos_vert_accuracy`` m;
    ``hagl_ratio`` and ``tas_ratio`` 0.  Flying on truth (``estimator`` None): flags 0x3F (attitude,
    horizontal/vertical velocity, relative/absolute horizontal and vertical position), ratios 0,
    accuracies 0.01 m.

    Parameters
    ----------
    status : FlightStatus
        The stack's status.
    t_us : int
        Vehicle (simulation) time, us (sent as ``time_usec``).
    """
    s = status.estimator
    if s is None:
        flags = 1 | 2 | 4 | 8 | 16 | 32
        return F.MAVLink_estimator_status_message(t_us, flags, 0, 0, 0, 0, 0, 0, 0.01, 0.01)
    return F.MAVLink_estimator_status_message(t_us, s.flags, s.vel_ratio, s.pos_horiz_ratio, s.pos_vert_ratio,
                                              s.mag_ratio, 0.0, 0.0, s.pos_horiz_accuracy_m, s.pos_vert_accuracy_m)


def odometry(status: FlightStatus, t_us: int):
    """ODOMETRY (#331): pose and velocity of the state flown on, with the covariance diagonal.

    Reads ``state`` and ``variance``.  Wire: ``frame_id`` MAV_FRAME_LOCAL_NED, ``child_frame_id``
    MAV_FRAME_BODY_FRD; ``x``, ``y``, ``z`` m NED about the origin; ``q`` (w, x, y, z; body FRD -> NED);
    ``vx``, ``vy``, ``vz`` m/s in NED (as estimated: not rotated into the child frame); body rates
    rad/s FRD.  ``pose_covariance`` (upper triangle, row-major) has the position variances m^2 and
    attitude variances rad^2 on its diagonal, ``velocity_covariance`` the velocity variances m^2/s^2
    (angular-rate variances 0), other entries 0; without ``variance`` both are all NaN (unknown).
    ``reset_counter`` 0, ``estimator_type`` MAV_ESTIMATOR_TYPE_AUTOPILOT, ``quality`` 100 %.

    Parameters
    ----------
    status : FlightStatus
        The stack's status, ``state`` not None.
    t_us : int
        Vehicle (simulation) time, us (sent as ``time_usec``).
    """
    st = status.state
    p, v, q, w = st.pos_ned_m, st.vel_ned_m_s, st.q_wxyz, st.rate_frd_rad_s
    pose = vel = None
    var = status.variance
    if var is not None:
        try:
            pc, vc, ac = var.pos_ned_m2, var.vel_ned_m2_s2, var.att_rad2
            # upper-right triangle, row-major: diagonal indices 0, 6, 11, 15, 18, 20
            p0, p1, p2, v0, v1, v2 = float(pc[0]), float(pc[1]), float(pc[2]), float(vc[0]), float(vc[1]), float(vc[2])
            a0, a1, a2 = float(ac[0]), float(ac[1]), float(ac[2])
            pose = [p0, 0.0, 0.0, 0.0, 0.0, 0.0, p1, 0.0, 0.0, 0.0, 0.0, p2, 0.0, 0.0, 0.0, a0, 0.0, 0.0, a1, 0.0, a2]
            vel = [v0, 0.0, 0.0, 0.0, 0.0, 0.0, v1, 0.0, 0.0, 0.0, 0.0, v2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        except Exception:               # the former loop, for its partly filled lists
            pose, vel = _odometry_covariance(var)
    if pose is None:
        pose, vel = [math.nan] * 21, [math.nan] * 21
    return _ODOMETRY(t_us, M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_FRD, p[0], p[1], p[2], list(q), v[0], v[1], v[2],
                     w[0], w[1], w[2], pose, vel, 0, M.MAV_ESTIMATOR_TYPE_AUTOPILOT, 100)


def _odometry_covariance(var):
    """ODOMETRY's covariance lists from a variance that failed the fast path: what the former loop left."""
    pose = [math.nan] * 21
    vel = [math.nan] * 21
    try:
        pc, vc, ac = var.pos_ned_m2, var.vel_ned_m2_s2, var.att_rad2
        pose = [0.0] * 21
        vel = [0.0] * 21
        for i, idx in enumerate((0, 6, 11)):
            pose[idx] = float(pc[i])
            vel[idx] = float(vc[i])
        for i, idx in enumerate((15, 18, 20)):
            pose[idx] = float(ac[i])
    except Exception:
        pass
    return pose, vel


def highres_imu(status: FlightStatus, t_us: int):
    """HIGHRES_IMU (#105): the newest IMU, magnetometer and barometer samples, or None before an IMU sample.

    Reads ``sensors.imu`` (``xacc``..``zacc`` specific force m/s^2, ``xgyro``..``zgyro`` rad/s, both
    body FRD), ``sensors.mag`` (``xmag``..``zmag`` gauss, body FRD; 0 without a sample) and
    ``sensors.baro`` (``abs_pressure`` hPa, ``pressure_alt`` m AMSL; 0 without a sample), whatever
    their age.  ``diff_pressure`` 0, ``temperature`` 20 C, ``fields_updated`` 0x1FFF, ``id`` 0.

    Parameters
    ----------
    status : FlightStatus
        The stack's status.
    t_us : int
        Vehicle (simulation) time, us (sent as ``time_usec``).
    """
    i = status.sensors.imu
    if i is None:
        return None
    a, g = i.accel_frd_m_s2, i.gyro_frd_rad_s
    m = status.sensors.mag.field_frd_gauss if status.sensors.mag else (0.0, 0.0, 0.0)
    b = status.sensors.baro
    press = b.pressure_pa / 100 if b else 0.0
    alt = b.alt_amsl_m if b else 0.0
    return _HIGHRES_IMU(t_us, a[0], a[1], a[2], g[0], g[1], g[2], m[0], m[1], m[2], press, 0.0, alt, 20.0, 0x1FFF, 0)


def scaled_pressure(status: FlightStatus, t_us: int):
    """SCALED_PRESSURE (#29): the newest barometer sample, or None before one arrived.

    Reads ``sensors.baro``: ``press_abs`` hPa; ``press_diff`` 0 hPa; ``temperature`` 2000 cdegC (20 C,
    not the sample's temperature); ``temperature_press_diff`` 0.

    Parameters
    ----------
    status : FlightStatus
        The stack's status.
    t_us : int
        Vehicle (simulation) time, us (sent as ``time_boot_ms``, ms).
    """
    b = status.sensors.baro
    if b is None:
        return None
    return F.MAVLink_scaled_pressure_message(time_boot_ms(t_us), b.pressure_pa / 100.0, 0.0, 2000, 0)


def gps_global_origin(status: FlightStatus, t_us: int):
    """GPS_GLOBAL_ORIGIN (#49): the local-frame origin (LOCAL_POSITION_NED is relative to it), or None.

    Reads ``origin_lla``: ``latitude``/``longitude`` degE7, ``altitude`` mm AMSL.  None before the
    origin is known.

    Parameters
    ----------
    status : FlightStatus
        The stack's status.
    t_us : int
        Vehicle (simulation) time, us (sent as ``time_usec``).
    """
    o = status.origin_lla
    if o is None:
        return None
    return F.MAVLink_gps_global_origin_message(int(round(o[0] * 1e7)), int(round(o[1] * 1e7)), int(round(o[2] * 1000)),
                                               t_us)


def mission_current(status: FlightStatus, mission_server=None):
    """MISSION_CURRENT (#42): current item, total, MISSION_STATE and whether MISSION mode flies it.

    Reads ``nav`` and ``mode``.  Wire: ``seq`` ``nav.mission_cur`` capped at the last item (after the
    mission completes MAVSDK reports the total); ``total`` ``nav.mission_count`` (65535 = no mission);
    ``mission_state`` ``nav.mission_state`` (NO_MISSION without items); ``mission_mode`` 1 in MISSION
    mode, else 0.

    Parameters
    ----------
    status : FlightStatus
        The stack's status.
    mission_server : MissionServer or None
        Unused (kept for the callers' signature; the plan's progress comes from ``status.nav``).
    """
    nav = status.nav
    n = nav.mission_count
    in_mission = status.mode == Mode.MISSION
    state = nav.mission_state if n else MissionState.NO_MISSION
    seq = min(nav.mission_cur, max(n - 1, 0))     # after COMPLETE: the last item (MAVSDK reports total)
    return F.MAVLink_mission_current_message(seq, n if n else 65535, state, 1 if in_mission else 0)


def autopilot_version(sysid: int):
    """AUTOPILOT_VERSION (#148): capabilities and version, as PX4 1.16.0 reports them.

    Wire: ``capabilities`` :data:`CAPABILITIES`; ``flight_sw_version`` :data:`FLIGHT_SW_VERSION`
    ("1.16.0 release"); middleware/OS versions 0; ``board_version`` 1; ``vendor_id`` 0x26AC,
    ``product_id`` 0x0011; ``uid`` 0x48585349544C0000 ("HXSITL") ORed with ``sysid``.

    Parameters
    ----------
    sysid : int
        Our MAVLink system id (makes ``uid`` unique per vehicle).
    """
    uid = 0x4858_5349_544C_0000 | sysid
    return M.MAVLink_autopilot_version_message(CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 1, [0] * 8, [0] * 8, [0] * 8,
                                               0x26AC, 0x0011, uid, [0] * 18)


# message id -> (builder, default interval on the GCS link (s), on the API link (s)); None = off.
# The rates are PX4 v1.15.3's own, measured in /work/shared/data/px4_v1_15_3 (flows 2, 3, 5, messages per second
# of each link's tlog): the GCS link is PX4's "normal" mode, the API link its "onboard" mode.  Strings name the
# builders :meth:`MavlinkVehicle.build` fills in itself.  Ground truth (HIL_STATE_QUATERNION) only when asked
# (SET_MESSAGE_INTERVAL, or the shell's --stream-truth).  Not streamed although PX4 does: OPEN_DRONE_ID_*,
# PING (requests), GPS_GLOBAL_ORIGIN is sent every 10 s here (PX4: on change).  The builders are wrapped in
# :func:`~autopilot.mavlink.telemetry_memo.last_built`: both links' copies of a stream due in the same poll are one
# build (SYSTEM_TIME and TIMESYNC stay bare: MavlinkVehicle.build recognises them by identity).
STREAMS = {
    M.MAVLINK_MSG_ID_SYS_STATUS: (last_built(sys_status), 1.0, 0.2),
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: (last_built(extended_sys_state), 1.0, 1.0),
    M.MAVLINK_MSG_ID_ATTITUDE: (last_built(attitude), 1 / 50, 1 / 100),
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: (last_built(attitude_quaternion), 1 / 50, 1 / 50),
    M.MAVLINK_MSG_ID_ATTITUDE_TARGET: (last_built(attitude_target), 1 / 50, 1 / 10),
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: (last_built(global_position_int), 1 / 50, 1 / 50),
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: (last_built(local_position_ned), 1 / 50, 1 / 30),
    M.MAVLINK_MSG_ID_GPS_RAW_INT: (last_built(gps_raw_int), 1 / 5, 1 / 5),
    M.MAVLINK_MSG_ID_VFR_HUD: (last_built(vfr_hud), 1 / 4, 1 / 10),
    M.MAVLINK_MSG_ID_ALTITUDE: (last_built(altitude), 1.0, 1 / 10),
    M.MAVLINK_MSG_ID_BATTERY_STATUS: (last_built(battery_status), 2.0, 2.0),
    M.MAVLINK_MSG_ID_HOME_POSITION: (last_built(home_position), 2.0, 2.0),
    M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: (last_built(servo_output_raw), 1 / 50, 1 / 10),
    M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: (last_built(actuator_output_status), None, None),
    M.MAVLINK_MSG_ID_HIL_STATE_QUATERNION: ("truth", None, None),
    M.MAVLINK_MSG_ID_ESTIMATOR_STATUS: (last_built(estimator_status), 2.0, 1.0),
    M.MAVLINK_MSG_ID_ODOMETRY: (last_built(odometry), None, 1 / 30),
    M.MAVLINK_MSG_ID_HIGHRES_IMU: (last_built(highres_imu), None, 1 / 50),
    M.MAVLINK_MSG_ID_SCALED_PRESSURE: (last_built(scaled_pressure), 1.0, 1.0),
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: (last_built(position_target_local_ned), 1 / 50, 1 / 10),
    M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT: (last_built(position_target_global_int), 1.0, 1 / 10),
    M.MAVLINK_MSG_ID_VIBRATION: ("vibration", 10.0, 2.0),
    M.MAVLINK_MSG_ID_ORBIT_EXECUTION_STATUS: (last_built(orbit_execution_status), 1 / 2, 1 / 5),
    M.MAVLINK_MSG_ID_SYSTEM_TIME: (system_time, None, 1.0),
    M.MAVLINK_MSG_ID_TIMESYNC: (timesync_request, None, 1 / 10),
    M.MAVLINK_MSG_ID_MISSION_CURRENT: ("mission_current", 1.0, 1.0),
    M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: (last_built(gps_global_origin), 10.0, 10.0),
}

F.make(*(M.mavlink_map[mid] for mid in (*STREAMS, M.MAVLINK_MSG_ID_HEARTBEAT)))   # their classes, at import
# the hot builders' classes as module names (one global load instead of a global and an attribute)
_ATTITUDE, _ATTITUDE_Q = F.MAVLink_attitude_message, F.MAVLink_attitude_quaternion_message
_SYS_STATUS = F.MAVLink_sys_status_message
_GLOBAL_POSITION_INT, _LOCAL_POSITION_NED = F.MAVLink_global_position_int_message, F.MAVLink_local_position_ned_message
_VFR_HUD, _ALTITUDE = F.MAVLink_vfr_hud_message, F.MAVLink_altitude_message
_SERVO_OUTPUT_RAW, _HIGHRES_IMU = F.MAVLink_servo_output_raw_message, F.MAVLink_highres_imu_message
_GPS_RAW_INT, _ODOMETRY = F.MAVLink_gps_raw_int_message, F.MAVLink_odometry_message

#: intervals (s) of the ground-truth stream with ``--stream-truth`` (GCS link, API link)
TRUTH_INTERVALS = (0.1, 0.04)
