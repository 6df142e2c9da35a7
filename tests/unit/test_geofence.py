"""autopilot.modes.geofence: fence geometry from fence items, the home cylinder, the braking-distance prediction."""
import math

import pytest

from autopilot.control.traj_math import braking_distance

from autopilot.frames import ned_to_lla
from autopilot.mavlink.mission_protocol import ACCEPTED, INVALID_PARAM1, MissionItem, validate_item
from autopilot.modes.geofence import (PREDICT_MARGIN_M, CLEAR, FenceArea, FenceKind, Geofence, Violation, areas_from_items,
                                      braking_distance_m, point_in_polygon)
from autopilot.param_table import build_registry

ORIGIN = (47.397742, 8.545594, 488.0)
SQUARE = ((-20.0, -20.0), (20.0, -20.0), (20.0, 20.0), (-20.0, 20.0))


def _item(seq, cmd, p1, n, e):
    lat, lon, _ = ned_to_lla(n, e, 0.0, *ORIGIN)
    return MissionItem(seq, 0, cmd, 0, 1, p1, 0.0, 0.0, 0.0, int(round(lat * 1e7)), int(round(lon * 1e7)), 0.0,
                       mission_type=1)


def _polygon(cmd, pts, first=0):
    return [_item(first + i, cmd, float(len(pts)), n, e) for i, (n, e) in enumerate(pts)]


def _fence(items, **params):
    gf = Geofence(build_registry(params))
    gf.set_plan(items, 1)
    return gf


# ----------------------------------------------------------------------------- geometry
@pytest.mark.parametrize("pt, inside", [((0.0, 0.0), True), ((19.9, 19.9), True), ((20.1, 0.0), False),
                                        ((0.0, -20.1), False), ((-30.0, 5.0), False), ((5.0, 100.0), False)])
def test_point_in_a_square(pt, inside):
    assert point_in_polygon(pt[0], pt[1], SQUARE) is inside


def test_point_in_a_concave_polygon():
    # Given an L shape (the notch north-east is outside)
    ell = ((0.0, 0.0), (20.0, 0.0), (20.0, 10.0), (10.0, 10.0), (10.0, 20.0), (0.0, 20.0))
    assert point_in_polygon(5.0, 5.0, ell) and point_in_polygon(15.0, 5.0, ell) and point_in_polygon(5.0, 15.0, ell)
    assert not point_in_polygon(15.0, 15.0, ell)


def test_degenerate_polygons_contain_nothing():
    assert not point_in_polygon(0.0, 0.0, ())
    assert not point_in_polygon(0.0, 0.0, ((1.0, 1.0), (-1.0, 1.0)))


@pytest.mark.parametrize("kind, d, allowed", [(FenceKind.CIRCLE_INCLUSION, 4.9, True),
                                              (FenceKind.CIRCLE_INCLUSION, 5.1, False),
                                              (FenceKind.CIRCLE_EXCLUSION, 4.9, False),
                                              (FenceKind.CIRCLE_EXCLUSION, 5.1, True)])
def test_circles_inclusion_and_exclusion(kind, d, allowed):
    a = FenceArea(kind, 0, center_ne_m=(30.0, 0.0), radius_m=5.0)
    assert a.allows(30.0 + d * math.cos(1.0), d * math.sin(1.0)) is allowed


@pytest.mark.parametrize("kind", [FenceKind.CIRCLE_INCLUSION, FenceKind.CIRCLE_EXCLUSION])
def test_a_radius_zero_circle_never_breaches(kind):
    a = FenceArea(kind, 0, center_ne_m=(0.0, 0.0), radius_m=0.0)
    assert all(a.allows(n, e) for n, e in ((0.0, 0.0), (0.001, 0.0), (100.0, -50.0)))


