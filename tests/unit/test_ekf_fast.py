"""The EKF's per-tick shortcuts give what the plain forms give (issue 15, session 5): the records built by their slot
descriptors, the strapdown and the motion detector written out in the prediction, the variances and accuracies
taken once per covariance, the prediction writing into two alternating buffers."""
from __future__ import annotations

import dataclasses
import math
import struct

import numpy as np
import pytest

from autopilot.estimation import ekf_kernel, ekf_params
from autopilot.estimation.ekf import EkfEstimator
from autopilot.estimation.ekf_constants import G_M_S2
from autopilot.estimation.ekf_gps_checks import MotionDetector
from autopilot.estimation.ekf_records import estimator_status, innovations_replaced, vehicle_state
from autopilot.estimation.strapdown import strapdown_step
from autopilot.messages import EkfInnovations, EstimatorStatus, VehicleState
from autopilot.params import ParamStore
from tests.unit.test_ekf import make_run, run_estimator


def _bits(vals):
    return [struct.pack("<d", float(v)) for v in vals]


def test_records_are_the_constructors_records():
    # Given random field values / When built quickly and by the dataclass constructors
    rng = np.random.default_rng(4)
    for _ in range(50):
        f = rng.standard_normal(20).tolist()
        st_args = (int(rng.integers(1 << 40)), tuple(f[0:3]), tuple(f[3:6]), tuple(f[6:10]), tuple(f[10:13]),
                   tuple(f[13:16]))
        a, b = vehicle_state(*st_args), VehicleState(*st_args)
        # Then they are the same class, equal, of equal hash and field for field the same objects
        assert type(a) is VehicleState and a == b and hash(a) == hash(b)
        inn = innovations_replaced(EkfInnovations(), {"baro_hgt_m": f[0], "heading_ratio": f[1]})
        assert inn == dataclasses.replace(EkfInnovations(), baro_hgt_m=f[0], heading_ratio=f[1])
        es_args = (st_args[0], int(rng.integers(4096)), *f[0:6], *(bool(v > 0) for v in f[6:11]), 3, 1, inn,
                   int(rng.integers(1 << 10)), tuple(f[11:14]))
        a, b = estimator_status(*es_args), EstimatorStatus(*es_args)
        assert type(a) is EstimatorStatus and a == b and hash(a) == hash(b)
        assert all(getattr(a, n) is getattr(b, n) for n in EstimatorStatus.__slots__)
    # records stay frozen
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.t_us = 0
    # an unknown field is refused, as by dataclasses.replace
    with pytest.raises(TypeError):
        innovations_replaced(EkfInnovations(), {"no_such_field": 1.0})


