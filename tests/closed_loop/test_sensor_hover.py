"""Closed-loop hover flown on the EKF (``truth_control=False``) with the px4_gazebo sensor models: GNSS
correlated error through the 120 ms receiver delay, baro drift, magnetometer bias and the location's
declination (taken by the EKF from its table, EKF2_DECL_TYPE = 7), IMU vibration at the rotors' speeds.

Judged on ground truth; limits are about twice the figures measured with seed 1 (printed with ``-s``):
takeoff to 10 m, hold 30 s: altitude error, horizontal wander (the GNSS error's random walk: the
vehicle follows its estimate), estimate-vs-truth errors, and the IMU's vibration level at hover.
"""
from __future__ import annotations

import math

import numpy as np

from autopilot.frames import lla_to_ned, ned_to_lla, quat_yaw
from autopilot.modes.mode_table import Mode
from autopilot.param_table import build_registry
from autopilot.stack_io import Arm, Takeoff
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle

# about twice the values measured with seed 1: 0.110 m, 0.327 m, 0.253 m, 0.276 m, 0.27 deg, 0.31 m/s^2
ALT_ERR_MAX_M = 0.25
WANDER_MAX_M = 0.65
H_RMS_MAX_M = 0.5
V_RMS_MAX_M = 0.55
YAW_RMS_MAX_DEG = 0.55
VIB_MAX_M_S2 = 0.6


def test_hover_on_the_ekf_with_sensor_error_models():
    p = build_registry()
    p.set("MIS_TAKEOFF_ALT", 10.0)
    veh = make_vehicle(SimConfig(seed=1, sensor_preset="px4_gazebo"), p, truth_control=False)
    sim = veh.sim
    while sim.t_us < 20e6 and not veh.status.prearm_ok:
        veh.run_for(0.1)
    assert veh.status.prearm_ok, veh.status.prearm_reason
    assert veh.command(Arm()).result == 0 and veh.command(Takeoff()).result == 0
    while sim.t_us < 60e6 and not (veh.status.mode == Mode.HOLD and abs(sim.x[2] + 10.0) < 0.3):
        veh.run_for(0.1)
    assert veh.status.mode == Mode.HOLD
    veh.run_for(5.0)
    home = sim.cfg.home_lla
    truth, err, acc, yaw_err = [], [], [], []
    for _ in range(30 * 250):
        st = veh.tick()
        truth.append((sim.x[0], sim.x[1], sim.x[2]))
        e = lla_to_ned(*ned_to_lla(*st.state.pos_ned_m, *st.origin_lla), *home)
        err.append((e[0] - sim.x[0], e[1] - sim.x[1], e[2] - sim.x[2]))
        dy = quat_yaw(st.state.q_wxyz) - quat_yaw(tuple(sim.x[6:10]))
        yaw_err.append((dy + math.pi) % (2 * math.pi) - math.pi)
        acc.append(st.sensors.imu.accel_frd_m_s2)
    assert not sim.crashed
    tr, er, ac = np.array(truth), np.array(err), np.array(acc)
    alt_err = float(np.max(np.abs(tr[:, 2] + 10.0)))
    wander = float(np.max(np.hypot(tr[:, 0] - tr[0, 0], tr[:, 1] - tr[0, 1])))
    h_rms = float(np.sqrt(np.mean(er[:, 0] ** 2 + er[:, 1] ** 2)))
    v_rms = float(np.sqrt(np.mean(er[:, 2] ** 2)))
    yaw_rms = math.degrees(float(np.sqrt(np.mean(np.square(yaw_err)))))
    vib = ac.std(axis=0)
    print(f"\nhover 30 s on the EKF: max altitude error {alt_err:.3f} m, horizontal wander {wander:.3f} m; "
          f"estimate vs truth: horizontal RMS {h_rms:.3f} m, vertical RMS {v_rms:.3f} m, yaw RMS {yaw_rms:.2f} deg; "
          f"IMU accel std at hover (vibration + noise) {vib.round(3)} m/s^2")
    assert alt_err < ALT_ERR_MAX_M
    assert wander < WANDER_MAX_M
    assert h_rms < H_RMS_MAX_M and v_rms < V_RMS_MAX_M and yaw_rms < YAW_RMS_MAX_DEG
    assert 0.05 < min(vib) and max(vib) < VIB_MAX_M_S2       # the rotors do shake the IMU
