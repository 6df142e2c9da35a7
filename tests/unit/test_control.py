"""Rate PID (derivative on measurement, integrator limit, anti-windup), attitude control (tilt before yaw),
position control basics."""
from __future__ import annotations

import math

import pytest

from autopilot.control.attitude import AttitudeControl
from autopilot.control.position import PositionControl, thrust_to_attitude
from autopilot.control.rate import RateControl
from autopilot.frames import euler_to_quat, quat_from_axis_angle, quat_mul, quat_normalize, quat_to_dcm, quat_yaw
from autopilot.param_table import build_registry

DT = 0.004


def _params(**kv):
    p = build_registry()
    for k, v in kv.items():
        p.set(k, v)
    return p


# ----------------------------------------------------------------------------- rate control
def test_derivative_on_measurement_no_kick_on_setpoint_step():
    p = _params(MC_ROLLRATE_I=0.0)
    rc = RateControl(p)
    for _ in range(50):
        out = rc.update((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), DT, False)
    assert out == [0.0, 0.0, 0.0]
    out = rc.update((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), DT, False)          # setpoint step
    assert out[0] == pytest.approx(p["MC_ROLLRATE_P"] * 1.0, abs=1e-15)    # pure P: no derivative kick


def test_derivative_acts_on_measured_rate_change():
    p = _params(MC_ROLLRATE_I=0.0)
    rc = RateControl(p)
    rc.update((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), DT, False)
    out = rc.update((0.2, 0.0, 0.0), (0.0, 0.0, 0.0), DT, False)          # the measurement jumps
    kp, kd = p["MC_ROLLRATE_P"], p["MC_ROLLRATE_D"]
    alpha = DT / (DT + 1 / (2 * math.pi * p["IMU_DGYRO_CUTOFF"]))
    assert out[0] == pytest.approx(-kp * 0.2 - kd * alpha * 0.2 / DT, rel=1e-12)
    assert out[0] < -kp * 0.2                                               # damping opposes the motion


def test_integrator_limit():
    p = _params()
    rc = RateControl(p)
    for _ in range(2000):
        rc.update((0.0, 0.0, 0.0), (2.0, -2.0, 2.0), DT, False)
    assert rc.integral == pytest.approx([p["MC_RR_INT_LIM"], -p["MC_PR_INT_LIM"], p["MC_YR_INT_LIM"]])


def test_integrator_gain_reduced_for_large_errors_and_off_when_landed():
    rc = RateControl(_params())
    rc.update((0.0, 0.0, 0.0), (math.radians(450), 0.0, 0.0), DT, False)
    assert rc.integral[0] == 0.0                                            # i_factor = 0 beyond 400 deg/s
    rc.update((0.0, 0.0, 0.0), (1.0, 1.0, 1.0), DT, True)
    assert rc.integral == [0.0, 0.0, 0.0]                                   # landed: no integration


def test_anti_windup_freezes_in_saturated_direction():
    rc = RateControl(_params())
    sat_pos, sat_neg = (True, False, False), (False, True, False)
    for _ in range(100):
        rc.update((0.0, 0.0, 0.0), (1.0, -1.0, 1.0), DT, False, sat_pos, sat_neg)
    assert rc.integral[0] == 0.0 and rc.integral[1] == 0.0                 # frozen towards the saturation
    assert rc.integral[2] > 0.0                                             # yaw not saturated: integrates
    for _ in range(10):
        rc.update((0.0, 0.0, 0.0), (-1.0, 1.0, 0.0), DT, False, sat_pos, sat_neg)
    assert rc.integral[0] < 0.0 and rc.integral[1] > 0.0                   # unwinding is allowed


# ----------------------------------------------------------------------------- attitude control
def test_attitude_small_roll_error_gives_roll_rate():
    p = _params()
    ac = AttitudeControl(p)
    sp = ac.update((1.0, 0.0, 0.0, 0.0), euler_to_quat(math.radians(10), 0.0, 0.0))
    assert sp[0] == pytest.approx(p["MC_ROLL_P"] * 2 * math.sin(math.radians(5)), rel=1e-12)
    assert sp[1] == pytest.approx(0.0, abs=1e-12) and sp[2] == pytest.approx(0.0, abs=1e-12)
    sp = ac.update((1.0, 0.0, 0.0, 0.0), euler_to_quat(0.0, 0.0, math.radians(4)))
    assert sp[2] == pytest.approx(p["MC_YAW_P"] * 2 * math.sin(math.radians(2)), rel=0.01)   # small-error yaw gain = MC_YAW_P
    sp = ac.update((1.0, 0.0, 0.0, 0.0), euler_to_quat(math.radians(80), 0.0, math.radians(170)))
    assert abs(sp[0]) <= math.radians(p["MC_ROLLRATE_MAX"]) + 1e-12
    assert abs(sp[2]) <= math.radians(p["MC_YAWRATE_MAX"]) + 1e-12


