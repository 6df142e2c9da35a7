"""The trajectory's rest-rewrite skip gives exactly what rewriting the rest state gives.

A rest step (:meth:`Trajectory._rest_step`) on the same target object and limits object as the previous rest
step, with no other step or reset in between, returns that step's tuples instead of writing the same values
again (``Trajectory.rest_rewrite_skip``, issue 15).  Two trajectories, one with the skip and one without, are fed
the same random sequences (long holds, new targets as new objects and as equal-valued copies with signed zeros,
limits swapped for equal copies, resets onto the target and elsewhere, line following, forced stops): outputs and
every attribute of every axis must be equal bit for bit.
"""
import dataclasses
import random

import pytest

from autopilot.control.trajectory import TrajLimits, Trajectory


def _bits(x):
    return tuple(float(v).hex() for v in x)


def _state(tr):
    return tuple(tuple(float(v).hex() if isinstance(v, float) else v for v in
                       (a.j, a.a, a.v, a.x, a.max_vel, a.max_accel, a.max_jerk, a._direction, a._t1, a._t2, a._t3,
                        a._vel_sp, a._local_time) + a._init)
                 for a in tr.axes) + (_bits(tr.unsmoothed_vel), tr.emergency_braking, tr._max_speed_prev)


@pytest.mark.parametrize("seed", range(4))
def test_rest_rewrite_skip_agrees(seed):
    rng = random.Random(seed)
    fast, full = Trajectory(), Trajectory()
    full.rest_rewrite_skip = False
    limits = [TrajLimits(), TrajLimits(cruise_xy_m_s=3.0, vel_up_m_s=2.0, jerk_m_s3=8.0)]
    lim = limits[0]
    target = (0.0, 0.0, -5.0)
    pos = [0.0, 0.0, -5.0]
    skipped = [0]
    orig = fast._rest_step

    def counted(t):
        before = fast._rest_out
        r = orig(t)
        skipped[0] += r is before
        return r
    fast._rest_step = counted
    mode = 0.0
    for k in range(6000):
        r = rng.random()
        if r < 0.001:
            target = (rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-8, -1))
        elif r < 0.002:
            target = tuple(-0.0 if v == 0.0 else v for v in target) if rng.random() < 0.5 else tuple(list(target))
        elif r < 0.003:
            lim = rng.choice(limits)
        elif r < 0.004:
            lim = dataclasses.replace(lim)          # an equal copy (not the same object)
        elif r < 0.005:
            p0 = target if rng.random() < 0.5 else tuple(rng.uniform(-1, 1) for _ in range(3))
            fast.reset(p0)
            full.reset(p0)
        if k % 300 == 0:
            mode = rng.random()
            if rng.random() < 0.3:
                target = (0.0, -0.0, 0.0)
        if mode < 0.85:
            wps, single, stop = (target, target, target), True, False
        elif mode < 0.95:
            wps, single, stop = ((0.0, 0.0, -5.0), target, target), False, False
        else:
            wps, single, stop = (target, target, target), True, True
        dt = rng.choice((0.008, 0.008, 0.004))
        a = fast.update(tuple(pos), wps, dt, lim, single=single, force_stop=stop)
        b = full.update(tuple(pos), wps, dt, lim, single=single, force_stop=stop)
        assert [_bits(x) for x in a] == [_bits(x) for x in b], k
        assert _state(fast) == _state(full), k
        pos = [p + 0.5 * (t - p) + rng.gauss(0.0, 0.01) * (mode > 0.5) for p, t in zip(pos, a[0])]
    print(f"seed {seed}: {skipped[0]} of 6000 rest steps returned the previous tuples")
    assert skipped[0] > 1000
