"""FlightStatus / SensorFrame / GroundTruth -> PX4 uORB topic records, pure (no files, no clocks).

Each ``*_record`` function returns ``{field: value}`` for the fields of one PX4 v1.15 topic
(:data:`autopilot.logging.px4_formats.FORMATS`) that this vehicle has; the writer fills the others with
zeros.  Array fields are given whole (``"q": (w, x, y, z)``).  The topics written at 50-250 Hz
(sensor_combined, the rate and thrust setpoints, the attitude and angular-velocity ground truth) return
instead a tuple of every value in field order (arrays flattened, trailing padding left out), which the
writer packs without a lookup: the logger's budget is 10 % of the simulation speed.  Units and frames are PX4's: SI units,
NED local frame, FRD body frame, quaternions ``[w, x, y, z]`` body -> NED, timestamps in us of vehicle
time.  NaN where PX4 puts NaN (setpoints not controlled, unused motors, unknown values).

The vehicle-state topics (vehicle_status, vehicle_land_detected, estimator_*, battery_status,
manual_control_setpoint) are in :mod:`autopilot.logging.ulog_topics_system`.  Which records are due at
which tick (PX4's logger intervals, SDLOG_PROFILE) is
:class:`autopilot.logging.ulog_recorder.UlogRecorder`.
"""
from __future__ import annotations

import math

from autopilot.frames import ned_to_lla, quat_to_euler, quat_yaw
from autopilot.messages import ImuSample, VehicleState
from autopilot.stack_io import FlightStatus

NAN = float("nan")
INF = float("inf")
MOTOR_SLOTS = 12                 # actuator_motors.control[12]


def _valid(st: FlightStatus) -> tuple[bool, bool, bool]:
    """(local position valid, global position valid, attitude valid) of the estimate flown on."""
    es = st.estimator
    if es is None:
        return st.state is not None, st.origin_lla is not None, st.state is not None
    return es.local_position_valid, es.global_position_valid, es.attitude_valid


def vehicle_attitude_record(st: FlightStatus) -> dict:
    """``vehicle_attitude``: the estimated attitude (quaternion body FRD -> NED).

    Parameters
    ----------
    st : FlightStatus
        The step's status (``st.state`` must not be None).

    Returns
    -------
    dict
    """
    t = st.t_us
    return {"timestamp": t, "timestamp_sample": st.state.t_us, "q": st.state.q_wxyz}


def vehicle_local_position_record(st: FlightStatus) -> dict:
    """``vehicle_local_position``: the estimate in the local NED frame (m, m/s, m/s^2) with validity.

    Parameters
    ----------
    st : FlightStatus
        The step's status (``st.state`` must not be None).

    Returns
    -------
    dict
    """
    s = st.state
    loc_ok, glob_ok, att_ok = _valid(st)
    (x, y, z), (vx, vy, vz), (ax, ay, az) = s.pos_ned_m, s.vel_ned_m_s, s.accel_ned_m_s2
    ref = st.origin_lla or (0.0, 0.0, 0.0)
    es, var = st.estimator, st.variance
    r = {"timestamp": st.t_us, "timestamp_sample": s.t_us, "ref_lat": ref[0], "ref_lon": ref[1], "ref_alt": ref[2],
         "x": x, "y": y, "z": z, "vx": vx, "vy": vy, "vz": vz, "z_deriv": vz, "ax": ax, "ay": ay, "az": az,
         "heading": quat_yaw(s.q_wxyz), "unaided_heading": NAN, "vxy_max": INF, "vz_max": INF,
         "hagl_min": INF, "hagl_max": INF, "xy_valid": loc_ok, "z_valid": loc_ok, "v_xy_valid": loc_ok,
         "v_z_valid": loc_ok, "heading_good_for_control": att_ok, "xy_global": glob_ok, "z_global": glob_ok}
    if st.home is not None:
        r["dist_bottom"] = st.home.ned_m[2] - z
    if es is not None:
        r["eph"], r["epv"] = es.pos_horiz_accuracy_m, es.pos_vert_accuracy_m
    if var is not None:
        vn, ve, vd = var.vel_ned_m2_s2
        r["evh"], r["evv"] = math.sqrt(max(vn + ve, 0.0)), math.sqrt(max(vd, 0.0))
        r["heading_var"] = var.att_rad2[2]
        r["tilt_var"] = var.att_rad2[0] + var.att_rad2[1]
    return r


