"""The EKF on the simulator's own sensor models: the GNSS delay (EKF2_GPS_DELAY) and the declination
(EKF2_MAG_DECL / EKF2_DECL_TYPE) have to be right for the estimate to be.

* Delay: a 5 m/s circle (radius 10 m, 2.5 m/s^2) sensed by ``sitl.sensors.Sensors`` (px4_gazebo: the
  receiver delivers each fix 120 ms after its time of validity, stamped at delivery).  The same sensor
  data is fused with EKF2_GPS_DELAY = 120 ms (right), 110 ms (PX4's default), 0 and 300 ms; the wrong
  delays compare the fixes with the state at the wrong time and the estimate is measurably worse.
* Declination: the simulated world's field (sitl.geomag, 3.6 deg at home), the vehicle standing at a
  40 deg heading; EKF2_DECL_TYPE = 0 with EKF2_MAG_DECL right / 10 deg off / 0, and the table (bit 0).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.estimation import ekf_params
from autopilot.estimation.ekf import EkfEstimator
from autopilot.frames import lla_to_ned, ned_to_lla, quat_conj, quat_mul, quat_yaw
from autopilot.messages import SensorFrame
from autopilot.params import ParamStore
from sitl.environment import Noise
from sitl.geomag import field_elements
from sitl.lockstep import SimConfig, Simulation
from sitl.sensor_presets import PRESETS
from sitl.sensors import Sensors
from tests.unit.test_ekf import G, attitude, kinematics

HOME = (47.397742, 8.545594, 488.0)
DT = 0.004


def _circle_frames(duration_s=50.0, seed=11):
    """Sensor frames of the circle flown by the kinematic truth, and the truth (t, pos, vel)."""
    n = int(round(duration_s / DT))
    t = np.arange(1, n + 1) * DT
    kw = dict(radius=10.0, speed=5.0)
    pos, vel, acc, yaw = kinematics(t, **kw)
    _, q = attitude(acc, yaw)
    _, _, acc_m, yaw_m = kinematics(t - DT / 2, **kw)
    Rm, _ = attitude(acc_m, yaw_m)
    f_frd = np.einsum("nji,nj->ni", Rm, acc_m - np.array([0.0, 0.0, G])).tolist()
    _, _, acc0, yaw0 = kinematics(np.array([0.0]), **kw)
    q_prev = tuple(attitude(acc0, yaw0)[1][0])
    sens = Sensors(PRESETS["px4_gazebo"], Noise(np.random.default_rng(seed)), HOME)
    frames = []
    pos_l, vel_l, q_l = pos.tolist(), vel.tolist(), q.tolist()
    for k in range(n):
        tu = (k + 1) * 4000
        qk = tuple(q_l[k])
        dq = quat_mul(quat_conj(q_prev), qk)
        q_prev = qk
        if dq[0] < 0:
            dq = tuple(-c for c in dq)
        vn = math.sqrt(dq[1] ** 2 + dq[2] ** 2 + dq[3] ** 2)
        ang = 2.0 * math.atan2(vn, dq[0])
        w = tuple(c / vn * ang / DT for c in dq[1:]) if vn > 1e-15 else (0.0, 0.0, 0.0)
        p = tuple(pos_l[k])
        frames.append(SensorFrame(tu, sens.imu(tu, f_frd[k], w), sens.gps(tu, p, tuple(vel_l[k])), sens.baro(tu, p),
                                  sens.mag(tu, qk, p)))
    return frames, t, pos, vel


def _errors(frames, t, pos, vel, delay_ms):
    params = ParamStore(ekf_params.PARAMS)
    params.set("EKF2_GPS_DELAY", delay_ms)
    est = EkfEstimator(params)
    ep, ev = [], []
    for k, fr in enumerate(frames):
        est.update(fr)
        if t[k] > 25.0 and est.origin is not None:            # on the circle at full speed
            s = est.state
            p = lla_to_ned(*ned_to_lla(*s.pos_ned_m, *est.origin), *HOME)
            ep.append(math.hypot(p[0] - pos[k, 0], p[1] - pos[k, 1]))
            ev.append(math.hypot(s.vel_ned_m_s[0] - vel[k, 0], s.vel_ned_m_s[1] - vel[k, 1]))
    return math.sqrt(np.mean(np.square(ep))), math.sqrt(np.mean(np.square(ev)))


@pytest.fixture(scope="module")
def circle():
    return _circle_frames()


def test_wrong_gps_delay_degrades_the_estimate(circle):
    res = {d: _errors(*circle, d) for d in (120.0, 110.0, 0.0, 300.0)}
    print("\nEKF2_GPS_DELAY -> horizontal position / velocity RMS error on a 5 m/s circle (receiver latency 120 ms):")
    for d, (ep, ev) in res.items():
        print(f"  {d:5.0f} ms: {ep:.3f} m, {ev:.3f} m/s")
    right_p, right_v = res[120.0]
    # PX4's default, 10 ms short: the position hardly suffers, the velocity already does (2.5 m/s^2 x 10 ms)
    assert res[110.0][0] < 1.15 * right_p and right_v < res[110.0][1] < res[0.0][1]
    for d in (0.0, 300.0):
        assert res[d][0] > 1.3 * right_p, f"delay {d} ms: position not worse"
        assert res[d][1] > 1.5 * right_v, f"delay {d} ms: velocity not worse"


def _yaw_error_deg(decl_type, mag_decl_deg, seconds=30.0, seed=4, yaw_deg=40.0):
    sim = Simulation(SimConfig(seed=seed, spawn_yaw_rad=math.radians(yaw_deg)))
    params = ParamStore(ekf_params.PARAMS)
    params.set("EKF2_DECL_TYPE", decl_type)
    params.set("EKF2_MAG_DECL", mag_decl_deg)
    est = EkfEstimator(params)
    errs = []
    while sim.t_us < seconds * 1e6:
        est.update(sim.sample_sensors())
        if sim.t_us > (seconds - 10.0) * 1e6:
            e = quat_yaw(est.state.q_wxyz) - quat_yaw(tuple(sim.x[6:10]))
            errs.append((e + math.pi) % (2 * math.pi) - math.pi)
        sim.actuate((0.0,) * sim.af.n_rotors, False)
        sim.advance()
    return math.degrees(float(np.mean(errs)))


def test_wrong_mag_declination_gives_a_yaw_error():
    decl = field_elements(*HOME)[0]
    right = _yaw_error_deg(0, decl)
    off10 = _yaw_error_deg(0, decl + 10.0)
    zero = _yaw_error_deg(0, 0.0)
    table = _yaw_error_deg(7, 0.0)
    print(f"\nworld declination {decl:.2f} deg; yaw error: EKF2_MAG_DECL right {right:+.2f} deg, +10 deg off "
          f"{off10:+.2f} deg, 0 (PX4's default without the table) {zero:+.2f} deg, EKF2_DECL_TYPE=7 table "
          f"{table:+.2f} deg")
    assert abs(right) < 1.5
    assert off10 - right == pytest.approx(10.0, abs=0.5)
    assert zero - right == pytest.approx(-decl, abs=0.5)
    assert abs(table - right) < 0.5                 # the table gets it right whatever EKF2_MAG_DECL says
