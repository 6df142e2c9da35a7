"""VIBRATION's metrics fold the IMU samples when read: the same numbers as folding each sample on arrival.

The reference is the per-sample update :class:`~autopilot.mavlink.telemetry_px4.VibrationMetric` had before
(copied here): PX4's 0.99 / 0.01 low-pass of the change of specific force, of the rate, and of the coning
cross product.  Random samples with repeats and gaps, metrics read at random moments and across the
fold-every bound; the floats must be equal, not close.  Both folds: the numba-compiled kernel and the same
function in Python (autopilot.mavlink.telemetry_vibration).
"""
import math
import random

import pytest

from autopilot.mavlink import telemetry_vibration as tv
from autopilot.mavlink.telemetry_px4 import VibrationMetric
from autopilot.messages import ImuSample

PATHS = [False] + ([True] if tv.JITABLE else [])


class _PerSample:
    def __init__(self, square=lambda x: x ** 2):
        self.sq = square
        self.acc = self.gyr = self.con = 0.0
        self.last = self.last_t = None

    def update(self, imu):
        if imu is None or imu.t_us == self.last_t:
            return
        if self.last is not None:
            a0, g0 = self.last
            a1, g1 = imu.accel_frd_m_s2, imu.gyro_frd_rad_s
            da = math.sqrt(sum(self.sq(a1[i] - a0[i]) for i in range(3)))
            dg = math.sqrt(sum(self.sq(g1[i] - g0[i]) for i in range(3)))
            c = (g0[1] * g1[2] - g0[2] * g1[1], g0[2] * g1[0] - g0[0] * g1[2], g0[0] * g1[1] - g0[1] * g1[0])
            self.acc = 0.99 * self.acc + 0.01 * da
            self.gyr = 0.99 * self.gyr + 0.01 * dg
            self.con = 0.99 * self.con + 0.01 * math.sqrt(sum(x * x for x in c))
        self.last = (tuple(imu.accel_frd_m_s2), tuple(imu.gyro_frd_rad_s))
        self.last_t = imu.t_us


def _compiled_metric(compiled):
    if compiled:
        tv.warm_up()                      # the compiled fold is used once numba's cache holds it
    m = VibrationMetric(compiled=compiled)
    assert (m._kernel is not None) == compiled
    return m


@pytest.mark.parametrize("compiled", PATHS)
def test_folded_metrics_equal_the_per_sample_update(compiled):
    # Given random IMU samples (repeats, None), When both metrics take them and are read at random moments,
    # Then the metrics and the VIBRATION message are bit-equal to the per-sample update
    rng = random.Random(3)
    ours, ref = _compiled_metric(compiled), _PerSample()
    t, reads = 0, 0
    for k in range(3 * VibrationMetric.FOLD_EVERY + 17):
        r = rng.random()
        if r < 0.05:
            imu = None
        else:
            if r > 0.1:
                t += 4000
            imu = ImuSample(t, tuple(rng.gauss(0, 3) + (-9.81 if i == 2 else 0) for i in range(3)),
                            tuple(rng.gauss(0, 0.5) for _ in range(3)))
        ours.update(imu)
        ref.update(imu)
        if rng.random() < 0.02 or k == VibrationMetric.FOLD_EVERY:
            reads += 1
            assert (ours.accel_m_s2, ours.gyro_rad_s, ours.coning_rad2_s2) == (ref.acc, ref.gyr, ref.con)
    m = ours.message(t)
    assert (m.vibration_x, m.vibration_y, m.vibration_z) == (ref.con, ref.gyr, ref.acc) and ref.acc > 0.1
    assert reads > 5 and len(ours._pending) == 0