def test_areas_from_items_take_the_vertex_count_from_the_items():
    # Given a 4-vertex inclusion square, a 3-vertex exclusion triangle, a return point and an exclusion circle
    items = (_polygon(5001, SQUARE) + _polygon(5002, [(0.0, 0.0), (5.0, 0.0), (0.0, 5.0)], 4)
             + [_item(7, 5000, 0.0, 1.0, 1.0), _item(8, 5004, 3.0, -10.0, -10.0)])
    areas = areas_from_items(items, ORIGIN)
    # Then three areas in plan order, projected to within a few cm of the planned NED points
    assert [a.kind for a in areas] == [FenceKind.POLYGON_INCLUSION, FenceKind.POLYGON_EXCLUSION,
                                       FenceKind.CIRCLE_EXCLUSION]
    assert [a.seq for a in areas] == [0, 4, 8]
    for (n, e), (pn, pe) in zip(areas[0].vertices_ne_m, SQUARE):
        assert abs(n - pn) < 0.02 and abs(e - pe) < 0.02
    assert areas[2].radius_m == 3.0 and abs(areas[2].center_ne_m[0] + 10.0) < 0.02


def test_a_polygon_running_past_the_plan_is_dropped():
    items = _polygon(5001, SQUARE)[:3]        # says 4 vertices, 3 present
    assert areas_from_items(items, ORIGIN) == ()


def test_the_upload_accepts_a_radius_zero_circle_and_refuses_a_negative_one():
    assert validate_item(_item(0, 5003, 0.0, 0.0, 0.0), 1) == ACCEPTED
    assert validate_item(_item(0, 5004, 0.0, 0.0, 0.0), 1) == ACCEPTED
    assert validate_item(_item(0, 5004, float("nan"), 0.0, 0.0), 1) == ACCEPTED
    assert validate_item(_item(0, 5004, -1.0, 0.0, 0.0), 1) == INVALID_PARAM1


# ----------------------------------------------------------------------------- breach check
def test_inclusion_square_and_exclusion_circle():
    # Given the MAVSDK example's shape: an inclusion square, an exclusion circle, a radius-0 placeholder circle
    gf = _fence(_polygon(5001, SQUARE) + [_item(4, 5004, 5.0, 10.0, 0.0), _item(5, 5003, 0.0, 0.0, 0.0)])
    at = lambda n, e: gf.check((n, e, -10.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), ORIGIN)  # noqa: E731
    # Then inside the square and outside the circle is fine, the rest breaches with the right violation
    assert not at(0.0, 0.0).triggered
    assert at(10.0, 2.0).violation is Violation.INSIDE_EXCLUSION and at(10.0, 2.0).breached
    assert at(25.0, 0.0).violation is Violation.OUTSIDE_INCLUSION
    assert at(25.0, 0.0).prearm_reason == "outside a geofence inclusion area"
    assert at(10.0, 2.0).text == "Geofence violation: approaching or outside geofence"


def test_the_home_cylinder():
    gf = _fence((), GF_MAX_HOR_DIST=30.0, GF_MAX_VER_DIST=20.0)
    home = (1.0, 1.0, 0.0)
    ok = gf.check((25.0, 1.0, -15.0), (0.0, 0.0, 0.0), home, ORIGIN)
    far = gf.check((32.0, 1.0, -15.0), (0.0, 0.0, 0.0), home, ORIGIN)
    high = gf.check((1.0, 1.0, -21.0), (0.0, 0.0, 0.0), home, ORIGIN)
    assert not ok.triggered
    assert far.violation is Violation.MAX_HOR_DIST
    assert high.violation is Violation.MAX_VER_DIST
    assert high.text == "Geofence violation: exceeding maximum altitude above Home"
    # without a home the cylinder is not checked
    assert gf.check((32.0, 1.0, -15.0), (0.0, 0.0, 0.0), None, ORIGIN) is CLEAR


def test_nothing_configured_is_clear_and_cheap():
    gf = Geofence(build_registry())
    assert gf.check((1e4, 0.0, -500.0), (10.0, 0.0, 0.0), (0.0, 0.0, 0.0), ORIGIN) is CLEAR


