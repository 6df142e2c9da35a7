"""PX4-like pre-arm GNSS checks on the ground with the simulated receiver (px4_gazebo preset).

* The estimator alone on a vehicle standing on the ground, 5 min of sim time, several seeds: the GNSS
  checks (PX4 EKF2's, incl. the 0.1 m/s horizontal / 0.2 m/s vertical drift limits) pass within
  EKF2_REQ_GPS_H (+ the first fixes) and never fail again; the largest drift figures are printed.
* The former white-noise-only model (0.5 m / 0.7 m per fix, what PX4's EKF2 complained about in our
  simulator) fails the drift check within a minute: the check can fail.
* The whole flight stack: pre-arm passes a few seconds after boot; with PX4's EKF2_REQ_GPS_H (10 s)
  about 10 s later; a receiver creeping at 0.3 m/s on the ground is refused with PX4's text
  "GPS Horizontal Pos Drift too high".
"""
from __future__ import annotations

from dataclasses import replace

import pytest

from autopilot.estimation import ekf_params
from autopilot.estimation.ekf import EkfEstimator
from autopilot.param_table import build_registry
from autopilot.params import ParamStore
from autopilot.stack_io import Arm
from sitl.lockstep import SimConfig, Simulation
from sitl.sensor_presets import PRESETS
from sitl.sensors import Sensors
from sitl.vehicle import make_vehicle


def _ground(seed: int, seconds: float, preset=None):
    """Estimator only, vehicle at rest: (time checks first passed s, fixes failing after that, max drifts)."""
    sim = Simulation(SimConfig(seed=seed))
    if preset is not None:
        sim.sensors = Sensors(preset, sim.noise, sim.cfg.home_lla)
    est = EkfEstimator(ParamStore(ekf_params.PARAMS))
    first = None
    fails = 0
    mx = [0.0, 0.0, 0.0]
    while sim.t_us < seconds * 1e6:
        f = sim.sample_sensors()
        est.update(f)
        if f.gps is not None:
            st = est.status
            if first is None and est._gps_checks_passed and not st.gps_check_fail_flags:
                first = sim.t_us * 1e-6
            elif first is not None and st.gps_check_fail_flags:
                fails += 1
            for i, v in enumerate(st.gps_drift_m_s):
                if v == v:
                    mx[i] = max(mx[i], v)
        sim.actuate((0.0,) * sim.af.n_rotors, False)
        sim.advance()
    return first, fails, mx


@pytest.mark.parametrize("seed", [1, pytest.param(2, marks=pytest.mark.slow), pytest.param(3, marks=pytest.mark.slow)])
def test_gnss_checks_pass_on_the_ground_for_5_min(seed):
    first, fails, mx = _ground(seed, 300.0)
    print(f"\nseed {seed}: GNSS checks passed at {first:.2f} s, failing fixes afterwards {fails}; max drift "
          f"horizontal {mx[0]:.3f} m/s (limit 0.1), vertical {mx[1]:.3f} m/s (limit 0.2), "
          f"speed {mx[2]:.3f} m/s (limit 0.1)")
    assert first is not None and first < 3.0            # EKF2_REQ_GPS_H = 1 s after the first fix
    assert fails == 0
    assert mx[0] < 0.1 and mx[1] < 0.2 and mx[2] < 0.1


def test_white_noise_only_receiver_fails_the_drift_check():
    old = replace(PRESETS["px4_gazebo"], gps_pos_std_h_m=0.5, gps_pos_std_v_m=0.7, gps_rw_std_h_m=0.0,
                  gps_rw_std_v_m=0.0, gps_vel_std_m_s=0.1, gps_vel_std_v_m_s=0.1)
    first, fails, mx = _ground(1, 60.0, old)
    print(f"\nwhite-noise receiver (0.5 m per fix): max horizontal drift {mx[0]:.3f} m/s, vertical {mx[1]:.3f} m/s")
    assert mx[0] > 0.1


def _time_to_prearm(params, seconds=30.0, creep=None):
    veh = make_vehicle(SimConfig(seed=5), params, truth_control=False)
    sim = veh.sim
    t_ok = None
    while sim.t_us < seconds * 1e6:
        if creep is not None:
            t = sim.t_us * 1e-6
            sim.sensors.gps_offset_ned_m = (creep * t, 0.0, 0.0)
        veh.run_for(0.1)
        if veh.status.prearm_ok and t_ok is None:
            t_ok = sim.t_us * 1e-6
    return veh, t_ok


def test_flight_stack_prearm_passes_like_px4():
    veh, t_ok = _time_to_prearm(build_registry(), 20.0)
    assert veh.status.prearm_ok, veh.status.prearm_reason
    p10 = build_registry()
    p10.set("EKF2_REQ_GPS_H", 10.0)                       # PX4's default
    veh10, t_ok10 = _time_to_prearm(p10, 30.0)
    print(f"\npre-arm passes at {t_ok:.1f} s (EKF2_REQ_GPS_H 1 s), {t_ok10:.1f} s with PX4's 10 s")
    assert t_ok < 4.0
    assert 10.0 < t_ok10 < 14.0
    assert veh10.status.prearm_ok


def test_creeping_receiver_refused_with_px4s_text():
    veh, t_ok = _time_to_prearm(build_registry(), 20.0, creep=0.3)
    st = veh.status
    print(f"\n0.3 m/s creep: pre-arm {st.prearm_ok}, reason {st.prearm_reason!r}")
    assert not st.prearm_ok and st.prearm_reason == "GPS Horizontal Pos Drift too high"
    assert veh.command(Arm()).result != 0
