"""The EKF's compiled per-tick path (issue 15, session 7) gives what its Python path gives, record for record: the
strapdown and the covariance step in one call (``ekf_covariance.propagate_predict``), the Python values the kernels
return (state tuple, history entry, the output record's tuples, the predicted covariance's variances, accuracies and
status tests), the records built in line (``ekf_records.record_twin``) and ``update`` with the propagation written in.
"""
from __future__ import annotations

import dataclasses
import math
import struct

import numpy as np
import pytest

from autopilot.estimation import ekf_kernel, ekf_params
from autopilot.estimation.ekf import EkfEstimator
from autopilot.estimation.ekf_constants import COV_CHECK_EVERY
from autopilot.estimation.ekf_records import record_twin
from autopilot.messages import EstimatorStatus, ImuSample, VehicleState
from autopilot.params import ParamStore
from tests.unit.test_ekf import make_run

needs_numba = pytest.mark.skipif(not ekf_kernel.JITABLE, reason="numba not installed")


def _bits(vals):
    return [struct.pack("<d", float(v)) for v in vals]


def _pair():
    ests = []
    for compiled in (True, False):
        params = ParamStore(ekf_params.PARAMS)
        params.set("EKF2_DECL_TYPE", 0)
        params.set("EKF2_MAG_DECL", 3.0)
        ests.append(EkfEstimator(params, compiled=compiled))
    return ests


def _reads(est):
    """What the flight stack reads every tick (state, status, the three variances), and P."""
    return (est.state, est.status, est.position_covariance_ned(), est.velocity_covariance_ned(),
            est.attitude_covariance(), est._kf.P.tobytes())


@needs_numba
def test_update_on_the_compiled_path_gives_the_python_paths_records_every_tick():
    # Given a 40 s noisy flight (GNSS, baro, mag, a circle), some ticks unread
    frames, _, _ = make_run(40.0, seed=7)
    a, b = _pair()
    assert a.kernel_compiled and not b.kernel_compiled
    read = 0
    for i, fr in enumerate(frames):
        # When both estimators take the tick (the compiled one: update's written-out propagation)
        a.update(fr)
        b.update(fr)
        if i % 7 == 3:
            continue                        # unread ticks: the caches must follow all the same
        # Then the state and status records, the variances and P are the same, bit for bit
        ra, rb = _reads(a), _reads(b)
        assert ra == rb, i
        assert _bits(ra[2] + ra[3] + ra[4]) == _bits(rb[2] + rb[3] + rb[4])
        assert type(ra[0]) is VehicleState and type(ra[1]) is EstimatorStatus
        read += 1
    assert a.aligned and a.status.converged and read > 8000
    assert _bits(a._x) == _bits(b._x) and list(a._hist) == list(b._hist)


def _due_tick(est):
    """The estimator set up so that its next 4 ms sample is a covariance prediction with the bounds check."""
    est._acc_us = est._predict_us - 4000
    est._npred = COV_CHECK_EVERY - 1


@needs_numba
@pytest.mark.parametrize("case", ["floor", "diverged", "not_finite", "params"])
def test_the_fused_prediction_handles_floors_divergence_and_bad_steps_as_python(case):
    # Given two aligned filters in the same state after a short flight, the next sample a checked prediction
    frames, _, _ = make_run(12.0, seed=9)
    a, b = _pair()
    for fr in frames:
        a.update(fr)
        b.update(fr)
    assert a.aligned and a.status.converged and _reads(a) == _reads(b)
    last = frames[-1]
    for est in (a, b):
        _due_tick(est)
        P = est._kf.P.copy()
        if case == "floor":
            P[12, :] = P[:, 12] = 0.0        # a bias variance under its floor after the prediction
            est._qdiag[12] = 0.0
            est._q_dt = None
        elif case == "diverged":
            P[7, 7] = 1e11                   # above VAR_DIVERGED: the filter resets its covariance
        elif case == "params":
            P[6, 6] = P[7, 7] = 3.0          # eph ~2.45 m: converged under the default 3 m, not under 2 m
            est._params.set("EKF2_REQ_EPH", 2.0)    # the covariance tests follow a parameter change
        est._kf.P = P
        if case == "not_finite":
            x = list(est._x)
            x[4] = 1.7e308                   # the propagated position overflows: the filter keeps its last good state
            est._x = x
    imu = last.imu
    t_us = imu.t_us + 4000
    fr = dataclasses.replace(last, t_us=t_us, imu=ImuSample(t_us, imu.accel_frd_m_s2, imu.gyro_frd_rad_s), gps=None,
                             baro=None, mag=None)
    # When both take the sample
    for est in (a, b):
        est.update(fr)
    # Then the same outcome: state, status, variances, P, events
    assert _reads(a) == _reads(b)
    ev_a, ev_b = a.events.drain(), b.events.drain()
    assert ev_a == ev_b
    if case in ("diverged", "not_finite"):
        assert any("filter reset" in e.text for e in ev_a)
    if case == "floor":
        assert a._kf.P[12, 12] > 0.0
    if case == "diverged":
        assert a.status.diverged and b.status.diverged
    if case == "params":
        assert not a.status.converged


def test_the_inline_twins_build_the_records():
    # Given the two per-tick records' twins / When filled field by field and given the record's class
    rng = np.random.default_rng(1)
    for cls in (VehicleState, EstimatorStatus):
        twin = record_twin(cls)
        names = [f.name for f in dataclasses.fields(cls)]
        vals = [float(v) for v in rng.standard_normal(len(names))]
        o = twin()
        for n, v in zip(names, vals):
            setattr(o, n, v)
        o.__class__ = cls
        # Then it is the constructor's record (equal, same hash, frozen)
        ref = cls(*vals)
        assert type(o) is cls and o == ref and hash(o) == hash(ref)
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(o, names[0], 0.0)
    # a class that is not a slotted dataclass is refused
    with pytest.raises(TypeError):
        record_twin(dict)


