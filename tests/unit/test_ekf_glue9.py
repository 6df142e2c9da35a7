"""The EKF's per-tick glue of session 9 (issue 15): the motion detector and the delayed-state history in the
strapdown's packed buffer, and :meth:`EkfEstimator.update_outputs`.

* The compiled step updates the motion detector's four values and writes the history row in the buffer
  (:mod:`autopilot.estimation.ekf_history`); ``_motion`` is the detector object, synced from the buffer when read
  (and then handed over: the next compiled step reloads the buffer from it), ``_hist`` the history as entry tuples.
  Checked every tick against the Python path (which keeps the object and a deque) in a flight with bad samples
  and repeated frames (the plain path updates the object between compiled steps): fails when the getter's or the setter's hand-over
  (``_mo_buf = False``) or the step's reload is dropped (checked).
* A kernel switch moves the history between the ring and the deque (``_hist_switch``); a pickle round trip keeps
  both; ``update_outputs`` gives what ``update`` and the three reads give.
* The status repeat (``_sq``, session 8) now survives the baro and heading fusions (and every correction): they clear
  it only when they change the status's validity (the height aiding's start, the first heading fusion).  Checked
  against full builds every tick in two flights that make those changes: fails when either clear is dropped
  (checked).
"""
from __future__ import annotations

import dataclasses
import pickle
import struct

import pytest

from autopilot.estimation import ekf_kernel, ekf_params
from autopilot.estimation.ekf import EkfEstimator
from autopilot.estimation.ekf_gps_checks import MotionDetector
from autopilot.params import ParamStore
from tests.unit.test_ekf import make_run

needs_numba = pytest.mark.skipif(not ekf_kernel.JITABLE, reason="numba not installed")


def _bits(values) -> tuple:
    """The doubles' bit patterns (NaN-safe, -0.0 distinct)."""
    return tuple(struct.pack("<d", float(v)) for v in values)


def _motion(est) -> tuple:
    mo = est._motion
    return (_bits((mo._g, mo._a)), mo._moved_t, mo.at_rest)


def _filter(compiled: bool) -> EkfEstimator:
    return EkfEstimator(ParamStore(ekf_params.PARAMS), compiled=compiled)


@needs_numba
@pytest.mark.parametrize("read_every", [1, 7])
def test_motion_and_history_follow_the_python_path_every_tick(read_every):
    # Given a 40 s flight with absurd IMU (and other) samples and two repeated frames (the plain path updates the
    # detector and stops at the repeated time), flown by the compiled filter and the Python one
    frames, _, _ = make_run(40.0, seed=4, inject_bad=True)
    frames = frames[:5001] + [frames[5000]] + frames[5001:9501] + [frames[9500]] + frames[9501:]
    fast, ref = _filter(True), _filter(False)
    bad = 0
    for k, fr in enumerate(frames):
        fast.update(fr)
        ref.update(fr)
        if not fast._aligned:
            continue
        bad += fast.bad_samples != ref.bad_samples
        # Then the state and (read every tick, or every 7th: the buffer's values carry on between reads) the motion
        # detector are the Python path's
        assert _bits(fast._x) == _bits(ref._x), fr.t_us
        if k % read_every == 0:
            assert _motion(fast) == _motion(ref), fr.t_us
        if k % 97 == 0:
            # and so are the history and its interpolation at the GNSS time of validity
            assert list(fast._hist) == list(ref._hist), fr.t_us
            tv = fr.t_us - fast._gps_delay_us
            for dt in (0, -1, -1999, 2001, 10 ** 7, -10 ** 7):
                assert _bits(fast._past_state(tv + dt)) == _bits(ref._past_state(tv + dt))
    assert bad == 0 and fast.bad_samples > 0 and fast._fast
    assert len(fast._hist) == len(ref._hist) == 256


@needs_numba
def test_assigning_the_motion_detector_reloads_the_buffer():
    # Given both filters aligned at 12 s, a new detector (moved 3 s ago, quiet) assigned to each
    frames, _, _ = make_run(20.0, seed=2)
    fast, ref = _filter(True), _filter(False)
    for fr in frames:
        if fr.t_us == 12_000_000:
            for est in (fast, ref):
                mo = MotionDetector()
                mo._g, mo._a, mo._moved_t, mo.at_rest = 0.0, 0.0, fr.t_us - 3_000_000, True
                est._motion = mo
        fast.update(fr)
        ref.update(fr)
        # Then the compiled step goes on from the new detector (read every 5th tick only)
        if fr.t_us >= 12_000_000 and fr.t_us % 20_000 == 0:
            assert _motion(fast) == _motion(ref), fr.t_us
    assert fast._fast


