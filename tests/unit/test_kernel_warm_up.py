"""The cold-cache start-up: the EKF flies on the Python kernel while its compiled kernel is built in a child
process, then switches (sitl.kernel_warm_up); the switch must not change a single double of the flight."""
from __future__ import annotations

import os
import struct

import numpy as np
import pytest

from autopilot.control import inner_kernel, inner_step
from autopilot.estimation import ekf_kernel
from autopilot.mavlink import telemetry_vibration
from autopilot.estimation.ekf import EkfEstimator
from autopilot.param_table import build_registry
from sitl.kernel_warm_up import EkfKernelWarmUp
from tests.unit.test_ekf import make_run

needs_numba = pytest.mark.skipif(not ekf_kernel.numba_default(), reason="numba not installed or SITL_NO_NUMBA")


def _bits(a) -> bytes:
    return struct.pack(f"{np.size(a)}d", *np.ravel(a))


def _fly(frames, switch_at: dict) -> tuple:
    params = build_registry({})
    params.set("EKF2_DECL_TYPE", 0)
    params.set("EKF2_MAG_DECL", 3.0)
    est = EkfEstimator(params)
    states = []
    for i, fr in enumerate(frames):
        if i in switch_at:
            est.set_compiled_kernel(switch_at[i])
            assert est.kernel_compiled == switch_at[i]
        est.update(fr)
        s = est.state
        states.append(s.pos_ned_m + s.vel_ned_m_s + s.q_wxyz)
    return _bits(np.array(states)), _bits(est.covariance())


@needs_numba
def test_switching_kernels_mid_flight_changes_no_double():
    # Given a 30 s noisy flight / When one run stays compiled and another starts in Python, switches to the
    # compiled kernel after 7 s (as after a cold start's compile) and back and forth later
    frames, _, _ = make_run(30.0, seed=4)
    n = len(frames)
    ref = _fly(frames, {})
    switched = _fly(frames, {0: False, int(n * 0.23): True, int(n * 0.5): False, int(n * 0.71): True})
    # Then every state and the final covariance are the same doubles
    assert switched[0] == ref[0]
    assert switched[1] == ref[1]


def test_nothing_starts_without_an_onboard_ekf_or_on_a_warm_cache(monkeypatch):
    # Given warm caches for the control kernels and VIBRATION's fold
    monkeypatch.setattr(inner_step, "cache_warm", lambda: True)
    monkeypatch.setattr(telemetry_vibration, "cache_warm", lambda: True)
    # Given no estimator (truth control) / Then no child and nothing pending
    w = EkfKernelWarmUp(None)
    assert not w.pending
    w.poll()
    w.stop()
    assert not w.switched
    # Given an EKF on the Python kernel (SITL_NO_NUMBA or a choice) / Then nothing to compile for it
    est = EkfEstimator(build_registry({}), compiled=False)
    assert not EkfKernelWarmUp(est).pending and not est.kernel_compiled


@needs_numba
def test_a_cold_cache_compiles_in_a_child_and_switches(tmp_path, monkeypatch):
    # Given an empty numba cache directory (a fresh install's first start)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(ekf_kernel, "cache_warm", lambda: False)
    monkeypatch.setattr(inner_step, "cache_warm", lambda: True)      # only the EKF's family is cold here
    monkeypatch.setattr(telemetry_vibration, "cache_warm", lambda: True)
    est = EkfEstimator(build_registry({}))
    assert est.kernel_compiled
    # When the warm-up starts / Then the EKF flies on the Python kernel while the child compiles
    w = EkfKernelWarmUp(est)
    assert w.pending and not est.kernel_compiled
    w._child.wait(timeout=300)
    assert w._child.returncode == 0
    # and the child wrote the kernel's cache to the directory it was given
    assert any(f.endswith(".nbi") for _, _, fs in os.walk(tmp_path) for f in fs)
    # When polled after the child ended / Then the EKF runs compiled again
    w.poll()
    assert w.switched and est.kernel_compiled and not w.pending


