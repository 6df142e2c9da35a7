"""Flyable plans: the flight margin, the flown-corridor check (legs, altitude tolerance, corner cuts, takeoff and
landing columns), the repair (smaller acceptance radius, stops, re-plan) or a one-line refusal, and the
rehearsal gate's verdict.  Pure: no vehicle."""
from __future__ import annotations

import math
import os
from types import SimpleNamespace

import numpy as np
import pytest

from gcs_scripts.planning.corridor import (DEFAULT_ALLOWANCE, VEHICLE_RADIUS_M, IssueKind, TrackingAllowance,
                                           check_corridor, corner_parameters_for, flight_margin)
from gcs_scripts.planning.flyable import PlanRefused, plan_flyable
from gcs_scripts.rehearsal_gate import GateThresholds, judge
from sitl.world import World, load_world

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BUG_TRAP = os.path.join(ROOT, "sitl", "worlds", "bug_trap.json")
SLOT = "/work/shared/bench/planning/scenarios/04_narrow_slot.json"


def _world(obstacles, start=(5, 5, 5), goal=(45, 5, 5), r=0.5):
    return World.from_dict({"bounds": [0, -20, 1, 50, 20, 20], "start": list(start), "goal": list(goal),
                            "goal_radius": 1.0, "safety_radius": r, "max_edge": 5.0, "obstacles": obstacles})


def _box(lo, hi):
    return {"type": "box", "min": list(lo), "max": list(hi)}


def test_margin_is_the_vehicle_radius_plus_the_measured_allowance():
    m = flight_margin()
    print(f"\n[margin] {m:.2f} m = {VEHICLE_RADIUS_M} + {DEFAULT_ALLOWANCE.cross_track_m} cross-track + "
          f"{DEFAULT_ALLOWANCE.estimator_m} estimator")
    assert m == pytest.approx(VEHICLE_RADIUS_M + DEFAULT_ALLOWANCE.cross_track_m + DEFAULT_ALLOWANCE.estimator_m)
    assert flight_margin(0.5, TrackingAllowance(0.1, 0.2)) == pytest.approx(0.8)


def test_a_leg_hugging_a_wall_fails_the_corridor_with_a_one_line_reason():
    # Given a path 0.6 m beside a wall (clear for the world's 0.5 m, not for 0.5 + margin)
    w = _world([_box((10, 0.6 + 0.0, 0), (30, 3, 30))])
    path = [[5, 0, 5], [40, 0, 5]]
    corners = corner_parameters_for(path, w, margin_m=flight_margin())
    chk = check_corridor(w, path, corners, margin_m=flight_margin())
    # Then the leg is reported, with its clearance and the requirement
    assert not chk.ok and chk.issues[0].kind is IssueKind.LEG
    assert chk.issues[0].clearance_m == pytest.approx(0.6, abs=0.06)
    assert "\n" not in chk.reason and "leg 0" in chk.reason and "needs 1.65 m" in chk.reason
    # and with no margin it passes
    assert check_corridor(w, path, corners, margin_m=0.0, allowance=TrackingAllowance(0, 0, 0, 0)).ok


def test_the_altitude_tolerance_catches_a_leg_just_under_a_ceiling():
    # Given a leg 1.75 m under a slab: clear for safety + margin (1.65 m) but not when it flies 0.45 m higher
    w = _world([_box((10, -10, 6.75), (30, 10, 8))])
    path = [[5, 0, 5], [40, 0, 5]]
    corners = corner_parameters_for(path, w, margin_m=flight_margin())
    chk = check_corridor(w, path, corners, margin_m=flight_margin())
    assert [i.kind for i in chk.issues] == [IssueKind.ALTITUDE]


def test_a_corner_cut_into_an_obstacle_gets_a_smaller_radius_or_a_stop():
    # Given a 90 deg corner around the corner of a block inside the turn, 1.8 m from both legs
    w = _world([_box((10, 1.8, 0), (18.2, 15, 30))], goal=(20, 15, 5))
    path = [[5, 0, 5], [20, 0, 5], [20, 15, 5]]
    m = flight_margin()
    # When the corner keeps MAVSDK's 3 m fly-through radius, the cut is flagged
    bad = [dict(fly_through=False, acceptance_radius=0.3), dict(fly_through=True, acceptance_radius=3.0),
           dict(fly_through=False, acceptance_radius=0.3)]
    chk = check_corridor(w, path, bad, margin_m=m)
    assert [i.kind for i in chk.issues] == [IssueKind.CORNER] and "waypoint 1" in chk.reason
    # Then the corner parameters for the corridor pick a radius that passes (or a stop)
    c = corner_parameters_for(path, w, margin_m=m)
    assert c[1]["acceptance_radius"] < 3.0 or not c[1]["fly_through"]
    assert check_corridor(w, path, c, margin_m=m).ok
    # and the cut at the chosen radius keeps safety + margin from the block
    print(f"\n[corner] acceptance radius {c[1]['acceptance_radius']:.2f} m, fly-through {c[1]['fly_through']}")


