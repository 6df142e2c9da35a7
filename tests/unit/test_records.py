"""sitl.records.builder: the per-tick records built without the frozen dataclass __init__ are the same records."""
from __future__ import annotations

import dataclasses
import pickle

import pytest

from autopilot.messages import BaroSample, EscSample, ImuSample, MagSample, SensorFrame, VehicleState
from autopilot.stack_io import StackInput
from sitl.records import builder

IMU = ImuSample(4000, (0.1, -0.2, -9.8), (0.01, 0.02, -0.03))
CASES = [
    (ImuSample, (4000, (0.1, -0.2, -9.8), (0.01, 0.02, -0.03))),
    (EscSample, (4000, (810.5, 811.0), (3.21, 3.25))),
    (BaroSample, (4000, 95000.0, 520.5, 20.0)),
    (MagSample, (4000, (0.2, 0.01, 0.4))),
    (SensorFrame, (4000, IMU, None, BaroSample(4000, 95000.0, 520.5, 20.0), None, EscSample(4000, (1.0,), (2.0,)))),
    (VehicleState, (4000, (1.0, 2.0, -3.0), (0.1, 0.2, 0.3), (1.0, 0.0, 0.0, 0.0), (0.0, 0.1, 0.0), (0.0, 0.0, 0.0))),
    (StackInput, (SensorFrame(4000, IMU), 15.2, 12.5, False, None)),
]


@pytest.mark.parametrize("cls, values", CASES, ids=[c.__name__ for c, _ in CASES])
def test_builder_makes_the_record_the_class_makes(cls, values):
    build = builder(cls)
    assert build is not cls                                   # the shortcut applies to these records
    fast, slow = build(*values), cls(*values)
    assert type(fast) is cls
    assert fast == slow and hash(fast) == hash(slow) and repr(fast) == repr(slow)
    for f in dataclasses.fields(cls):
        assert getattr(fast, f.name) is getattr(slow, f.name)
    assert pickle.loads(pickle.dumps(fast)) == slow
    name = dataclasses.fields(cls)[0].name
    assert dataclasses.replace(fast, **{name: values[0]}) == slow
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(fast, name, 0)                                # still frozen


def test_builder_falls_back_to_the_class_where_it_does_not_fit():
    @dataclasses.dataclass(frozen=True)
    class NoSlots:
        a: int

    @dataclasses.dataclass(frozen=True, slots=True)
    class Checked:
        a: int

        def __post_init__(self):
            if self.a < 0:
                raise ValueError("negative")

    @dataclasses.dataclass(frozen=True, slots=True)
    class OutsideInit:
        a: int
        b: int = dataclasses.field(default=0, init=False)

    assert builder(NoSlots) is NoSlots
    assert builder(Checked) is Checked
    assert builder(OutsideInit) is OutsideInit                # a field outside __init__
    assert builder(int) is int


def test_replacer_is_dataclasses_replace():
    from autopilot.messages import GpsSample
    from sitl.records import replacer
    fix = GpsSample(1000, 47.3, 8.5, 490.0, (0.1, 0.2, 0.3), eph_m=0.9, epv_m=1.4, time_utc_us=7, sacc_m_s=0.3)
    restamp = replacer(GpsSample, "t_us")
    a, b = restamp(fix, 1120), dataclasses.replace(fix, t_us=1120)
    assert type(a) is GpsSample and a == b and repr(a) == repr(b)
    with pytest.raises(ValueError):
        replacer(GpsSample, "no_such_field")
