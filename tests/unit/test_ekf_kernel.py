"""The EKF's covariance-prediction kernel: compiled and Python fallback give the same doubles, and both are
``F P F^T + Q`` (to round-off against the dense product)."""
from __future__ import annotations

import struct

import numpy as np
import pytest

from autopilot.estimation import ekf_kernel
from autopilot.estimation.ekf import EkfEstimator
from autopilot.frames import quat_to_dcm
from autopilot.param_table import build_registry
from tests.unit.test_ekf import make_run, run_estimator

needs_numba = pytest.mark.skipif(not ekf_kernel.JITABLE, reason="numba not installed")


def _inputs(rng):
    """A random covariance (symmetric positive definite, EKF-like scales) and a random interval's inputs."""
    scale = np.array([1e-2] * 3 + [1e-1] * 3 + [1.0] * 3 + [1e-4] * 3 + [1e-3] * 3)
    A = rng.standard_normal((15, 15)) * scale[:, None]
    P = A @ A.T + np.diag(scale ** 2)
    P[3, 7] += 1e-9                                   # not exactly symmetric (as after a Joseph update)
    q = rng.standard_normal(4)
    q /= np.linalg.norm(q)
    a = rng.standard_normal(3) * 3.0 + (0.0, 0.0, -9.8)
    dt = float(rng.choice([0.004, 0.008, 0.012, 0.0081]))
    qdiag = np.array([0.015 ** 2] * 3 + [0.35 ** 2] * 3 + [0.0] * 3 + [1e-6] * 3 + [9e-6] * 3) * dt * dt
    return P, qdiag, tuple(float(v) for v in q), tuple(float(v) for v in a), dt


def _python(P, qdiag, q, a, dt):
    out = [0.0] * 225
    ekf_kernel.predict_covariance(P.ravel().tolist(), [0.0] * 225, out, qdiag.tolist(), *q, *a, dt)
    return np.array(out).reshape(15, 15)


def _bits(a):
    return [struct.pack("<d", float(v)) for v in np.asarray(a).ravel()]


def test_env_var_selects_the_fallback(monkeypatch):
    monkeypatch.setenv("SITL_NO_NUMBA", "1")
    assert not ekf_kernel.numba_default()
    assert EkfEstimator(build_registry())._cov_kernel is None
    monkeypatch.setenv("SITL_NO_NUMBA", "0")
    assert ekf_kernel.numba_default() == ekf_kernel.JITABLE
    assert (EkfEstimator(build_registry())._cov_kernel is not None) == ekf_kernel.JITABLE


def test_kernel_is_the_dense_product_to_round_off():
    # Given random covariances and intervals / When predicted by the kernel and by the dense F P F^T + Q
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(200):
        P, qdiag, q, a, dt = _inputs(rng)
        R = np.array(quat_to_dcm(q))
        F = np.eye(15)
        F[0:3, 9:12] = F[3:6, 12:15] = -R * dt
        an, ae, ad = a
        F[3:6, 0:3] = np.array([[0.0, ad, -ae], [-ad, 0.0, an], [ae, -an, 0.0]]) * dt
        F[6:9, 3:6] = np.eye(3) * dt
        G = F @ P @ F.T
        want = (G + G.T) * 0.5 + np.diag(qdiag)
        got = _python(P, qdiag, q, a, dt)
        # Then they agree to round-off, and the kernel's result is exactly symmetric
        assert np.array_equal(got, got.T)
        rel = np.abs(got - want) / (np.sqrt(np.outer(np.diag(want), np.diag(want))))
        worst = max(worst, float(rel.max()))
    print(f"max |kernel - dense| / sqrt(P_ii P_jj) = {worst:.2e}")
    assert worst < 1e-13


@needs_numba
def test_compiled_and_python_give_the_same_doubles():
    rng = np.random.default_rng(3)
    f = ekf_kernel.compiled()
    for _ in range(300):
        P, qdiag, q, a, dt = _inputs(rng)
        out = np.empty(225)
        f(P.reshape(-1), np.empty(225), out, qdiag, *q, *a, dt)
        assert _bits(out) == _bits(_python(P, qdiag, q, a, dt))


@needs_numba
def test_a_60_s_flight_is_the_same_on_both_paths(monkeypatch):
    # Given a 60 s noisy flight (GNSS, baro, mag, a circle) / When estimated on the compiled and the Python kernel
    frames, _, _ = make_run(60.0, seed=2)
    runs = {}
    for no_numba in ("0", "1"):
        monkeypatch.setenv("SITL_NO_NUMBA", no_numba)
        est, out = run_estimator(frames, record_cov_every=50)
        assert (est._cov_kernel is None) == (no_numba == "1")
        runs[no_numba] = (est, out)
    (e0, o0), (e1, o1) = runs["0"], runs["1"]
    # Then every tick's estimate and the covariances are the same doubles
    diff = {k: float(np.abs(o0[k] - o1[k]).max()) for k in ("pos", "vel", "q")}
    print(f"max |compiled - python| over 60 s: {diff}")
    for k in ("pos", "vel", "q"):
        assert _bits(o0[k]) == _bits(o1[k]), k
    assert len(o0["covs"]) > 20
    assert all(_bits(a) == _bits(b) for a, b in zip(o0["covs"], o1["covs"]))
    assert _bits(e0.covariance()) == _bits(e1.covariance())


@needs_numba
def test_compiled_step_checks_floors_and_divergence_as_the_python_step():
    # Given covariances inside the bounds, with a variance under its floor, a huge one, a NaN
    from autopilot.estimation.ekf_constants import VAR_DIVERGED, VAR_MIN
    rng = np.random.default_rng(11)
    step = ekf_kernel.compiled_step()
    codes = []
    for k in range(120):
        P, qdiag, q, a, dt = _inputs(rng)
        if k % 4 == 1:
            P[12, 12] = 0.0                     # below VAR_MIN after the prediction
            qdiag[12] = 0.0
        elif k % 4 == 2:
            P[7, 7] = 1e11                      # above VAR_DIVERGED
        elif k % 4 == 3:
            P[5, 5] = float("nan")
        out_c, out_p = np.empty((15, 15)), np.empty((15, 15))
        c = step(P, out_c, ekf_kernel.pack_constants(qdiag, VAR_MIN, VAR_DIVERGED), *q, *a, dt, True)
        p = ekf_kernel.predict_step(P, [0.0] * 225, out_p, qdiag.tolist(), *q, *a, dt, True, VAR_MIN.tolist(),
                                    VAR_DIVERGED.tolist())
        # Then both give the same code and the same doubles (floors applied in both)
        assert c == p
        assert _bits(out_c) == _bits(out_p)
        codes.append(c)
    assert set(codes) == {0, 1, 2}
    assert all(c == 1 for c in codes[1::4]) and all(c == 2 for c in codes[2::4]) and all(c == 2 for c in codes[3::4])