def vehicle_global_position_record(st: FlightStatus) -> dict:
    """``vehicle_global_position``: the estimate as WGS-84 latitude/longitude (deg) and AMSL altitude (m).

    Parameters
    ----------
    st : FlightStatus
        The step's status (``st.state`` and ``st.origin_lla`` must not be None).

    Returns
    -------
    dict
    """
    s = st.state
    lat, lon, alt = ned_to_lla(*s.pos_ned_m, *st.origin_lla)
    es = st.estimator
    r = {"timestamp": st.t_us, "timestamp_sample": s.t_us, "lat": lat, "lon": lon, "alt": alt,
         "alt_ellipsoid": alt, "terrain_alt": NAN}
    if es is not None:
        r["eph"], r["epv"] = es.pos_horiz_accuracy_m, es.pos_vert_accuracy_m
    return r


def gps_record(st: FlightStatus, utc_offset_us: int) -> dict:
    """``vehicle_gps_position`` / ``sensor_gps``: the newest GNSS fix.

    Parameters
    ----------
    st : FlightStatus
        The step's status (``st.sensors.gps`` must not be None).
    utc_offset_us : int
        UTC minus vehicle time, us (``time_utc_usec`` = sample time + offset; 0 = unknown, then
        ``time_utc_usec`` is 0).

    Returns
    -------
    dict
    """
    g = st.sensors.gps
    vn, ve, vd = g.vel_ned_m_s
    return {"timestamp": st.sensors.gps_t_us, "timestamp_sample": g.t_us, "latitude_deg": g.lat_deg,
            "longitude_deg": g.lon_deg, "altitude_msl_m": g.alt_amsl_m, "altitude_ellipsoid_m": g.alt_amsl_m,
            "time_utc_usec": g.t_us + utc_offset_us if utc_offset_us else 0, "eph": g.eph_m, "epv": g.epv_m,
            "vel_m_s": math.hypot(vn, ve), "vel_n_m_s": vn, "vel_e_m_s": ve, "vel_d_m_s": vd,
            "cog_rad": math.atan2(ve, vn), "heading": NAN, "heading_offset": NAN, "fix_type": g.fix_type,
            "vel_ned_valid": True, "satellites_used": g.satellites}


def sensor_combined_record(t_us: int, imu: ImuSample, dt_us: int) -> tuple:
    """``sensor_combined``: the IMU sample (FRD body frame; rad/s and m/s^2).

    Parameters
    ----------
    t_us : int
        Vehicle time of the tick, us.
    imu : ImuSample
        The tick's IMU sample.
    dt_us : int
        Integration interval of the sample (the control period), us.

    Returns
    -------
    tuple
        Every field in order: timestamp, gyro_rad[3], gyro_integral_dt, accelerometer_timestamp_relative,
        accelerometer_m_s2[3], accelerometer_integral_dt, the clipping flags and calibration counts.
    """
    return (t_us, *imu.gyro_frd_rad_s, dt_us, 0, *imu.accel_frd_m_s2, dt_us, 0, 0, 0, 0)


def vehicle_attitude_setpoint_record(st: FlightStatus) -> dict:
    """``vehicle_attitude_setpoint``: attitude setpoint (quaternion and Euler, rad) and thrust (body FRD, 0..1).

    Parameters
    ----------
    st : FlightStatus
        The step's status.

    Returns
    -------
    dict
    """
    q = st.att_sp_q
    roll, pitch, yaw = quat_to_euler(q)
    return {"timestamp": st.t_us, "roll_body": roll, "pitch_body": pitch, "yaw_body": yaw, "q_d": q,
            "thrust_body": (0.0, 0.0, -st.thrust_norm)}


def vehicle_rates_setpoint_record(st: FlightStatus) -> tuple:
    """``vehicle_rates_setpoint``: body rate setpoint (FRD, rad/s) and thrust (body FRD, 0..1).

    Parameters
    ----------
    st : FlightStatus
        The step's status.

    Returns
    -------
    tuple
        Every field in order: timestamp, roll, pitch, yaw, thrust_body[3], reset_integral.
    """
    p, q, r = st.rate_sp_frd_rad_s
    return (st.t_us, p, q, r, 0.0, 0.0, -st.thrust_norm, False)


