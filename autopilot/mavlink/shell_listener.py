"""The MAVLink shell's ``listener TOPIC``: a flight status printed as PX4's uORB listener prints a topic.

PX4's ``listener vehicle_attitude`` prints ``TOPIC: vehicle_attitude``, then each message as
`` vehicle_attitude`` followed by one ``    field: value`` line per field (timestamps with "(x seconds
ago)", floats with four decimals, arrays in brackets).  Here each topic is a pure function of the
:class:`~autopilot.stack_io.FlightStatus` (PX4's field names, PX4's units); fields PX4 has and this vehicle
does not are left out.  Pure: values in, text out.
"""
from __future__ import annotations

import math

from autopilot.frames import quat_to_euler, quat_yaw
from autopilot.modes.mode_table import nav_state
from autopilot.stack_io import FlightStatus

_NEVER = -(10 ** 12) // 2


def _f(v: float, digits: int = 4) -> str:
    return "nan" if v != v else f"{v:.{digits}f}"


def _vec(v, digits: int = 4) -> str:
    return "[" + ", ".join(_f(float(x), digits) for x in v) + "]"


def _b(v) -> str:
    return "True" if v else "False"


def _stamp(t_us: int, now_us: int) -> str:
    return f"{max(0, t_us)} ({max(0, now_us - t_us) * 1e-6:.6f} seconds ago)"


def _vehicle_status(st: FlightStatus, now_us: int, ids) -> list | None:
    sysid, compid, mav_type = ids
    ns = nav_state(st.mode)
    return [("timestamp", _stamp(st.t_us, now_us)),
            ("armed_time", str(st.t_armed_us if st.armed else 0)),
            ("arming_state", "2" if st.armed else "1"),
            ("nav_state", str(ns)),
            ("nav_state_user_intention", str(ns)),
            ("failsafe", _b(st.failsafe)),
            ("vehicle_type", "1"),
            ("system_type", str(mav_type)),
            ("system_id", str(sysid)),
            ("component_id", str(compid)),
            ("pre_flight_checks_pass", _b(st.prearm_ok))]


def _vehicle_local_position(st: FlightStatus, now_us: int, ids) -> list | None:
    s = st.state
    if s is None:
        return None
    e = st.estimator
    valid = e.local_position_valid if e is not None else True
    o = st.origin_lla
    lat, lon, alt = o if o is not None else (math.nan, math.nan, math.nan)
    eph = e.pos_horiz_accuracy_m if e is not None else 0.01
    epv = e.pos_vert_accuracy_m if e is not None else 0.01
    return [("timestamp", _stamp(st.t_us, now_us)),
            ("timestamp_sample", f"{s.t_us} ({max(0, st.t_us - s.t_us)} us before timestamp)"),
            ("xy_valid", _b(valid)), ("z_valid", _b(valid)), ("v_xy_valid", _b(valid)), ("v_z_valid", _b(valid)),
            ("x", _f(s.pos_ned_m[0])), ("y", _f(s.pos_ned_m[1])), ("z", _f(s.pos_ned_m[2])),
            ("vx", _f(s.vel_ned_m_s[0])), ("vy", _f(s.vel_ned_m_s[1])), ("vz", _f(s.vel_ned_m_s[2])),
            ("ax", _f(s.accel_ned_m_s2[0])), ("ay", _f(s.accel_ned_m_s2[1])), ("az", _f(s.accel_ned_m_s2[2])),
            ("heading", _f(quat_yaw(s.q_wxyz))),
            ("xy_global", _b(o is not None)), ("z_global", _b(o is not None)),
            ("ref_lat", _f(lat, 7)), ("ref_lon", _f(lon, 7)), ("ref_alt", _f(alt)),
            ("eph", _f(eph)), ("epv", _f(epv))]


def _vehicle_attitude(st: FlightStatus, now_us: int, ids) -> list | None:
    s = st.state
    if s is None:
        return None
    r, p, y = (math.degrees(a) for a in quat_to_euler(s.q_wxyz))
    return [("timestamp", _stamp(st.t_us, now_us)),
            ("timestamp_sample", f"{s.t_us} ({max(0, st.t_us - s.t_us)} us before timestamp)"),
            ("q", f"{_vec(s.q_wxyz)} (Roll: {r:.1f} deg, Pitch: {p:.1f} deg, Yaw: {y:.1f} deg)"),
            ("delta_q_reset", "[0.0000, 0.0000, 0.0000, 0.0000]"),
            ("quat_reset_counter", "0")]