@needs_numba
def test_variance_outputs_are_p_refresh():
    # Given random covariances (some variances at the thresholds) / When reduced by the kernel's function and by
    # the status's refresh
    from autopilot.estimation.ekf_covariance import variance_outputs
    rng = np.random.default_rng(3)
    est = _pair()[1]
    for k in range(200):
        A = rng.standard_normal((15, 15)) * rng.choice([1e-3, 0.05, 1.0])
        P = A @ A.T
        if k % 5 == 0:
            P[0, 0] = 0.01
        if k % 7 == 0:
            P[6, 6] = math.nan
        est._p_refresh(P)
        want = (est._var_att, est._var_vel, est._var_pos, est._pd_eph, est._pd_epv, est._pd_conv, est._pd_att_big)
        got = variance_outputs(P.reshape(-1).tolist(), est._req_eph, est._req_epv)
        # Then the same doubles and verdicts
        assert _bits(got[0] + got[1] + got[2] + got[3:5]) == _bits(want[0] + want[1] + want[2] + want[3:5])
        assert (bool(got[5]), bool(got[6])) == (bool(want[5]), bool(want[6]))


@needs_numba
def test_switching_kernels_mid_flight_changes_nothing():
    # Given a 20 s noisy flight / When one estimator switches between its compiled and Python kernels every 37 ticks
    # (the accumulated increments move between the strapdown's buffer and the Python attributes) and one stays
    # on the Python kernels
    frames, _, _ = make_run(20.0, seed=4)
    a, b = _pair()
    for i, fr in enumerate(frames):
        if i % 37 == 0:
            a.set_compiled_kernel(not a.kernel_compiled)
        a.update(fr)
        b.update(fr)
        # Then every tick's records, variances, covariance and accumulated increments are the same
        assert _reads(a) == _reads(b), i
        assert _bits(a._dv_accumulated()) == _bits(b._dv_accumulated())
    assert a.aligned and a.status.converged


@needs_numba
def test_the_compiled_injection_is_the_python_injection():
    # Given two aligned filters (compiled / Python kernels) and random nominal states, corrections and error states
    # (some beyond the bias limits, some not finite)
    frames, _, _ = make_run(8.0, seed=5)
    a, b = _pair()
    for fr in frames:
        a.update(fr)
        b.update(fr)
    rng = np.random.default_rng(21)
    for k in range(300):
        x = rng.standard_normal(16).tolist()
        n = math.sqrt(sum(v * v for v in x[0:4]))
        x[0:4] = [v / n for v in x[0:4]]
        x[10:16] = [v * 0.3 for v in x[10:16]]
        dx = rng.standard_normal(15) * rng.choice([1e-3, 0.1, 1.0])
        if k % 40 == 9:
            dx[rng.integers(15)] = rng.choice([math.inf, math.nan])
        c = rng.standard_normal(6).tolist()
        out = []
        for est in (a, b):
            if k % 3:                       # a new list (the buffer reloads), else the previous injection's own
                est._x = list(x)
                est._cpn, est._cpe, est._cpd, est._cvn, est._cve, est._cvd = c
            est._kf.x = dx.reshape(15, 1).copy()
            # When injected
            est._inject()
            out.append((_bits(est._x), _bits((est._cpn, est._cpe, est._cpd, est._cvn, est._cve, est._cvd)),
                        est._kf.x.tobytes(), est._diverged))
        # Then the same nominal state, corrections, zeroed error state and verdict, bit for bit
        assert out[0] == out[1], k
        assert not np.any(a._kf.x)
    assert a._diverged


@needs_numba
def test_the_compiled_heading_sample_is_its_python_form():
    # Given random attitudes, fields (some absurd, some nearly vertical), declinations and window sums
    from autopilot.estimation.ekf_mag import heading_sample
    f = ekf_kernel.compiled_heading()
    rng = np.random.default_rng(8)
    S = np.zeros(34)
    codes = set()
    for k in range(20000):
        q = rng.standard_normal(4)
        S[0:4] = q / np.linalg.norm(q)
        m = (rng.standard_normal(3) * rng.choice([0.001, 0.3, 20.0])).tolist()
        if k % 9 == 0:
            m[0:2] = [v * 1e-3 for v in m[0:2]]
        decl, msum = float(rng.uniform(-3.5, 3.5)), float(rng.standard_normal() * 3.0)
        n = int(rng.integers(0, 6))
        # When computed compiled and in Python (libm atan2, Python's float modulo in both)
        a, b = f(S, *m, decl, msum, n), heading_sample(S, *m, decl, msum, n)
        # Then the same code and the same double
        assert a[0] == b[0] and _bits(a[1:]) == _bits(b[1:]), k
        codes.add(a[0])
    assert codes == {0, 1, 2}


@needs_numba
def test_variances_is_the_three_getters():
    # Given a noisy flight read every tick / Then variances() gives the getters' tuples (after predictions and fusions)
    frames, _, _ = make_run(6.0, seed=3)
    for est in _pair():
        for fr in frames:
            est.update(fr)
            assert est.variances() == (est.position_covariance_ned(), est.velocity_covariance_ned(),
                                       est.attitude_covariance())
