"""The EKF's per-tick glue of session 8 (issue 15): the caches it keeps follow their inputs.

* ``_noaid_due``: :meth:`EkfEstimator.update` runs the no-aiding step (``_fake_pos_step``) when
  ``t >= _noaid_due``, which stands for ``_last_haid is None or t - _last_haid > _noaid_tout or
  _gps_lost_check <= t``; every writer of the three calls ``_set_noaid_due``.  Checked after every tick of a
  flight through GNSS aiding, a GNSS loss (dead reckoning, "no horizontal aiding"), ``EKF2_NOAID_TOUT`` changes and
  a GNSS return: fails when the call in ``_load_params``, ``_reset_aiding``, ``_reset_h_to_gps`` or
  ``_fake_pos_step`` is dropped (checked); the three others only move the deadline later (a dropped one would run the
  idempotent step early, which the step's own check here would flag once a fix is not fused for 1 s).
* The status repeat (``_sq``): every status equal (by ``repr``) to a full build's, every tick, in five flights
  (parameter changes that act at once, a pickle round trip mid-flight); fails when the clear in ``_on_gps``,
  ``_bad_sample`` or ``_load_params`` is dropped (checked).  The baro, heading, no-aiding and correction clears
  guard inputs these flights do not move while repeating (the height aiding's return after a lapse, the first
  heading fusion after the position is valid): kept on the safe side.
* ``variances()``: the three triples of the current ``P``, the same objects as the three single getters.
"""
from __future__ import annotations

import dataclasses
import pickle

import pytest

from autopilot.estimation import ekf_kernel, ekf_params
from autopilot.estimation.ekf import EkfEstimator
from autopilot.messages import SensorFrame
from autopilot.params import ParamStore
from tests.unit.test_ekf import make_run


def _reference_due(est) -> int:
    """``_noaid_due`` from its inputs (the condition's plain form, solved for t)."""
    lh = est._last_haid
    if lh is None:
        return -(1 << 62)
    return min(lh + est._noaid_tout + 1, est._gps_lost_check)


def _plain_condition(est, t: int) -> bool:
    """The former per-tick test: no horizontal aiding (for ``_noaid_tout``), or the GNSS-lost check due."""
    lh = est._last_haid
    return lh is None or t - lh > est._noaid_tout or est._gps_lost_check <= t


def _gps_gap(frames, t0_s: float, t1_s: float):
    """``frames`` without GNSS between ``t0_s`` and ``t1_s`` (s)."""
    out = []
    for fr in frames:
        if fr.gps is not None and t0_s * 1e6 <= fr.t_us < t1_s * 1e6:
            fr = SensorFrame(fr.t_us, fr.imu, None, fr.baro, fr.mag)
        out.append(fr)
    return out


@pytest.mark.parametrize("compiled", [False, pytest.param(True, marks=pytest.mark.skipif(
    not ekf_kernel.JITABLE, reason="numba not installed"))])
def test_noaid_deadline_follows_its_inputs_every_tick(compiled):
    # Given a 60 s flight with GNSS lost from 25 s to 45 s and EKF2_NOAID_TOUT changed while aided (20 s), during
    # the gap before its timeout (27 s: 5 s -> 3 s, an earlier deadline) and after it (38 s)
    frames, _, _ = make_run(60.0, seed=3)
    frames = _gps_gap(frames, 25.0, 45.0)
    params = ParamStore(ekf_params.PARAMS)
    est = EkfEstimator(params, compiled=compiled)
    steps = []
    real = est._fake_pos_step

    def counted(t):
        # the step runs only where the plain condition holds (a deadline left too early would run it more often)
        assert _plain_condition(est, t), t
        steps.append(t)
        real(t)
    est._fake_pos_step = counted
    assert est._noaid_due == _reference_due(est)
    texts = []
    for fr in frames:
        if fr.t_us in (20_000_000, 38_000_000):
            params.set("EKF2_NOAID_TOUT", 4_000_000)
        if fr.t_us == 27_000_000:
            params.set("EKF2_NOAID_TOUT", 3_000_000)
        aligned = est._aligned
        n = len(steps)
        # When the filter takes the tick
        est.update(fr)
        # Then the deadline is the one its inputs give, after every tick, and no step was left out (a tick without
        # one ends in the state its test saw)
        assert est._noaid_due == _reference_due(est), fr.t_us
        if aligned and len(steps) == n:
            assert not _plain_condition(est, fr.t_us), fr.t_us
        texts += [e.text for e in est.events.drain()]
    # And the flight went through the states the deadline guards (GNSS lost, no aiding, aiding again)
    assert est._noaid_tout == 4_000_000
    assert any(28e6 <= t < 29e6 for t in steps), "the shortened timeout ran the no-aiding step from 28 s"
    assert any("GPS lost" in s for s in texts) and any("no horizontal aiding" in s for s in texts)
    assert any("GPS regained" in s for s in texts)
    assert est.status.local_position_valid, "aiding again after the gap"
    print(f"no-aiding steps {len(steps)} of {len(frames)} ticks")


