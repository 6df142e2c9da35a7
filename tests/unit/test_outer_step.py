"""The outer loop's one-call line step (:func:`autopilot.control.outer_step.line_position`) computes, step by step,
the doubles of the two calls it replaced (``Trajectory.update`` then ``PositionControl.update_attitude``).

* Objects: a trajectory and a position controller driven through :func:`line_position` (the two calls when it
  declines) against a pair driven through the two calls, over random goto legs, corners, short last legs where the
  reference arrives and waits (the in-kernel reset), resets into emergency braking (the kernel declines), new limits
  objects and the kernel kind switching mid-flight: the outputs every step and the whole state (every axis
  attribute, the unsmoothed velocity, ``_max_speed_prev``, the controller's state vector and ``acc_sp_z``) by
  ``float.hex`` now and then and on every arrival.
* Flight: two EKF vehicles flown tick by tick on the same script (takeoff, two repositions), one with the one-call
  step, the other with it declining (the former path); the true state and the motors equal by ``float.hex`` on
  every tick.
* Both harnesses catch a dropped write-back (checked below by dropping one on purpose).
"""
import math
import random

import pytest

from autopilot.control import outer_step, traj_kernel
from autopilot.control.position import PositionControl
from autopilot.control.traj_math import TrajLimits
from autopilot.control.trajectory import Trajectory
from autopilot.param_table import build_registry
from tests.unit.test_traj_state import _hx, _limits, _traj_state

MODES = [False] + ([True] if traj_kernel.JITABLE else [])


def _state(tr, pc):
    s = pc._s.tolist() if pc._s_c else list(pc._s)
    return _traj_state(tr) + _hx([tuple(s), pc.acc_sp_z])


def _new_step(tr, pc, pos, vel, wps, dt, lim, yaw):
    r = outer_step.line_position(tr, pc, vel, (pos, wps, dt, lim), yaw)
    if r is None:
        p, v, a = tr.update(pos, wps, dt, lim, False, False)
        q, mag = pc.update_attitude(pos, vel, p, v, a, dt, yaw)
        return p, v, a, q, mag, False
    return r + (True,)


def _ref_step(tr, pc, pos, vel, wps, dt, lim, yaw):
    p, v, a = tr.update(pos, wps, dt, lim, False, False)
    q, mag = pc.update_attitude(pos, vel, p, v, a, dt, yaw)
    return p, v, a, q, mag


def _fly(seed, compiled, legs=24):
    """Fly the two forms side by side; returns (steps, one-call steps, state comparisons)."""
    rng = random.Random(seed)
    params = build_registry()
    new, ref = (Trajectory(), PositionControl(params)), (Trajectory(), PositionControl(params))
    for tr, pc in (new, ref):
        tr.compiled = pc.compiled = compiled
    pos, vel = [0.0, 0.0, -10.0], [0.0, 0.0, 0.0]
    prev = tuple(pos)
    steps = fused = checks = 0
    was_still = False
    for leg in range(legs):
        lim = _limits(rng)
        if len(MODES) > 1 and rng.random() < 0.3:
            kind = rng.choice(MODES)                       # the kind switches mid-flight
            for tr, pc in (new, ref):
                tr.compiled = pc.compiled = kind
        tgt = (rng.uniform(-40, 40), rng.uniform(-40, 40), rng.uniform(-25, -2))
        r = rng.random()
        nxt = tgt if r < 0.4 else (prev if r < 0.5 else
                                   (tgt[0] + rng.uniform(-30, 30), tgt[1] + rng.uniform(-30, 30),
                                    tgt[2] + rng.uniform(-8, 8)))
        lag = rng.choice((0.0, 0.02, 0.5))
        n = rng.randrange(60, 400)
        if rng.random() < 0.3:                        # a short last leg: the reference arrives and waits on it
            tgt = nxt = (pos[0] + rng.uniform(-6, 6), pos[1] + rng.uniform(-6, 6), pos[2] + rng.uniform(-2, 2))
            lag, n = 0.0, rng.randrange(600, 900)
        if rng.random() < 0.15:                       # far beyond the limits: emergency braking
            v = (rng.uniform(-30, 30), rng.uniform(-30, 30), rng.uniform(-6, 6))
            new[0].reset(tuple(pos), v)
            ref[0].reset(tuple(pos), v)
        if rng.random() < 0.2:
            new[1].reset()
            ref[1].reset()
        wps = (prev, tgt, nxt)
        for k in range(n):
            if k % 97 == 96:                          # a new limits object with the same values
                lim = TrajLimits(**{f: getattr(lim, f) for f in lim.__dataclass_fields__})
            dt = 0.008 if rng.random() < 0.9 else rng.uniform(0.002, 0.03)
            yaw = rng.uniform(-4.0, 4.0)
            p = tuple(pos)
            got = _new_step(*new, p, tuple(vel), wps, dt, lim, yaw)
            want = _ref_step(*ref, p, tuple(vel), wps, dt, lim, yaw)
            fused += got[-1]
            assert _hx(got[:-1]) == _hx(want), (seed, leg, k)
            still = want[1] == (0.0, 0.0, 0.0)
            if rng.random() < 0.03 or (still and not was_still):      # now and then, and on every arrival
                assert _state(*new) == _state(*ref), (seed, leg, k)
                checks += 1
            was_still = still
            p_ref = want[0]
            nv = [(p_ref[i] - pos[i]) * (1.0 - lag) / dt + rng.gauss(0, 0.02) for i in range(3)]
            pos = [pos[i] + nv[i] * dt for i in range(3)]
            vel = nv
            steps += 1
        assert _state(*new) == _state(*ref), (seed, leg)
        checks += 1
        prev = tuple(pos) if rng.random() < 0.5 else tgt
    return steps, fused, checks


