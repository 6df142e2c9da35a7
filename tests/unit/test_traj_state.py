"""The outer loop's state-vector forms compute, step by step, the doubles of the attribute forms they replaced.

* :class:`Trajectory` with ``state_vector`` (the line-following step :func:`autopilot.control.traj_state.line_step`
  on a state vector that holds the state between steps) against ``state_vector = False`` (the fused step on the axes'
  attributes, the former form): random legs, corners, reversals, single-target holds, forced stops, resets into
  emergency braking, the kernel kind switching mid-flight (compiled <-> Python) and limits objects changing.  The
  outputs are compared on every step, the whole state (every axis attribute, the unsmoothed velocity,
  ``_max_speed_prev``) by ``float.hex`` only now and then, so that the vector holds the state over many steps.
* :meth:`PositionControl.update_attitude` (:func:`autopilot.control.position_kernel.position_attitude_state` on the
  state vector, ``vel_int`` a view) against the former 34-argument :func:`~autopilot.control.position_kernel.
  position_attitude` call on plain lists, with hover-thrust changes, resets and kind switches.
* Both harnesses catch a dropped write-back (checked below by dropping one on purpose).
"""
import math
import random

import pytest

from autopilot.constants import GRAVITY_M_S2 as G
from autopilot.control import position as position_mod
from autopilot.control import position_kernel, traj_kernel, traj_state
from autopilot.control.position import PositionControl
from autopilot.control.traj_math import TrajLimits
from autopilot.control.trajectory import Trajectory
from autopilot.param_table import build_registry

MODES = [False] + ([True] if traj_kernel.JITABLE else [])


def _hx(v):
    if isinstance(v, bool) or v is None:
        return repr(v)
    if isinstance(v, int):
        return "i%d" % v
    if isinstance(v, float):
        return float(v).hex()
    return tuple(_hx(x) for x in v)


def _traj_state(tr):
    return _hx([(a.j, a.a, a.v, a.x, a._vel_sp, a._local_time, a._direction, a._t1, a._t2, a._t3, a._init,
                 a.max_jerk, a.max_accel, a.max_vel) for a in tr.axes]
               + [tuple(tr.unsmoothed_vel), tr._max_speed_prev, tr.emergency_braking])


def _limits(rng):
    if rng.random() < 0.4:
        return TrajLimits()
    return TrajLimits(cruise_xy_m_s=rng.uniform(0.5, 12.0), vel_max_xy_m_s=12.0, vel_up_m_s=rng.uniform(0.5, 5.0),
                      vel_dn_m_s=rng.uniform(0.5, 3.0), acc_xy_m_s2=rng.uniform(1.0, 6.0),
                      acc_up_m_s2=rng.uniform(1.0, 6.0), acc_dn_m_s2=rng.uniform(1.0, 5.0),
                      jerk_m_s3=rng.uniform(1.0, 20.0), acc_rad_xy_m=rng.choice((0.3, 2.0, 5.0)),
                      acc_rad_z_m=rng.uniform(0.1, 2.0), traj_p=rng.uniform(0.1, 1.0),
                      err_max_xy_m=rng.choice((0.0, 2.0, rng.uniform(0.1, 5.0))))


def _fly_trajectories(seed, compiled, legs=30):
    """Fly the two forms side by side; returns (steps, line steps on the vector, state comparisons)."""
    rng = random.Random(seed)
    new, ref = Trajectory(), Trajectory()
    new.compiled = ref.compiled = compiled
    ref.state_vector = False
    pos = [0.0, 0.0, -10.0]
    prev = tuple(pos)
    steps = live = checks = 0
    was_still = False
    for leg in range(legs):
        lim = _limits(rng)
        if len(MODES) > 1 and rng.random() < 0.3:
            new.compiled = ref.compiled = rng.choice(MODES)          # the kind switches mid-flight
        tgt = (rng.uniform(-40, 40), rng.uniform(-40, 40), rng.uniform(-25, -2))
        r = rng.random()
        nxt = tgt if r < 0.3 else (prev if r < 0.45 else
                                   (tgt[0] + rng.uniform(-30, 30), tgt[1] + rng.uniform(-30, 30),
                                    tgt[2] + rng.uniform(-8, 8)))
        lag = rng.choice((0.0, 0.02, 0.5))
        wind = (rng.gauss(0, 0.05), rng.gauss(0, 0.05))
        n = rng.randrange(60, 400)
        if rng.random() < 0.3:                        # a short last leg: the reference arrives and waits on it
            tgt = nxt = (pos[0] + rng.uniform(-6, 6), pos[1] + rng.uniform(-6, 6), pos[2] + rng.uniform(-2, 2))
            lag, wind, n = 0.0, (0.0, 0.0), rng.randrange(600, 900)
        if rng.random() < 0.15:                       # far beyond the limits: emergency braking
            v = (rng.uniform(-30, 30), rng.uniform(-30, 30), rng.uniform(-6, 6))
            new.reset(tuple(pos), v)
            ref.reset(tuple(pos), v)
        for k in range(n):
            single = rng.random() < 0.03
            force = rng.random() < 0.01
            if k % 97 == 96:                          # a new limits object with the same values
                lim = TrajLimits(**{f: getattr(lim, f) for f in lim.__dataclass_fields__})
            was_live = new._st_live
            outs = [tr.update(tuple(pos), (prev, tgt, nxt), 0.008, lim, single=single, force_stop=force)
                    for tr in (new, ref)]
            live += was_live and new._st_live
            assert _hx(outs[0]) == _hx(outs[1]), (seed, leg, k)
            still = outs[1][1] == (0.0, 0.0, 0.0)
            if rng.random() < 0.03 or (still and not was_still):      # now and then, and on every arrival
                assert _traj_state(new) == _traj_state(ref), (seed, leg, k)
                checks += 1
            was_still = still
            p_ref = outs[0][0]
            pos = [pos[i] + (p_ref[i] - pos[i]) * (1.0 - lag) + (wind[i] if i < 2 else 0.0) for i in range(3)]
            steps += 1
        assert _traj_state(new) == _traj_state(ref), (seed, leg)
        checks += 1
        prev = tuple(pos) if rng.random() < 0.5 else tgt
    return steps, live, checks


