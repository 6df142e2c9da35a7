"""One kernel call per control period (``Dynamics.step_n``) is the same physics as the sub-steps one by one
(``Dynamics.step``), bit for bit, on both kernels: states, contacts, rotor power, accelerometer truth."""
from __future__ import annotations

import math
import struct

import pytest

from sitl.airframe import load_airframe
from sitl.dynamics import Dynamics
from sitl.plant_jit import numba_available


def _bits(values):
    return [struct.pack("<d", float(v)) for v in values]


def _commands(d: Dynamics, t: float):
    wh = math.sqrt(d.m * d.g / (d.n * d.k_n))
    if t < 0.3:
        return [d.w_min] * d.n
    if t < 6.0:
        base = wh * (1.06 if t < 2.0 else (1.0 + 0.02 * math.sin(0.7 * t)))
        return [base * (1.0 + 0.01 * math.sin(3.1 * t + i)) for i in range(d.n)]
    return [0.9 * wh] * d.n if t < 9.0 else [d.w_min] * d.n


@pytest.mark.parametrize("compiled", [False, pytest.param(True, marks=pytest.mark.skipif(
    not numba_available(), reason="numba not installed"))])
def test_step_n_is_four_steps(compiled):
    """12 s: spool-up on the ground, climb, descent, touchdown on the legs, rest (250 Hz x 4 sub-steps)."""
    one, four = Dynamics(load_airframe("hexa_x"), compiled=compiled), Dynamics(load_airframe("hexa_x"), compiled=compiled)
    xa = xb = one.initial_state((0.0, 0.0, 0.0), 0.3)
    touched = flown = 0
    for k in range(3000):
        t = k * 0.004
        cmd = _commands(one, t)
        wind = (2.0 + math.sin(0.3 * t), -1.0, 0.2 * math.cos(t))
        steps = []
        for _ in range(4):
            xa, c = one.step(xa, cmd, wind, 0.001)
            steps.append(c)
        xb, contacts, power = four.step_n(xb, cmd, wind, 0.001, 4)
        assert _bits(xa) == _bits(xb), k
        assert (contacts is None) == all(c is None for c in steps)
        if contacts is not None:
            assert contacts == steps
            touched += 1
        else:
            flown += 1
        assert _bits([power]) == _bits([one.rotor_power_w(xa)])
        on_ground = contacts is not None
        assert _bits(four.specific_force_frd(xb, wind, on_ground)) == _bits(one.specific_force_frd(list(xa), wind, on_ground))
    assert touched > 100 and flown > 100
