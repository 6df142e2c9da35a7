"""The trajectory's fused regular step (:func:`autopilot.control.traj_setpoint.traj_step`) computes bit for bit what
the methods compute (``internal_waypoints``, ``Trajectory._velocity_setpoint`` with its helpers, the time stretch
and the smoothing: ``Trajectory.fused = False``), compiled (numba, CPython's hypot) and in the Python fallback.

Random flights with random limits: straight legs, corners, reversals, climbs and descents, single-target steps,
a vehicle lagging behind or blown off the line (so the internal waypoints, the L1 point, the turn speeds and the
time stretch all change), compared by ``repr`` (every double) in the outputs and in every state the next step reads.
"""
import math
import random

import pytest

from autopilot.control import traj_kernel, traj_setpoint
from autopilot.control.traj_math import TrajLimits
from autopilot.control.trajectory import Trajectory

MODES = [False] + ([True] if traj_kernel.JITABLE else [])


def _state(tr):
    return repr(([(a.j, a.a, a.v, a.x, a._t1, a._t2, a._t3, a._direction, a._local_time, a._vel_sp, a._init,
                   a.max_jerk, a.max_accel, a.max_vel) for a in tr.axes],
                 tr.unsmoothed_vel, tr._max_speed_prev, tr.emergency_braking))


def _limits(rng):
    if rng.random() < 0.5:
        return TrajLimits()
    return TrajLimits(cruise_xy_m_s=rng.uniform(0.5, 12.0), vel_max_xy_m_s=12.0, vel_up_m_s=rng.uniform(0.5, 5.0),
                      vel_dn_m_s=rng.uniform(0.5, 3.0), acc_xy_m_s2=rng.uniform(1.0, 6.0),
                      acc_up_m_s2=rng.uniform(1.0, 6.0), acc_dn_m_s2=rng.uniform(1.0, 5.0),
                      jerk_m_s3=rng.uniform(1.0, 20.0), acc_rad_xy_m=rng.choice((0.3, 2.0, 5.0)),
                      acc_rad_z_m=rng.uniform(0.1, 2.0), traj_p=rng.uniform(0.1, 1.0),
                      err_max_xy_m=rng.choice((0.0, 2.0, rng.uniform(0.1, 5.0))))


@pytest.mark.parametrize("compiled", MODES)
@pytest.mark.parametrize("seed", range(3))
def test_fused_step_matches_the_methods(compiled, seed):
    rng = random.Random(seed)
    new, ref = Trajectory(), Trajectory()
    new.compiled = ref.compiled = compiled
    new.fused, ref.fused = True, False
    pos = [0.0, 0.0, -10.0]
    prev = tuple(pos)
    steps = 0
    for leg in range(45):
        lim = _limits(rng)
        tgt = (rng.uniform(-40, 40), rng.uniform(-40, 40), rng.uniform(-25, -2))
        r = rng.random()
        if r < 0.3:
            nxt = tgt
        elif r < 0.45:
            nxt = prev                                   # reversal
        else:
            nxt = (tgt[0] + rng.uniform(-30, 30), tgt[1] + rng.uniform(-30, 30), tgt[2] + rng.uniform(-8, 8))
        lag = rng.choice((0.0, 0.02, 0.5))
        wind = (rng.gauss(0, 0.05), rng.gauss(0, 0.05))
        single = rng.random() < 0.25
        for k in range(rng.randrange(60, 500)):
            outs = [tr.update(tuple(pos), (prev, tgt, nxt), 0.008, lim, single=single) for tr in (new, ref)]
            assert repr(outs[0]) == repr(outs[1]), (seed, leg, k)
            assert _state(new) == _state(ref), (seed, leg, k)
            p_ref = outs[0][0]
            pos = [pos[i] + (p_ref[i] - pos[i]) * (1.0 - lag) + (wind[i] if i < 2 else 0.0) for i in range(3)]
            steps += 1
        prev = tuple(pos) if rng.random() < 0.5 else tgt
    assert steps > 5000


@pytest.mark.parametrize("compiled", MODES)
def test_kernel_against_the_helpers_on_random_triplets(compiled):
    """The kernel's velocity setpoint alone against ``_velocity_setpoint`` on random reference states."""
    from autopilot.control.traj_waypoints import internal_waypoints
    rng = random.Random(7)
    k = traj_setpoint.kernel(compiled)
    for n in range(4000):
        lim = _limits(rng)
        tr = Trajectory((rng.uniform(-20, 20), rng.uniform(-20, 20), rng.uniform(-15, -1)),
                        (rng.gauss(0, 4), rng.gauss(0, 4), rng.gauss(0, 1)))
        tr._max_speed_prev = rng.choice((0.0, rng.uniform(0, 10)))
        for i, ax in enumerate(tr.axes):
            ax.max_jerk, ax.max_accel = lim.jerk_m_s3, (lim.acc_xy_m_s2 if i < 2 else lim.acc_up_m_s2)
            ax.max_vel = lim.vel_max_xy_m_s if i < 2 else lim.vel_up_m_s
        pos = tuple(a.x + rng.gauss(0, rng.choice((0.01, 1.0, 5.0))) for a in tr.axes)
        wps = tuple(tuple(rng.uniform(-30, 30) if j < 2 else rng.uniform(-15, -1) for j in range(3)) for _ in range(3))
        if n % 5 == 0:
            wps = (wps[0], wps[1], wps[1])
        if n % 17 == 0:
            wps = (wps[1], wps[1], wps[2])
        single = n % 4 == 0
        flown = wps if single else internal_waypoints(pos, wps, lim.acc_rad_xy_m)
        msp = tr._max_speed_prev
        want = tr._velocity_setpoint(flown, single, lim) + [tr._max_speed_prev]
        a0, a1, a2 = tr.axes
        got = k(*pos, *wps[0], *wps[1], *wps[2], single, lim.acc_rad_xy_m, lim.acc_rad_z_m, lim.jerk_m_s3,
                lim.acc_xy_m_s2, lim.traj_p, lim.cruise_xy_m_s, lim.err_max_xy_m, msp,
                a0.a, a0.v, a0.x, a0.max_jerk, a0.max_accel, a0.max_vel, a1.a, a1.v, a1.x, a1.max_jerk,
                a1.max_accel, a1.max_vel, a2.a, a2.v, a2.x, a2.max_jerk, a2.max_accel, a2.max_vel, 0.008)
        assert repr(list(got[:4])) == repr(want), n
        assert all(math.isfinite(v) for v in got[:4])
