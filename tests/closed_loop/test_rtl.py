"""Closed-loop RTL flights, in process (controllers on the true state, sensor noise on), judged on the
simulator's truth:

* 25 m from home at 10 m with RTL_MIN_DIST 30 m: the RTL_CONE_ANG cone (45 deg) sets the return altitude
  to 25 m, so the vehicle climbs to about 25 m and never towards RTL_RETURN_ALT (60 m);
* a rally point closer than home: RTL lands at the rally point, within 1 m (truth), not at home.
"""
from __future__ import annotations

import math

from autopilot.frames import ned_to_lla
from autopilot.mav_enums import MavCmd, MavFrame
from autopilot.mavlink.mission_protocol import MissionItem
from autopilot.modes.mode_table import Mode
from autopilot.stack_io import Reposition, ReturnToLaunch, SetRally
from sitl.lockstep import SimConfig

from tests.closed_loop.test_flight import TAKEOFF_ALT_M, _params, takeoff_and_settle


def _goto(veh, home, n, e, alt_rel, max_s=30.0):
    lat, lon, _ = ned_to_lla(n, e, 0.0, *home)
    assert veh.command(Reposition(lat, lon, home[2] + alt_rel)).result == 0
    sim = veh.sim
    t_end = sim.t_us + int(max_s * 1e6)
    while sim.t_us < t_end:
        veh.run_for(0.2)
        if math.hypot(sim.x[0] - n, sim.x[1] - e) < 0.3 and abs(-sim.x[2] - alt_rel) < 0.3:
            break
    veh.run_for(1.0)


def _rtl_until_disarmed(veh, max_s=120.0):
    """RTL, then sample the truth (n, e, altitude above home) until disarmed; returns the samples."""
    assert veh.command(ReturnToLaunch()).result == 0
    sim, track = veh.sim, []
    t_end = sim.t_us + int(max_s * 1e6)
    while sim.t_us < t_end and veh.status.armed:
        veh.run_for(0.1)
        track.append((sim.x[0], sim.x[1], -sim.x[2]))
    assert not veh.status.armed, "still armed after RTL"
    assert not sim.crashed, sim.crash_reason
    return track


def test_rtl_25m_from_home_at_10m_climbs_only_to_the_cone():
    cfg = SimConfig(seed=21, sensor_preset="px4_gazebo")
    veh = takeoff_and_settle(cfg, _params(RTL_MIN_DIST=30.0), settle_s=1.0)
    _goto(veh, cfg.home_lla, 25.0, 0.0, TAKEOFF_ALT_M)
    track = _rtl_until_disarmed(veh)
    top = max(a for _, _, a in track)
    print(f"\nRTL from 25 m at 10 m (RTL_MIN_DIST 30, cone 45 deg): highest {top:.2f} m")
    assert 24.0 <= top <= 26.5, top                      # the cone's 25 m, nowhere near RTL_RETURN_ALT 60 m
    n, e, _ = track[-1]
    assert math.hypot(n, e) < 1.0


def test_rtl_lands_at_a_rally_point_closer_than_home():
    cfg = SimConfig(seed=22, sensor_preset="px4_gazebo")
    veh = takeoff_and_settle(cfg, _params(RTL_RETURN_ALT=15.0, RTL_DESCEND_ALT=10.0), settle_s=1.0)
    home = cfg.home_lla
    lat, lon, _ = ned_to_lla(30.0, 10.0, 0.0, *home)
    rally = MissionItem(seq=0, frame=MavFrame.GLOBAL_RELATIVE_ALT_INT, command=MavCmd.NAV_RALLY_POINT,
                        x=round(lat * 1e7), y=round(lon * 1e7), z=0.0, mission_type=2)
    assert veh.command(SetRally((rally,), 1)).result == 0
    _goto(veh, home, 35.0, 0.0, TAKEOFF_ALT_M)
    track = _rtl_until_disarmed(veh)
    n, e, _ = track[-1]
    miss = math.hypot(n - 30.0, e - 10.0)
    top = max(a for _, _, a in track)
    print(f"\nRTL with a rally point 11 m away (home 35 m): landed {miss:.2f} m from it, highest {top:.2f} m")
    assert miss <= 1.0, (n, e)
    assert veh.status.mode != Mode.RTL or veh.status.landed
