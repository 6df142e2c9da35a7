"""The simulator's per-tick shortcuts give what the plain paths give, bit for bit (issue 15, session 5).

* ``Dynamics.step_n(..., voltage_v=v)`` maps normalised commands inside the compiled call: the same as
  ``step_n`` on ``rotor_command(u, True, v)``.
* ``Simulation.actuate`` leaves the rotor setpoints to the physics kernel (``omega_cmd`` built when asked):
  a flight whose setpoints are read (built) after every ``actuate`` is the same flight.
"""
from __future__ import annotations

import math

import pytest

from sitl.airframe import load_airframe
from sitl.dynamics import Dynamics
from sitl.lockstep import SimConfig, Simulation
from sitl.plant_jit import numba_default

COMPILED = [False] + ([True] if numba_default() else [])


@pytest.mark.parametrize("compiled", COMPILED)
def test_step_n_maps_the_commands_as_rotor_command_does(compiled):
    dyn = Dynamics(load_airframe("hexa_x"), compiled=compiled)
    x = dyn.initial_state((0.0, 0.0, -10.0))
    x[3:6] = [0.4, -0.2, 0.1]
    x[13:] = [500.0, 510.0, 490.0, 505.0, 495.0, 500.0]
    for u, v in [((0.3, 0.35, 0.31, 0.33, 0.29, 0.3), 15.6), ((-0.1, 1.2, math.nan, 0.0, 1.0, 0.5), 14.8),
                 ((0.6,) * 6, 0.0), ((0.45,) * 6, math.nan)]:
        dyn.reset_contacts()
        a = dyn.step_n(list(x), u, (1.0, -0.5, 0.0), 0.001, 4, v)
        dyn.reset_contacts()
        b = dyn.step_n(list(x), dyn.rotor_command(u, True, v), (1.0, -0.5, 0.0), 0.001, 4)
        assert a[0] == b[0] and a[2] == b[2]


def _fly(read_setpoints: bool, ticks: int = 1500):
    sim = Simulation(SimConfig(seed=3))
    states = []
    for k in range(ticks):
        sim.sample_sensors()
        u = 0.62 + 0.05 * math.sin(k * 0.01) if k > 50 else 0.0
        sim.actuate(tuple(u + 0.01 * i for i in range(sim.af.n_rotors)), k > 20)
        if read_setpoints:
            cmd = sim.omega_cmd                     # built now: the physics then integrates this list
            assert len(cmd) == sim.af.n_rotors
        sim.advance()
        states.append((tuple(sim.x), sim.voltage_v, sim.on_ground))
    return states


def test_setpoints_built_when_asked_give_the_same_flight():
    assert _fly(False) == _fly(True)


def test_omega_cmd_after_actuate_is_rotor_command_at_that_voltage():
    sim = Simulation(SimConfig(seed=3))
    sim.actuate((0.5, 0.6, 0.7, 0.5, 0.6, 0.7), True)
    v = sim.voltage_v
    sim.voltage_v = 1.0                             # the setpoints are those of actuate's voltage
    assert sim.omega_cmd == sim.dyn.rotor_command((0.5, 0.6, 0.7, 0.5, 0.6, 0.7), True, v)
    sim.omega_cmd[2] = 0.0                          # an element changed by hand stays changed
    assert sim.omega_cmd[2] == 0.0


def test_a_calm_wind_is_the_wind_it_would_compute_and_gusts_still_blow():
    from sitl.environment import Noise, Wind, WindConfig
    import numpy as np
    calm = Wind(WindConfig((1.5, -0.5, 0.0)), Noise(np.random.default_rng(1)))
    first = calm.step(0.004)
    assert first == (1.5 + 0.0, -0.5 + 0.0, 0.0 + 0.0)
    assert all(calm.step(0.004) == first for _ in range(10))
    gusty = Wind(WindConfig((1.5, -0.5, 0.0), 0.8), Noise(np.random.default_rng(1)))
    assert len({gusty.step(0.004) for _ in range(10)}) == 10


def test_step_take_is_step_then_take_across_noise_blocks():
    from sitl.environment import Noise
    from sitl.sensor_models import GaussMarkov3
    import numpy as np
    a_noise, b_noise = Noise(np.random.default_rng(7), block=10), Noise(np.random.default_rng(7), block=10)
    a = GaussMarkov3((0.3, 0.2, 0.1), 60.0, 0.02, a_noise)
    b = GaussMarkov3((0.3, 0.2, 0.1), 60.0, 0.02, b_noise)
    for k in range(40):                              # blocks of 10: every alignment of a 4- or 6-draw step
        extra = 1 + 2 * (k % 2)
        v, n = a.step_take(extra)
        w = list(b.step())
        assert v == w and n[3:] == b_noise.take(extra)


def test_a_pickled_simulation_flies_on_as_the_original():
    import pickle
    a = Simulation(SimConfig(seed=2))
    for k in range(300):
        a.sample_sensors()
        a.actuate((0.7,) * 6 if k > 20 else (0.0,) * 6, k > 20)
        a.advance()
    b = pickle.loads(pickle.dumps(a))            # views of the packed arrays are remade, entry points rebuilt
    for k in range(500):
        assert repr(a.sample_sensors()) == repr(b.sample_sensors())
        for s in (a, b):
            s.actuate((0.62,) * 6, True)
            s.advance()
        assert a.x == b.x
    if b.dyn.compiled:                             # the anchors are still the packed array's, which the kernel reads
        b.dyn.reset_contacts()
        assert b.dyn._AN.base is b.dyn._S and not b.dyn._S[int(b.dyn._S[3]):int(b.dyn._S[4])].any()