def _battery_status(st: FlightStatus, now_us: int, ids) -> list | None:
    b = st.battery
    return [("timestamp", _stamp(b.t_us, now_us)),
            ("voltage_v", _f(b.voltage_v)),
            ("current_a", _f(b.current_a)),
            ("discharged_mah", _f(b.consumed_mah)),
            ("remaining", _f(b.remaining)),
            ("cell_count", str(b.cell_count)),
            ("connected", _b(b.voltage_v == b.voltage_v)),
            ("warning", str(st.battery_warning))]


def _sensor_combined(st: FlightStatus, now_us: int, ids) -> list | None:
    imu = st.sensors.imu
    if imu is None:
        return None
    return [("timestamp", _stamp(imu.t_us, now_us)),
            ("gyro_rad", _vec(imu.gyro_frd_rad_s)),
            ("gyro_integral_dt", "4000"),
            ("accelerometer_timestamp_relative", "0"),
            ("accelerometer_m_s2", _vec(imu.accel_frd_m_s2)),
            ("accelerometer_integral_dt", "4000"),
            ("accelerometer_clipping", "0"),
            ("gyro_clipping", "0")]


def _vehicle_gps_position(st: FlightStatus, now_us: int, ids) -> list | None:
    g = st.sensors.gps
    if g is None:
        return None
    v = g.vel_ned_m_s
    return [("timestamp", _stamp(st.sensors.gps_t_us, now_us)),
            ("timestamp_sample", str(g.t_us)),
            ("latitude_deg", _f(g.lat_deg, 7)),
            ("longitude_deg", _f(g.lon_deg, 7)),
            ("altitude_msl_m", _f(g.alt_amsl_m)),
            ("fix_type", str(g.fix_type)),
            ("eph", _f(g.eph_m)), ("epv", _f(g.epv_m)),
            ("vel_m_s", _f(math.hypot(v[0], v[1]))),
            ("vel_n_m_s", _f(v[0])), ("vel_e_m_s", _f(v[1])), ("vel_d_m_s", _f(v[2])),
            ("cog_rad", _f(math.atan2(v[1], v[0]))),
            ("vel_ned_valid", "True"),
            ("satellites_used", str(g.satellites))]


def _vehicle_land_detected(st: FlightStatus, now_us: int, ids) -> list | None:
    return [("timestamp", _stamp(st.t_us, now_us)),
            ("freefall", "False"),
            ("ground_contact", _b(st.ground_contact)),
            ("maybe_landed", _b(st.maybe_landed)),
            ("landed", _b(st.landed))]


def _estimator_status(st: FlightStatus, now_us: int, ids) -> list | None:
    e = st.estimator
    if e is None:
        return None
    return [("timestamp", _stamp(e.t_us, now_us)),
            ("vel_test_ratio", _f(e.vel_ratio)),
            ("pos_test_ratio", _f(e.pos_horiz_ratio)),
            ("hgt_test_ratio", _f(e.pos_vert_ratio)),
            ("mag_test_ratio", _f(e.mag_ratio)),
            ("pos_horiz_accuracy", _f(e.pos_horiz_accuracy_m)),
            ("pos_vert_accuracy", _f(e.pos_vert_accuracy_m)),
            ("solution_status_flags", str(e.flags))]


#: topic name -> builder ``fn(status, now_us, (sysid, compid, mav_type)) -> [(field, text)] or None``
TOPICS = {
    "vehicle_status": _vehicle_status,
    "vehicle_local_position": _vehicle_local_position,
    "vehicle_attitude": _vehicle_attitude,
    "battery_status": _battery_status,
    "sensor_combined": _sensor_combined,
    "vehicle_gps_position": _vehicle_gps_position,
    "vehicle_land_detected": _vehicle_land_detected,
    "estimator_status": _estimator_status,
}


def format_topic(topic: str, status: FlightStatus, now_us: int, ids: tuple) -> str | None:
    """One message of a topic, as PX4's listener prints it (`` topic`` then ``    field: value`` lines).

    Parameters
    ----------
    topic : str
        A key of :data:`TOPICS` (PX4's uORB topic name).
    status : FlightStatus
        The flight status the message is taken from.
    now_us : int
        Vehicle time now, us (for "seconds ago").
    ids : tuple of 3 int
        ``(sysid, compid, mav_type)`` of the vehicle (vehicle_status).

    Returns
    -------
    str or None
        The text (lines ending in ``\\n``); None when the topic has not been published yet (no state, no
        GPS sample, flying on truth for estimator_status).

    Raises
    ------
    KeyError
        ``topic`` is not in :data:`TOPICS`.
    """
    fields = TOPICS[topic](status, now_us, ids)
    if fields is None:
        return None
    return f" {topic}\n" + "".join(f"    {k}: {v}\n" for k, v in fields)
