"""ORBIT geometry and Follow Me geometry (pure), and a closed-loop orbit and follow judged on the simulator's truth."""
import math

import pytest

from autopilot.frames import ned_to_lla
from autopilot.modes.mode_table import Mode, custom_mode, mode_from_custom
from autopilot.modes.navigator.follow import TargetReport, filter_target, follow_point
from autopilot.modes.navigator.orbit import orbit_setpoint, sanitize
from autopilot.param_table import build_registry
from autopilot.stack_io import Arm, FollowTarget, Orbit, SetMode, Takeoff
from sitl.lockstep import SimConfig
from sitl.vehicle import make_vehicle


@pytest.mark.parametrize("angle_deg", range(0, 360, 30))
@pytest.mark.parametrize("speed", [3.0, -2.0])
def test_orbit_setpoint_is_on_the_circle_at_the_commanded_speed(angle_deg, speed):
    # Given a centre, radius and speed, When the setpoint is taken at an angle
    c, r = (5.0, -3.0), 10.0
    p, v, a = orbit_setpoint(c, r, speed, math.radians(angle_deg))
    # Then it lies on the circle, moves tangentially at the speed, and accelerates v^2/r towards the centre
    assert math.isclose(math.hypot(p[0] - c[0], p[1] - c[1]), r, rel_tol=1e-12)
    assert math.isclose(math.hypot(*v), abs(speed), rel_tol=1e-12)
    assert abs((p[0] - c[0]) * v[0] + (p[1] - c[1]) * v[1]) < 1e-9
    assert math.isclose(math.hypot(*a), speed * speed / r, rel_tol=1e-12)
    assert (p[0] - c[0]) * a[0] + (p[1] - c[1]) * a[1] < 0
    # positive speed is clockwise seen from above: north of the centre it moves east
    if angle_deg == 0:
        assert (v[1] > 0) == (speed > 0)


def test_orbit_limits_as_px4():
    assert sanitize(0.2, 1.0, 1000.0, 12.0, 3.0) == (1.0, 1.0)              # radius at least 1 m
    assert sanitize(5000.0, 1.0, 1000.0, 12.0, 3.0)[0] == 1000.0            # MC_ORBIT_RAD_MAX
    r, v = sanitize(10.0, -20.0, 1000.0, 12.0, 3.0)                          # centripetal limit v^2 <= a r
    assert r == 10.0 and math.isclose(v, -math.sqrt(30.0))


def test_orbit_is_posctl_sub_mode_1():
    assert custom_mode(Mode.ORBIT) == (3 << 16) | (1 << 24)
    assert mode_from_custom((3 << 16) | (1 << 24)) is Mode.ORBIT
    assert mode_from_custom(3 << 16) is Mode.POSCTL
    assert custom_mode(Mode.FOLLOW_ME) == (4 << 16) | (8 << 24)


def test_follow_point_and_filter():
    # behind a target driving north (follow angle 180 deg): south of it
    p = follow_point((10.0, 0.0, 0.0), math.radians(0 + 180), 8.0, -8.0)
    assert math.isclose(p[0], 2.0, abs_tol=1e-9) and abs(p[1]) < 1e-9 and p[2] == -8.0
    # responsiveness 0: the report as it is; 1: the old estimate carried forward by its velocity
    rep = TargetReport(1_000_000, (10.0, 0.0, 0.0), (2.0, 0.0, 0.0))
    assert filter_target((0.0, 0.0, 0.0), (2.0, 0.0, 0.0), 0, rep, 0.0)[0] == (10.0, 0.0, 0.0)
    assert filter_target((0.0, 0.0, 0.0), (2.0, 0.0, 0.0), 0, rep, 1.0)[0] == (2.0, 0.0, 0.0)


def _airborne(alt_m=10.0, seed=2):
    params = build_registry({"MIS_TAKEOFF_ALT": alt_m})
    veh = make_vehicle(SimConfig(seed=seed), params, truth_control=False)
    for _ in range(250 * 6):
        veh.tick()
    assert veh.command(Arm()).result == 0 and veh.command(Takeoff()).result == 0
    for _ in range(250 * 14):
        veh.tick()
    return veh, params


def test_closed_loop_orbit_stays_on_the_circle():
    # Given a vehicle hovering at 10 m on its EKF
    veh, _ = _airborne()
    home = veh.sim.cfg.home_lla
    lat, lon, _ = ned_to_lla(5.0, 0.0, 0.0, *home)
    # When DO_ORBIT: radius 10 m clockwise, 3 m/s, centre 5 m north of home, 12 m above the ground
    r = veh.command(Orbit(10.0, 3.0, 0, lat, lon, home[2] + 12.0))
    assert r.result == 0 and veh.stack.status.mode == Mode.ORBIT
    errs, speeds, status = [], [], None
    for k in range(250 * 45):
        st = veh.tick()
        if k > 250 * 15:
            x = veh.sim.x
            errs.append(abs(math.hypot(x[0] - 5.0, x[1]) - 10.0))
            speeds.append(math.hypot(x[3], x[4]))
            status = st.orbit
    # Then on ground truth it stays within 1 m of the circle, at the commanded speed, reporting the orbit
    assert max(errs) < 1.0, max(errs)
    assert abs(sum(speeds) / len(speeds) - 3.0) < 0.3
    assert status is not None and status.radius_m == 10.0 and math.isclose(status.lat_deg, lat, abs_tol=1e-7)


def test_orbit_refused_on_the_ground():
    params = build_registry()
    veh = make_vehicle(SimConfig(seed=2), params, truth_control=False)
    for _ in range(250 * 6):
        veh.tick()
    assert veh.command(Orbit(10.0, 2.0)).result != 0


def test_closed_loop_follow_me_keeps_the_distance():
    # Given a vehicle hovering at 10 m, FLW_TGT_DST 8 m behind, FLW_TGT_HT 10 m
    veh, params = _airborne(10.0, seed=4)
    params.set("FLW_TGT_DST", 8.0)
    params.set("FLW_TGT_HT", 10.0)
    home = veh.sim.cfg.home_lla
    assert veh.command(SetMode(Mode.FOLLOW_ME)).result == 0
    # When a target drives east at 2 m/s from 8 m east of the vehicle, reported once a second (MAVSDK's rate)
    dists = []
    for k in range(250 * 50):
        t = k / 250
        if k % 250 == 0:
            lat, lon, alt = ned_to_lla(0.0, 8.0 + 2.0 * t, 0.0, *home)
            veh.command(FollowTarget(lat, lon, alt, (0.0, 2.0, 0.0)))
        veh.tick()
        if t > 25:
            x = veh.sim.x
            dists.append(math.hypot(x[0] - 0.0, x[1] - (8.0 + 2.0 * t)))
    # Then it follows within the configured distance +- 2 m (ground truth)
    assert dists and max(abs(d - 8.0) for d in dists) < 2.0, (min(dists), max(dists))
