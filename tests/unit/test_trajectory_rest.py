"""The trajectory's at-rest skip gives exactly what the full step gives.

:meth:`Trajectory.update` skips the computation of a single-target step that starts at rest on the target
it already held (a speed measure, issue 15).  Two trajectories, one with the skip and one without
(``rest_skip = False``), are fed the same random sequences (holds of a target, new targets, gotos along a
line, forced stops, external resets, changing limits, noisy vehicle positions and steps); outputs and the
state the next steps read must be equal bit for bit.
"""
import math
import random

import pytest

from autopilot.control.trajectory import TrajLimits, Trajectory


def _bits(x):
    return tuple(float(v).hex() for v in x)


def _state(tr):
    return tuple((a.j, a.a, a.v, a.x, a.max_vel, a.max_accel, a.max_jerk, a._direction, a._t1, a._t2, a._t3)
                 for a in tr.axes) + (tuple(tr.unsmoothed_vel), tr.emergency_braking, tr._max_speed_prev)


@pytest.mark.parametrize("seed", range(6))
def test_rest_skip_agrees_with_full_step(seed):
    rng = random.Random(seed)
    fast, full = Trajectory(), Trajectory()
    full.rest_skip = False
    limits = [TrajLimits(), TrajLimits(cruise_xy_m_s=3.0, vel_up_m_s=2.0, jerk_m_s3=8.0)]
    lim = limits[0]
    target = (0.0, 0.0, -5.0)
    pos = [0.0, 0.0, 0.0]
    n_rest = [0]
    rest_step = fast._rest_step

    def counted(t):
        n_rest[0] += 1
        return rest_step(t)
    fast._rest_step = counted
    for k in range(8000):
        r = rng.random()
        if r < 0.0007:
            target = (rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-8, -1))
        elif r < 0.001:
            lim = rng.choice(limits)
        elif r < 0.0012:
            p0 = tuple(rng.uniform(-1, 1) for _ in range(3))
            fast.reset(p0)
            full.reset(p0)
        if k % 200 == 0:
            mode = rng.random()            # segments of one kind of step
        if mode < 0.8:
            wps, single, stop = (target, target, target), True, False
        elif mode < 0.92:
            wps, single, stop = ((0.0, 0.0, -5.0), target, target), False, False
        else:
            wps, single, stop = (target, target, target), True, True
        dt = rng.choice((0.008, 0.008, 0.004, 0.012))
        a = fast.update(tuple(pos), wps, dt, lim, single=single, force_stop=stop)
        b = full.update(tuple(pos), wps, dt, lim, single=single, force_stop=stop)
        assert [_bits(x) for x in a] == [_bits(x) for x in b], k
        assert _state(fast) == _state(full), k
        # the vehicle follows the reference with some lag and noise
        pos = [p + 0.5 * (t - p) + rng.gauss(0.0, 0.01) for p, t in zip(pos, a[0])]
    print(f"seed {seed}: {n_rest[0]} of 8000 steps skipped at rest")
    assert n_rest[0] > 30          # the skip path is exercised (61-300+ skips per seed with line following)
