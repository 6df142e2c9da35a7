"""The numba-compiled plant kernel and its pure-Python fallback agree (same source, same operation order)."""
from __future__ import annotations

import math

import pytest

from autopilot.param_table import build_registry
from autopilot.stack_io import Arm, Takeoff
from sitl.airframe import load_airframe
from sitl.dynamics import Dynamics
from sitl.lockstep import SimConfig
from sitl.plant_jit import numba_available, numba_default
from sitl.vehicle import make_vehicle

needs_numba = pytest.mark.skipif(not numba_available(), reason="numba not installed")


def test_env_var_selects_the_fallback(monkeypatch):
    monkeypatch.setenv("SITL_NO_NUMBA", "1")
    assert not numba_default() and not Dynamics(load_airframe("hexa_x")).compiled
    monkeypatch.setenv("SITL_NO_NUMBA", "0")
    assert numba_default() == numba_available()


def _open_loop(compiled: bool, seconds: float = 60.0):
    """Take off, fly a varying command pattern through wind, come down hard-ish on the legs, rest."""
    d = Dynamics(load_airframe("hexa_x"), compiled=compiled)
    x = d.initial_state((0.0, 0.0, 0.0), 0.3)
    wh = math.sqrt(d.m * d.g / (d.n * d.k_n))
    out = []
    for k in range(int(seconds * 1000)):
        t = k * 1e-3
        if t < 0.5:
            cmd = [d.w_min] * d.n
        elif t < 40.0:
            base = wh * (1.05 if t < 3.0 else (1.0 + 0.02 * math.sin(0.7 * t)))
            cmd = [base * (1.0 + 0.01 * math.sin(3.1 * t + i)) for i in range(d.n)]
        else:
            cmd = [0.93 * wh] * d.n if t < 55.0 else [d.w_min] * d.n
        wind = (3.0 + math.sin(0.3 * t), -1.0, 0.2 * math.cos(t))
        x, contact = d.step(x, cmd, wind, 0.001)
        if k % 1000 == 0:
            out.append((list(x), contact))
    return x, out


@needs_numba
def test_compiled_and_fallback_agree_over_60_s():
    xc, sc = _open_loop(True)
    xp, sp = _open_loop(False)
    diff = max(abs(a - b) for a, b in zip(xc, xp))
    worst = max(max(abs(a - b) for a, b in zip(c[0], p[0])) for c, p in zip(sc, sp))
    print(f"\ncompiled vs fallback, 60 s open loop: final max |dx| {diff:.3e}, worst per-second sample {worst:.3e}, "
          f"final p_d {xc[2]:.4f} m, bit-identical {xc == xp}")
    assert [c[1] is None for c in sc] == [p[1] is None for p in sp]      # same contact history
    assert any(c[1] is not None for c in sc[30:]) and any(c[1] is None for c in sc)
    assert worst < 1e-9


def _fly(monkeypatch, no_numba: str, seconds: float):
    monkeypatch.setenv("SITL_NO_NUMBA", no_numba)
    veh = make_vehicle(SimConfig(seed=3), build_registry(), truth_control=False)
    for _ in range(60):                               # the EKF aligns first
        veh.run_for(0.5)
        if veh.command(Arm()).result == 0:
            break
    assert veh.status.armed
    veh.command(Takeoff())
    veh.run_for(seconds)
    return veh.sim


@needs_numba
def test_closed_loop_flight_agrees_on_both_kernels(monkeypatch):
    """A takeoff and hold on the EKF with sensor noise, flown once per kernel: the same flight."""
    a = _fly(monkeypatch, "0", 20.0)
    b = _fly(monkeypatch, "1", 20.0)
    assert a.dyn.compiled and not b.dyn.compiled
    diff = max(abs(p - q) for p, q in zip(a.x, b.x))
    print(f"\nclosed loop 20 s, compiled vs fallback: max |dx| {diff:.3e} (altitude {-a.x[2]:.3f} m)")
    assert -a.x[2] > 2.0 and not a.crashed            # MIS_TAKEOFF_ALT 2.5 m
    assert diff < 1e-6
