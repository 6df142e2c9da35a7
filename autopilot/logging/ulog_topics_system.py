"""Vehicle-state PX4 topics from a FlightStatus, pure: vehicle_status, vehicle_land_detected, estimator_status
and the estimator_innovation* topics, battery_status, manual_control_setpoint.

Same conventions as :mod:`autopilot.logging.ulog_topics`: ``{field: value}`` of the fields this vehicle
has, PX4's units (SI, squared test ratios, sticks in [-1, 1]), NaN where PX4 puts NaN.
"""
from __future__ import annotations

from autopilot.messages import EkfInnovations
from autopilot.modes.mode_table import MODE_TABLE
from autopilot.stack_io import FlightStatus

NAN = float("nan")
ARMING_STATE_STANDBY, ARMING_STATE_ARMED = 1, 2
VEHICLE_TYPE_ROTARY_WING = 1
MANUAL_SOURCE_MAVLINK_0 = 2      # manual_control_setpoint.SOURCE_MAVLINK_0
_NO_INNOV = EkfInnovations()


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
    return {"timestamp": st.t_us, "ground_contact": bool(st.ground_contact), "maybe_landed": bool(st.maybe_landed),
            "landed": landed,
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


def hover_thrust_estimate_record(st: FlightStatus) -> dict:
    """``hover_thrust_estimate``: the hover-thrust estimator's state (normalised thrust, m/s^2) and validity.

    Parameters
    ----------
    st : FlightStatus
        The step's status (``st.hover_thrust`` must not be None).

    Returns
    -------
    dict
    """
    h = st.hover_thrust
    return {"timestamp": st.t_us, "timestamp_sample": h.t_us, "hover_thrust": h.hover_thrust,
            "hover_thrust_var": h.hover_thrust_var, "accel_innov": h.accel_innov, "accel_innov_var": h.accel_innov_var,
            "accel_innov_test_ratio": h.accel_innov_test_ratio, "accel_noise_var": h.accel_noise_var,
            "valid": h.valid}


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