def test_takeoff_under_an_overhang_is_refused():
    w = _world([_box((3, 3, 2.0), (7, 7, 2.5))], start=(5, 5, 5))
    with pytest.raises(PlanRefused, match="takeoff column"):
        plan_flyable(w, None, 0.3, 1)


def test_start_too_close_for_the_margin_is_refused_and_the_margin_override_plans():
    w = _world([_box((10, -10, 0), (12, 10, 30))], start=(8.8, 0, 5), goal=(30, 0, 5))
    with pytest.raises(PlanRefused, match=r"start .* 1.20 m from an obstacle; the flight margin needs 1.65 m"):
        plan_flyable(w, None, 0.3, 1)
    fp = plan_flyable(w, None, 0.5, 1, margin_m=0.5)
    assert fp.result.success and fp.radius_m == pytest.approx(1.0)
    assert fp.check.min_leg_clearance_m >= 1.0 - 0.05


@pytest.mark.skipif(not os.path.exists(SLOT), reason="shared scenarios not present")
def test_the_narrow_slot_is_refused_with_the_margin():
    # 0.6 m free for the centre at r = 0.5: no path keeps 1.65 m
    with pytest.raises(PlanRefused, match="RRT\\* found no path .* too narrow"):
        plan_flyable(load_world(SLOT), None, 0.3, 1)


def test_bug_trap_plan_keeps_the_margin_along_legs_and_corners():
    w = load_world(BUG_TRAP)
    fp = plan_flyable(w, None, 0.5, 2)
    P = np.asarray(fp.result.path)
    need = w.safety_radius + fp.margin_m
    print(f"\n[bug trap] {len(P)} waypoints, {fp.result.cost:.1f} m, legs >= {fp.check.min_leg_clearance_m:.2f} m "
          f"(need {need:.2f}), {sum(not c['fly_through'] for c in fp.corners[1:-1])} stops")
    assert fp.check.ok and fp.check.min_leg_clearance_m >= need - 0.06


def test_replan_on_a_corridor_failure_then_refuse():
    # a planner that always returns the same wall-hugging path: re-planned with a larger radius, then refused
    w = _world([_box((10, 0.6, 0), (30, 3, 30))])
    calls = []

    def planner(world, start, goal, budget, rng, radius):
        calls.append(radius)
        return SimpleNamespace(success=True, path=[[5, 0, 5], [40, 0, 5]], cost=35.0)
    with pytest.raises(PlanRefused, match="leg 0 passes 0.6"):
        plan_flyable(w, None, 0.1, 1, planner=planner, max_replans=2)
    assert len(calls) == 3 and calls[1] == pytest.approx(calls[0] + DEFAULT_ALLOWANCE.altitude_m)


def _campaign(outcomes, clearances):
    recs = [SimpleNamespace(seed=i, outcome=SimpleNamespace(value=o), reason="" if o == "completed" else "CRASH",
                            wind="2 m/s", min_clearance_m=c) for i, (o, c) in enumerate(zip(outcomes, clearances))]
    done = sum(o == "completed" for o in outcomes)
    return SimpleNamespace(records=recs, success_rate=done / len(recs), min_clearance_m=min(clearances),
                           wilson_interval=lambda: (0.5, 1.0))


def test_rehearsal_gate():
    ok = judge(_campaign(["completed"] * 4, [1.2, 1.0, 1.4, 0.9]))
    assert ok.go and "4/4 runs completed" in ok.lines[0]
    bad = judge(_campaign(["completed", "crashed", "completed"], [1.2, 0.2, 1.1]))
    assert not bad.go and bad.reason.startswith("rehearsal success rate 67% < 100%") and "seed 1: CRASH" in bad.reason
    assert judge(_campaign(["completed", "crashed"], [1, 0.2]), GateThresholds(min_success=0.5,
                                                                                 min_clearance_m=0.1)).go
    close = judge(_campaign(["completed"] * 2, [1.0, 0.25]))
    assert not close.go and "minimum true clearance 0.25 m < 0.30 m" in close.reason
    assert not judge(SimpleNamespace(records=[])).go
    assert math.isclose(GateThresholds().min_clearance_m, VEHICLE_RADIUS_M)