def test_the_record_builders_show_the_records_signatures_and_pickle():
    # Given the two per-tick builders (autopilot.record_build functions with generated v0, v1, ... parameters)
    import inspect
    import pickle
    for build, cls in ((vehicle_state, VehicleState), (estimator_status, EstimatorStatus)):
        # Then introspection shows the record's field names, in order, and the builder's name
        assert list(inspect.signature(build).parameters) == [f.name for f in dataclasses.fields(cls)]
        assert build.__name__ in ("vehicle_state", "estimator_status") and "Parameters" in build.__doc__
    # And a built record pickles to an equal record of the same class
    st = vehicle_state(5, (1.0, 2.0, 3.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    back = pickle.loads(pickle.dumps(st))
    assert type(back) is VehicleState and back == st


def test_the_written_out_strapdown_is_strapdown_step():
    # Given an aligned filter in an arbitrary nominal state (covariance prediction not due)
    frames, _, _ = make_run(8.0, seed=5)
    est, _ = run_estimator(frames)
    assert est.aligned
    est._predict_us = 1 << 40               # no covariance prediction (this test is about the nominal state)
    rng = np.random.default_rng(11)
    for _ in range(200):
        x = rng.standard_normal(16).tolist()
        n = math.sqrt(sum(v * v for v in x[0:4]))
        x[0:4] = [v / n for v in x[0:4]]
        x[10:16] = [v * 0.01 for v in x[10:16]]
        est._x = list(x)
        est._acc_us = 0
        dt_us = int(rng.choice([4000, 3999, 8000]))
        imu = (rng.standard_normal(3) * 3.0 + (0.0, 0.0, -9.8)).tolist() + (rng.standard_normal(3) * 0.5).tolist()
        ax, ay, az, gx, gy, gz = imu
        # When propagated by the filter and by strapdown_step plus the velocity/position update
        assert est._propagate(est._t + dt_us, dt_us, ax, ay, az, gx, gy, gz)
        dt = dt_us * 1e-6
        qw, qx, qy, qz, vn, ve, vd, pn, pe, pd = x[0:10]
        nw, nx, ny, nz, an, ae, ad = strapdown_step(qw, qx, qy, qz, gx - x[10], gy - x[11], gz - x[12],
                                                    ax - x[13], ay - x[14], az - x[15], dt)
        g = G_M_S2
        vn1, ve1, vd1 = vn + an * dt, ve + ae * dt, vd + (ad + g) * dt
        hdt = 0.5 * dt
        want = [nw, nx, ny, nz, vn1, ve1, vd1, pn + (vn + vn1) * hdt, pe + (ve + ve1) * hdt, pd + (vd + vd1) * hdt]
        # Then the same doubles
        assert _bits(est._x[0:10]) == _bits(want)
        assert _bits(est._acc_ned) == _bits((an, ae, ad + g))


@pytest.mark.skipif(not ekf_kernel.JITABLE, reason="numba not installed")
def test_the_compiled_strapdown_is_the_python_propagation():
    # Given two aligned filters in the same arbitrary nominal states, one on the compiled kernels, one on Python
    frames, _, _ = make_run(8.0, seed=5)
    ests = []
    for compiled in (True, False):
        est, _ = run_estimator(frames)
        est.set_compiled_kernel(compiled)
        assert est.aligned and (est._prop_kernel is not None) == compiled
        ests.append(est)
    rng = np.random.default_rng(12)
    for k in range(300):
        x = rng.standard_normal(16).tolist()
        n = math.sqrt(sum(v * v for v in x[0:4]))
        x[0:4] = [v / n for v in x[0:4]]
        x[10:16] = [v * 0.01 for v in x[10:16]]
        dt_us = int(rng.choice([4000, 3999, 8000]))
        imu = (rng.standard_normal(3) * 3.0 + (0.0, 0.0, -9.8)).tolist() + (rng.standard_normal(3) * 0.5).tolist()
        if k % 50 == 7:
            imu[3] = 1e200                      # overflows: not finite, the filter is reset
        out = []
        for est in ests:
            if k % 3:                           # a new list (as after a fusion); else the previous step's own output
                est._x = list(x)
            # When propagated (the covariance prediction due every second sample)
            ok = est._propagate(est._t + dt_us, dt_us, *imu)
            est._t += dt_us
            out.append((ok, list(est._x), est._rate, est._acc_ned, est._hist[-1], est._dv_accumulated(),
                        est._kf.P.ravel().tolist()))
        # Then the same doubles: state, rate, acceleration, history entry, velocity increments, covariance
        (ok0, *a), (ok1, *b) = out
        assert ok0 == ok1 == (k % 50 != 7)
        for u, v in zip(a, b):
            assert _bits(u) == _bits(v)


def test_the_written_out_motion_detector_is_motion_detector():
    # Given a flight's IMU samples (a few absurd ones among them) / When fed to the filter and to a MotionDetector
    frames, _, _ = make_run(34.0, seed=3, inject_bad=True)
    est = EkfEstimator(ParamStore(ekf_params.PARAMS))
    ref = MotionDetector()
    last = None
    rests = 0
    for fr in frames:
        est.update(fr)
        a, g = fr.imu.accel_frd_m_s2, fr.imu.gyro_frd_rad_s
        if a[0] * a[0] + a[1] * a[1] + a[2] * a[2] < 40000.0 and g[0] * g[0] + g[1] * g[1] + g[2] * g[2] < 2500.0:
            last = (*a, *g)
        if last is None:
            continue
        ref.update(fr.imu.t_us, *last)
        mo = est._motion
        # Then the same filter values, times and verdict every sample
        assert _bits((mo._g, mo._a)) == _bits((ref._g, ref._a))
        assert (mo._moved_t, mo.at_rest) == (ref._moved_t, ref.at_rest)
        rests += ref.at_rest
    assert est.bad_samples > 0
    print(f"at rest on {rests} of {len(frames)} samples")


def test_variances_and_accuracies_follow_the_covariance():
    # Given a 30 s noisy flight, read every tick as the flight stack reads (state, status, the three variances)
    frames, _, _ = make_run(30.0, seed=2)
    params = ParamStore(ekf_params.PARAMS)
    params.set("EKF2_DECL_TYPE", 0)
    params.set("EKF2_MAG_DECL", 3.0)
    est = EkfEstimator(params)
    seen = set()
    for i, fr in enumerate(frames):
        est.update(fr)
        if i % 3 == 2:
            continue                         # some ticks unread: the cache must follow P all the same
        P = est.covariance()
        d = np.diag(P).tolist()
        # Then the getters are the covariance's diagonal, the accuracies its square roots (when aligned)
        assert _bits(est.attitude_covariance() + est.velocity_covariance_ned() + est.position_covariance_ned()) \
            == _bits(d[0:9])
        st, s = est.state, est.status
        if est.aligned:
            assert _bits((s.pos_horiz_accuracy_m, s.pos_vert_accuracy_m)) == _bits((math.sqrt(d[6] + d[7]),
                                                                                    math.sqrt(d[8])))
            x = est._x
            assert st == VehicleState(est._t, (x[7], x[8], x[9]), (x[4], x[5], x[6]), (x[0], x[1], x[2], x[3]),
                                      est._rate, est._acc_ned)
        assert all(type(v) is float for v in (s.vel_ratio, s.pos_horiz_ratio, s.pos_vert_ratio, s.mag_ratio))
        seen.add(id(est._kf.P))
    # the prediction alternates between its two buffers (plus the arrays filterpy's updates make)
    assert id(est._cov_a) in seen and id(est._cov_b) in seen
    assert est.status.converged


def test_the_bias_clamp_picks_as_min_max():
    # Given corrections that put the biases inside, on and beyond their limits (NaN excluded: it resets the filter)
    est = EkfEstimator(ParamStore(ekf_params.PARAMS))
    lim_a = est._abl_lim
    cases = [0.0, -0.0, 0.1, -0.1, 0.5, -0.5, 0.7, -0.7, lim_a, -lim_a, 1e9, -1e9, 0.49999999999999994]
    for b in cases:
        for d in (0.0, -0.0, 1e-17, -1e-17):
            est._x = [1.0, 0.0, 0.0, 0.0] + [0.0] * 6 + [b] * 6
            est._kf.x = np.zeros((15, 1))
            est._kf.x[9:15, 0] = d
            # When injected
            est._inject()
            # Then each bias is min(lim, max(-lim, b + d)), the same double (signed zeros included)
            want = [min(0.5, max(-0.5, b + d))] * 3 + [min(lim_a, max(-lim_a, b + d))] * 3
            assert _bits(est._x[10:16]) == _bits(want), (b, d)


def test_the_scalar_fusion_with_1x1_arrays_is_filterpys_scalar_form():
    # Given one filter state after a noisy flight, and a set of innovations / noises / Jacobians
    frames, _, _ = make_run(10.0, seed=6)
    est, _ = run_estimator(frames)
    P0, x0 = est._kf.P.copy(), list(est._x)
    rng = np.random.default_rng(2)
    for _ in range(20):
        y, r = float(rng.standard_normal()), float(rng.uniform(0.01, 10.0))
        H = np.zeros((1, 15))
        H[0, rng.integers(15)] = 1.0
        H[0, rng.integers(15)] += float(rng.standard_normal())
        runs = []
        for scalar in (False, True):
            est._kf.P, est._x = P0.copy(), list(x0)
            est._kf.x = np.zeros((15, 1))
            # When fused as the filter does (1x1 arrays) and with filterpy's scalar arguments
            if scalar:
                est._kf.update_sequential(0, y, r, H)
                est._inject()
            else:
                est._fuse_scalar(y, r, H)
            kf = est._kf
            runs.append((kf.P.tobytes(), kf.K.tobytes(), kf.y.tobytes(), kf.z.tobytes(), _bits(est._x)))
        # Then the same covariance, gain, residual, measurement and state, bit for bit
        assert runs[0] == runs[1]


def test_the_gnss_gates_on_python_floats_are_the_numpy_gates():
    # Given a filter after a noisy flight and random innovations, some beyond the gates
    frames, _, _ = make_run(10.0, seed=8)
    est, _ = run_estimator(frames)
    P = est._kf.P
    rng = np.random.default_rng(5)
    s = frames[-1].gps or next(f.gps for f in reversed(frames) if f.gps is not None)
    t = est._t
    for _ in range(40):
        yv = tuple((rng.standard_normal(3) * rng.choice([0.1, 3.0])).tolist())
        yn, ye, yd = (rng.standard_normal(3) * rng.choice([0.3, 10.0])).tolist()
        est._last_vel_fuse = est._last_hpos_fuse = t          # no reset branch
        est._innov_new.clear()
        idx, ys, rs = [], [], []
        # When gated by the filter
        est._gps_vel(t, yv, idx, ys, rs)
        est._gps_hpos(s, t, yn, ye, idx, ys, rs)
        est._gps_hgt(s, t, yd, idx, ys, rs)
        # Then the ratios, variances and verdicts are the former numpy-scalar expressions' doubles
        rv, g2v = est._gps_v_noise ** 2, est._gps_v_gate ** 2
        r_vel = max(yv[i] * yv[i] / (g2v * (P[3 + i, 3 + i] + rv)) for i in range(3))
        rp, g2p = max(s.eph_m, est._gps_p_noise) ** 2, est._gps_p_gate ** 2
        r_pos = max(yn * yn / (g2p * (P[6, 6] + rp)), ye * ye / (g2p * (P[7, 7] + rp)))
        rh = max(s.epv_m, 1.5 * est._gps_p_noise) ** 2
        r_hgt = yd * yd / (est._baro_gate ** 2 * (P[8, 8] + rh))
        assert _bits((est._r_vel, est._r_pos, est._r_hgt)) == _bits((r_vel, r_pos, r_hgt))
        assert all(type(v) is float for v in (est._r_vel, est._r_pos, est._r_hgt))
        n = est._innov_new
        assert _bits(n["gps_vel_var_m2_s2"]) == _bits([P[3 + i, 3 + i] + rv for i in range(3)])
        assert _bits(n["gps_vel_ratio"]) == _bits([yv[i] * yv[i] / (g2v * float(P[3 + i, 3 + i] + rv))
                                                   for i in range(3)])
        assert _bits(n["gps_pos_var_m2"] + (n["gps_hgt_var_m2"],)) == _bits((P[6, 6] + rp, P[7, 7] + rp,
                                                                            P[8, 8] + rh))
        want_idx = ([3, 4, 5] if r_vel <= 1.0 else []) + ([6, 7] if r_pos <= 1.0 else []) + \
            ([8] if r_hgt <= 1.0 else [])
        assert idx == want_idx


def _reference_validity(est):
    """The status's flags and validity by the plain formula (before the aligned/aiding branches were folded)."""
    from autopilot.estimation import ekf_status as S
    t, aligned = est._t, est._aligned
    d = est._kf.P.diagonal().tolist()
    eph, epv = (math.sqrt(d[6] + d[7]), math.sqrt(d[8])) if aligned else (1e3, 1e3)
    noaid, lh = est._noaid_tout, est._last_haid
    haid = aligned and lh is not None and t - lh <= noaid
    zvalid = aligned and t - max(est._last_baro_fuse or -10 ** 15, est._last_gps_hgt_fuse or -10 ** 15) <= noaid
    xy_valid = haid and est._origin is not None
    flags = ((S.FLAG_ATTITUDE if aligned else 0) | (S.FLAG_VELOCITY_HORIZ if haid else 0)
             | (S.FLAG_VELOCITY_VERT if zvalid or haid else 0)
             | (S.FLAG_POS_HORIZ_REL | S.FLAG_POS_HORIZ_ABS if xy_valid else 0)
             | (S.FLAG_POS_VERT_ABS if zvalid else 0) | (S.FLAG_CONST_POS_MODE if aligned and not haid else 0)
             | (S.FLAG_GPS_GLITCH if est._glitch else 0)
             | (S.FLAG_ACCEL_ERROR if est._accel_err_t is not None and t - est._accel_err_t < 1_000_000 else 0))
    if xy_valid or (aligned and est._gps_ok_since is not None and t - est._gps_ok_since >= est._req_gps_h_us):
        flags |= S.FLAG_PRED_POS_HORIZ_REL | S.FLAG_PRED_POS_HORIZ_ABS
    att = bool(aligned and not (est._diverged and d[0] > 0.01))
    conv = bool(aligned and xy_valid and zvalid and est._yaw_aligned and t - est._align_t >= 1_000_000
                and eph < est._req_eph and epv < est._req_epv and d[0] < 0.01 and d[1] < 0.01 and d[2] < 0.04)
    lp = bool(xy_valid and zvalid)
    return flags, att, lp, lp and est._origin is not None, conv, eph, epv


@pytest.mark.parametrize("kw", [dict(glitch=(20.0, 24.0, 30.0), gps_off_from=30.0, inject_bad=True)])
def test_the_folded_status_branches_give_the_plain_formula_every_tick(kw):
    # Given a filter through alignment, a GNSS glitch, bad samples and a GNSS loss (every branch of the flags)
    frames, _, _ = make_run(45.0, seed=3, **kw)
    params = ParamStore(ekf_params.PARAMS)
    params.set("EKF2_DECL_TYPE", 0)
    params.set("EKF2_MAG_DECL", 3.0)
    est = EkfEstimator(params)
    seen = set()
    for f in frames:
        est.update(f)
        ref = _reference_validity(est)
        st = est.status
        # Then each tick's status has the plain formula's flags, validity and accuracies
        assert (st.flags, st.attitude_valid, st.local_position_valid, st.global_position_valid, st.converged,
                st.pos_horiz_accuracy_m, st.pos_vert_accuracy_m) == ref
        seen.add(st.flags)
    print("distinct flag words", sorted(seen))
    assert len(seen) >= 4