def _tilt_and_yaw_error(q, qd):
    zc, zd = [r[2] for r in quat_to_dcm(q)], [r[2] for r in quat_to_dcm(qd)]
    tilt = math.acos(max(-1.0, min(1.0, sum(a * b for a, b in zip(zc, zd)))))
    yaw = abs((quat_yaw(qd) - quat_yaw(q) + math.pi) % (2 * math.pi) - math.pi)
    return tilt, yaw


def test_tilt_before_yaw():
    p = _params()
    ac = AttitudeControl(p)
    q = (1.0, 0.0, 0.0, 0.0)
    qd = euler_to_quat(math.radians(20), 0.0, math.radians(20))       # equal roll and yaw errors
    sp = ac.update(q, qd)
    tilt_rate, yaw_rate = math.hypot(sp[0], sp[1]), abs(sp[2])
    print(f"\n20 deg roll + 20 deg yaw error: tilt rate {math.degrees(tilt_rate):.0f} deg/s, "
          f"yaw rate {math.degrees(yaw_rate):.0f} deg/s")
    assert tilt_rate > 2.5 * yaw_rate
    # fly it with perfect rate tracking: the tilt error is gone long before the yaw error
    t_tilt = t_yaw = None
    tilt0, yaw0 = _tilt_and_yaw_error(q, qd)
    for k in range(1, 1000):
        w = ac.update(q, qd)
        n = math.sqrt(sum(c * c for c in w))
        q = quat_normalize(quat_mul(q, quat_from_axis_angle(w, n * DT)))
        tilt, yaw = _tilt_and_yaw_error(q, qd)
        if t_tilt is None and tilt < 0.1 * tilt0:
            t_tilt = k * DT
        if t_yaw is None and yaw < 0.1 * yaw0:
            t_yaw = k * DT
    print(f"90 % of the tilt error corrected after {t_tilt:.2f} s, of the yaw error after {t_yaw:.2f} s")
    assert t_tilt is not None and t_yaw is not None and t_tilt < 0.5 * t_yaw


def test_yaw_weight_one_treats_axes_alike():
    ac = AttitudeControl(_params(MC_YAW_WEIGHT=1.0, MC_YAW_P=9.0))
    sp = ac.update((1.0, 0.0, 0.0, 0.0), euler_to_quat(0.0, 0.0, math.radians(10)))
    sr = ac.update((1.0, 0.0, 0.0, 0.0), euler_to_quat(math.radians(10), 0.0, 0.0))
    assert sp[2] == pytest.approx(sr[0], rel=1e-9)


# ----------------------------------------------------------------------------- position control
def test_position_control_hover_and_tilt_direction():
    p = _params()
    pc = PositionControl(p)
    hover = p["MPC_THR_HOVER"]
    thr, vsp = pc.update((0.0, 0.0, -10.0), (0.0, 0.0, 0.0), (0.0, 0.0, -10.0), (0.0, 0.0, 0.0),
                         (float("nan"),) * 3, 0.008)
    assert thr == pytest.approx((0.0, 0.0, -hover), abs=1e-12)
    q, mag = thrust_to_attitude(thr, 0.3)
    assert mag == pytest.approx(hover) and quat_yaw(q) == pytest.approx(0.3)
    # target 1 m north: the thrust vector tilts north (nose down: negative pitch for yaw 0)
    pc.reset()
    thr, vsp = pc.update((0.0, 0.0, -10.0), (0.0, 0.0, 0.0), (1.0, 0.0, -10.0), (0.0, 0.0, 0.0),
                         (float("nan"),) * 3, 0.008)
    assert vsp[0] == pytest.approx(p["MPC_XY_P"]) and thr[0] > 0
    q, _ = thrust_to_attitude(thr, 0.0)
    assert 2 * (q[0] * q[2] - q[3] * q[1]) < 0


def test_position_control_tilt_limit():
    p = _params()
    pc = PositionControl(p)
    thr, _ = pc.update((0.0, 0.0, -10.0), (0.0, 0.0, 0.0), (0.0, 0.0, -10.0), (float("nan"),) * 3,
                       (30.0, 0.0, 0.0), 0.008)
    tilt = math.atan2(math.hypot(thr[0], thr[1]), -thr[2])
    assert tilt <= math.radians(p["MPC_TILTMAX_AIR"]) + 1e-9
