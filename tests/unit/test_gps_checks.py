"""PX4 EKF2's GNSS quality checks (autopilot/estimation/ekf_gps_checks.py) and the commander's pre-arm use.

Synthetic fixes at 5 Hz: a still receiver passes; a position creeping at 0.2 m/s fails the horizontal
drift check ("GPS Horizontal Pos Drift too high", as PX4 words it) within the 10 s filter's reach, a
vertical creep the vertical one; moving resets the drift checks; accuracy checks follow EKF2_REQ_*;
EKF2_GPS_CHECK masks them; the commander refuses to arm on them unless COM_ARM_WO_GPS.
"""
from __future__ import annotations

import math

from autopilot.estimation.ekf_gps_checks import (GnssChecks, GpsCheckFail, GpsCheckMask, MotionDetector,
                                                 preflight_text)
from autopilot.frames import ned_to_lla
from autopilot.messages import GpsSample
from autopilot.modes.commander import Commander
from autopilot.modes.commander_types import Inputs
from autopilot.modes.navigator import Navigator
from autopilot.param_table import build_registry

HOME = (47.397742, 8.545594, 488.0)
REQ = {"req_nsats": 6, "req_eph": 3.0, "req_epv": 5.0, "req_sacc": 0.5, "req_hdrift": 0.1, "req_vdrift": 0.2,
       "mask": 245}


def _fix(t_us, n=0.0, e=0.0, d=0.0, vel=(0.0, 0.0, 0.0), eph=0.4, epv=0.6, sacc=0.05, sats=12):
    lat, lon, alt = ned_to_lla(n, e, d, *HOME)
    return GpsSample(t_us, lat, lon, alt, vel, eph, epv, satellites=sats, sacc_m_s=sacc)


def _run(creep_ned_m_s, seconds, at_rest=True, req=REQ, in_air=False, **kw):
    c = GnssChecks()
    first_fail = None
    for k in range(int(seconds * 5)):
        t = k * 200_000
        s = t * 1e-6
        ok = c.run(_fix(t, *(v * s for v in creep_ned_m_s), **kw), t, in_air, at_rest, 0.0, req)
        if not ok and first_fail is None and k > 0:
            first_fail = s
    return c, first_fail


def test_still_receiver_passes():
    c, fail = _run((0.0, 0.0, 0.0), 60.0)
    assert fail is None and c.masked(245) == 0
    assert c.drift_m_s[0] == 0.0 and c.last_pass_us == 59_800_000


def test_horizontal_creep_fails_drift_check():
    c, fail = _run((0.2, 0.0, 0.0), 60.0)
    print(f"\n0.2 m/s creep: hdrift fails after {fail:.1f} s, drift {c.drift_m_s[0]:.3f} m/s")
    assert fail is not None and 2.0 < fail < 10.0          # 10 s filter: 0.2 (1 - exp(-t/10)) > 0.1 at ~7 s
    assert c.fail_flags & (1 << GpsCheckFail.MAX_HORZ_DRIFT)
    assert preflight_text(c.masked(245)) == "GPS Horizontal Pos Drift too high"
    assert c.drift_m_s[0] == math.hypot(c._dn, c._de) and 0.19 < c.drift_m_s[0] < 0.2
    # below the limit it passes
    _, fail_slow = _run((0.05, 0.05, 0.0), 120.0)
    assert fail_slow is None


def test_vertical_creep_fails_vertical_drift():
    c, fail = _run((0.0, 0.0, -0.4), 60.0)
    assert fail is not None
    assert preflight_text(c.masked(245)) == "GPS Vertical Pos Drift too high"


def test_in_air_passes_moving_on_the_ground_keeps_the_last_result():
    c, fail = _run((0.5, 0.0, 0.0), 30.0, in_air=True)
    assert fail is None and all(math.isnan(v) for v in c.drift_m_s)
    c, fail = _run((0.5, 0.0, 0.0), 30.0, at_rest=False)
    assert fail is None and all(math.isnan(v) for v in c.drift_m_s)
    # failed at rest on the ground, then moved (carried): the failure stays until it is re-checked at rest
    c, _ = _run((0.3, 0.0, 0.0), 20.0)
    assert c.fail_flags & (1 << GpsCheckFail.MAX_HORZ_DRIFT)
    assert not c.run(_fix(20_000_000, 6.0), 20_000_000, False, False, 0.0, REQ)
    assert c.run(_fix(20_200_000, 6.0), 20_200_000, True, False, 0.0, REQ)       # took off: passes


def test_accuracy_checks_and_mask():
    c, fail = _run((0.0, 0.0, 0.0), 5.0, eph=3.5)
    assert fail is not None and preflight_text(c.masked(245)) == "GPS Horizontal Pos Error too high"
    c, fail = _run((0.0, 0.0, 0.0), 5.0, sacc=0.8)
    assert preflight_text(c.masked(245)) == "GPS Speed Accuracy too low"
    c, fail = _run((0.0, 0.0, 0.0), 5.0, sats=5)
    assert preflight_text(c.masked(245)) == "not enough GPS Satellites"
    # epv is not in PX4's default mask (245); with its bit it counts
    c, fail = _run((0.0, 0.0, 0.0), 5.0, epv=6.0)
    assert fail is None and c.masked(245) == 0
    assert c.masked(245 | GpsCheckMask.VACC) == 1 << GpsCheckFail.MAX_VERT_ERR
    # EKF2_GPS_CHECK = 0: the drift no longer counts
    c, fail = _run((0.2, 0.0, 0.0), 30.0, req=dict(REQ, mask=0))
    assert fail is None and c.fail_flags and c.masked(0) == 0


def test_motion_detector():
    m = MotionDetector()
    for k in range(500):
        m.update(k * 4000, 0.0, 0.0, -9.80665, 0.001, 0.0, 0.0)
    assert m.at_rest
    m.update(500 * 4000, 0.0, 0.0, -9.8, 2.0, 0.0, 0.0)
    assert not m.at_rest


def _inputs(flags):
    return Inputs(pos_ned_m=(0.0, 0.0, 0.0), vel_ned_m_s=(0.0, 0.0, 0.0), rate_frd_rad_s=(0.0, 0.0, 0.0), yaw_rad=0.0,
                  thrust_norm=0.0, hover_thrust=0.5, local_ok=True, global_ok=True, attitude_ok=True,
                  estimator_converged=True, sensors_ok=True, origin_lla=HOME, gcs_link_lost=False,
                  gps_check_fail_flags=flags)


def test_commander_prearm_refuses_on_gps_checks_unless_com_arm_wo_gps():
    p = build_registry()
    cmd = Commander(p, Navigator(p))
    ok, why = cmd.prearm_check(_inputs(1 << GpsCheckFail.MAX_HORZ_DRIFT))
    assert not ok and why == "GPS Horizontal Pos Drift too high"
    assert cmd.prearm_check(_inputs(0)) == (True, "")
    p.set("COM_ARM_WO_GPS", 1)
    assert cmd.prearm_check(_inputs(1 << GpsCheckFail.MAX_HORZ_DRIFT))[0]
