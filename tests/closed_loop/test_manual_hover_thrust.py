"""Stabilized throttle centred on the learnt hover thrust (PX4 ``mc_att_control``, ``MPC_THR_CURVE`` 0).

Closed loop in process, flown on the EKF with sensor noise, judged on the simulator's truth.  With
``MPC_THR_HOVER`` set well below the airframe's real hover thrust, the vehicle flies ALTCTL long enough for the
hover thrust estimator to learn it, then switches to STABILIZED with a centred throttle: with curve 0 the
collective is the (slewed) estimate and the vehicle about holds its height; with curve 2 (the parameter, what the
stack did before) it sinks.  The stick's hover point slews at 5 %/s as PX4's (pure unit checks below).
"""
import pytest

from autopilot.control.manual import StickHoverThrust, stabilized_setpoint
from autopilot.control.manual_input import Sticks
from autopilot.modes.mode_table import Mode
from autopilot.param_table import build_registry
from autopilot.stack_io import SetMode
from tests.closed_loop.test_manual_flight import _airborne

WRONG_HOVER = 0.3


def test_stick_hover_thrust_slews_to_the_valid_estimate_and_back():
    h = StickHoverThrust()
    assert h.value is None
    h.update(0, False, 0.0, 0.5)
    assert h.value == 0.5                                   # first report: the parameter
    for k in range(1, 21):                                  # 2 s of a valid 0.3 estimate at 10 Hz
        h.update(k * 100_000, True, 0.3, 0.5)
    assert h.value == pytest.approx(0.4)                    # 5 %/s
    for k in range(21, 61):
        h.update(k * 100_000, True, 0.3, 0.5)
    assert h.value == pytest.approx(0.3)
    for k in range(61, 71):                                 # invalid: back towards MPC_THR_HOVER
        h.update(k * 100_000, False, 0.3, 0.5)
    assert h.value == pytest.approx(0.35)
    h2 = StickHoverThrust()
    h2.update(0, True, 0.99, 0.5)
    for k in range(1, 200):
        h2.update(k * 100_000, True, 0.99, 0.5)
    assert h2.value == pytest.approx(0.9)                   # clamped like PX4 (0.05..0.9)


@pytest.mark.parametrize("curve, expected", [(0, 0.42), (2, 0.5), (1, 0.54)])
def test_centred_throttle_by_curve(curve, expected):
    p = build_registry({"MPC_THR_CURVE": curve, "MPC_THR_HOVER": 0.5, "MPC_MANTHR_MIN": 0.08, "MPC_THR_MAX": 1.0})
    _, thrust, _, _ = stabilized_setpoint(Sticks(0.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.01, p, False, hover_thrust=0.42)
    assert thrust == pytest.approx(expected)


def _sink_in_stabilized(curve: int):
    pl = _airborne(Mode.ALTCTL, alt=10.0, MPC_THR_HOVER=WRONG_HOVER, MPC_THR_CURVE=curve)
    pl.sticks = (0.0, 0.0, 0.5, 0.0)
    pl.run(25.0)                                            # the estimator learns, the stick point slews
    learnt = pl.veh.status.hover_thrust.hover_thrust
    assert pl.veh.command(SetMode(Mode.STABILIZED)).result == 0
    z0 = pl.truth().pos_ned_m[2]
    pl.run(3.0)
    return pl.truth().pos_ned_m[2] - z0, learnt           # metres sunk (NED down)


def test_stabilized_centred_throttle_holds_height_on_the_learnt_hover_thrust():
    sink_learnt, est = _sink_in_stabilized(0)
    sink_param, _ = _sink_in_stabilized(2)
    print(f"\nMPC_THR_HOVER {WRONG_HOVER}, learnt {est:.3f}: 3 s of centred throttle in STABILIZED sinks "
          f"{sink_learnt:.2f} m (curve 0, learnt) vs {sink_param:.2f} m (curve 2, parameter)")
    assert est > WRONG_HOVER + 0.1
    assert abs(sink_learnt) < 0.5 * abs(sink_param) and sink_param > 2.0