@pytest.mark.parametrize("compiled", [False, pytest.param(True, marks=pytest.mark.skipif(
    not ekf_kernel.JITABLE, reason="numba not installed"))])
def test_variances_triple_is_the_three_getters_of_the_current_P(compiled):
    frames, _, _ = make_run(30.0, seed=7)
    est = EkfEstimator(ParamStore(ekf_params.PARAMS), compiled=compiled)
    for i, fr in enumerate(frames):
        est.update(fr)
        if i % 3:
            continue                # (unread ticks: the triple must follow P all the same)
        vp, vv, va = est.variances()
        assert vp is est.position_covariance_ned() and vv is est.velocity_covariance_ned()
        assert va is est.attitude_covariance()
        d = est._kf.P.diagonal().tolist()
        assert (vp, vv, va) == ((d[6], d[7], d[8]), (d[3], d[4], d[5]), (d[0], d[1], d[2]))


def _status_pair(compiled):
    ests = []
    for skips in (True, False):
        params = ParamStore(ekf_params.PARAMS)
        est = EkfEstimator(params, compiled=compiled)
        if not skips:
            est._status_skips = False
        ests.append((est, params))
    return ests


def _gps_one_tick_early(frames):
    """Each GNSS sample delivered one tick earlier (stamped with that tick's time): on ticks without baro or mag
    samples, so that no other fusion of the tick rebuilds the status."""
    out = list(frames)
    for i in range(1, len(out)):
        fr = out[i]
        if fr.gps is not None:
            prev = out[i - 1]
            out[i - 1] = SensorFrame(prev.t_us, prev.imu, dataclasses.replace(fr.gps, t_us=prev.t_us), prev.baro,
                                     prev.mag)
            out[i] = SensorFrame(fr.t_us, fr.imu, None, fr.baro, fr.mag)
    return out


_SCENARIOS = {
    "square": dict(duration_s=40.0, seed=7),
    "square_gps_apart": dict(duration_s=40.0, seed=7, gps_early=True),
    "glitch": dict(duration_s=60.0, seed=2, glitch=(25.0, 35.0, 30.0)),
    "gps_loss": dict(duration_s=45.0, seed=3, gps_off_from=30.0),
    "bad_samples": dict(duration_s=40.0, seed=4, inject_bad=True),
}


@pytest.mark.parametrize("scenario", sorted(_SCENARIOS))
@pytest.mark.parametrize("compiled", [False, pytest.param(True, marks=pytest.mark.skipif(
    not ekf_kernel.JITABLE, reason="numba not installed"))])
def test_status_repeat_gives_the_full_builds_status_every_tick(scenario, compiled):
    # Given two filters on the same frames, one repeating the last status's validity and flags while nothing but the
    # time and P changed (_sq), one building every status in full; parameters changed mid-flight in both
    kw = dict(_SCENARIOS[scenario])
    early = kw.pop("gps_early", False)
    frames, _, _ = make_run(**kw)
    if early:
        frames = _gps_one_tick_early(frames)
    (a, pa), (b, pb) = _status_pair(compiled)
    repeats = 0
    for i, fr in enumerate(frames):
        if fr.t_us == 1_852_000:                    # (before the GNSS health time: the predicted-position bits at once)
            for p in (pa, pb):
                p.set("EKF2_REQ_GPS_H", 0.3)
        if fr.t_us in (20_000_000, 20_900_000):
            for p in (pa, pb):
                p.set("EKF2_NOAID_TOUT", 500_000 if fr.t_us == 20_000_000 else 5_000_000)
        if i == 5003:
            a = pickle.loads(pickle.dumps(a))       # (the repeat's state travels with the filter)
            pa = a._params                          # (with a copy of its parameters)
        # When both take the tick (some ticks unread: the flag must hold across them)
        a.update(fr)
        b.update(fr)
        if i % 11 == 5:
            continue
        repeats += a._sq and a._t < a._sq_until
        # Then the records are the same, field for field
        assert repr(a.status) == repr(b.status), fr.t_us
        assert a.state == b.state
    assert not b._sq and repeats > len(frames) // 2, repeats
    print(f"{scenario}: status repeated on {repeats} of {len(frames)} ticks")
