"""The flight stack's per-tick glue of session 7 (issue 15) changes no value.

Two vehicles with the same seed and commands, one with :attr:`FlightStack.glue_skips` (the estimator's
``set_in_air`` handed over only when the landed flag changes, the ``EstimateVariance`` record reused while the
estimator returns the same covariance tuples), one without: every ``FlightStatus`` equal to the last bit
(``repr``) on every tick, on the EKF, through arming, takeoff, a goto, a ground-link loss and its Return, a
``GF_MAX_HOR_DIST`` breach and a landing.  The status's ``failsafe`` (the commander's property written out in the
status build) is the property's value on every tick.
"""
from __future__ import annotations

from autopilot.estimation.ekf import EkfEstimator
from autopilot.flight_stack import FlightStack
from autopilot.modes.commander import Commander
from autopilot.frames import ned_to_lla
from autopilot.modes.mode_table import Mode
from autopilot.param_table import build_registry
from autopilot.stack_io import Arm, Land, LinkState, Reposition, SetMode, Takeoff
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle


def test_the_glue_skips_agree_with_the_full_glue_and_the_failsafe_property(monkeypatch):
    vehicles, registries = [], []
    for _ in range(2):
        p = build_registry({"MIS_TAKEOFF_ALT": 6.0, "NAV_DLL_ACT": 2})
        registries.append(p)
        vehicles.append(make_vehicle(SimConfig(seed=5), p))          # on the EKF
    home = vehicles[0].sim.cfg.home_lla
    lat, lon, _ = ned_to_lla(10.0, 4.0, 0.0, *home)
    # (times after the EKF let the vehicle arm: an arming is tried every 0.5 s from 2 s on)
    script = {0.1: lambda v, p: v.command(Takeoff()),
              7.0: lambda v, p: v.command(Reposition(lat, lon, home[2] + 7.0, float("nan"))),
              12.0: lambda v, p: v.stack.set_link_state(LinkState(gcs_link_lost=True)),
              17.0: lambda v, p: v.stack.set_link_state(LinkState(gcs_link_lost=False)),
              17.5: lambda v, p: v.command(SetMode(Mode.HOLD)),
              19.0: lambda v, p: p.set("GF_MAX_HOR_DIST", 5.0),
              22.0: lambda v, p: p.set("GF_MAX_HOR_DIST", 0.0),
              22.5: lambda v, p: v.command(SetMode(Mode.HOLD)),
              24.0: lambda v, p: v.command(Land())}
    t_armed = []
    calls = {True: 0, False: 0}                 # set_in_air calls with the skips on / off
    est_cls = EkfEstimator
    set_in_air = est_cls.set_in_air

    def counted(self, in_air):
        calls[FlightStack.glue_skips] += 1
        return set_in_air(self, in_air)
    monkeypatch.setattr(est_cls, "set_in_air", counted)
    commanders = {}                             # each vehicle's commander, by the vehicle's skip setting
    update = Commander.update

    def noted(self, *a):
        commanders[FlightStack.glue_skips] = self
        return update(self, *a)
    monkeypatch.setattr(Commander, "update", noted)
    last_variance = {True: None, False: None}
    period_us = vehicles[0].sim.control_period_us
    modes, failsafes, reused = set(), 0, 0
    for k in range(int(50.0 * 1e6 / period_us)):
        t_s = round(k * period_us * 1e-6, 6)
        out = []
        for v, p, skips in ((vehicles[0], registries[0], True), (vehicles[1], registries[1], False)):
            monkeypatch.setattr(FlightStack, "glue_skips", skips)
            if not t_armed and t_s >= 2.0 and k % 125 == 0 and v.command(Arm()).result == 0 and skips is False:
                t_armed.append(t_s)
            rel = round(t_s - t_armed[0], 6) if t_armed else None
            if rel in script:
                script[rel](v, p)
            st = v.tick()
            if skips and st.variance is not None and st.variance is last_variance[skips]:
                reused += 1
            last_variance[skips] = st.variance
            if skips in commanders:
                assert st.failsafe == commanders[skips].failsafe, (t_s, st.failsafe)
            out.append(st)
        a, b = out
        assert repr(a) == repr(b), (t_s, a, b)
        modes.add(a.mode)
        failsafes += a.failsafe is not None
    print(f"\n[glue7] modes {sorted(m.name for m in modes)}, failsafe ticks {failsafes}, set_in_air calls "
          f"{calls[True]} (skips) / {calls[False]} (full), variance records reused on {reused} ticks")
    assert {Mode.TAKEOFF, Mode.HOLD, Mode.RTL} <= modes and failsafes > 100
    assert 0 < calls[True] < calls[False] / 100 and reused > 1000
    assert t_armed and t_armed[0] < 15.0 and set(commanders) == {True, False}
