"""EKF localizer on synthetic sensor data from an analytic trajectory (no simulator involved).

Trajectory: 8 s at rest on the ground (alignment, GNSS start), smooth climb to 5 m, then a horizontal
circle (radius 8 m, 3 m/s, heading along the path) entered with a C2 speed ramp.  Sensors mimic the
simulator's ``px4_gazebo`` preset: 250 Hz IMU (gyro sigma 5.4e-3 rad/s, accel 0.063 m/s^2 per sample,
turn-on bias + random walk), 5 Hz GNSS delayed 120 ms (0.5 m / 0.7 m / 0.1 m/s), 50 Hz baro (0.1 m +
drift), 50 Hz mag (0.005 G, 0.48 G field, inclination 63 deg, declination 3 deg).  Seeded Generator.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from autopilot.estimation import ekf_params
from autopilot.estimation.ekf import EkfEstimator
from autopilot.estimation.ekf_status import FLAG_GPS_GLITCH
from autopilot.frames import lla_to_ned, ned_to_lla, quat_conj, quat_mul
from autopilot.messages import BaroSample, GpsSample, ImuSample, MagSample, SensorFrame
from autopilot.params import ParamStore

from autopilot.constants import GRAVITY_M_S2 as G  # noqa: E402
DT = 0.004
HOME = (47.397742, 8.545594, 488.0)
INC, DEC = math.radians(63.0), math.radians(3.0)
FIELD_NED = 0.48 * np.array([math.cos(INC) * math.cos(DEC), math.cos(INC) * math.sin(DEC), math.sin(INC)])


# ------------------------------------------------------------------------------------------- truth
def _smooth(u):
    u = np.clip(u, 0.0, 1.0)
    return (6 * u ** 5 - 15 * u ** 4 + 10 * u ** 3, 30 * u ** 4 - 60 * u ** 3 + 30 * u ** 2,
            120 * u ** 3 - 180 * u ** 2 + 60 * u)


def kinematics(t, t_climb=8.0, climb_s=6.0, climb_m=5.0, t_circ=14.0, ramp_s=4.0, radius=8.0, speed=3.0):
    """Position, velocity, acceleration NED and yaw, yaw rate at times t (arrays)."""
    t = np.asarray(t, dtype=float)
    s, s1, s2 = _smooth((t - t_climb) / climb_s)
    d = -climb_m * s
    vd = -climb_m * s1 / climb_s * ((t > t_climb) & (t < t_climb + climb_s))
    ad = -climb_m * s2 / climb_s ** 2 * ((t > t_climb) & (t < t_climb + climb_s))
    w = speed / radius
    u = np.clip((t - t_circ) / ramp_s, 0.0, 1.0)
    S_int = u ** 6 - 3 * u ** 5 + 2.5 * u ** 4
    phi = np.where(t < t_circ + ramp_s, w * ramp_s * S_int, w * ramp_s * 0.5 + w * (t - t_circ - ramp_s))
    sig, sig1, _ = _smooth(u)
    inramp = (t > t_circ) & (t < t_circ + ramp_s)
    phid = w * sig
    phidd = w * sig1 / ramp_s * inramp
    c, sn = np.cos(phi), np.sin(phi)
    n, e = radius * sn, radius * (1 - c)
    vn, ve = radius * phid * c, radius * phid * sn
    an = radius * (phidd * c - phid ** 2 * sn)
    ae = radius * (phidd * sn + phid ** 2 * c)
    pos = np.stack([n, e, d], -1)
    vel = np.stack([vn, ve, vd], -1)
    acc = np.stack([an, ae, ad], -1)
    return pos, vel, acc, phi


def attitude(acc, yaw):
    """Multicopter attitude: body z along -(a - g), heading yaw.  Returns R (N,3,3) and q (N,4)."""
    f = acc - np.array([0.0, 0.0, G])
    b3 = -f / np.linalg.norm(f, axis=-1, keepdims=True)
    xc = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], -1)
    b2 = np.cross(b3, xc)
    b2 /= np.linalg.norm(b2, axis=-1, keepdims=True)
    b1 = np.cross(b2, b3)
    R = np.stack([b1, b2, b3], -1)
    tr = R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2]
    w = 0.5 * np.sqrt(1.0 + tr)
    q = np.stack([w, (R[:, 2, 1] - R[:, 1, 2]) / (4 * w), (R[:, 0, 2] - R[:, 2, 0]) / (4 * w),
                  (R[:, 1, 0] - R[:, 0, 1]) / (4 * w)], -1)
    return R, q


def make_run(duration_s=60.0, seed=1, glitch=None, gps_off_from=None, inject_bad=False):
    """Frames and the truth.  glitch=(t0, t1, dn): GNSS north offset; gps_off_from: no GNSS after."""
    rng = np.random.default_rng(seed)
    n = int(round(duration_s / DT))
    t = np.arange(1, n + 1) * DT
    pos, vel, acc, yaw = kinematics(t)
    R, q = attitude(acc, yaw)
    # IMU: delta angle over (t-dt, t], specific force at the interval midpoint
    _, _, acc_m, yaw_m = kinematics(t - DT / 2)
    Rm, _ = attitude(acc_m, yaw_m)
    _, _, acc0, yaw0 = kinematics(np.array([0.0]))
    _, q0 = attitude(acc0, yaw0)
    qprev = np.vstack([q0, q[:-1]])
    gyro = np.empty((n, 3))
    for k in range(n):
        dq = quat_mul(quat_conj(tuple(qprev[k])), tuple(q[k]))
        if dq[0] < 0:
            dq = tuple(-c for c in dq)
        vn_ = math.sqrt(dq[1] ** 2 + dq[2] ** 2 + dq[3] ** 2)
        ang = 2.0 * math.atan2(vn_, dq[0])
        gyro[k] = (np.array(dq[1:]) / vn_ * ang / DT) if vn_ > 1e-15 else 0.0
    f_ned = acc_m - np.array([0.0, 0.0, G])
    accel = np.einsum("nji,nj->ni", Rm, f_ned)
    gb = rng.normal(0, 0.003, 3) + np.cumsum(rng.normal(0, 3.88e-5 * math.sqrt(DT), (n, 3)), 0)
    ab = rng.normal(0, 0.05, 3) + np.cumsum(rng.normal(0, 6e-4 * math.sqrt(DT), (n, 3)), 0)
    gyro_m = gyro + gb + rng.normal(0, 5.4e-3, (n, 3))
    accel_m = accel + ab + rng.normal(0, 0.063, (n, 3))
    mag = np.einsum("nji,j->ni", R, FIELD_NED) + rng.normal(0, 0.005, (n, 3))
    baro = HOME[2] - pos[:, 2] + 0.005 * t + rng.normal(0, 0.1, n)
    gps_noise = rng.normal(0, 1, (n, 6)) * np.array([0.5, 0.5, 0.7, 0.1, 0.1, 0.1])
    accel_m, gyro_m, mag, baro = accel_m.tolist(), gyro_m.tolist(), mag.tolist(), baro.tolist()
    pos_l, vel_l, gps_noise = pos.tolist(), vel.tolist(), gps_noise.tolist()
    frames = []
    gps_queue = []
    bad_expected = 0
    for k in range(n):
        tu = (k + 1) * 4000
        a = tuple(accel_m[k])
        g = tuple(gyro_m[k])
        gps = baro_s = mag_s = None
        if (k + 1) % 50 == 0:                      # 5 Hz fix, valid now, delivered 120 ms later
            pn, pe, pd = (pos_l[k][i] + gps_noise[k][i] for i in range(3))
            if glitch and glitch[0] <= t[k] < glitch[1]:
                pn += glitch[2]
            lat, lon, alt = ned_to_lla(pn, pe, pd, *HOME)
            gps_queue.append(GpsSample(tu, lat, lon, alt, tuple(vel_l[k][i] + gps_noise[k][3 + i] for i in range(3)), 0.75, 1.05))
        if gps_queue and tu - gps_queue[0].t_us >= 120_000:
            gps = replace(gps_queue.pop(0), t_us=tu)      # stamped with the delivery time, as a receiver
            if gps_off_from is not None and tu * 1e-6 >= gps_off_from:
                gps = None
        if (k + 1) % 5 == 0:
            baro_s = BaroSample(tu, 0.0, baro[k])
            mag_s = MagSample(tu, tuple(mag[k]))
        if inject_bad:
            if k in (3000, 6000):
                a = (float("nan"), 0.0, -9.8)
                bad_expected += 1
            if k == 7000:
                g = (0.0, float("inf"), 0.0)
                bad_expected += 1
            if k == 8000:
                a = (0.0, 500.0, -9.8)
                bad_expected += 1
            if gps is not None and 20 < t[k] < 21:
                gps = GpsSample(gps.t_us, 95.0, gps.lon_deg, gps.alt_amsl_m, gps.vel_ned_m_s, 0.75, 1.05)
                bad_expected += 1
            if baro_s is not None and k == 9004:
                baro_s = BaroSample(tu, 0.0, float("nan"))
                bad_expected += 1
            if mag_s is not None and k == 9504:
                mag_s = MagSample(tu, (float("inf"), 0.0, 0.0))
                bad_expected += 1
        frames.append(SensorFrame(tu, ImuSample(tu, a, g), gps, baro_s, mag_s))
    truth = dict(t=t, pos=pos, vel=vel, q=q)
    return frames, truth, bad_expected


def run_estimator(frames, record_cov_every=0, overrides=None):
    """Run the estimator; positions are returned in the truth's frame (NED about HOME) via the origin."""
    params = ParamStore(ekf_params.PARAMS)
    # this synthetic world's declination is 3 deg (FIELD_NED): given as the parameter, no table lookup
    params.set("EKF2_DECL_TYPE", 0)
    params.set("EKF2_MAG_DECL", 3.0)
    for k_, v_ in (overrides or {}).items():
        params.set(k_, v_)
    est = EkfEstimator(params)
    N = len(frames)
    pos = np.empty((N, 3))
    vel = np.empty((N, 3))
    q = np.empty((N, 4))
    stat = []
    covs = []
    events = []
    for i, fr in enumerate(frames):
        est.update(fr)
        s = est.state
        pos[i] = s.pos_ned_m if est.origin is None else lla_to_ned(*ned_to_lla(*s.pos_ned_m, *est.origin), *HOME)
        vel[i] = s.vel_ned_m_s
        q[i] = s.q_wxyz
        stat.append(est.status)
        events.extend(est.events.drain())
        if record_cov_every and i % record_cov_every == 0 and est.aligned:
            covs.append(est.covariance())
    return est, dict(pos=pos, vel=vel, q=q, status=stat, covs=covs, events=events)


