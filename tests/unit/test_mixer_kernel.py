"""The generated mixer kernel (:func:`autopilot.mixer.mix_kernel`) computes bit for bit what the row loop computes.

The kernel writes each rotor's ``roll * r + pitch * p + thrust * t + yaw * y`` with the row's coefficients as float
literals (a speed measure, issue 15).  Random and special coefficients (negative, zero, signed zero, tiny,
huge) and inputs must give identical floats (``float.hex``); rows with a non-finite coefficient take the
loop itself; the allocation of every shipped airframe equals the loop's.
"""
import math
import random

import pytest

from autopilot.mixer import Mixer, mix_kernel


def _loop(rows, roll, pitch, yaw, thrust):
    return tuple([roll * r + pitch * p + thrust * t + yaw * y for r, p, t, y in rows])


def _hex(v):
    return tuple(float(x).hex() for x in v)


@pytest.mark.parametrize("seed", range(3))
def test_kernel_equals_the_row_loop(seed):
    rng = random.Random(seed)
    special = (0.0, -0.0, 1.0, -1.0, 1e-300, -3.5e-17, 0.1, 1 / 3, 1e300)
    for _ in range(300):
        n = rng.randint(1, 8)
        rows = [tuple(rng.choice(special) if rng.random() < 0.2 else rng.uniform(-2.0, 2.0) for _ in range(4))
                for _ in range(n)]
        k = mix_kernel(rows)
        for _ in range(20):
            c = [rng.choice((0.0, -0.0, rng.uniform(-1.0, 1.0), rng.uniform(-1e-6, 1e-6))) for _ in range(4)]
            assert _hex(k(*c)) == _hex(_loop(rows, *c)), (rows, c)


def test_non_finite_rows_take_the_loop():
    rows = [(math.inf, 0.0, 1.0, 0.0), (math.nan, 1.0, 0.0, 0.0)]
    k = mix_kernel(rows)
    got, want = k(0.0, 0.5, 0.1, 0.2), _loop(rows, 0.0, 0.5, 0.1, 0.2)
    assert [math.isnan(v) for v in got] == [math.isnan(v) for v in want] == [True, True]


def test_mixer_uses_the_kernel_rows():
    from autopilot.airframe_file import load_airframe, shipped
    rng = random.Random(5)
    for name in shipped():
        m = Mixer(load_airframe(name).geometry())
        for failed in (0, 1):
            m.set_failed_motors(failed)                    # the kernel is rebuilt with the rows
            for _ in range(200):
                c = (rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-0.2, 0.2), rng.uniform(0.0, 1.0))
                assert _hex(m._mix_rows(*c)) == _hex(_loop(m._rows, *c)), name


def test_mixer_pickles_and_rebuilds_its_kernel():
    import pickle

    from autopilot.airframe_file import load_airframe
    m = Mixer(load_airframe("hexa_x").geometry())
    m.set_failed_motors(2)
    m2 = pickle.loads(pickle.dumps(m))
    c = (0.05, -0.02, 0.01, 0.5)
    assert m2.failed_index == m.failed_index == 1 and _hex(m2.allocate(*c).motors) == _hex(m.allocate(*c).motors)