@pytest.mark.parametrize("compiled", MODES)
@pytest.mark.parametrize("seed", range(3))
def test_trajectory_state_vector_matches_the_attribute_form(compiled, seed):
    steps, live, checks = _fly_trajectories(seed, compiled)
    print(f"seed {seed}: {steps} steps, {live} on a vector that held the state, {checks} state comparisons")
    assert steps > 3000 and live > steps // 3 and checks > 50


def test_a_dropped_trajectory_write_back_is_caught(monkeypatch):
    """Dropping one slot of the vector's write-back (the axes' ``_vel_sp``) makes the harness fail."""
    store = traj_state._store_axis

    def dropping(st, b, j, a, v, x, vel_sp, *rest):
        store(st, b, j, a, v, x, st[b + 4], *rest)
    monkeypatch.setattr(traj_state, "_store_axis", dropping)
    with pytest.raises(AssertionError):
        _fly_trajectories(0, False, legs=6)


class _FormerPosition:
    """``PositionControl.update_attitude`` before the state vector (main 4a344fd), on plain lists.

    Parameters
    ----------
    pc : PositionControl
        Its gains, limits and hover thrust are used (the state is this object's own).
    """

    def __init__(self, pc):
        self.pc = pc
        self.vel_int, self._vel_dot, self._vel_prev, self.acc_sp_z = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], None, math.nan

    def update_attitude(self, pos, vel, pos_sp, vel_sp_in, acc_ff, dt_s, yaw_sp_rad, compiled):
        pc = self.pc
        vp = self._vel_prev
        if vp is None:
            vp = vel
        alpha = (dt_s / (dt_s + 1.0 / (2 * math.pi * pc.veld_lp)) if pc.veld_lp > 0 else 1.0) if dt_s > 0 else 1.0
        if not dt_s > 0:
            alpha = pc._alpha
        import numpy as np
        g = np.array(pc._gains, dtype=np.float64) if compiled else pc._gains
        vi, vd = self.vel_int, self._vel_dot
        (w, x, y, z, mag, self.acc_sp_z, vi[0], vi[1], vi[2], vd[0], vd[1], vd[2]) = position_kernel.fused(compiled)(
            g, vel_sp_in[0], vel_sp_in[1], vel_sp_in[2], pos_sp[0], pos_sp[1], pos_sp[2], pos[0], pos[1], pos[2],
            vel[0], vel[1], vel[2], pc.vel_max_xy, pc.vel_max_up, pc.vel_max_dn, vp[0], vp[1], vp[2],
            vd[0], vd[1], vd[2], dt_s, alpha, vi[0], vi[1], vi[2], acc_ff[0], acc_ff[1], acc_ff[2],
            math.cos(pc.tilt_max), math.sin(pc.tilt_max), pc.hover, yaw_sp_rad)
        self._vel_prev = vel
        return (w, x, y, z), mag


def _vec(rng, scale, nan_p=0.15):
    return tuple(math.nan if rng.random() < nan_p else rng.uniform(-scale, scale) for _ in range(3))