@needs_numba
def test_a_kernel_switch_moves_the_history():
    # Given a compiled filter switched to Python at 10 s and back at 17 s (the history crosses both forms)
    frames, _, _ = make_run(25.0, seed=5)
    sw, ref = _filter(True), _filter(True)
    for fr in frames:
        if fr.t_us in (10_000_000, 17_000_000):
            sw.set_compiled_kernel(fr.t_us == 17_000_000)
            assert list(sw._hist) == list(ref._hist)
        sw.update(fr)
        ref.update(fr)
        # Then every state and every history equals the unswitched filter's
        assert _bits(sw._x) == _bits(ref._x), fr.t_us
        if fr.t_us % 1_000_000 == 0:
            assert list(sw._hist) == list(ref._hist), fr.t_us
            assert _motion(sw) == _motion(ref)
    assert sw._hist_py is None and sw._fast


@pytest.mark.parametrize("compiled", [False, pytest.param(True, marks=needs_numba)])
def test_pickle_mid_flight_keeps_history_and_motion(compiled):
    frames, _, _ = make_run(25.0, seed=6)
    a = _filter(compiled)
    b = None
    for fr in frames:
        if fr.t_us == 15_000_000:
            b = pickle.loads(pickle.dumps(a))
        a.update(fr)
        if b is not None:
            b.update(fr)
            assert _bits(a._x) == _bits(b._x)
            assert repr(a.state) == repr(b.state) and repr(a.status) == repr(b.status)
    assert list(a._hist) == list(b._hist) and _motion(a) == _motion(b)
    assert (a._hist_py is None) == compiled


@pytest.mark.parametrize("compiled", [False, pytest.param(True, marks=needs_numba)])
def test_update_outputs_is_update_and_the_three_reads(compiled):
    frames, _, _ = make_run(30.0, seed=7, inject_bad=True)
    a, b = _filter(compiled), _filter(compiled)
    for fr in frames:
        a.update(fr)
        st, es, v = b.update_outputs(fr)
        assert repr(st) == repr(a.state) and repr(es) == repr(a.status)
        assert v == a.variances() and v is b.variances()
        assert st is b.state and es is b.status


def _without(frames, kind: str, t0_s: float, t1_s: float):
    """``frames`` without their ``kind`` samples ("baro", "mag") between ``t0_s`` and ``t1_s`` (s)."""
    out = []
    for fr in frames:
        if getattr(fr, kind) is not None and t0_s * 1e6 <= fr.t_us < t1_s * 1e6:
            fr = dataclasses.replace(fr, **{kind: None})
        out.append(fr)
    return out


@pytest.mark.parametrize("case", ["baro_returns", "first_heading"])
@pytest.mark.parametrize("compiled", [False, pytest.param(True, marks=needs_numba)])
def test_status_repeat_through_the_fusions_that_change_it(case, compiled):
    # Given the status repeat kept through baro and heading fusions (they clear it only when they change the
    # status: the height aiding's start, the first heading fusion), and two flights where they do: no GNSS height
    # (EKF2_GPS_CTRL 5) and no baro from 8 s to 16 s (the height aiding lapses after EKF2_NOAID_TOUT 2 s, then
    # the baro returns), or no magnetometer before 12 s (aligned without heading)
    frames, _, _ = make_run(24.0, seed=8)
    frames = (_without(frames, "baro", 8.0, 16.0) if case == "baro_returns"
              else _without(frames, "mag", 0.0, 12.0))
    pair = []
    for skips in (True, False):
        params = ParamStore(ekf_params.PARAMS)
        if case == "baro_returns":
            params.set("EKF2_GPS_CTRL", 5)
            params.set("EKF2_NOAID_TOUT", 2_000_000)
        est = EkfEstimator(params, compiled=compiled)
        est._status_skips = skips
        pair.append(est)
    a, b = pair
    flips = set()
    for fr in frames:
        a.update(fr)
        b.update(fr)
        # Then every status is the full build's, field for field
        assert repr(a.status) == repr(b.status), fr.t_us
        flips.add((b.status.flags & 32, b._yaw_aligned, b.status.converged))
    # (the flights do move the status: the height aiding off and on, the heading aligned late)
    if case == "baro_returns":
        assert {f[0] for f in flips} == {0, 32}
    else:
        assert {f[1] for f in flips} == {False, True} and {f[2] for f in flips} == {False, True}