def att_err_deg(q_true, q_est):
    dot = np.abs(np.sum(q_true * q_est, axis=1)).clip(0, 1)
    return np.degrees(2 * np.arccos(dot))


@pytest.fixture(scope="module")
def nominal():
    frames, truth, _ = make_run(60.0, seed=1)
    est, out = run_estimator(frames, record_cov_every=25)
    return frames, truth, est, out


# ------------------------------------------------------------------------------------------- tests
def test_alignment_and_convergence(nominal):
    frames, truth, est, out = nominal
    conv = [s.converged for s in out["status"]]
    assert any(conv[:int(5.0 / DT)]), "not converged within 5 s"
    t_conv = conv.index(True) * DT
    assert all(conv[int(t_conv / DT) + 1:]), "lost convergence"
    texts = [e.text for e in out["events"]]
    assert any("aligned (tilt + mag heading)" in s for s in texts)
    assert est.origin is not None and abs(est.origin[0] - HOME[0]) < 1e-4
    assert out["status"][-1].attitude_valid and out["status"][-1].local_position_valid


def test_accuracy(nominal):
    frames, truth, est, out = nominal
    sel = truth["t"] >= 10.0
    dp = out["pos"][sel] - truth["pos"][sel]
    dv = out["vel"][sel] - truth["vel"][sel]
    h_rms = math.sqrt(np.mean(dp[:, 0] ** 2 + dp[:, 1] ** 2))
    v_rms = math.sqrt(np.mean(dp[:, 2] ** 2))
    vel_rms = math.sqrt(np.mean(np.sum(dv ** 2, 1)))
    att_rms = math.sqrt(np.mean(att_err_deg(truth["q"][sel], out["q"][sel]) ** 2))
    print(f"\nEKF accuracy: horiz {h_rms:.3f} m, vert {v_rms:.3f} m, vel {vel_rms:.3f} m/s, att {att_rms:.3f} deg")
    assert h_rms <= 0.3
    assert v_rms <= 0.5
    assert vel_rms <= 0.1
    assert att_rms <= 1.0
    st = out["status"][-1]
    assert st.pos_horiz_ratio < 1 and st.vel_ratio < 1 and st.mag_ratio < 1
    assert 0.0 < st.pos_horiz_accuracy_m < 3.0


