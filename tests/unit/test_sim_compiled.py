"""The simulator's compiled per-tick path (``Dynamics.step_n`` starting from the kernel's own last row, the IMU,
rotor vibration and ESC values in one kernel call: :mod:`sitl.sensor_imu`) against the pure-Python fallback
(``SITL_NO_NUMBA=1``): the same sensor frames and states, bit for bit, tick by tick."""
from __future__ import annotations

import math
import struct

import pytest

from sitl.lockstep import SimConfig, Simulation
from sitl.plant_jit import numba_available


def _bits(values):
    return [struct.pack("<d", float(v)) for v in values]


def _run(monkeypatch, no_numba: str, ticks: int = 3000):
    monkeypatch.setenv("SITL_NO_NUMBA", no_numba)
    sim = Simulation(SimConfig(seed=5, sensor_preset="px4_gazebo"))
    frames, states = [], []
    for k in range(ticks):
        t = k * 0.004
        frames.append(repr(sim.sample_sensors()))     # repr of a float round-trips: bit for bit
        armed = 0.4 < t < 10.0
        u = 0.85 if t < 3.0 else 0.6
        sim.actuate(tuple(u + 0.03 * math.sin(2.3 * t + i) for i in range(6)), armed)
        sim.advance()
        states.append(list(sim.x))
    return sim, frames, states


@pytest.mark.skipif(not numba_available(), reason="numba not installed")
def test_compiled_sim_ticks_are_the_fallback_bit_for_bit(monkeypatch):
    """12 s open loop: on the ground, spool-up, a climb, a fall back onto the legs when disarmed, rest."""
    a, fa, xa = _run(monkeypatch, "0")
    b, fb, xb = _run(monkeypatch, "1")
    assert a.dyn.compiled and a.sensors.vibration.compiled and a.sensors._imu_key is not None   # the fused path ran
    assert not b.dyn.compiled and not b.sensors.vibration.compiled
    for k in range(len(fa)):
        assert fa[k] == fb[k], k
        assert _bits(xa[k]) == _bits(xb[k]), k
    assert max(-x[2] for x in xa) > 1.0                 # it did fly
    assert _bits(list(a.sensors.gyro_bias) + list(a.sensors.accel_bias)) == \
        _bits(b.sensors.gyro_bias + b.sensors.accel_bias)