def vehicle_thrust_setpoint_record(st: FlightStatus) -> tuple:
    """``vehicle_thrust_setpoint``: collective thrust, body FRD, normalised.

    Parameters
    ----------
    st : FlightStatus
        The step's status.

    Returns
    -------
    tuple
        Every field in order: timestamp, timestamp_sample, xyz[3].
    """
    return (st.t_us, st.t_us, 0.0, 0.0, -st.thrust_norm)


def trajectory_setpoint_record(st: FlightStatus) -> dict:
    """``trajectory_setpoint``: the position controller's input (NED m, m/s, m/s^2, rad; NaN = free).

    Parameters
    ----------
    st : FlightStatus
        The step's status (``st.traj_sp`` must not be None).

    Returns
    -------
    dict
    """
    pos, vel, acc, yaw = st.traj_sp
    return {"timestamp": st.t_us, "position": pos, "velocity": vel, "acceleration": acc,
            "jerk": (NAN, NAN, NAN), "yaw": yaw, "yawspeed": NAN}


def actuator_motors_record(st: FlightStatus) -> dict:
    """``actuator_motors``: motor commands 0..1 in airframe order, NaN for the unused slots.

    Parameters
    ----------
    st : FlightStatus
        The step's status.

    Returns
    -------
    dict
    """
    m = tuple(st.motors[:MOTOR_SLOTS])
    return {"timestamp": st.t_us, "timestamp_sample": st.t_us, "control": m + (NAN,) * (MOTOR_SLOTS - len(m))}


def groundtruth_records(t_us: int, s: VehicleState, topics: tuple, origin_lla: tuple | None,
                        lla: tuple | None = None) -> list[tuple[str, dict | tuple]]:
    """The simulator's true state as PX4 SITL's ``vehicle_{attitude,angular_velocity,local_position,
    global_position}_groundtruth``.

    Parameters
    ----------
    t_us : int
        Vehicle time of the tick, us.
    s : VehicleState
        The true state (local NED relative to the simulator's home, m, m/s, m/s^2; attitude body FRD ->
        NED; rates FRD rad/s).
    topics : tuple of str
        The ground-truth topics wanted.
    origin_lla : tuple of 3 float or None
        The simulator's home (lat deg, lon deg, alt AMSL m): the local frame's reference (None: 0, and
        no global position unless ``lla`` is given).
    lla : tuple of 3 float or None
        The true WGS-84 position (deg, deg, AMSL m) if known; else computed from ``origin_lla``.

    Returns
    -------
    list of (str, dict or tuple)
        (topic, record) pairs, in the order of ``topics`` (attitude and angular velocity as value tuples
        in field order).
    """
    ts = s.t_us
    ref = origin_lla or (0.0, 0.0, 0.0)
    out = []
    for topic in topics:
        if topic == "vehicle_attitude_groundtruth":
            out.append((topic, (t_us, ts, *s.q_wxyz, 0.0, 0.0, 0.0, 0.0, 0)))
        elif topic == "vehicle_angular_velocity_groundtruth":
            out.append((topic, (t_us, ts, *s.rate_frd_rad_s, 0.0, 0.0, 0.0)))
        elif topic == "vehicle_local_position_groundtruth":
            (x, y, z), (vx, vy, vz), (ax, ay, az) = s.pos_ned_m, s.vel_ned_m_s, s.accel_ned_m_s2
            out.append((topic, {
                "timestamp": t_us, "timestamp_sample": ts, "ref_lat": ref[0], "ref_lon": ref[1], "ref_alt": ref[2],
                "x": x, "y": y, "z": z, "vx": vx, "vy": vy, "vz": vz, "z_deriv": vz, "ax": ax, "ay": ay, "az": az,
                "heading": quat_yaw(s.q_wxyz), "xy_valid": True, "z_valid": True, "v_xy_valid": True,
                "v_z_valid": True, "xy_global": True, "z_global": True, "heading_good_for_control": True}))
        elif topic == "vehicle_global_position_groundtruth" and (lla is not None or origin_lla is not None):
            lat, lon, alt = lla if lla is not None else ned_to_lla(*s.pos_ned_m, *origin_lla)
            out.append((topic, {"timestamp": t_us, "timestamp_sample": ts, "lat": lat, "lon": lon, "alt": alt,
                                "alt_ellipsoid": alt}))
    return out