def test_covariance_symmetric_psd(nominal):
    covs = nominal[3]["covs"]
    assert len(covs) > 500
    for P in covs:
        assert np.all(np.isfinite(P))
        scale = np.max(np.abs(P))
        assert np.max(np.abs(P - P.T)) <= 1e-9 * scale
        assert np.min(np.linalg.eigvalsh(0.5 * (P + P.T))) >= -1e-12 * scale


def test_gps_glitch_rejected_then_reset():
    frames, truth, _ = make_run(60.0, seed=2, glitch=(30.0, 40.0, 20.0))
    est, out = run_estimator(frames)
    t = truth["t"]
    st = out["status"]
    i_g = int(30.4 / DT)
    during = [s for s, tt in zip(st, t) if 30.4 <= tt < 34.5]
    assert all(s.pos_horiz_ratio > 1.0 for s in during)
    assert all(s.flags & FLAG_GPS_GLITCH for s in during)
    err = np.linalg.norm(out["pos"][:, :2] - truth["pos"][:, :2], axis=1)
    assert err[int(34.0 / DT)] < 1.5, "glitch must not pull the estimate while rejected"
    assert st[i_g].local_position_valid        # velocity aiding continues
    resets = [e for e in out["events"] if "GPS glitch, reset" in e.text]
    assert resets and 34.9 <= resets[0].t_us * 1e-6 <= 36.0
    assert abs(err[int(37.0 / DT)] - 20.0) < 2.0, "reset to the (glitched) GNSS"
    assert len(resets) >= 2 and resets[1].t_us * 1e-6 > 40.0
    assert err[int(50.0 / DT):].max() < 1.5, "recovered after the glitch"
    assert st[-1].gps_rejected_count > 20


