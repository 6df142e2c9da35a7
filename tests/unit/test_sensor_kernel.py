"""The sensor kernels (rotor vibration, ESC telemetry) and the fast rounding: compiled, fallback and the former
per-sample Python code give the same doubles, bit for bit."""
from __future__ import annotations

import cmath
import math
import random
import struct

import numpy as np
import pytest

from sitl import sensor_kernel
from sitl.environment import Noise
from sitl.plant_jit import numba_available
from sitl.sensor_models import RotorVibration, round_fixed

needs_numba = pytest.mark.skipif(not numba_available(), reason="numba not installed")


def _bits(values):
    return [struct.pack("<d", float(v)) for v in values]


def _reference_vibration(vib: RotorVibration):
    """The per-sample code RotorVibration.sample had before the kernel (pure Python complex arithmetic)."""
    ph, zs = list(vib.phase), [cmath.exp(1j * p) for p in vib.phase]

    def sample(dt_s, rotor_rad_s):
        axy = gxy = 0j
        az = gz = 0.0
        for i, w, sp, oa, ob, oc in zip(range(vib.n), rotor_rad_s, vib.spins, vib._oa, vib._ob, vib._oc):
            if not w > 0.0:
                continue
            d = sp * w * dt_s
            p1 = ph[i] + d
            if not -1e4 < p1 < 1e4:
                p1 = math.fmod(p1, 2.0 * math.pi)
            ph[i] = p1
            z1 = cmath.exp(1j * p1)
            km = (w * w) * ((z1 - zs[i]) * (-1j / d) if not -1e-9 < d < 1e-9 else z1)
            zs[i] = z1
            axy += km
            az += (km * oa).real
            gxy += km * ob
            gz += (km * oc).real
        s = vib._inv_ref2
        ka, kg = vib.axy * s, vib.gxy * s
        return ((ka * axy.real, ka * axy.imag, vib.az * s * az), (kg * gxy.real, kg * gxy.imag, vib.gz * s * gz))
    return sample


def _speeds(rng: random.Random, k: int):
    if k % 997 == 0:                    # stopped rotors and a phase step below 1e-9 rad
        return (1e-9, 0.0, 2e-7, 900.0, 900.0, 900.0)
    return tuple(rng.uniform(0.0, 1000.0) if rng.random() > 0.02 else 0.0 for _ in range(6))


def _vib(compiled: bool) -> RotorVibration:
    return RotorVibration((1, -1, 1, -1, 1, -1), 1000.0, (0.5, 0.3), (0.01, 0.005),
                          Noise(np.random.default_rng(4)), compiled=compiled)


def test_vibration_fallback_is_the_former_code_bit_for_bit():
    """20 000 IMU intervals (80 s at 250 Hz): the phases wrap (fmod) several times."""
    vib = _vib(False)
    ref = _reference_vibration(vib)
    rng = random.Random(1)
    for k in range(20000):
        sp = _speeds(rng, k)
        a, b = vib.sample(0.004, list(sp)), ref(0.004, sp)
        assert _bits(a[0] + a[1]) == _bits(b[0] + b[1]), k
    assert max(abs(p) for p in vib.phase) < 1e4


@needs_numba
def test_vibration_compiled_agrees_with_fallback_bit_for_bit():
    a, b = _vib(True), _vib(False)
    assert a.compiled and not b.compiled
    rng = random.Random(2)
    for k in range(20000):
        sp = _speeds(rng, k)
        ra, rb = a.sample(0.004, sp), b.sample(0.004, list(sp))
        assert _bits(ra[0] + ra[1]) == _bits(rb[0] + rb[1]), k
    assert _bits(a.phase) == _bits(b.phase)


