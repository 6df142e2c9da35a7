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


def test_the_quick_status_builder_makes_the_constructors_record():
    from autopilot.battery import _battery_status
    from autopilot.messages import BatteryStatus
    args = (123456, 15.2, 9.75, 0.61, 312.5, 4)
    quick, ref = _battery_status(*args), BatteryStatus(*args)
    assert type(quick) is BatteryStatus
    assert quick == ref and hash(quick) == hash(ref) and repr(quick) == repr(ref)
    with pytest.raises(AttributeError):          # still frozen
        quick.voltage_v = 1.0
    mon = BatteryMonitor(build_registry())       # the record update builds (tuple.__new__) is the constructor's
    st = mon.update(4000, 16.4, 12.5, 0.004, 0.5)
    assert type(st) is BatteryStatus and st is mon.status
    assert repr(st) == repr(BatteryStatus(4000, 16.4, 12.5, mon._soc, mon.consumed_mah, 4))


class _ReferenceMonitor:
    """The battery update before the issue-15 session-5 rewrite (locals, gradual written out), kept verbatim."""

    def __init__(self, p):
        self.p, self.consumed_mah, self.soc_voltage, self.scale = p, 0.0, 1.0, 1.0
        self.voltage_filtered_v = self.current_filtered_a = self._throttle_f = 0.0
        self._soc, self._initialized, self.warning = 1.0, False, 0

    def update(self, voltage_v, current_a, dt_s, throttle):
        p = self.p
        pv = (int(p["BAT1_N_CELLS"]), p["BAT_EMERGEN_THR"], p["BAT_CRIT_THR"], p["BAT_LOW_THR"],
              p["BAT1_R_INTERNAL"], p["BAT1_V_LOAD_DROP"], p["BAT1_V_CHARGED"], p["BAT1_V_EMPTY"], p["BAT1_CAPACITY"])
        if not self._initialized:
            self.voltage_filtered_v, self.current_filtered_a, self._throttle_f = voltage_v, current_a, throttle
        else:
            self.voltage_filtered_v += dt_s / (dt_s + 1.0) * (voltage_v - self.voltage_filtered_v)
            self.current_filtered_a += dt_s / (dt_s + 0.5) * (current_a - self.current_filtered_a)
            self._throttle_f += dt_s / (dt_s + 1.0) * (throttle - self._throttle_f)
        loop_mah = current_a * 1e3 * dt_s / 3600.0 if current_a >= 0.0 else 0.0
        self.consumed_mah += loop_mah
        cell_v = self.voltage_filtered_v / pv[0]
        r = pv[4]
        cell_v += r * self.current_filtered_a if r >= 0.0 else self._throttle_f * pv[5]
        full, empty = pv[6], pv[7]
        v, lo, hi = cell_v, empty, full
        self.soc_voltage = soc_v = 0.0 if v <= lo else (1.0 if v >= hi else (v - lo) / (hi - lo))
        cap = pv[8]
        if cap > 0.0:
            if not self._initialized:
                self._soc = soc_v
            else:
                w = 3e-4 * (1.0 - soc_v)
                self._soc = max((1.0 - w) * self._soc + w * soc_v - loop_mah / cap, 0.0)
                self._soc = min(max(1.0 - self.consumed_mah / cap, 0.0), self._soc)
        else:
            self._soc = soc_v
        bat_v = empty + (full - empty) * soc_v
        scale = full / bat_v if bat_v > 0.0 else 1.0
        self.scale = 1.3 if scale > 1.3 else (scale if scale >= 1.0 else 1.0)
        if self.voltage_filtered_v > 2.1:
            self._initialized = True
        soc = self._soc
        lvl = 3 if soc < pv[1] else (2 if soc < pv[2] else (1 if soc < pv[3] else 0))
        self.warning = max(self.warning, lvl)
        return (voltage_v, current_a, self._soc, self.consumed_mah, pv[0])


@pytest.mark.parametrize("seed", range(6))
def test_update_agrees_with_the_reference_bit_for_bit(seed):
    import random
    rng = random.Random(seed)
    p_new, p_ref = build_registry(), build_registry()
    for p in (p_new, p_ref):
        p.set("BAT1_CAPACITY", (-1.0, 500.0, 5000.0)[seed % 3])
        p.set("BAT1_R_INTERNAL", (0.005, -1.0)[seed % 2])
    new, ref = BatteryMonitor(p_new), _ReferenceMonitor(p_ref)
    volts = 16.4
    for k in range(4000):
        volts = max(0.0, volts - rng.random() * 0.004 + (rng.random() - 0.5) * 0.05)
        amps = rng.choice((rng.random() * 40.0, -1.0)) if rng.random() < 0.05 else rng.random() * 30.0
        dt, thr = rng.choice((0.004, 0.002, 0.0)), rng.random()
        st = new.update(k * 4000, volts, amps, dt, thr)
        assert (st.voltage_v, st.current_a, st.remaining, st.consumed_mah, st.cell_count) == ref.update(volts, amps,
                                                                                                         dt, thr)
        assert (new.scale, new.soc_voltage, new.warning, new.voltage_filtered_v, new.current_filtered_a) == (
            ref.scale, ref.soc_voltage, ref.warning, ref.voltage_filtered_v, ref.current_filtered_a)


@pytest.mark.parametrize("store", ["registry", "mapping"])
def test_update_follows_parameter_changes_bit_for_bit(store):
    """The parameters are read once per registry version (a plain mapping: at every update): changed mid-run
    (thresholds, resistance, cells, capacity), the monitor agrees with the reference that reads them each time."""
    import random
    rng = random.Random(11)
    p_ref = build_registry({"BAT1_CAPACITY": 2000.0})
    p_new = build_registry({"BAT1_CAPACITY": 2000.0}) if store == "registry" else {
        name: p_ref[name] for name in ("BAT1_N_CELLS", "BAT_EMERGEN_THR", "BAT_CRIT_THR", "BAT_LOW_THR",
                                       "BAT1_R_INTERNAL", "BAT1_V_LOAD_DROP", "BAT1_V_CHARGED", "BAT1_V_EMPTY",
                                       "BAT1_CAPACITY")}
    new, ref = BatteryMonitor(p_new), _ReferenceMonitor(p_ref)
    changes = (("BAT_LOW_THR", 0.5), ("BAT_CRIT_THR", 0.45), ("BAT1_R_INTERNAL", -1.0), ("BAT1_N_CELLS", 3),
               ("BAT1_CAPACITY", -1.0), ("BAT_EMERGEN_THR", 0.4), ("BAT1_V_EMPTY", 3.5))
    volts, seen = 16.0, set()
    for k in range(3000):
        if k % 400 == 399:
            name, value = changes[k // 400]
            p_ref.set(name, value)
            if store == "registry":
                p_new.set(name, value)
            else:
                p_new[name] = value
        volts = max(0.0, volts - rng.random() * 0.004)
        amps, thr = rng.random() * 30.0, rng.random()
        st = new.update(k * 4000, volts, amps, 0.004, thr)
        assert (st.voltage_v, st.current_a, st.remaining, st.consumed_mah, st.cell_count) == ref.update(
            volts, amps, 0.004, thr), k
        assert (new.scale, new.soc_voltage, new.warning) == (ref.scale, ref.soc_voltage, ref.warning), k
        seen.add(new.warning)
    assert seen == {0, 1, 2, 3}
