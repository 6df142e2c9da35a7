"""The hover-thrust glue of session 8 (issue 15) changes no value.

* ``FlightStack._hover_thrust_update``'s stick hover thrust (:meth:`StickHoverThrust.update`, once written out here,
  now the method again): over an EKF flight (takeoff, a
  hover long enough for the hover-thrust estimate to become valid, an ``MPC_THR_HOVER`` change, a landing and the
  auto-disarm) the stack's stick hover thrust equals, by ``float.hex`` after every tick, a
  :class:`StickHoverThrust` fed the same estimator reports through the method.
* The hover-thrust filter step compiled (:mod:`autopilot.control.hover_kernel`) and in Python: two vehicles with the
  same seed and commands, every ``FlightStatus`` equal by ``repr`` on every tick (the estimate's status included).
"""
from __future__ import annotations

import pytest

from autopilot.control import inner_kernel
from autopilot.control.hover_thrust import HoverThrustEstimator
from autopilot.control.manual import StickHoverThrust
from autopilot.modes.mode_table import Mode
from autopilot.param_table import build_registry
from autopilot.stack_io import Arm, Land, Takeoff
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle


def _hex(v):
    return None if v is None else float(v).hex()


def test_the_written_out_stick_hover_update_follows_the_method_over_a_flight(monkeypatch):
    made, reports = [], []
    init, update = StickHoverThrust.__init__, HoverThrustEstimator.update

    def noted_init(self):
        made.append(self)
        init(self)

    def noted_update(self, t_us, *a):
        hs = update(self, t_us, *a)
        reports.append((t_us, hs.valid, hs.hover_thrust))
        return hs
    monkeypatch.setattr(StickHoverThrust, "__init__", noted_init)
    monkeypatch.setattr(HoverThrustEstimator, "update", noted_update)
    p = build_registry({"MIS_TAKEOFF_ALT": 6.0, "COM_DISARM_LAND": 1.0})
    v = make_vehicle(SimConfig(seed=3), p)                  # on the EKF
    sh, ref = made[0], StickHoverThrust()
    period_us = v.sim.control_period_us
    t_armed, valid_reports, modes, disarmed = None, 0, set(), False
    for k in range(int(60.0 * 1e6 / period_us)):
        t_s = round(k * period_us * 1e-6, 6)
        if t_armed is None and t_s >= 2.0 and k % 125 == 0 and v.command(Arm()).result == 0:
            t_armed = t_s
            v.command(Takeoff())
        if t_armed is not None:
            rel = round(t_s - t_armed, 6)
            if rel == 30.0:
                p.set("MPC_THR_HOVER", 0.45)
            elif rel == 40.0:
                v.command(Land())
        n = len(reports)
        st = v.tick()
        for t_us, valid, hover in reports[n:]:
            ref.update(t_us, valid, hover, p["MPC_THR_HOVER"])
            valid_reports += valid
        assert (_hex(sh.value), sh._t_us) == (_hex(ref.value), ref._t_us), t_s
        modes.add(st.mode)
        disarmed |= t_armed is not None and not st.armed
    print(f"\n[glue8] {len(reports)} estimator reports, {valid_reports} valid, stick hover thrust {sh.value:.4f}")
    assert t_armed is not None and disarmed and Mode.TAKEOFF in modes and Mode.LAND in modes
    assert valid_reports > 500 and sh.value != 0.5


@pytest.mark.skipif(not inner_kernel.JITABLE, reason="numba missing or SITL_NO_NUMBA=1")
def test_the_compiled_filter_step_flies_the_python_doubles(monkeypatch):
    vehicles = [make_vehicle(SimConfig(seed=4), build_registry({"MIS_TAKEOFF_ALT": 6.0})) for _ in range(2)]
    period_us = vehicles[0].sim.control_period_us
    armed_at, valid = None, 0
    for k in range(int(30.0 * 1e6 / period_us)):
        t_s = round(k * period_us * 1e-6, 6)
        out = []
        for v, compiled in ((vehicles[0], True), (vehicles[1], False)):
            monkeypatch.setattr(HoverThrustEstimator, "compiled", compiled)
            if armed_at in (None, t_s) and t_s >= 2.0 and k % 125 == 0 and v.command(Arm()).result == 0:
                armed_at = t_s
                v.command(Takeoff())
            out.append(v.tick())
        a, b = out
        assert repr(a) == repr(b), (t_s, a, b)
        valid += a.hover_thrust is not None and a.hover_thrust.valid
    print(f"\n[glue8] compiled and Python filter steps: {valid} ticks with a valid estimate")
    assert armed_at is not None and valid > 1000
