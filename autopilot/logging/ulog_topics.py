"""FlightStatus / SensorFrame / GroundTruth -> PX4 uORB topic records, pure (no files, no clocks).

Each ``*_record`` function returns ``{field: value}`` for the fields of one PX4 v1.15 topic
(:data:`autopilot.logging.px4_formats.FORMATS`) that this vehicle has; the writer fills the others with
zeros.  Array fields are given whole (``"q": (w, x, y, z)``).  The topics written at 50-250 Hz
(sensor_combined, the rate and thrust setpoints, the attitude and angular-velocity ground truth) return
instead a tuple of every value in field order (arrays flattened, trailing padding left out), which the
writer packs without a lookup: the logger's budget is 10 % of the simulation speed.  Units and frames are PX4's: SI units,
NED local frame, FRD body frame, quaternions ``[w, x, y, z]`` body -> NED, timestamps in us of vehicle
time.  NaN where PX4 puts NaN (setpoints not controlled, unused motors, unknown values).

Which records are due at which tick (PX4's logger intervals, SDLOG_PROFILE) is
:class:`autopilot.logging.ulog_recorder.UlogRecorder`.
"""
from __future__ import annotations

import math

from autopilot.frames import ned_to_lla, quat_to_euler, quat_yaw
from autopilot.messages import EkfInnovations, ImuSample, VehicleState
from autopilot.modes.mode_table import MODE_TABLE
from autopilot.stack_io import FlightStatus

NAN = float("nan")
INF = float("inf")
MOTOR_SLOTS = 12                 # actuator_motors.control[12]
ARMING_STATE_STANDBY, ARMING_STATE_ARMED = 1, 2
VEHICLE_TYPE_ROTARY_WING = 1
MANUAL_SOURCE_MAVLINK_0 = 2      # manual_control_setpoint.SOURCE_MAVLINK_0
_NO_INNOV = EkfInnovations()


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


def sensor_combined_record(t_us: int, imu: ImuSample, dt_us: int) -> dict:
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


def vehicle_rates_setpoint_record(st: FlightStatus) -> dict:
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


def vehicle_thrust_setpoint_record(st: FlightStatus) -> dict:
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


def vehicle_status_record(st: FlightStatus, nav_state_t_us: int, ids: tuple[int, int, int]) -> dict:
    """``vehicle_status``: arming, navigation state (PX4 nav_state), failsafe, pre-flight checks.

    Parameters
    ----------
    st : FlightStatus
        The step's status.
    nav_state_t_us : int
        Vehicle time the current mode was entered, us.
    ids : tuple of 3 int
        (MAV_TYPE, system id, component id).

    Returns
    -------
    dict
    """
    info = MODE_TABLE.get(st.mode)
    nav = info.nav_state if info is not None else 0
    return {"timestamp": st.t_us, "armed_time": st.t_armed_us if st.armed else 0, "nav_state_timestamp": nav_state_t_us,
            "arming_state": ARMING_STATE_ARMED if st.armed else ARMING_STATE_STANDBY, "nav_state_user_intention": nav,
            "nav_state": nav, "vehicle_type": VEHICLE_TYPE_ROTARY_WING, "failsafe": bool(st.failsafe),
            "system_type": ids[0], "system_id": ids[1], "component_id": ids[2], "safety_off": True,
            "power_input_valid": True, "pre_flight_checks_pass": bool(st.prearm_ok)}


def vehicle_land_detected_record(st: FlightStatus) -> dict:
    """``vehicle_land_detected``: the land detector's verdict.

    Parameters
    ----------
    st : FlightStatus
        The step's status.

    Returns
    -------
    dict
    """
    landed = bool(st.landed)
    return {"timestamp": st.t_us, "ground_contact": landed, "maybe_landed": landed, "landed": landed,
            "in_descend": bool(st.nav.landing), "close_to_ground_or_skipped_check": landed, "at_rest": landed}