def _fly_position(seed, compiled, n=6000):
    rng = random.Random(seed)
    new = PositionControl(build_registry({"MPC_VELD_LP": (5.0, 0.0, 5.0)[seed % 3]}))
    ref = _FormerPosition(new)
    new.compiled = compiled
    kind = compiled
    for k in range(n):
        if len(MODES) > 1 and k % 400 == 399:
            kind = new.compiled = rng.choice(MODES)                 # the kind switches mid-flight
        if k % 1000 == 999:
            new.reset()
            ref.vel_int, ref._vel_dot, ref._vel_prev = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], None
        if k % 700 == 350:                  # PositionControl.update_hover_thrust on both integrators
            h, previous = rng.uniform(0.2, 0.8), new.hover
            new.update_hover_thrust(h)
            a_z = ref.acc_sp_z
            if a_z == a_z:
                ref.vel_int[2] += (a_z - G) * previous / h + G - a_z
        if k % 50 == 0:
            pos, vel = _vec(rng, 50.0, 0.0), _vec(rng, rng.choice((0.2, 1.0, 15.0)), 0.0)
        else:
            vel = tuple(v + d for v, d in zip(vel, _vec(rng, 0.02, 0.0)))
            pos = tuple(x + v * 0.008 for x, v in zip(pos, vel))
        pos_sp = tuple(a + b for a, b in zip(pos, _vec(rng, rng.choice((0.1, 0.5, 3.0, 60.0)))))
        vel_sp, acc_ff = _vec(rng, rng.choice((0.1, 1.0, 20.0))), _vec(rng, rng.choice((0.1, 1.0, 30.0)), 0.5)
        dt = rng.choice((0.008, 0.008, 0.004, rng.uniform(0.001, 0.05)))
        yaw = rng.uniform(-4.0, 4.0)
        got = new.update_attitude(pos, vel, pos_sp, vel_sp, acc_ff, dt, yaw)
        want = ref.update_attitude(pos, vel, pos_sp, vel_sp, acc_ff, dt, yaw, kind)
        assert _hx(got) == _hx(want), (seed, k)
        assert (_hx(list(new.vel_int)), _hx(list(new._vel_dot)), _hx(new._vel_prev), _hx(new.acc_sp_z)) == (
            _hx(ref.vel_int), _hx(ref._vel_dot), _hx(tuple(ref._vel_prev)), _hx(ref.acc_sp_z)), (seed, k)


@pytest.mark.parametrize("compiled", MODES)
@pytest.mark.parametrize("seed", range(3))
def test_position_state_vector_matches_the_former_call(compiled, seed):
    _fly_position(seed, compiled)


def test_a_dropped_position_write_back_is_caught(monkeypatch):
    """The kernel's derivative write-back undone (one slot) makes the harness fail."""
    real = position_kernel.position_attitude_state

    def dropping(g, s, *args):
        old = s[position_kernel.S_VEL_DOT + 1]
        out = real(g, s, *args)
        s[position_kernel.S_VEL_DOT + 1] = old
        return out
    monkeypatch.setitem(position_mod._FUSED, False, dropping)
    with pytest.raises(AssertionError):
        _fly_position(0, False, n=300)


def test_vel_int_is_a_live_view():
    """``vel_int[2] += x`` (the flight stack's hover-thrust hand-over) changes the state the kernel reads, both kinds."""
    for compiled in MODES:
        pc = PositionControl(build_registry())
        pc.compiled = compiled
        pc.update_attitude((0.0, 0.0, -5.0), (0.0, 0.0, 0.0), (1.0, 0.0, -5.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                           0.008, 0.0)
        before = float(pc.vel_int[2])
        pc.vel_int[2] += 0.25
        assert float(pc.vel_int[2]) == before + 0.25
        assert float(pc._s[position_kernel.S_VEL_INT + 2]) == before + 0.25
        pc.reset()
        assert list(pc.vel_int) == [0.0, 0.0, 0.0] and pc._vel_prev is None


def test_copies_keep_the_views_live():
    """A pickled or deep-copied controller's ``vel_int`` is a view of its own state vector; a copied trajectory
    holding its state in the vector flies on as the original."""
    import copy
    import pickle
    for compiled in MODES:
        pc = PositionControl(build_registry())
        pc.compiled = compiled
        pc.update_attitude((0.0, 0.0, -5.0), (0.1, 0.0, 0.0), (1.0, 0.0, -5.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                           0.008, 0.0)
        for c in (pickle.loads(pickle.dumps(pc)), copy.deepcopy(pc)):
            c.vel_int[2] += 0.5
            assert float(c._s[position_kernel.S_VEL_INT + 2]) == float(pc.vel_int[2]) + 0.5
            assert float(pc._s[position_kernel.S_VEL_INT + 2]) == float(pc.vel_int[2])
        tr, lim = Trajectory(), TrajLimits()
        tr.compiled = compiled
        wps = ((0.0, 0.0, -10.0), (30.0, 5.0, -12.0), (30.0, 5.0, -12.0))
        for _ in range(50):
            tr.update((0.0, 0.0, -10.0), wps, 0.008, lim)
        assert tr._st_live
        twin = pickle.loads(pickle.dumps(tr))
        for _ in range(50):
            assert _hx(twin.update((0.0, 0.0, -10.0), wps, 0.008, lim)) == _hx(tr.update((0.0, 0.0, -10.0), wps,
                                                                                         0.008, lim))
        assert _traj_state(twin) == _traj_state(tr)
