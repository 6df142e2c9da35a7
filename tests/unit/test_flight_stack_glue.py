"""The flight stack's per-tick glue (issue 15, session 6) reports what a fresh build reports.

:meth:`FlightStack.step` builds its status from what this step's ``_ingest`` read (the estimator status, the
calibrator's activity) instead of reading them again; the status a command's fresh build gives (``status`` after
``set_truth_origin``, which rebuilds it from the members) must be the same value, tick after tick: on the ground,
through a gyro calibration (whose end replaces the estimator, so the status read at ``_ingest`` belongs to the old
one), armed, taking off and flying, on the EKF and on truth.  The quick record builders make the constructors'
records.
"""
from __future__ import annotations

import dataclasses
import math
import pickle

import pytest

from autopilot.calibration.types import CalibrationKind
from autopilot.control.hover_thrust import HoverThrustStatus, _hover_thrust_status
from autopilot.messages import BatteryStatus
from autopilot.modes.mode_table import Mode
from autopilot.record_build import record_builder
from autopilot.stack_io import Arm, Orbit, StartCalibration, Takeoff
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle


def _fresh(veh, home):
    """The status a fresh build gives now (a boundary call that drops the kept status, changing nothing)."""
    veh.stack.set_truth_origin(home)
    return veh.stack.status


@pytest.mark.parametrize("truth", [False, True], ids=["ekf", "truth"])
def test_the_step_status_is_the_fresh_build(truth):
    cfg = SimConfig(seed=3)
    veh = make_vehicle(cfg, truth_control=truth)
    home = cfg.home_lla
    checked = {"cal": 0, "flying": 0}

    def compare(st):
        fresh = _fresh(veh, home)
        assert fresh == st._replace(events=(), reached=())
        if st.calibration is not None:
            checked["cal"] += 1
        if not st.landed and st.armed:
            checked["flying"] += 1

    veh.run_for(1.0, compare)
    assert veh.command(StartCalibration(CalibrationKind.GYRO)).result == 0
    texts = []

    def compare_cal(st):
        compare(st)
        texts.extend(e.text for e in st.events)
    veh.run_for(1.5, compare_cal)
    assert "[cal] calibration done: gyro" in texts and veh.status.calibration is None
    veh.run_for(9.0, compare)                        # the new estimator aligns and converges
    assert veh.command(Arm()).result == 0
    assert veh.command(Takeoff(float("nan"))).result == 0
    veh.run_for(8.0, compare)
    print(f"\n[glue] truth={truth}: {checked['cal']} calibration ticks, {checked['flying']} flying ticks compared")
    assert checked["cal"] > 100 and checked["flying"] > 500
    assert abs(veh.sim.truth_state().pos_ned_m[2]) > 1.0        # it did take off


def test_the_orbit_status_is_there_only_while_orbiting():
    """``FlightStatus.orbit`` (the navigator's ``orbit_status`` written out in the status build): None while the
    orbit mode is not flown, the commanded orbit (signed radius, m) while it is; a fresh build agrees every tick."""
    cfg = SimConfig(seed=4)
    veh = make_vehicle(cfg, truth_control=True)
    seen = {"orbit": 0, "none": 0}

    def compare(st):
        assert _fresh(veh, cfg.home_lla) == st._replace(events=(), reached=())
        if st.mode != Mode.ORBIT:
            assert st.orbit is None
            seen["none"] += 1
        elif st.orbit is not None:
            assert st.orbit.radius_m == 5.0
            seen["orbit"] += 1
    veh.run_for(1.0, compare)
    assert veh.command(Arm()).result == 0
    assert veh.command(Takeoff(float("nan"))).result == 0
    veh.run_for(6.0, compare)
    assert veh.command(Orbit(radius_m=5.0, speed_m_s=2.0)).result == 0
    veh.run_for(4.0, compare)
    print(f"\n[glue] orbit: {seen['orbit']} orbiting ticks, {seen['none']} others compared")
    assert seen["orbit"] > 500 and seen["none"] > 500


@dataclasses.dataclass(frozen=True, slots=True)
class _Slotted:
    """A frozen slotted record for the builder test.

    Attributes
    ----------
    t_us : int
        Time, us.
    value : float
        A value.
    flag : bool
        A flag.
    """
    t_us: int
    value: float
    flag: bool


def test_record_builder_makes_the_constructors_record():
    values = (123456, 15.2, True)
    build = record_builder(_Slotted)
    quick, ref = build(*values), _Slotted(*values)
    assert type(quick) is _Slotted
    assert quick == ref and hash(quick) == hash(ref) and repr(quick) == repr(ref)
    assert dataclasses.replace(quick, t_us=1) == dataclasses.replace(ref, t_us=1)
    with pytest.raises(dataclasses.FrozenInstanceError):
        quick.t_us = 0                                       # still frozen


# the two per-tick records are NamedTuples since issue 15 session 9 (built with tuple.__new__); the repr the frozen
# dataclasses printed, field by field, is the NamedTuple's
@pytest.mark.parametrize("cls, values, old_repr", [
    (BatteryStatus, (123456, 15.2, 9.75, 0.61, 312.5, 4),
     "BatteryStatus(t_us=123456, voltage_v=15.2, current_a=9.75, remaining=0.61, consumed_mah=312.5, cell_count=4)"),
    (HoverThrustStatus, (8000, 0.42, 1e-4, -0.3, 2.5, 0.01, 3.2, True),
     "HoverThrustStatus(t_us=8000, hover_thrust=0.42, hover_thrust_var=0.0001, accel_innov=-0.3, "
     "accel_innov_var=2.5, accel_innov_test_ratio=0.01, accel_noise_var=3.2, valid=True)"),
], ids=["BatteryStatus", "HoverThrustStatus"])
def test_the_per_tick_records_behave_as_the_frozen_records_did(cls, values, old_repr):
    quick, ref = tuple.__new__(cls, values), cls(*values)
    assert type(quick) is cls and repr(quick) == repr(ref) == old_repr
    assert quick == ref and hash(quick) == hash(ref) and quick != cls(*values[:-1], not values[-1])
    assert pickle.loads(pickle.dumps(quick)) == ref and type(pickle.loads(pickle.dumps(quick))) is cls
    assert quick._replace(t_us=1) == ref._replace(t_us=1) and quick._replace(t_us=1).t_us == 1
    assert [getattr(quick, n) for n in cls._fields] == list(values)
    with pytest.raises(AttributeError):
        quick.t_us = 0                                       # immutable


def test_the_hover_thrust_status_builder_is_the_constructor():
    args = (4000, 0.4, 2e-3, math.nan, 1.0, 0.2, 5.0, False)
    a, b = _hover_thrust_status(*args), HoverThrustStatus(*args)
    assert type(a) is HoverThrustStatus and repr(a) == repr(b)


def test_record_builder_refuses_what_it_cannot_build():
    @dataclasses.dataclass(frozen=True)
    class NoSlots:
        a: int

    @dataclasses.dataclass(frozen=True, slots=True)
    class Checked:
        a: int

        def __post_init__(self):
            pass

    for cls in (NoSlots, Checked, int):
        with pytest.raises(TypeError):
            record_builder(cls)