def estimator_status_record(st: FlightStatus) -> dict:
    """``estimator_status``: test ratios (squared, PX4's), accuracies (m), ESTIMATOR_STATUS_FLAGS.

    Parameters
    ----------
    st : FlightStatus
        The step's status (``st.estimator`` must not be None).

    Returns
    -------
    dict
    """
    es = st.estimator
    checks = ((es.vel_ratio > 1.0) * 3 | (es.pos_horiz_ratio > 1.0) << 2 | (es.pos_vert_ratio > 1.0) << 3
              | (es.mag_ratio > 1.0) << 7)
    return {"timestamp": st.t_us, "timestamp_sample": es.t_us, "pos_horiz_accuracy": es.pos_horiz_accuracy_m,
            "pos_vert_accuracy": es.pos_vert_accuracy_m, "mag_test_ratio": es.mag_ratio, "vel_test_ratio": es.vel_ratio,
            "pos_test_ratio": es.pos_horiz_ratio, "hgt_test_ratio": es.pos_vert_ratio, "hagl_test_ratio": NAN,
            "mag_inclination_deg": NAN, "mag_inclination_ref_deg": NAN, "mag_strength_gs": NAN,
            "mag_strength_ref_gs": NAN, "innovation_check_flags": checks, "solution_status_flags": es.flags}


def estimator_innovation_records(st: FlightStatus) -> tuple[dict, dict, dict]:
    """``estimator_innovations``, ``estimator_innovation_variances``, ``estimator_innovation_test_ratios``.

    GNSS velocity (NED, m/s), GNSS position (NE, m) and height (D, m), baro height (D, m) and magnetic
    heading (rad); their variances (squared units) and squared test ratios.  NaN: not fused yet.

    Parameters
    ----------
    st : FlightStatus
        The step's status (``st.estimator`` must not be None).

    Returns
    -------
    tuple of 3 dict
        The innovations, variances and test ratios records.
    """
    es = st.estimator
    i = es.innovations or _NO_INNOV
    t, ts = st.t_us, es.t_us
    out = []
    for vel, pos, hgt, baro, hdg in (
            (i.gps_vel_ned_m_s, i.gps_pos_ne_m, i.gps_hgt_m, i.baro_hgt_m, i.heading_rad),
            (i.gps_vel_var_m2_s2, i.gps_pos_var_m2, i.gps_hgt_var_m2, i.baro_hgt_var_m2, i.heading_var_rad2),
            (i.gps_vel_ratio, i.gps_pos_ratio, i.gps_hgt_ratio, i.baro_hgt_ratio, i.heading_ratio)):
        out.append({"timestamp": t, "timestamp_sample": ts, "gps_hvel": vel[:2], "gps_vvel": vel[2], "gps_hpos": pos,
                    "gps_vpos": hgt, "baro_vpos": baro, "heading": hdg})
    return out[0], out[1], out[2]


def battery_status_record(st: FlightStatus) -> dict:
    """``battery_status``: voltage (V), current (A), discharged (mAh), remaining (0..1), warning.

    Parameters
    ----------
    st : FlightStatus
        The step's status.

    Returns
    -------
    dict
    """
    b = st.battery
    return {"timestamp": st.t_us, "voltage_v": b.voltage_v, "voltage_filtered_v": b.voltage_v,
            "current_a": b.current_a, "current_filtered_a": b.current_a, "current_average_a": b.current_a,
            "discharged_mah": b.consumed_mah, "remaining": b.remaining, "scale": 1.0, "time_remaining_s": NAN,
            "temperature": NAN, "connected": True, "cell_count": b.cell_count, "id": 1,
            "warning": st.battery_warning}


def manual_control_setpoint_record(st: FlightStatus) -> dict:
    """``manual_control_setpoint``: the MANUAL_CONTROL sticks in PX4's ranges (all in [-1, 1]).

    Parameters
    ----------
    st : FlightStatus
        The step's status (``st.manual_sticks`` must not be None).

    Returns
    -------
    dict
    """
    x, y, z, r = st.manual_sticks
    return {"timestamp": st.t_us, "timestamp_sample": st.manual_t_us, "roll": y, "pitch": x, "yaw": r,
            "throttle": 2.0 * z - 1.0, "valid": st.t_us - st.manual_t_us < 500_000,
            "data_source": MANUAL_SOURCE_MAVLINK_0}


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
