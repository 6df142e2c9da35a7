"""Closed loop, in process, flying on the EKF with sensor noise (``truth_control=False``), judged on truth: a goto
(DO_REPOSITION, MAVSDK's goto_location) sent during the takeoff climb, at 9.5 m of a 10 m takeoff while still in
TAKEOFF, is flown at cruise speed to PX4's acceptance radius (``NAV_ACC_RAD``).

Before the fix the reference deadlocked at the target altitude above the goto's line (see
tests/unit/test_goto_during_takeoff.py): the vehicle crept at about 0.5 m/s, 2-3.5 m out, for 2.3 s and reached
2 m of the 20 m goto after 9.1 s (seed 5); a loaded e2e run stayed 16.8 m short for more than 30 s.
"""
from __future__ import annotations

import math

from autopilot.frames import ned_to_lla
from autopilot.modes.mode_table import Mode
from autopilot.stack_io import Reposition, Takeoff
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle

from tests.closed_loop.test_flight import TAKEOFF_ALT_M, _arm_when_ready, _params

GOTO_N_M = 20.0
GOTO_AT_ALT_M = 9.5
# about twice the measured values (seed 5; printed); before the fix: 9.1 s, 2.3 s slow
REACH_MAX_S = 12.0          # measured 6.2 s to NAV_ACC_RAD (truth)
SLOW_MAX_S = 0.5            # measured 0.0 s below 1 m/s farther than 3 m out after the first 1.5 s
ALT_ERR_MAX_M = 0.6         # measured 0.24 m (0.19 before the fix) from the 10 m goto altitude during the goto


def test_goto_sent_during_the_takeoff_climb_reaches_the_acceptance_radius_at_cruise_speed():
    # Given a vehicle taking off to 10 m on the EKF
    cfg = SimConfig(seed=5, sensor_preset="px4_gazebo")
    params = _params()
    veh = make_vehicle(cfg, params, truth_control=False)
    sim = veh.sim
    _arm_when_ready(veh)
    assert veh.command(Takeoff()).result == 0, "takeoff denied"
    t_end = sim.t_us + 30_000_000
    while -sim.x[2] < GOTO_AT_ALT_M and sim.t_us < t_end:
        veh.run_for(0.02)
    assert veh.status.mode == Mode.TAKEOFF, f"not in the takeoff climb: {veh.status.mode.name}"
    # When a goto 20 m north at the takeoff altitude comes at 9.5 m
    home = cfg.home_lla
    lat, lon, _ = ned_to_lla(GOTO_N_M, 0.0, 0.0, *home)
    assert veh.command(Reposition(lat, lon, home[2] + TAKEOFF_ALT_M)).result == 0, "goto denied"
    acc_rad_m = params["NAV_ACC_RAD"]
    t_s, slow_s, alt_err_m, reach_s = 0.0, 0.0, 0.0, None
    while t_s < 30.0:
        veh.run_for(0.1)
        t_s += 0.1
        truth = sim.truth_state()
        x, v = truth.pos_ned_m, truth.vel_ned_m_s
        d = math.hypot(x[0] - GOTO_N_M, x[1])
        speed = math.hypot(v[0], v[1])
        if t_s > 1.5 and d > 3.0 and speed < 1.0:
            slow_s += 0.1
        if t_s > 1.5:
            alt_err_m = max(alt_err_m, abs(-x[2] - TAKEOFF_ALT_M))
        if d < acc_rad_m:
            reach_s = t_s
            break
    print(f"\n[goto at {GOTO_AT_ALT_M} m in TAKEOFF, truth] NAV_ACC_RAD ({acc_rad_m} m) reached after {reach_s:.1f} s "
          f"(pure distance / MPC_XY_CRUISE {GOTO_N_M / params['MPC_XY_CRUISE']:.1f} s), {slow_s:.1f} s below 1 m/s "
          f"farther than 3 m out, altitude error {alt_err_m:.2f} m")
    # Then it reaches PX4's acceptance radius in a time consistent with the cruise speed, without creeping
    assert not sim.crashed, sim.crash_reason
    assert reach_s is not None, f"goto not reached: {d:.1f} m short after 30 s"
    assert reach_s <= REACH_MAX_S
    assert slow_s <= SLOW_MAX_S
    assert alt_err_m <= ALT_ERR_MAX_M
    assert veh.status.mode == Mode.HOLD