def test_gps_loss_dead_reckoning_then_invalid():
    frames, truth, _ = make_run(45.0, seed=3, gps_off_from=30.0)
    est, out = run_estimator(frames)
    t = truth["t"]
    st = out["status"]
    # GNSS last fused around 30 s (samples valid at <= 29.88 s)
    assert st[int(33.0 / DT)].local_position_valid
    assert st[int(34.6 / DT)].local_position_valid
    assert not st[int(35.6 / DT)].local_position_valid
    assert not st[-1].local_position_valid and not st[-1].global_position_valid
    assert st[-1].attitude_valid
    err = np.linalg.norm(out["pos"] - truth["pos"], axis=1)
    assert err[int(33.0 / DT)] < 3.0, "dead reckoning for 3 s"
    verr = np.abs(out["pos"][:, 2] - truth["pos"][:, 2])
    assert verr[int(44.0 / DT)] < 2.0, "baro keeps the height"
    texts = [e.text for e in out["events"]]
    assert any("GPS lost" in s for s in texts) and any("no horizontal aiding" in s for s in texts)
    assert np.all(np.isfinite(out["pos"])) and np.all(np.isfinite(out["q"]))


def test_bad_samples_rejected_and_counted():
    frames, truth, n_bad = make_run(40.0, seed=4, inject_bad=True)
    est, out = run_estimator(frames)
    assert n_bad >= 7
    assert est.status.bad_samples == n_bad
    for k in ("pos", "vel", "q"):
        assert np.all(np.isfinite(out[k]))
    texts = [e.text for e in out["events"] if "bad" in e.text]
    assert sorted(texts) == sorted({"EKF: bad IMU sample rejected", "EKF: bad GPS sample rejected",
                                    "EKF: bad baro sample rejected", "EKF: bad mag sample rejected"})
    sel = truth["t"] >= 25.0
    dp = out["pos"][sel] - truth["pos"][sel]
    assert math.sqrt(np.mean(dp[:, 0] ** 2 + dp[:, 1] ** 2)) < 0.5


