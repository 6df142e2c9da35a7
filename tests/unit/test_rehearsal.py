"""Rehearsal campaign building blocks, pure (no flight): seeds -> draws, --fail / range parsing, MAVSDK -> wire
conversion, .plan round trip, the judging geometry, the Wilson interval, the record's fields, and the upload of a
mission through the vehicle's MAVLink mission protocol in process."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from autopilot.frames import ned_to_lla
from gcs_scripts.rehearsal import (RECORD_FIELDS, Conditions, FaultKind, FaultRequest, Outcome, RunRecord, draw_run,
                                   mission_from_mavsdk_items, mission_from_plan_file, parse_fault_request,
                                   parse_range, wilson_interval, write_plan_file)
from gcs_scripts.rehearsal.mission import DEFAULT_ORIGIN_LLA, mavsdk_to_wire
from gcs_scripts.rehearsal.record import polyline_distance
from sitl.world import World

WORLD = {"bounds": [0, 0, 1, 20, 12, 8], "start": [3, 6, 2.5], "goal": [9, 6, 2.5], "goal_radius": 0.5,
         "safety_radius": 0.5, "max_edge": 6.0,
         "obstacles": [{"type": "box", "min": [14, 0, 0], "max": [15, 12, 8]}]}


def _items(home, sx=3.0, sy=6.0):
    def item(e, n, alt, action="NONE", speed=3.0, fly_through=False):
        lat, lon, _ = ned_to_lla(n - sy, e - sx, 0.0, *home)
        return SimpleNamespace(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=alt, speed_m_s=speed,
                               is_fly_through=fly_through, acceptance_radius_m=float("nan"), yaw_deg=None,
                               loiter_time_s=None, vehicle_action=SimpleNamespace(name=action))
    return [item(3, 6, 2.5, "TAKEOFF"), item(9, 6, 3.0, fly_through=True), item(9, 9, 3.0, "LAND", speed=2.0)]


@pytest.fixture()
def mission():
    w = World.from_dict(WORLD)
    home = ned_to_lla(6.0, 3.0, 0.0, *DEFAULT_ORIGIN_LLA)
    return mission_from_mavsdk_items(_items(home), home, w)


def test_mavsdk_items_become_the_wire_items_mavsdk_sends(mission):
    # NAV_TAKEOFF, a speed item after every item with a speed, waypoints with hold 0 (fly-through) / 0.5 s and
    # MAVSDK's default radii 3 / 1 m, a waypoint then NAV_LAND at z = 0 for the land action; only the first current
    cmds = [(w.command, w.current) for w in mission.items]
    assert cmds == [(22, 1), (178, 0), (16, 0), (178, 0), (16, 0), (178, 0), (21, 0)]
    wp1, wp2, land = mission.items[2], mission.items[4], mission.items[6]
    assert (wp1.param1, wp1.param2, wp2.param1, wp2.param2) == (0.0, 3.0, 0.5, 1.0)
    assert land.z == 0.0 and (land.x, land.y) == (wp2.x, wp2.y)
    assert [w.param2 for w in mission.items if w.command == 178] == [3.0, 3.0, 2.0]


def test_polyline_starts_on_the_ground_and_ends_at_the_landing_point(mission):
    P = mission.polyline_enu
    assert np.allclose(P[0], (3, 6, 0)) and np.allclose(P[1], (3, 6, 2.5), atol=0.02)
    assert np.allclose(mission.land_enu, (9, 9, 0), atol=0.02) and np.allclose(P[-1], mission.land_enu)
    assert mission.length_m == pytest.approx(2.5 + math.hypot(6, 0.5) + 3 + 3, abs=0.05)


def test_plan_file_round_trip_is_exact(tmp_path, mission):
    write_plan_file(mission, str(tmp_path / "m.plan"))
    m2 = mission_from_plan_file(str(tmp_path / "m.plan"), mission.world)
    assert [w.__dict__ for w in m2.items] == [w.__dict__ for w in mission.items] or all(
        tuple(map(repr, a.__dict__.values())) == tuple(map(repr, b.__dict__.values()))
        for a, b in zip(m2.items, mission.items))
    assert m2.origin_lla == mission.origin_lla and m2.spawn_enu == mission.spawn_enu
    assert np.array_equal(m2.polyline_enu, mission.polyline_enu)


def test_a_foreign_plan_is_flown_from_its_planned_home(tmp_path, mission):
    import json
    write_plan_file(mission, str(tmp_path / "m.plan"))
    d = json.loads((tmp_path / "m.plan").read_text())
    del d["rehearsal"]
    (tmp_path / "q.plan").write_text(json.dumps(d))
    m2 = mission_from_plan_file(str(tmp_path / "q.plan"), mission.world)
    assert np.abs(m2.polyline_enu - mission.polyline_enu).max() < 1e-3
    assert m2.spawn_enu == (3.0, 6.0, 0.0)


def test_draws_are_a_function_of_the_seed_with_independent_streams():
    c = Conditions(wind_m_s=(0, 5), gust_std_m_s=(0, 1))
    a, b = draw_run(7, c, 40.0), draw_run(7, c, 40.0)
    assert a == b and draw_run(8, c, 40.0) != a
    assert 0 <= a.wind_speed_m_s <= 5 and 0 <= a.wind_from_deg < 360 and 0 <= a.gust_std_m_s <= 1
    f = draw_run(7, Conditions(wind_m_s=(0, 5), gust_std_m_s=(0, 1), fault=FaultRequest(None)), 40.0)
    # asking for a failure does not change the wind, gusts or noise of the seed
    assert (f.wind_speed_m_s, f.wind_from_deg, f.gust_std_m_s, f.sim_seed) == \
        (a.wind_speed_m_s, a.wind_from_deg, a.gust_std_m_s, a.sim_seed)
    ts = [draw_run(s, Conditions(fault=FaultRequest(None)), 40.0).fault for s in range(200)]
    assert {t.motor for t in ts} == set(range(1, 7))
    nominal = 40.0 / 3.0 + 10.0
    assert all(5.0 <= t.after_start_s <= 0.8 * nominal for t in ts)
    assert a.time_limit_s == 100.0 and draw_run(1, Conditions(time_limit_s=30.0), 40.0).time_limit_s == 30.0
    n, e, _ = a.wind_ned_m_s
    assert math.hypot(n, e) == pytest.approx(a.wind_speed_m_s)


@pytest.mark.parametrize("text, want", [
    ("motor:random@random", FaultRequest(None, FaultKind.OFF, 0.0, None)),
    ("motor:3@20", FaultRequest(3, FaultKind.OFF, 0.0, 20.0)),
    ("motor:random:partial=0.5@random", FaultRequest(None, FaultKind.PARTIAL, 0.5, None)),
    ("motor2:stuck@12.5", FaultRequest(2, FaultKind.STUCK, 0.0, 12.5)),
])
def test_fail_spec(text, want):
    assert parse_fault_request(text) == want


@pytest.mark.parametrize("text", ["motor:7@1", "motor:0@1", "motor:random", "rotor:1@2", "motor:1:partial=1.5@2",
                                  "motor:1:off=0.3@2", "motor1:2@3"])
def test_bad_fail_spec_is_one_line(text):
    with pytest.raises(ValueError) as e:
        parse_fault_request(text)
    assert "\n" not in str(e.value) and "--fail" in str(e.value)


def test_ranges():
    assert parse_range("0:5", "--wind") == (0.0, 5.0) and parse_range("3", "--wind") == (3.0, 3.0)
    for bad in ("5:0", "-1:2", "a", "1:2:3", "nan"):
        with pytest.raises(ValueError, match="--wind"):
            parse_range(bad, "--wind")


def test_polyline_distance():
    V = [(0, 0, 0), (10, 0, 0), (10, 10, 0)]
    d = polyline_distance([(5, 3, 0), (12, 5, 0), (-3, -4, 0), (10, 0, 2)], V)
    assert np.allclose(d, [3, 2, 5, 2])


def test_wilson_interval():
    assert wilson_interval(0, 0) == (0.0, 1.0)
    lo, hi = wilson_interval(20, 20)
    assert hi == 1.0 and lo == pytest.approx(0.8389, abs=1e-3)
    lo, hi = wilson_interval(10, 20)
    assert (lo, hi) == (pytest.approx(0.2993, abs=1e-3), pytest.approx(0.7007, abs=1e-3))


def test_record_has_exactly_the_issue_fields():
    r = RunRecord(3, Outcome.CRASHED, min_clearance_m=0.1234567, landing_error_m=math.nan, max_cross_track_m=math.inf)
    d = r.to_dict()
    assert tuple(d) == RECORD_FIELDS == ("seed", "outcome", "min_clearance_m", "max_cross_track_m",
                                         "landing_error_m", "flight_time_s", "energy_wh")
    assert d["outcome"] == "crashed" and d["min_clearance_m"] == 0.1235 and d["landing_error_m"] is None
    assert d["max_cross_track_m"] is None


def test_upload_goes_through_the_vehicle_mission_protocol(mission):
    from gcs_scripts.rehearsal.flight import GroundLink, _make
    spec = draw_run(1, Conditions(), mission.length_m)
    veh, gnd = _make(mission, spec)
    gnd.upload(0, mission.items)
    stored = gnd.v.mission.mission
    assert len(stored) == len(mission.items) == veh.stack.status.nav.mission_count
    assert [(it.command, it.x, it.y) for it in stored] == [(w.command, w.x, w.y) for w in mission.items]
    assert isinstance(gnd, GroundLink)