@pytest.mark.parametrize("compiled", PATHS)
def test_every_read_equals_the_per_sample_update_and_pow_is_pow(compiled):
    # Given samples over six decades of magnitude, When the metrics are read after every sample,
    # Then they equal the per-sample update with ``** 2`` every time; the same update with ``x * x`` (which
    # LLVM would make of a constant exponent) differs: the comparison sees the last bit
    rng = random.Random(11)
    ours, ref, mul = _compiled_metric(compiled), _PerSample(), _PerSample(lambda x: x * x)
    differs = 0
    for k in range(30000):
        imu = ImuSample(4000 * k, tuple(rng.gauss(0, 3) * 10 ** rng.randint(-3, 2) for _ in range(3)),
                        tuple(rng.gauss(0, 1) * 10 ** rng.randint(-3, 2) for _ in range(3)))
        ours.update(imu)
        ref.update(imu)
        mul.update(imu)
        got = (ours.accel_m_s2, ours.gyro_rad_s, ours.coning_rad2_s2)
        assert got == (ref.acc, ref.gyr, ref.con), k
        differs += (mul.acc, mul.gyr) != (ref.acc, ref.gyr)
    print(f"x * x instead of ** 2 differs after {differs} of 30000 samples")
    assert differs > 0


def test_cold_cache_folds_in_python_then_switches(monkeypatch):
    # Given a cold cache (compiled requested), When samples come, Then the Python fold runs; once the cache
    # is there the next fold switches, and the metrics continue bit-equal to the per-sample update
    if not tv.JITABLE:
        pytest.skip("numba is not installed")
    warm = [False]
    monkeypatch.setattr(tv, "cache_warm", lambda: warm[0])
    ours, ref = VibrationMetric(compiled=True), _PerSample()
    rng = random.Random(5)
    for k in range(700):
        if k == 300:
            tv.warm_up()
            warm[0] = True
        imu = ImuSample(4000 * k, tuple(rng.gauss(0, 3) for _ in range(3)), tuple(rng.gauss(0, 1) for _ in range(3)))
        ours.update(imu)
        ref.update(imu)
        if k in (100, 299):
            assert ours._kernel is None
        assert (ours.accel_m_s2, ours.gyro_rad_s) == (ref.acc, ref.gyr)
    assert ours._kernel is not None


@pytest.mark.parametrize("compiled", PATHS)
def test_pickled_metric_continues_with_the_same_numbers(compiled):
    # Given a metric with folded and pending samples, When it is pickled and restored, Then both continue alike
    # (the compiled kernel is not pickled: the copy finds it again)
    import pickle
    rng = random.Random(9)
    ours = _compiled_metric(compiled)
    samples = [ImuSample(4000 * k, tuple(rng.gauss(0, 3) for _ in range(3)), tuple(rng.gauss(0, 1) for _ in range(3)))
               for k in range(900)]
    for s in samples[:400]:
        ours.update(s)
    copy = pickle.loads(pickle.dumps(ours))
    assert (copy._kernel is not None) == compiled and copy._pending == ours._pending
    for s in samples[400:]:
        ours.update(s)
        copy.update(s)
    assert (copy.accel_m_s2, copy.gyro_rad_s, copy.coning_rad2_s2) == (ours.accel_m_s2, ours.gyro_rad_s,
                                                                        ours.coning_rad2_s2)


def test_compiled_fold_calls_the_entry_point_after_the_first_fold():
    # Given the compiled fold, When the first fold has run (through numba's dispatcher, which loads the cache),
    # Then later folds call the overload's entry point (no dispatcher), with the per-sample update's numbers
    if not tv.JITABLE:
        pytest.skip("numba is not installed")
    ours, ref = _compiled_metric(True), _PerSample()
    dispatcher = ours._kernel
    rng = random.Random(13)
    for k in range(3 * VibrationMetric.FOLD_EVERY + 5):
        imu = ImuSample(4000 * k, tuple(rng.gauss(0, 3) for _ in range(3)), tuple(rng.gauss(0, 1) for _ in range(3)))
        ours.update(imu)
        ref.update(imu)
    assert ours._kernel is not dispatcher and ours._kernel is tv.entry_point(dispatcher)
    assert (ours.accel_m_s2, ours.gyro_rad_s, ours.coning_rad2_s2) == (ref.acc, ref.gyr, ref.con)