def test_nan_everywhere_never_leaks():
    frames, truth, _ = make_run(12.0, seed=5)
    nan = float("nan")
    bad = [SensorFrame(fr.t_us, ImuSample(fr.t_us, (nan, nan, nan), (nan, nan, nan)),
                       GpsSample(fr.t_us, nan, nan, nan, (nan, nan, nan), nan, nan),
                       BaroSample(fr.t_us, nan, nan), MagSample(fr.t_us, (nan, nan, nan)))
           if 2000 <= i < 2100 else fr for i, fr in enumerate(frames)]
    est, out = run_estimator(bad)
    for k in ("pos", "vel", "q"):
        assert np.all(np.isfinite(out[k]))
    assert est.status.bad_samples == 400
    assert math.isfinite(est.status.pos_horiz_accuracy_m)


def test_determinism():
    frames, _, _ = make_run(20.0, seed=6)
    _, a = run_estimator(frames)
    _, b = run_estimator(frames)
    assert np.array_equal(a["pos"], b["pos"]) and np.array_equal(a["q"], b["q"])
    assert [s for s in a["status"]] == [s for s in b["status"]]


def test_params_declared():
    names = {p.name for p in ekf_params.PARAMS}
    for n in ("EKF2_GYR_NOISE", "EKF2_ACC_NOISE", "EKF2_GPS_P_GATE", "EKF2_HDG_GATE", "EKF2_MAG_DECL",
              "EKF2_NOAID_TOUT", "EKF2_HGT_REF", "EKF2_REQ_EPH", "EKF2_EN", "EKF2_GPS_DELAY"):
        assert n in names
    d = {p.name: p for p in ekf_params.PARAMS}
    assert d["EKF2_NOAID_TOUT"].type == "INT32" and d["EKF2_NOAID_TOUT"].default == 5000000
    assert d["EKF2_HGT_REF"].default == 1 and d["EKF2_MAG_DECL"].default == 0.0 and d["EKF2_DECL_TYPE"].default == 7


def test_divergence_detected_and_reset():
    frames, truth, _ = make_run(30.0, seed=7)
    est = EkfEstimator(ParamStore(ekf_params.PARAMS))
    seen = []
    for i, fr in enumerate(frames):
        if i == 5000:
            P = est.covariance()
            P[3, 3] = float("nan")
            est._kf.P = P                    # simulate a numerical blow-up
        est.update(fr)
        s = est.state
        assert all(math.isfinite(v) for v in s.pos_ned_m + s.vel_ned_m_s + s.q_wxyz)
        if i in (5001, 5100, 7400):
            seen.append(est.status)
    assert seen[0].diverged and not seen[0].converged
    assert seen[1].diverged                  # held for >= 1 s
    assert not seen[2].diverged and seen[2].converged
    assert any("filter reset" in e.text for e in est.events.drain())
