"""Unit tests of RTL's destination choice and return altitude (PX4 v1.15 ``RTL::findRtlDestination`` and
``RTL::computeReturnAltitude``), and of the RTL mode's phases with a rally point."""
import math

import pytest

from autopilot.frames import ned_to_lla
from autopilot.mav_enums import MavCmd, MavFrame
from autopilot.mavlink.mission_protocol import MissionItem
from autopilot.modes.home import Home
from autopilot.modes.mode_table import Mode
from autopilot.modes.navigator import Navigator, RtlPhase
from autopilot.modes.navigator.rtl_destination import (DestinationKind, RtlType, choose_destination,
                                                       rally_points_ned, return_height_m)
from autopilot.param_table import build_registry

ORIGIN = (47.397742, 8.545594, 488.0)
HOME = Home(*ORIGIN, (0.0, 0.0, 0.0), 0.3)


def _rally(n, e, rel_alt=0.0, seq=0, frame=MavFrame.GLOBAL_RELATIVE_ALT_INT):
    lat, lon, _ = ned_to_lla(n, e, 0.0, *ORIGIN)
    return MissionItem(seq=seq, frame=frame, command=MavCmd.NAV_RALLY_POINT, x=round(lat * 1e7), y=round(lon * 1e7),
                       z=rel_alt, mission_type=2)


def _h(dist, height, ret=60.0, cone=45.0, min_dist=10.0, acc=2.0):
    return return_height_m(dist, height, ret, cone, min_dist, acc)


# ----------------------------------------------------------------------------- return altitude
@pytest.mark.parametrize("dist, height, expected", [
    (50.0, 10.0, 60.0),      # beyond RTL_MIN_DIST: RTL_RETURN_ALT
    (25.0, 10.0, 60.0),      # 25 m > RTL_MIN_DIST 10 m: PX4 v1.15 climbs to RTL_RETURN_ALT too
    (7.07, 10.0, 10.0),      # flow 3 of the PX4 recording: cone 7.07 m < current 10 m -> stay at 10 m
    (8.0, 3.0, 8.0),         # cone 8 m above 3 m: climb to the cone
    (3.0, 1.0, 4.0),         # cone 3 m, but at least 2 x NAV_ACC_RAD outside the acceptance radius
    (1.0, 0.5, 2.0),         # inside NAV_ACC_RAD: 2 x distance
    (50.0, 80.0, 80.0),      # above RTL_RETURN_ALT: return at the current altitude
    (5.0, 70.0, 70.0),
])
def test_return_height_with_the_default_cone(dist, height, expected):
    assert _h(dist, height) == pytest.approx(expected, abs=1e-6)


def test_cone_limits_the_climb_within_rtl_min_dist():
    # Given RTL_MIN_DIST 30 m, When the vehicle is 25 m from home at 10 m, Then a 45 deg cone gives 25 m, not 60 m
    assert _h(25.0, 10.0, min_dist=30.0) == pytest.approx(25.0)
    # a wider cone (65 deg) lets it return lower: 25 / tan(65 deg) = 11.66 m
    assert _h(25.0, 10.0, cone=65.0, min_dist=30.0) == pytest.approx(25.0 / math.tan(math.radians(65.0)))
    # 25 deg: the cone is higher than RTL_RETURN_ALT at 30 m away, so RTL_RETURN_ALT caps it
    assert _h(29.0, 10.0, cone=25.0, min_dist=30.0, ret=40.0) == pytest.approx(40.0)


def test_no_cone_always_climbs_to_the_return_altitude():
    assert _h(3.0, 5.0, cone=0.0) == 60.0
    assert _h(3.0, 75.0, cone=0.0) == 75.0


def test_cone_90_is_clamped_to_89_degrees():
    # 9 m away: 9 / tan(89 deg) = 0.16 m, raised to 2 x NAV_ACC_RAD = 4 m, current altitude 2 m
    assert _h(9.0, 2.0, cone=90.0) == pytest.approx(4.0)


# ----------------------------------------------------------------------------- destination choice
def test_rally_points_are_placed_in_the_local_frame():
    pts = rally_points_ned([_rally(30.0, 40.0, 5.0, 0), _rally(-10.0, 0.0, 0.0, 1, frame=MavFrame.GLOBAL_INT)],
                           ORIGIN, HOME)
    (i0, a), (i1, b) = pts
    assert i0 == 0 and a == pytest.approx((30.0, 40.0, -5.0), abs=0.02)
    assert i1 == 1 and b == pytest.approx((-10.0, 0.0, 488.0), abs=0.02)     # AMSL 0 m: 488 m below the origin


@pytest.mark.parametrize("rtl_type", [RtlType.HOME_OR_RALLY, RtlType.CLOSEST])
def test_closest_of_home_and_rally(rtl_type):
    rally = [(0, (40.0, 0.0, 0.0)), (1, (100.0, 0.0, 0.0))]
    # nearer the first rally point than home: go there
    c = choose_destination((45.0, 0.0, -10.0), HOME, rally, rtl_type)
    assert c.destination.kind is DestinationKind.RALLY and c.destination.rally_index == 0
    assert math.isnan(c.destination.yaw_rad) and c.texts == ()
    # nearer home: home, with its heading
    c = choose_destination((15.0, 0.0, -10.0), HOME, rally, rtl_type)
    assert c.destination.kind is DestinationKind.HOME and c.destination.yaw_rad == 0.3
    # a rally point must be 2 m closer than home (PX4's MIN_DIST_THRESHOLD)
    c = choose_destination((20.5, 0.0, -10.0), HOME, rally, rtl_type)
    assert c.destination.kind is DestinationKind.HOME
    c = choose_destination((21.5, 0.0, -10.0), HOME, rally, rtl_type)
    assert c.destination.kind is DestinationKind.RALLY