def test_areas_wait_for_an_origin():
    gf = _fence(_polygon(5001, SQUARE))
    assert gf.check((100.0, 0.0, -10.0), (0.0, 0.0, 0.0), None, None) is CLEAR
    assert gf.check((100.0, 0.0, -10.0), (0.0, 0.0, 0.0), None, ORIGIN).breached


# ----------------------------------------------------------------------------- prediction
def test_braking_distance_jerk_limited():
    # v > a^2/j: v^2/(2a) + v a/(2j); below: v sqrt(v/j); no jerk limit: v^2/(2a)
    assert braking_distance_m(5.0, 3.0, 4.0) == pytest.approx(25 / 6 + 5 * 3 / 8)
    assert braking_distance_m(1.0, 3.0, 4.0) == pytest.approx(1.0 * math.sqrt(1 / 4))
    assert braking_distance_m(-5.0, 3.0, math.inf) == pytest.approx(25 / 6)
    assert braking_distance_m(0.0, 3.0, 4.0) == 0.0
    # continuous at v = a^2/j
    v = 9.0 / 4.0
    assert braking_distance_m(v - 1e-9, 3.0, 4.0) == pytest.approx(braking_distance_m(v + 1e-9, 3.0, 4.0))


def test_prediction_fires_before_the_boundary():
    # Given an exclusion circle of 5 m at 30 m north and GF_PREDICT on
    items = [_item(0, 5004, 5.0, 30.0, 0.0)]
    gf = _fence(items, MPC_ACC_HOR=3.0, MPC_JERK_AUTO=4.0)
    d = braking_distance(5.0, 4.0, 3.0, 0.6 * 4.0) + PREDICT_MARGIN_M   # the HOLD's stop point + margin
    # When the vehicle flies north at 5 m/s, Then a breach is predicted once the stop point reaches the circle
    before = gf.check((25.0 - d - 0.1, 0.0, -10.0), (5.0, 0.0, 0.0), None, ORIGIN)
    after = gf.check((25.0 - d + 0.1, 0.0, -10.0), (5.0, 0.0, 0.0), None, ORIGIN)
    assert not before.triggered
    assert after.predicted and not after.breached and after.rising
    assert after.test_point_ned_m[0] == pytest.approx(25.1, abs=0.05)
    # flying away from it, or with the prediction off, the same point is fine
    assert not gf.check((25.0 - d + 0.1, 0.0, -10.0), (-5.0, 0.0, 0.0), None, ORIGIN).triggered
    off = _fence(items, GF_PREDICT=0)
    assert not off.check((25.0 - d + 0.1, 0.0, -10.0), (5.0, 0.0, 0.0), None, ORIGIN).triggered


def test_vertical_prediction_for_a_climb():
    gf = _fence((), GF_MAX_VER_DIST=20.0, MPC_ACC_DOWN_MAX=3.0, MPC_JERK_AUTO=4.0)
    climbing = gf.check((0.0, 0.0, -17.5), (0.0, 0.0, -3.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    descending = gf.check((0.0, 0.0, -17.0), (0.0, 0.0, 3.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert climbing.predicted and climbing.violation is Violation.MAX_VER_DIST
    assert not descending.triggered


def test_rising_edge_once_per_breach():
    gf = _fence([_item(0, 5004, 5.0, 0.0, 0.0)])
    flags = [gf.check((n, 0.0, -10.0), (0.0, 0.0, 0.0), None, ORIGIN).rising for n in (10.0, 4.0, 3.0, 10.0, 4.0)]
    assert flags == [False, True, False, False, True]


def test_a_new_plan_replaces_the_areas():
    gf = _fence([_item(0, 5004, 5.0, 0.0, 0.0)])
    assert gf.check((0.0, 0.0, -10.0), (0.0, 0.0, 0.0), None, ORIGIN).breached
    gf.set_plan((), 2)
    assert gf.check((0.0, 0.0, -10.0), (0.0, 0.0, 0.0), None, ORIGIN) is CLEAR and gf.version == 2
