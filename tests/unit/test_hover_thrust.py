"""PX4's hover-thrust estimator (autopilot.control.hover_thrust) on a simulated vertical dynamics, and the
position controller taking its estimate without a thrust jump."""
from __future__ import annotations

import math
import random

from autopilot.constants import GRAVITY_M_S2 as G
from autopilot.control.hover_thrust import INVALID, HoverThrustEstimator, ZeroOrderHoverThrustEkf
from autopilot.control.position import PositionControl
from autopilot.param_table import build_registry

DT_S = 0.008             # the position-control rate (125 Hz)


def _vertical_flight(true_hover, start_hover, seconds, seed=1, noise=0.5, outliers=()):
    """A vertical point mass held at 10 m by the position controller, which starts from ``start_hover`` and
    takes the estimator's valid estimate; accelerometer noise ``noise`` m/s^2 (1 sigma).  Returns the
    estimator, the controller and the altitude trace."""
    rng = random.Random(seed)
    p = build_registry({"MPC_THR_HOVER": start_hover})
    hte, pc = HoverThrustEstimator(p), PositionControl(p)
    z, vz, thrust, t_us, trace = 0.0, 0.0, 0.0, 0, []
    for k in range(int(seconds / DT_S)):
        t_us += int(DT_S * 1e6)
        acc_up = G * thrust / true_hover - G if z < -0.01 or thrust > true_hover else 0.0
        meas = acc_up + rng.gauss(0.0, noise)
        if k in outliers:
            meas += 40.0
        st = hte.update(t_us, True, False, (0.0, 0.0, z), (0.0, 0.0, vz), meas, thrust)
        if st.valid:
            pc.update_hover_thrust(st.hover_thrust)
        thr, _ = pc.update((0.0, 0.0, z), (0.0, 0.0, vz), (0.0, 0.0, -10.0), (0.0, 0.0, 0.0),
                           (math.nan,) * 3, DT_S)
        thrust = -thr[2]
        vz -= acc_up * DT_S
        z += vz * DT_S
        if z > 0.0:
            z, vz = 0.0, 0.0
        trace.append(-z)
    return hte, pc, trace


def test_converges_to_the_true_hover_thrust_from_a_wrong_start():
    for start in (0.3, 0.7):
        hte, pc, trace = _vertical_flight(true_hover=0.5 + (start - 0.5) * 0.4, start_hover=start, seconds=40.0)
        truth = 0.5 + (start - 0.5) * 0.4
        st = hte.status
        print(f"\n[hte] start {start} true {truth:.3f}: estimate {st.hover_thrust:.4f} var {st.hover_thrust_var:.2e} "
              f"valid {st.valid}; controller hover {pc.hover:.4f}; altitude at the end {trace[-1]:.3f} m")
        assert st.valid
        assert abs(st.hover_thrust - truth) < 0.01
        assert abs(pc.hover - truth) < 0.01
        assert abs(trace[-1] - 10.0) < 0.1


def test_estimate_is_limited_to_the_parameter_range():
    # PX4 HTE_THR_RANGE 0.2: MPC_THR_HOVER 0.7 -> [0.5, 0.9]; a true 0.4 ends at the bound
    hte, _, _ = _vertical_flight(true_hover=0.4, start_hover=0.7, seconds=30.0)
    print(f"\n[hte] true 0.4 from 0.7: estimate {hte.status.hover_thrust:.4f} (bound 0.5)")
    assert abs(hte.status.hover_thrust - 0.5) < 1e-6


def test_gate_rejects_outliers():
    ekf = ZeroOrderHoverThrustEkf()
    ekf.set_hover_thrust(0.5)
    ekf.state_var = 1e-5
    for _ in range(200):
        ekf.predict(DT_S)
        assert ekf.fuse_acc_z(0.0, 0.5)
    before, var = ekf.hover_thrust, ekf.state_var
    ekf.predict(DT_S)
    assert not ekf.fuse_acc_z(25.0, 0.5)            # 25 m/s^2 at hover thrust: beyond 3 sigma
    assert ekf.innov_test_ratio > 1.0
    assert ekf.hover_thrust == before and ekf.state_var >= var
    # and a burst of spikes in a flight does not move the estimate
    hte, _, _ = _vertical_flight(0.45, 0.45, 30.0, outliers=set(range(2500, 3750, 50)))
    assert abs(hte.status.hover_thrust - 0.45) < 0.01


