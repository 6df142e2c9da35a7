"""The trajectory's three-axis kernel (:func:`autopilot.control.traj_kernel.integrate_axes`) computes bit for bit
what the axes' methods compute (``update_durations``, the time synchronisation, ``update_traj``: the former
``Trajectory._integrate``), compiled (numba) and in the Python fallback alike.

Random axis states (at rest, cruising, accelerating, beyond the limits), setpoints (zero, small, beyond the
velocity limit, NaN), limits, steps and clock stretches; every value the kernel writes compared by ``float.hex``.
The whole trajectory is also compared with the kernel on and off over random flights (test_trajectory_inline.py
runs its reference against ``Trajectory`` with the default kernel).
"""
import math
import random

import pytest

from autopilot.control import traj_kernel
from autopilot.control.traj_math import TrajLimits
from autopilot.control.trajectory import Trajectory
from autopilot.control.velocity_smoothing import VelocitySmoothing

MODES = [False] + ([True] if traj_kernel.JITABLE else [])
_EPS = 1.1920929e-07


def _reference(axes, v_sp, dt_s, stretch):
    """The former Trajectory._integrate after its stretch, on VelocitySmoothing objects."""
    a0, a1, a2 = axes
    a0.update_durations(v_sp[0])
    a1.update_durations(v_sp[1])
    a2.update_durations(v_sp[2])
    t0 = a0._t1 + a0._t2 + a0._t3
    t1 = a1._t1 + a1._t2 + a1._t3
    t2 = a2._t1 + a2._t2 + a2._t3
    desired, longest = 0.0, 0
    if t0 > desired:
        desired, longest = t0, 0
    if t1 > desired:
        desired, longest = t1, 1
    if t2 > desired:
        desired, longest = t2, 2
    if desired > _EPS:
        if longest != 0 and t0 < desired:
            a0.update_durations_given_total_time(desired)
        if longest != 1 and t1 < desired:
            a1.update_durations_given_total_time(desired)
        if longest != 2 and t2 < desired:
            a2.update_durations_given_total_time(desired)
    a0.update_traj(dt_s, stretch)
    a1.update_traj(dt_s, stretch)
    a2.update_traj(dt_s, 1.0)
    out = []
    for a in axes:
        out += [a.j, a.a, a.v, a.x, a._vel_sp, a._local_time, a._direction, a._t1, a._t2, a._t3]
    return tuple(out)


def _key(vals):
    return [v.hex() if isinstance(v, float) else (type(v).__name__, v) for v in vals]


def _rand_axis(rng):
    ax = VelocitySmoothing()
    kind = rng.random()
    a = 0.0 if kind < 0.3 else rng.gauss(0.0, 2.0)
    v = 0.0 if kind < 0.15 else rng.gauss(0.0, 4.0)
    ax.reset(a, v, rng.uniform(-50.0, 50.0))
    ax.max_jerk = rng.choice((4.0, 9.80665, rng.uniform(1.0, 20.0)))
    ax.max_accel = rng.choice((3.0, 4.0, 9.80665, rng.uniform(0.5, 10.0)))
    ax.max_vel = rng.choice((12.0, 3.0, 1.5, rng.uniform(0.0, 15.0)))
    return ax


@pytest.mark.parametrize("compiled", MODES)
@pytest.mark.parametrize("seed", range(3))
def test_kernel_matches_the_axis_methods(compiled, seed):
    rng = random.Random(seed)
    k = traj_kernel.kernel(compiled)
    for n in range(6000):
        axes = [_rand_axis(rng) for _ in range(3)]
        v_sp = [rng.choice((0.0, rng.gauss(0.0, 5.0), rng.gauss(0.0, 0.05), axes[i].v)) for i in range(3)]
        if n % 401 == 0:
            v_sp[rng.randrange(3)] = math.nan
        dt = rng.choice((0.008, 0.004, rng.uniform(0.0, 0.1)))
        stretch = rng.choice((1.0, 0.0, rng.random()))
        args = []
        for a in axes:
            args += [a.a, a.v, a.x, a.max_jerk, a.max_accel, a.max_vel]
        got = k(*args, v_sp[0], v_sp[1], v_sp[2], dt, stretch)
        want = _reference(axes, v_sp, dt, stretch)
        assert _key(got) == _key(want), (n, args, v_sp, dt, stretch)


@pytest.mark.parametrize("seed", range(2))
def test_trajectory_with_and_without_the_compiled_kernel(seed):
    if not traj_kernel.JITABLE:
        pytest.skip("numba is not installed")
    rng = random.Random(seed)
    trs = [Trajectory(), Trajectory()]
    trs[1].compiled = False
    lim = TrajLimits()
    pos = [0.0, 0.0, -10.0]
    for leg in range(40):
        tgt = (rng.uniform(-30, 30), rng.uniform(-30, 30), rng.uniform(-20, -2))
        nxt = rng.choice((tgt, (rng.uniform(-30, 30), rng.uniform(-30, 30), -10.0)))
        prev = tuple(pos)
        for _ in range(rng.randrange(50, 400)):
            single = rng.random() < 0.3
            outs = [tr.update(pos, (prev, tgt, nxt), 0.008, lim, single=single) for tr in trs]
            assert repr(outs[0]) == repr(outs[1])
            pos = [p + rng.gauss(0.0, 0.02) for p in outs[0][0]]
        states = [[(a.j, a.a, a.v, a.x, a._t1, a._t2, a._t3, a._direction, a._local_time, a._vel_sp, a._init)
                   for a in tr.axes] for tr in trs]
        assert repr(states[0]) == repr(states[1])
