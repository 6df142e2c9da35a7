"""PX4's battery estimate (autopilot.battery): voltage-based state of charge with load compensation, coulomb
counting with a known capacity, the thrust scale, and against the simulator's sagging pack."""
from __future__ import annotations

import pytest

from autopilot.battery import BatteryMonitor
from autopilot.param_table import build_registry
from sitl.battery import BatteryModel


def _settle(b, volts, amps, seconds=10.0, dt=0.004, throttle=0.0):
    st = None
    for k in range(int(seconds / dt)):
        st = b.update(k * 4000, volts, amps, dt, throttle)
    return st


def test_voltage_based_soc_is_linear_between_empty_and_charged():
    p = build_registry({"BAT1_R_INTERNAL": 0.0})
    for cell_v, soc in ((3.6, 0.0), (3.825, 0.5), (4.05, 1.0), (3.3, 0.0), (4.2, 1.0)):
        assert _settle(BatteryMonitor(p), 4 * cell_v, 0.0, 1.0).remaining == pytest.approx(soc, abs=1e-9)


def test_load_compensation_with_internal_resistance():
    # 4 cells at 3.8 V under 20 A with 0.005 Ohm per cell: 3.9 V unloaded
    p = build_registry({"BAT1_R_INTERNAL": 0.005})
    st = _settle(BatteryMonitor(p), 4 * 3.8, 20.0)
    assert st.remaining == pytest.approx((3.9 - 3.6) / 0.45, abs=1e-6)
    p0 = build_registry({"BAT1_R_INTERNAL": 0.0})
    assert _settle(BatteryMonitor(p0), 4 * 3.8, 20.0).remaining == pytest.approx(0.2 / 0.45, abs=1e-6)


def test_load_compensation_with_throttle_when_no_resistance_is_given():
    p = build_registry({"BAT1_R_INTERNAL": -1.0, "BAT1_V_LOAD_DROP": 0.2})
    st = _settle(BatteryMonitor(p), 4 * 3.7, 20.0, throttle=0.5)      # +0.5 * 0.2 V per cell
    assert st.remaining == pytest.approx((3.8 - 3.6) / 0.45, abs=1e-6)


def test_voltage_is_filtered():
    b = BatteryMonitor(build_registry({"BAT1_R_INTERNAL": 0.0}))
    _settle(b, 16.2, 0.0, 2.0)
    st = b.update(10 ** 7, 14.4, 0.0, 0.004)        # a 4 ms dip to empty barely moves the estimate (1 s filter)
    assert st.remaining > 0.95


def test_coulomb_counting_with_a_known_capacity():
    p = build_registry({"BAT1_CAPACITY": 1000.0, "BAT1_R_INTERNAL": 0.0})
    b = BatteryMonitor(p)
    st = _settle(b, 4 * 4.05, 36.0, 10.0)            # 36 A for 10 s = 100 mAh of 1000
    assert b.consumed_mah == pytest.approx(100.0, rel=1e-3)
    assert st.remaining == pytest.approx(0.9, abs=1e-3)
    assert b.warning == 0
    p.set("BAT_LOW_THR", 0.5)
    st = _settle(b, 4 * 4.05, 36.0, 41.0)            # 510 mAh drawn: below half although the voltage is full
    assert st.remaining == pytest.approx(0.49, abs=1e-3)
    assert b.warning == 1


def test_scale_grows_as_the_voltage_sags():
    p = build_registry({"BAT1_R_INTERNAL": 0.0})
    full, half = BatteryMonitor(p), BatteryMonitor(p)
    _settle(full, 4 * 4.1, 0.0, 1.0)
    _settle(half, 4 * 3.825, 0.0, 1.0)
    assert full.scale == 1.0
    assert half.scale == pytest.approx(4.05 / 3.825, rel=1e-9)
    empty = BatteryMonitor(p)
    _settle(empty, 4 * 3.0, 0.0, 1.0)
    assert empty.scale == pytest.approx(4.05 / 3.6)


def _fly_pack(r_internal):
    pack = BatteryModel(soc=0.6)
    b = BatteryMonitor(build_registry({"BAT1_R_INTERNAL": r_internal}))
    idle = None
    for k in range(2500):                                   # 10 s: 2 s idle, then 8 s at 400 W
        v, i = pack.step(0.0 if k < 500 else 400.0, 0.004)
        st = b.update(k * 4000, v, i, 0.004)
        if k == 499:
            idle = (v, st.remaining)
    return idle, (v, i, st.remaining)


def test_reads_the_simulated_pack_under_load():
    # the simulator's pack (0.005 Ohm per cell) sags under load; compensated with BAT1_R_INTERNAL the
    # estimate stays, uncompensated it drops
    (v0, soc0), (v1, i1, soc1) = _fly_pack(0.005)
    _, (_, _, soc1_raw) = _fly_pack(0.0)
    print(f"\n[battery] idle {v0:.2f} V soc {soc0:.3f}; at 400 W {v1:.2f} V {i1:.1f} A soc {soc1:.3f} "
          f"(uncompensated {soc1_raw:.3f})")
    assert v1 < v0 - 0.3
    assert abs(soc1 - soc0) < 0.01
    assert soc0 - soc1_raw > 0.1