@needs_numba
def test_cold_control_kernels_fly_python_until_the_child_has_compiled_them(tmp_path, monkeypatch):
    # Given a cold cache for the control kernels and VIBRATION's fold only (the EKF's is warm)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(ekf_kernel, "cache_warm", lambda: True)
    monkeypatch.setattr(inner_step, "cache_warm", lambda: False)
    monkeypatch.setattr(telemetry_vibration, "cache_warm", lambda: False)
    before = inner_kernel.compiled_default()
    try:
        inner_kernel.set_compiled_default(True)
        est = EkfEstimator(build_registry({}))
        # When the warm-up starts / Then the controllers' default is the Python form and the EKF is untouched
        w = EkfKernelWarmUp(est)
        assert w.pending and w.families == ("control", "vibration")
        assert not inner_kernel.compiled_default() and est.kernel_compiled
        w._child.wait(timeout=300)
        assert w._child.returncode == 0
        # and the child wrote both families' caches to the directory it was given
        names = [f for _, _, fs in os.walk(tmp_path) for f in fs if f.endswith(".nbi")]
        assert any("inner_kernel" in f for f in names) and any("telemetry_vibration" in f for f in names), names
        # When polled after the child ended / Then the controllers run compiled again
        w.poll()
        assert w.switched and inner_kernel.compiled_default() and not w.pending
    finally:
        inner_kernel.set_compiled_default(before)


@needs_numba
def test_a_warm_cache_loads_the_control_kernels_once_before_any_flight(monkeypatch):
    # Given a warm control cache (the kernels are in numba's disk cache: this process wrote or read them)
    monkeypatch.setattr(telemetry_vibration, "cache_warm", lambda: True)
    inner_step.warm_up()
    assert inner_step.cache_warm()
    # When the shell's warm-up object is made / Then no child, one preload pending (the control kernels would
    # otherwise load at their first call, at arming)
    w = EkfKernelWarmUp(None)
    assert not w.pending and w.preload_pending
    calls = []
    monkeypatch.setattr(inner_step, "warm_up", lambda: calls.append(1))
    w.preload()
    w.preload()
    assert calls == [1] and not w.preload_pending
    # Given the Python forms chosen (a shell on a cold cache, or SITL_NO_NUMBA) / Then nothing to preload
    monkeypatch.setattr(inner_kernel, "compiled_default", lambda: False)
    assert not EkfKernelWarmUp(None).preload_pending


_SIM_SPLIT_PROBE = """
import sys, time
from sitl.lockstep import SimConfig
from sitl import plant_jit, sensor_kernel
from sitl.kernel_warm_up import SimKernelPrecompile, sim_cache_warm
from autopilot.numba_cache import cache_index_exists
assert not sim_cache_warm()
pre = SimKernelPrecompile(SimConfig(seed=1))
assert pre.pending
end = time.monotonic() + 240
while pre.pending and time.monotonic() < end:
    time.sleep(0.1)
assert not pre.pending and pre._child.returncode == 0, "the child did not finish"
pre.stop()
print(cache_index_exists(plant_jit.compiled_functions()[1]),
      cache_index_exists(sensor_kernel.compiled(sensor_kernel.imu_esc_tuples)),
      cache_index_exists(plant_jit.compiled_steps()), sim_cache_warm(), end=" ")
again = SimKernelPrecompile(SimConfig(seed=1))
print(again.pending)
again.stop()
"""


@needs_numba
def test_a_cold_start_compiles_the_force_and_imu_kernels_in_a_child(tmp_path):
    # Given an empty numba cache / When SimKernelPrecompile runs its child alone (no Simulation built here)
    import subprocess
    import sys
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path), PYTHONPATH=root)
    r = subprocess.run([sys.executable, "-c", _SIM_SPLIT_PROBE], env=env, cwd=root, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    # Then the specific force and the IMU kernel are in the cache, the period kernel (the vehicle's own process
    # compiles it meanwhile) is not, so the cache is not warm yet and a second start would start a child again
    assert r.stdout.split() == ["True", "True", "False", "False", "True"], r.stdout
