"""The simulator tick's written-out paths give what the plain paths give, bit for bit (issue 15, session 7).

* ``Simulation.advance()`` (armed, compiled, one control period: wind, ``step_n``, battery written out) against
  ``advance(control_period_us)``, the general path, over a flight with a take-off, a landing and its contacts;
* ``sensor_kernel.imu_esc_tuples`` compiled against its Python form, and against ``imu_esc_sample``'s output;
* the barometer and magnetometer with their error processes inlined against ``GaussMarkov3.step_take`` and the
  ``autopilot.frames`` functions, across noise-block boundaries;
* ``truth_state``'s velocity (the physics kernel's) against ``Dynamics.vel_ned``.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.frames import pressure_from_alt, quat_rotate_inv
from sitl.environment import Noise
from sitl.lockstep import SimConfig, Simulation
from sitl.plant_jit import numba_default
from sitl.sensor_models import GaussMarkov3
from sitl.sensors import PRESETS, Sensors

needs_numba = pytest.mark.skipif(not numba_default(), reason="the written-out path is the compiled one")


def _u(k: int) -> float:
    """A take-off, a climb, a hover with a wobble, then a descent to a touchdown."""
    if k < 40:
        return 0.0
    if k < 400:
        return 0.75
    if k < 900:
        return 0.62 + 0.05 * math.sin(k * 0.02)
    return 0.45


def _fly(general: bool, ticks: int = 1800):
    sim = Simulation(SimConfig(seed=5))
    out = []
    for k in range(ticks):
        frame = sim.sample_sensors()
        sim.actuate(tuple(_u(k) + 0.004 * i for i in range(sim.af.n_rotors)), k > 20)
        sim.advance(sim.control_period_us if general else None)
        b = sim.battery
        out.append((repr(frame), tuple(sim.x), sim.t_us, sim.voltage_v, sim.current_a, b.soc, b.energy_wh,
                    sim.on_ground, sim.crashed, repr(sim.truth_state())))
    return out


@needs_numba
def test_advance_written_out_is_the_general_path():
    fast, general = _fly(False), _fly(True)
    assert any(not r[7] for r in fast) and fast[-1][7]          # it flew, and it is back on the ground
    assert fast == general


@needs_numba
def test_imu_esc_tuples_compiled_and_python_agree_with_imu_esc_sample():
    from sitl import sensor_kernel as SK
    sim = Simulation(SimConfig(seed=4))
    s = sim.sensors
    rng = np.random.default_rng(9)
    nz = rng.standard_normal(64)
    n = sim.af.n_rotors
    tup = SK.compiled(SK.imu_esc_tuples)
    ref = SK.compiled(SK.imu_esc_sample)
    for k in range(200):
        X = tuple(float(v) for v in rng.normal(0.0, 1.0, 13)) + tuple(float(w) for w in rng.uniform(0, 900, n))
        acc = tuple(float(v) for v in rng.normal(0.0, 5.0, 3))
        volt = float(rng.uniform(12.0, 16.8))
        F0, Z0 = s._imu_F.copy(), s._imu_Z.copy()
        arrays = [(F0.copy(), Z0.copy()) for _ in range(3)]
        a = tup(acc, X, nz, k % 40, *arrays[0], volt)
        b = SK.imu_esc_tuples(acc, X, nz, k % 40, *arrays[1], volt)
        slow = ref(acc[0], acc[1], acc[2], X[10:], nz, k % 40, *arrays[2], volt)
        assert repr(a) == repr(b)
        F, Z = arrays[2]
        assert all((x[0] == F).all() and (x[1] == Z).all() for x in arrays[:2])
        out = F[SK.F_SPINS + 2 * n + 3:].tolist()
        assert a == (tuple(out[0:3]), tuple(out[3:6]), tuple(out[6:6 + n]), tuple(out[6 + n:6 + 2 * n]), slow)
        s._imu_F[:], s._imu_Z[:] = F, Z                           # walk the biases and phases on


def test_baro_and_mag_are_their_error_processes_step_take_across_noise_blocks():
    p = PRESETS["px4_gazebo"]
    home = (47.397742, 8.545594, 488.0)
    a = Sensors(p, Noise(np.random.default_rng(3), block=7), home)
    b = Sensors(p, Noise(np.random.default_rng(3), block=7), home)
    t = 0
    for k in range(60):                              # blocks of 7: every alignment of the 4- and 6-draw steps
        t += 20_000
        pos = (1.0 + k, -2.0, -10.0 - 0.1 * k)
        q = (math.cos(0.01 * k), 0.0, 0.0, math.sin(0.01 * k))
        sa = a.baro(t, pos)
        # the former code: GaussMarkov3.step_take, pressure_from_alt
        b._next_baro = t + b.baro_period_us
        b._baro_drift += p.baro_drift_m_s * b.baro_period_us * 1e-6
        e, n = b._baro_err.step_take(1)
        b.baro_offset_m = b._baro_drift + e[0]
        alt = b.home[2] - pos[2] + b.baro_offset_m + p.baro_alt_std_m * n[3]
        assert (sa.pressure_pa, sa.alt_amsl_m) == (pressure_from_alt(alt), alt)
        ma = a.mag(t, q, pos)
        b._next_mag = t + b.mag_period_us
        v = quat_rotate_inv(q, b.field_ned)
        rw, w = b._mag_rw.step_take(3)
        mb = [b._mag_b0[i] + rw[i] for i in range(3)]
        assert ma.field_frd_gauss == tuple(v[i] + mb[i] + p.mag_std_gauss * w[3 + i] for i in range(3))
        assert a.mag_bias == mb and a.noise._i == b.noise._i


@pytest.mark.parametrize("compiled", [False] + ([True] if numba_default() else []))
def test_truth_velocity_is_vel_ned_of_the_state(compiled, monkeypatch):
    if not compiled:
        monkeypatch.setenv("SITL_NO_NUMBA", "1")
    sim = Simulation(SimConfig(seed=6))
    assert sim.dyn.compiled == compiled
    for k in range(700):
        sim.sample_sensors()
        sim.actuate(tuple(_u(k) + 0.01 * i for i in range(6)), k > 20)
        sim.advance()
        st = sim.truth_state()
        assert st.vel_ned_m_s == sim.dyn.vel_ned(sim.x)
        assert st.pos_ned_m == tuple(sim.x[0:3]) and st.q_wxyz == tuple(sim.x[6:10])
    sim.x[3] += 0.5                                  # changed by hand (then touch(): the state contract): the
    sim.touch()                                      # cached velocity is not used
    assert sim.truth_state().vel_ned_m_s == sim.dyn.vel_ned(sim.x)


@pytest.mark.parametrize("compiled", [False] + ([True] if numba_default() else []))
def test_battery_step_kernel_is_battery_model_step(compiled):
    from sitl.battery import BatteryModel, battery_step
    fn = battery_step
    if compiled:
        from numba import njit
        fn = njit(battery_step)
    rng = np.random.default_rng(11)
    socs = list(rng.uniform(-0.1, 1.1, 3000)) + [0.0, 0.05, 0.1, 1.0, 1.0000001, math.nan, -math.inf]
    powers = list(rng.uniform(-50.0, 2000.0, len(socs) - 3)) + [0.0, 1e6, math.nan]
    out = np.zeros(6)
    for k, (soc, p) in enumerate(zip(socs, powers)):
        m = BatteryModel(cells=3 + k % 3, soc=float(soc), energy_wh=0.1 * k)
        bat = (m.soc, m.energy_wh, m.cells, m.r_internal_ohm_per_cell, m.avionics_current_a, m.capacity_mah, 0.004, 0.5)
        fn(bat, float(p), out, 1)
        v, i = m.step(float(p), 0.004)
        assert repr(out[1:5].tolist()) == repr([v, i, m.soc, m.energy_wh])


class _Ceiling:
    """A stand-in world: an obstacle everywhere 1.5 m above the ground."""

    def distance(self, enu) -> float:
        return 1.5 - enu[2]


@needs_numba
def test_an_obstacle_crash_is_the_same_on_both_paths():
    runs = []
    for general in (False, True):
        sim = Simulation(SimConfig(seed=5), world=_Ceiling())
        for k in range(700):
            sim.sample_sensors()
            sim.actuate(tuple(_u(k) for _ in range(6)), k > 20)
            sim.advance(sim.control_period_us if general else None)
        runs.append((list(sim.events), tuple(sim.x), sim.crashed, sim.crash_reason, sim.voltage_v))
    assert runs[0][2] and "obstacle" in runs[0][3]
    assert runs[0] == runs[1]
