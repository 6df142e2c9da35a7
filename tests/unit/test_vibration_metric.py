"""VIBRATION's metrics fold the IMU samples when read: the same numbers as folding each sample on arrival.

The reference is the per-sample update :class:`~autopilot.mavlink.telemetry_px4.VibrationMetric` had before
(copied here): PX4's 0.99 / 0.01 low-pass of the change of specific force, of the rate, and of the coning
cross product.  Random samples with repeats and gaps, metrics read at random moments and across the
fold-every bound; the floats must be equal, not close.
"""
import math
import random

from autopilot.mavlink.telemetry_px4 import VibrationMetric
from autopilot.messages import ImuSample


class _PerSample:
    def __init__(self):
        self.acc = self.gyr = self.con = 0.0
        self.last = self.last_t = None

    def update(self, imu):
        if imu is None or imu.t_us == self.last_t:
            return
        if self.last is not None:
            a0, g0 = self.last
            a1, g1 = imu.accel_frd_m_s2, imu.gyro_frd_rad_s
            da = math.sqrt(sum((a1[i] - a0[i]) ** 2 for i in range(3)))
            dg = math.sqrt(sum((g1[i] - g0[i]) ** 2 for i in range(3)))
            c = (g0[1] * g1[2] - g0[2] * g1[1], g0[2] * g1[0] - g0[0] * g1[2], g0[0] * g1[1] - g0[1] * g1[0])
            self.acc = 0.99 * self.acc + 0.01 * da
            self.gyr = 0.99 * self.gyr + 0.01 * dg
            self.con = 0.99 * self.con + 0.01 * math.sqrt(sum(x * x for x in c))
        self.last = (tuple(imu.accel_frd_m_s2), tuple(imu.gyro_frd_rad_s))
        self.last_t = imu.t_us


def test_folded_metrics_equal_the_per_sample_update():
    # Given random IMU samples (repeats, None), When both metrics take them and are read at random moments,
    # Then the metrics and the VIBRATION message are bit-equal to the per-sample update
    rng = random.Random(3)
    ours, ref = VibrationMetric(), _PerSample()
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