def _values_near_ties():
    rng = random.Random(5)
    vals = [rng.uniform(-2000.0, 2000.0) for _ in range(20000)] + [rng.uniform(0.0, 5.0) for _ in range(20000)]
    for k in range(-3000, 3000):
        for sc in (10.0, 100.0):
            h = (k + 0.5) / sc
            vals += [h, math.nextafter(h, math.inf), math.nextafter(h, -math.inf), k / sc]
    vals += [0.0, -0.0, -0.04, 0.04, -0.004, math.inf, -math.inf, 1e300, 5e-324, 99999999.95, 123456789.25]
    return vals


def test_round_fixed_is_round_bit_for_bit():
    n = 0
    for v in _values_near_ties() + [math.nan]:
        for nd, sc in ((1, 10.0), (2, 100.0)):
            a, b = round(v, nd), round_fixed(v, nd, sc)
            assert (math.isnan(a) and math.isnan(b)) or _bits([a]) == _bits([b]), (v, nd)
            n += 1
    assert n > 100000


@pytest.mark.parametrize("compiled", [False, pytest.param(True, marks=needs_numba)])
def test_esc_values_are_the_former_rounding(compiled):
    """Speeds to 0.1 rad/s and currents to 0.01 A as ``round`` gives them; near-ties left to ``round``."""
    fn = sensor_kernel.compiled(sensor_kernel.esc_values) if compiled else sensor_kernel.esc_values
    rng = random.Random(7)
    k, i0, w_idle = 8.5e-9 / (0.7 * 15.2), 0.5, 120.0
    ties = [(j + 0.5) / 10.0 for j in range(7000, 7006)]              # exact halves: the slow path
    slow_seen = 0
    for case in range(3000):
        om = tuple(rng.uniform(0.0, 1100.0) for _ in range(6)) if case % 50 else tuple(ties)
        out = np.zeros(18) if compiled else [0.0] * 18
        slow = fn(om if compiled else list(om), k, i0, w_idle, out)
        v = out.tolist() if compiled else out
        cur = [k * w * w * w + i0 * min(1.0, abs(w) / w_idle) for w in om]
        assert _bits(v[12:18]) == _bits(cur)
        if slow:
            slow_seen += 1
            continue
        assert _bits(v[:6]) == _bits([round(w, 1) for w in om])
        assert _bits(v[6:12]) == _bits([round(c, 2) for c in cur])
    assert slow_seen >= 60


@needs_numba
def test_imu_compiled_agrees_with_fallback_bit_for_bit(monkeypatch):
    """20 000 IMU samples with rotor vibration (sitl.sensor_kernel.imu_vib_sample against Sensors.imu's Python
    arithmetic): the same samples and biases bit for bit, across noise-block boundaries (8192 draws, 12 per sample)."""
    from sitl import sensor_models
    from sitl.sensors import PRESETS, Sensors
    home = (47.397742, 8.545594, 488.0)
    spins = (1, -1, 1, -1, 1, -1)
    a = Sensors(PRESETS["px4_gazebo"], Noise(np.random.default_rng(7)), home, rotor_spins=spins)
    monkeypatch.setattr(sensor_models, "numba_default", lambda: False)
    b = Sensors(PRESETS["px4_gazebo"], Noise(np.random.default_rng(7)), home, rotor_spins=spins)
    assert a.vibration.compiled and not b.vibration.compiled
    rng = random.Random(3)
    for k in range(20000):
        sp = _speeds(rng, k)
        acc = (rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-12, -8))
        gyr = (rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1))
        ia, ib = a.imu(k * 4000, acc, gyr, list(sp)), b.imu(k * 4000, acc, gyr, list(sp))
        assert ia.t_us == ib.t_us
        assert _bits(ia.accel_frd_m_s2 + ia.gyro_frd_rad_s) == _bits(ib.accel_frd_m_s2 + ib.gyro_frd_rad_s), k
    assert _bits(list(a.gyro_bias) + list(a.accel_bias)) == _bits(b.gyro_bias + b.accel_bias)
    assert _bits(a.vibration.phase) == _bits(b.vibration.phase)