@pytest.mark.parametrize("compiled", MODES)
@pytest.mark.parametrize("seed", range(2))
def test_one_call_matches_the_two_calls(compiled, seed):
    steps, fused, checks = _fly(seed, compiled)
    print(f"seed {seed}: {steps} steps, {fused} in one call, {checks} state comparisons")
    assert steps > 2000 and fused > steps // 2 and checks > 40


def test_mixed_kinds_take_the_two_calls():
    """A trajectory and a controller of different kernel kinds: the one-call step declines (nothing changed)."""
    if len(MODES) < 2:
        pytest.skip("numba not available")
    tr, pc = Trajectory(), PositionControl(build_registry())
    tr.compiled, pc.compiled = True, False
    before = _state(tr, pc)
    wps = ((0.0, 0.0, -10.0), (10.0, 0.0, -10.0), (10.0, 0.0, -10.0))
    assert outer_step.line_position(tr, pc, (0.0, 0.0, 0.0), ((0.0, 0.0, -10.0), wps, 0.008, TrajLimits()),
                                    0.0) is None
    assert _state(tr, pc) == before


@pytest.mark.parametrize("drop", ["acc_sp_z", "live"])
def test_a_dropped_write_back_is_caught(monkeypatch, drop):
    """Dropping one of line_position's write-backs (``acc_sp_z``, or the vector holding the state) fails the harness."""
    real = outer_step.line_position

    def dropping(tr, pc, vel, line, yaw):
        a_z, live = pc.acc_sp_z, tr._st_live
        r = real(tr, pc, vel, line, yaw)
        if r is not None:
            if drop == "acc_sp_z":
                pc.acc_sp_z = a_z
            else:
                tr._st_live = live
        return r
    monkeypatch.setattr(outer_step, "line_position", dropping)
    with pytest.raises(AssertionError):
        _fly(0, False, legs=6)


def _vehicles():
    from sitl.lockstep import SimConfig
    from sitl.vehicle import make_vehicle
    out = []
    for _ in range(2):
        p = build_registry()
        p.set("MIS_TAKEOFF_ALT", 6.0)
        out.append(make_vehicle(SimConfig(airframe="hexa_x", seed=5, sensor_preset="px4_gazebo"), p,
                                truth_control=False))
    return out


def test_flight_with_the_one_call_step_is_bit_identical(monkeypatch):
    """EKF flight, takeoff and two repositions: the one-call step against the former two calls, every tick."""
    from autopilot.frames import ned_to_lla
    from autopilot.modes.mode_table import Mode
    from autopilot.stack_io import Arm, Reposition, Takeoff
    real = outer_step.line_position
    vehs = _vehicles()
    forms = (real, lambda *a: None)
    home = vehs[0].sim.cfg.home_lla
    goals = [(12.0, 4.0), (-3.0, 10.0)]
    fused, stage, compared = [0], "arm", 0

    def counting(*a):
        r = real(*a)
        fused[0] += r is not None
        return r
    forms = (counting, forms[1])

    def both(cmd):
        res = [v.command(cmd).result for v in vehs]
        assert res[0] == res[1]
        return res[0]
    for k in range(250 * 40):
        for veh, form in zip(vehs, forms):
            monkeypatch.setattr(outer_step, "line_position", form)
            veh.tick()
        a, b = vehs
        assert _hx(list(a.sim.x)) == _hx(list(b.sim.x)), k
        assert _hx(a.status.motors) == _hx(b.status.motors), k
        compared += 1
        if k % 25:
            continue
        st = a.status
        if stage == "arm" and k > 250:
            if both(Arm()) == 0:
                both(Takeoff())
                stage = "takeoff"
        elif stage == "takeoff" and st.mode == Mode.HOLD and not st.landed and abs(a.sim.x[2] + 6.0) < 0.5:
            stage = 0
        elif isinstance(stage, int) and stage < len(goals) and (stage == 0 or math.hypot(
                a.sim.x[0] - goals[stage - 1][0], a.sim.x[1] - goals[stage - 1][1]) < 0.5):
            lat, lon, _ = ned_to_lla(goals[stage][0], goals[stage][1], 0.0, *home)
            both(Reposition(lat, lon, home[2] + 6.0, float("nan")))
            stage += 1
    print(f"{compared} ticks compared, {fused[0]} one-call outer steps, stage {stage}")
    assert stage == len(goals) and fused[0] > 500
