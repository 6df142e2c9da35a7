"""Closed-loop auto-mode trajectories on the EKF (in process, controllers on the estimate), judged on the
simulator's truth: cruise through collinear fly-through waypoints, HOLD during a goto brakes within PX4's
braking distance and holds, a new goto from HOLD reaches its target.

PX4 v1.15.3 reference (recording flow3, this simulator): 90 deg fly-through turns at 3 m acceptance radius
passed at 1.4-1.8 m/s; cruise 5 m/s on the legs.
"""
from __future__ import annotations

import math

import pytest

from autopilot.control.trajectory import braking_distance
from autopilot.frames import ned_to_lla
from autopilot.mavlink.mission_protocol import MissionItem
from autopilot.modes.mode_table import Mode
from autopilot.param_table import build_registry
from autopilot.stack_io import Arm, Reposition, SetMission, SetMode, Takeoff
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle

NAN = float("nan")


def _item(seq, cfg, n, e, alt=10.0, hold_s=0.0, radius_m=3.0):
    lat, lon, _ = ned_to_lla(n, e, 0.0, *cfg.home_lla)
    return MissionItem(seq=seq, frame=3, command=16, current=int(seq == 0), autocontinue=1, param1=hold_s,
                       param2=radius_m, param3=0.0, param4=NAN, x=int(round(lat * 1e7)), y=int(round(lon * 1e7)),
                       z=alt, mission_type=0)


def _hspeed(sim):
    v = sim.dyn.vel_ned(sim.x)
    return math.hypot(v[0], v[1])


@pytest.fixture(scope="module")
def collinear_mission():
    # Given five fly-through waypoints 20 m apart on a line north, 10 m up (MAVSDK's 3 m radius, no hold)
    cfg = SimConfig(seed=7)
    p = build_registry()
    veh = make_vehicle(cfg, p, truth_control=False)
    veh.run_for(6.0)
    wps = [(20.0 * (i + 1), 0.0) for i in range(5)]
    items = tuple(_item(i, cfg, n, e) for i, (n, e) in enumerate(wps))
    assert veh.command(SetMission(items, 1)).result == 0
    assert veh.command(Arm()).result == 0
    assert veh.command(SetMode(Mode.MISSION)).result == 0
    # When it is flown to the end
    sim, track = veh.sim, []
    for _ in range(int(90 / 0.02)):
        veh.run_for(0.02)
        track.append((sim.x[0], sim.x[1], _hspeed(sim)))
        if veh.status.nav.mission_state == 5 and _hspeed(sim) < 0.1:
            break
    return p, wps, track, veh


def test_collinear_waypoints_are_flown_at_cruise_speed(collinear_mission):
    p, wps, track, veh = collinear_mission
    cruise = p["MPC_XY_CRUISE"]
    mins = []
    for w in wps[1:4]:                       # the middle waypoints
        near = [s for n, e, s in track if math.hypot(n - w[0], e - w[1]) < 3.0]
        mins.append(min(near))
    last = wps[-1]
    print(f"\n[collinear] min speed within 3 m of the middle waypoints {[round(m, 2) for m in mins]} m/s "
          f"(cruise {cruise}); final stop {math.hypot(track[-1][0] - last[0], track[-1][1] - last[1]):.2f} m "
          f"from the last")
    # Then the speed holds >= 0.9 cruise through them (was 3.1 m/s before PX4's smoothing)
    assert min(mins) >= 0.9 * cruise
    # and the mission stops at the last waypoint
    assert veh.status.nav.mission_state == 5
    assert math.hypot(track[-1][0] - last[0], track[-1][1] - last[1]) < 0.5      # PX4: loiters on it


@pytest.fixture(scope="module")
def goto_hold_goto():
    # Given a vehicle hovering at 10 m
    cfg = SimConfig(seed=9)
    p = build_registry()
    p.set("MIS_TAKEOFF_ALT", 10.0)
    veh = make_vehicle(cfg, p, truth_control=False)
    sim, home = veh.sim, cfg.home_lla
    veh.run_for(6.0)
    assert veh.command(Arm()).result == 0 and veh.command(Takeoff()).result == 0
    for _ in range(400):
        veh.run_for(0.1)
        if veh.status.mode == Mode.HOLD and abs(sim.x[2] + 10.0) < 0.3:
            break
    veh.run_for(3.0)
    # When it is sent 100 m north and HOLD is commanded 3 s later
    lat, lon, _ = ned_to_lla(sim.x[0] + 100.0, sim.x[1], 0.0, *home)
    assert veh.command(Reposition(lat, lon, home[2] + 10.0, NAN)).result == 0
    veh.run_for(3.0)
    speed = _hspeed(sim)
    at_hold = (sim.x[0], sim.x[1])
    assert veh.command(SetMode(Mode.HOLD)).result == 0
    path = []
    for _ in range(150):                      # 15 s
        veh.run_for(0.1)
        path.append((sim.x[0], sim.x[1], _hspeed(sim)))
    # and then sent 30 m east from HOLD
    tgt = (sim.x[0], sim.x[1] + 30.0)
    lat, lon, _ = ned_to_lla(tgt[0], tgt[1], 0.0, *home)
    assert veh.command(Reposition(lat, lon, home[2] + 10.0, NAN)).result == 0
    t_goto = 0.0
    while t_goto < 30.0 and math.hypot(sim.x[0] - tgt[0], sim.x[1] - tgt[1]) >= 1.0:
        veh.run_for(0.1)
        t_goto += 0.1
    miss = math.hypot(sim.x[0] - tgt[0], sim.x[1] - tgt[1])
    return p, speed, at_hold, path, miss, t_goto, veh


def test_hold_during_a_goto_brakes_within_the_braking_distance_and_holds(goto_hold_goto):
    p, speed, at_hold, path, _, _, veh = goto_hold_goto
    a, j = p["MPC_ACC_HOR"], p["MPC_JERK_AUTO"]
    allowed = braking_distance(speed, j, a, 0.6 * j)          # v^2 / 2a + 0.6 v (PX4 calculate_breaking_stop)
    stop = next(i for i, (_, _, s) in enumerate(path) if s < 0.2)
    stop_pt = path[stop][:2]
    travelled = math.hypot(stop_pt[0] - at_hold[0], stop_pt[1] - at_hold[1])
    furthest = max(math.hypot(n - at_hold[0], e - at_hold[1]) for n, e, _ in path)
    held = path[-100:]                                        # the last 10 s
    drift = max(math.hypot(n - held[0][0], e - held[0][1]) for n, e, _ in held)
    print(f"\n[goto+hold] {speed:.2f} m/s at HOLD: stopped {travelled:.2f} m on (furthest {furthest:.2f} m; "
          f"PX4 braking distance {allowed:.2f} m, v^2/2a {speed * speed / (2 * a):.2f} m), "
          f"held within {drift:.2f} m for 10 s")
    # Then it stops within the braking distance (+1 m: the stack brakes on its estimate, judged here on truth) and stays within 1 m for 10 s
    assert speed > 4.0
    assert furthest <= allowed + 1.0
    assert drift <= 1.0
    assert veh.status.mode == Mode.HOLD


def test_a_new_goto_from_hold_reaches_its_target(goto_hold_goto):
    *_, miss, t_goto, veh = goto_hold_goto
    print(f"\n[goto from HOLD] within {miss:.2f} m of the target after {t_goto:.1f} s")
    assert miss < 1.0
    assert not veh.sim.crashed
