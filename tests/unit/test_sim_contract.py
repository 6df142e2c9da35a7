"""The simulation's state contract (issue 15, session 9): only its own methods change its state between ticks.

The per-tick path trusts what the previous tick left (``Simulation._next``: the state's tuple and its specific force;
``_fast``: the written-out physics' constants).  These tests check that

* a write through the documented method (:meth:`Simulation.set_state`, or a write then :meth:`Simulation.touch`) is
  seen by the next tick, exactly as the general path sees it;
* the per-tick path gives, bit for bit, what the general path gives (``touch()`` before every tick and
  ``advance(control_period_us)``) over a flight with a motor fault, a wind change, the pack's sag and an outside
  state write through the method;
* a closed-loop flight (flight stack, fault schedule, truth reads) honours the contract: after every tick what the
  simulation carries is what it would compute afresh.
"""
from __future__ import annotations

import math

import pytest

from sitl.environment import WindConfig
from sitl.faults import FaultKind, MotorFault, parse_fault_spec
from sitl.lockstep import SimConfig, Simulation
from sitl.plant_jit import numba_default

COMPILED = [False] + ([True] if numba_default() else [])


def _u(k: int) -> float:
    """A take-off, a climb, a hover with a wobble."""
    if k < 40:
        return 0.0
    if k < 400:
        return 0.75
    return 0.62 + 0.05 * math.sin(k * 0.02)


def _moved(x: list) -> list:
    """``x`` 2 m further north, turned 30 degrees about the vertical, rolling at 0.2 rad/s."""
    y = list(x)
    y[0] += 2.0
    c, s = math.cos(math.radians(15.0)), math.sin(math.radians(15.0))
    y[6:10] = [c, 0.0, 0.0, s]
    y[10] = 0.2
    return y


def _fly(general: bool, ticks: int = 1300, in_place: bool = False):
    """Fly a sim; ``general``: every tick on the general path. Events: motor 3 at 70 % (tick 500), a 3 m/s wind
    from the west (tick 700), the vehicle moved by hand (tick 900: ``set_state``, or an in-place write + ``touch``)."""
    sim = Simulation(SimConfig(seed=8))
    out = []
    for k in range(ticks):
        if k == 500:
            sim.set_motor_fault(MotorFault(2, FaultKind.PARTIAL, 0.7))
        if k == 700:
            sim.wind.cfg = WindConfig((0.0, 3.0, 0.0))
            sim.touch()
        if k == 900:
            if in_place:
                sim.x[:] = _moved(sim.x)
                sim.touch()
            else:
                sim.set_state(_moved(sim.x))
        if general:
            sim.touch()
        frame = sim.sample_sensors()
        truth = sim.truth_state()
        sim.actuate(tuple(_u(k) + 0.004 * i for i in range(sim.af.n_rotors)), k > 20)
        sim.advance(sim.control_period_us if general else None)
        b = sim.battery
        out.append((repr(frame), repr(truth), tuple(sim.x), sim.t_us, sim.voltage_v, sim.current_a, b.soc,
                    b.energy_wh, sim.on_ground, sim.crashed))
    return out


def test_the_per_tick_path_is_the_general_path_with_faults_wind_sag_and_an_outside_write(monkeypatch):
    fast, general = _fly(False), _fly(True)
    assert not fast[450][8] and fast[-1][6] < fast[0][6]          # it flew, drew charge
    assert min(r[4] for r in fast) < fast[0][4] - 0.2             # and the pack sagged under load
    assert fast == general
    assert _fly(False, in_place=True) == fast                   # write in place + touch() == set_state


@pytest.mark.parametrize("compiled", COMPILED)
def test_set_state_is_seen_by_the_next_tick(compiled, monkeypatch):
    if not compiled:
        monkeypatch.setenv("SITL_NO_NUMBA", "1")
    sim = Simulation(SimConfig(seed=3))
    assert sim.dyn.compiled == compiled
    for k in range(500):
        sim.sample_sensors()
        sim.actuate(tuple(_u(k) for _ in range(6)), k > 20)
        sim.advance()
    assert not sim.on_ground
    y = _moved(sim.x)
    sim.set_state(y)
    st = sim.truth_state()
    assert st.pos_ned_m == tuple(y[0:3]) and st.q_wxyz == tuple(y[6:10]) and st.vel_ned_m_s == sim.dyn.vel_ned(y)
    imu = sim.sample_sensors().imu
    assert abs(imu.gyro_frd_rad_s[0] - 0.2) < 0.05               # the new roll rate, seen by the IMU now
    with pytest.raises(ValueError):
        sim.set_state(y[:-1])


@pytest.mark.skipif(not numba_default(), reason="the carried state exists on the compiled path only")
def test_a_write_in_place_without_touch_is_what_the_contract_forbids():
    # (why the method exists: the per-tick path samples the state the physics left, not the list's new values)
    a, b = Simulation(SimConfig(seed=3)), Simulation(SimConfig(seed=3))
    for k in range(500):
        for s in (a, b):
            s.sample_sensors()
            s.actuate(tuple(_u(k) for _ in range(6)), k > 20)
            s.advance()
    y = _moved(a.x)
    a.x[:] = y
    b.x[:] = y
    b.touch()
    assert a.truth_state() != b.truth_state()
    assert b.truth_state().pos_ned_m == tuple(y[0:3])


def _carried_is_fresh(sim) -> bool:
    """Whether what the simulation carries to the next tick is what it would compute now (the contract honoured)."""
    c = sim._next
    if c is not None:
        if not (c[0] is sim.x and c[1] == tuple(sim.x) and c[2] is sim.wind_ned and not sim.on_ground):
            return False
        if c[3] != sim.dyn.specific_force_frd(sim.x, sim.wind_ned, False):
            return False
    f = sim._fast
    if f is not None:
        g = sim._fast_constants()
        if not all(p is q or p == q for p, q in zip(f, g)):
            return False
    return True


def test_a_closed_loop_flight_honours_the_contract():
    from autopilot.param_table import build_registry
    from autopilot.stack_io import Arm, Takeoff
    from sitl.faults import FaultSchedule
    from sitl.vehicle import make_vehicle
    veh = make_vehicle(SimConfig(seed=4), build_registry(), truth_control=True)
    veh.faults = FaultSchedule(parse_fault_spec("motor3:partial=0.8@14"))
    sim, fresh, carried = veh.sim, [], 0
    veh.run_for(2.0)
    assert veh.command(Arm()).result == 0 and veh.command(Takeoff()).result == 0
    for k in range(250 * 16):
        veh.tick()
        if k % 5 == 0:
            fresh.append(_carried_is_fresh(sim))
            carried += sim._next is not None
    assert carried > 0.5 * len(fresh) or not sim.dyn.compiled      # (the per-tick path flew until the fault)
    assert sim.motor_faults and not sim.crashed and not sim.on_ground
    assert all(fresh), fresh.index(False)


def test_a_flying_simulation_keeps_at_most_29_instance_attributes():
    # CPython 3.11 keeps an instance's attributes inline (its fastest attribute read) only while its class's
    # shared keys hold them all, i.e. up to 29 of them; the tick reads ~40 of the simulation's a tick
    sim = Simulation(SimConfig(seed=2))
    for k in range(300):
        sim.sample_sensors()
        sim.actuate((0.7,) * 6 if k > 20 else (0.0,) * 6, k > 20)
        sim.advance()
    sim.set_motor_fault(MotorFault(1, FaultKind.STUCK))
    sim.advance()
    assert len(vars(sim)) <= 29, sorted(vars(sim))