def test_type_1_prefers_a_rally_point_over_a_closer_home():
    rally = [(0, (100.0, 0.0, 0.0))]
    c = choose_destination((5.0, 0.0, -10.0), HOME, rally, RtlType.LANDING_OR_RALLY)
    assert c.destination.kind is DestinationKind.RALLY
    c = choose_destination((5.0, 0.0, -10.0), HOME, [], RtlType.LANDING_OR_RALLY)
    assert c.destination.kind is DestinationKind.HOME


def test_type_2_ignores_rally_points_and_says_the_mission_path_is_not_supported():
    rally = [(0, (40.0, 0.0, 0.0))]
    c = choose_destination((45.0, 0.0, -10.0), HOME, rally, RtlType.MISSION_PATH, has_mission=False)
    assert c.destination.kind is DestinationKind.HOME and c.texts == ()
    c = choose_destination((45.0, 0.0, -10.0), HOME, rally, RtlType.MISSION_PATH, has_mission=True)
    assert c.destination.kind is DestinationKind.HOME and "not supported" in c.texts[0]


def test_mission_landing_is_announced_as_not_supported():
    c = choose_destination((45.0, 0.0, -10.0), HOME, [], RtlType.CLOSEST, mission_has_landing=True)
    assert c.destination.kind is DestinationKind.HOME and "mission landing not supported" in c.texts[0]
    c = choose_destination((45.0, 0.0, -10.0), HOME, [], RtlType.HOME_OR_RALLY, mission_has_landing=True)
    assert c.texts == ()


# ----------------------------------------------------------------------------- the mode
def _nav(**params):
    return Navigator(build_registry(params))


def _step(nav, pos, t_us=8000):
    return nav.update(t_us, 0.008, pos, (0.0, 0.0, 0.0), 0.0, False, HOME, ORIGIN)


def test_rtl_near_home_returns_at_the_cone_altitude_and_announces_it():
    nav = _nav(RTL_MIN_DIST=30.0)
    nav.enter(Mode.RTL, (25.0, 0.0, -10.0), (0.0, 0.0, 0.0), 0.0, False, 0, HOME)
    out = _step(nav, (25.0, 0.0, -10.0))
    assert nav.rtl.rtl_alt == pytest.approx(25.0)
    assert nav.phase is RtlPhase.CLIMB_GO and nav.target == pytest.approx((25.0, 0.0, -25.0))
    h = math.ceil(nav.rtl.rtl_alt)                               # PX4 prints ceil(); 25 / tan(45 deg) is 25 + 4e-15
    assert out.texts == [f"RTL: start return at {math.ceil(488.0 + nav.rtl.rtl_alt)} m ({h} m above destination)"]


def test_rtl_goes_to_the_closer_rally_point_and_lands_there():
    nav = _nav(RTL_DESCEND_ALT=5.0)
    nav.set_rally([_rally(30.0, 0.0)], 1)
    nav.enter(Mode.RTL, (39.0, 0.0, -10.0), (0.0, 0.0, 0.0), 0.0, False, 0, HOME)
    out = _step(nav, (39.0, 0.0, -10.0))
    assert nav.rtl.destination.kind is DestinationKind.RALLY
    assert nav.rtl.rtl_alt == pytest.approx(10.0)                # 9 m away: cone 9 m < current 10 m
    assert out.texts[0].endswith("(10 m above destination)")
    # climb target is here; over the rally point the RETURN leg, then DESCEND to RTL_DESCEND_ALT above it
    _step(nav, (39.0, 0.0, -10.0))
    assert nav.phase is RtlPhase.RETURN and nav.target[:2] == pytest.approx((30.0, 0.0), abs=0.02)
    _step(nav, (30.0, 0.0, -10.0))
    assert nav.phase is RtlPhase.DESCEND and nav.target[2] == pytest.approx(-5.0, abs=0.02)
    _step(nav, (30.0, 0.0, -5.0))
    assert nav.phase is RtlPhase.LOITER
    out = _step(nav, (30.0, 0.0, -5.0), 20000)
    assert nav.phase is RtlPhase.LAND and out.land and out.texts == ["RTL: land at destination"]
    assert out.pos_sp[:2] == pytest.approx((30.0, 0.0), abs=0.02)


def test_rtl_takes_the_home_heading_over_home():
    nav = _nav()
    nav.enter(Mode.RTL, (1.5, 0.0, -5.0), (0.0, 0.0, 0.0), 1.2, False, 0, HOME)
    _step(nav, (1.5, 0.0, -5.0))
    _step(nav, (1.5, 0.0, -5.0))
    assert nav.phase is RtlPhase.RETURN and nav.ctx.yaw_sp == pytest.approx(0.3)    # within RTL_MIN_DIST
    _step(nav, (0.0, 0.0, -5.0))
    out = _step(nav, (0.0, 0.0, -5.0))
    assert nav.phase is RtlPhase.LOITER or nav.phase is RtlPhase.LAND
    assert out.yaw_sp == pytest.approx(0.3)