def test_persistent_offset_bumps_the_variance_and_relearns():
    # a sudden change (a payload): rejected at first, then the variance bump lets it re-learn
    ekf = ZeroOrderHoverThrustEkf()
    ekf.set_hover_thrust(0.5)
    for _ in range(int(30.0 / DT_S)):                  # settled: small variance, measurement noise learnt down
        ekf.predict(DT_S)
        ekf.fuse_acc_z(0.0, 0.5)
    rejected = 0
    for _ in range(int(30.0 / DT_S)):
        ekf.predict(DT_S)
        rejected += not ekf.fuse_acc_z(G * 0.5 / 0.85 - G, 0.5)     # the true hover thrust is now 0.85
    print(f"\n[hte] step 0.5 -> 0.85: {rejected} measurements rejected, estimate {ekf.hover_thrust:.4f}")
    assert rejected > 0
    assert abs(ekf.hover_thrust - 0.85) < 0.01


def test_inactive_on_the_ground_and_reset_when_disarmed():
    p = build_registry({"MPC_THR_HOVER": 0.4})
    hte = HoverThrustEstimator(p)
    # armed but below 1 m: no estimate (PX4: dist_bottom > 1 m)
    for k in range(100):
        st = hte.update(k * 8000, True, False, (0.0, 0.0, -0.5), (0.0, 0.0, 0.0), 0.0, 0.5)
    assert st is INVALID and hte.ekf.hover_thrust == 0.4
    for k in range(100, 2000):
        st = hte.update(k * 8000, True, False, (0.0, 0.0, -5.0), (0.0, 0.0, 0.0), 0.0, 0.45)
    assert st.valid and abs(st.hover_thrust - 0.45) < 0.01
    # validity took PX4's 2 s hysteresis: not valid in the first 2 s of estimating
    assert hte.update(2000 * 8000, True, True, (0.0, 0.0, -5.0), (0.0,) * 3, 0.0, 0.45) is INVALID   # landed
    assert abs(hte.ekf.hover_thrust - 0.45) < 0.01                 # landed: kept until disarmed
    hte.update(2001 * 8000, False, True, (0.0, 0.0, 0.0), (0.0,) * 3, 0.0, 0.0)
    assert hte.ekf.hover_thrust == 0.4 and abs(hte.ekf.state_var - 0.01) < 1e-12


def test_validity_needs_two_seconds():
    p = build_registry({"MPC_THR_HOVER": 0.45})
    hte = HoverThrustEstimator(p)
    hte.update(0, True, False, (0.0, 0.0, 0.0), (0.0,) * 3, 0.0, 0.0)      # armed on the ground
    first_valid = None
    for k in range(1, 5000):
        st = hte.update(k * 8000, True, False, (0.0, 0.0, -5.0), (0.0,) * 3, 0.0, 0.45)
        if st.valid:
            first_valid = k * 8000
            break
        if hte.ekf.state_var >= 0.001:
            became_small = k * 8000
    print(f"\n[hte] variance < 0.001 at {became_small * 1e-6 + 0.008:.3f} s, valid at {first_valid * 1e-6:.3f} s")
    assert first_valid - became_small >= 2_000_000


def test_controller_takes_the_new_hover_thrust_without_a_thrust_jump():
    # no integration in the step itself (I gain 0): only updateHoverThrust's integrator correction acts
    pc = PositionControl(build_registry({"MPC_THR_HOVER": 0.5, "MPC_Z_VEL_I_ACC": 0.0}))
    args = ((0.0, 0.0, -10.0), (0.0, 0.0, 0.3), (0.0, 0.0, -10.0), (0.0, 0.0, 0.0), (math.nan,) * 3, DT_S)
    thr0, _ = pc.update(*args)
    pc.update_hover_thrust(0.6)
    thr1, _ = pc.update(*args)
    print(f"\n[hte] thrust before {-thr0[2]:.6f}, after the hover change 0.5 -> 0.6 {-thr1[2]:.6f}")
    assert pc.hover == 0.6 and pc.vel_int[2] != 0.0
    assert abs(thr1[2] - thr0[2]) < 1e-9
