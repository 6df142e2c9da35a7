"""Mission legs on the EKF (px4_gazebo sensor noise, calm air, controllers on the estimate), in process: climbs,
descents and level legs held within +-0.3 m vertically and 0.5 m cross-track on the estimate (issue 14), judged
outside the corner zones (the acceptance radius around each waypoint, at least 1 m: the corner cut there is
checked by the planner's corridor, gcs_scripts/planning/corridor.py).  The estimate's height is taken relative to
home (the mission's altitude reference).  Measured (seed 3): before the fixes (5 m radii) 0.68 m above a 1:3
climb after the corner cut; with PX4's 5 m L1 minimum and 3 m radii 0.92 m inside the leg after a 90 deg turn;
after: vertical 0.26 m (first leg, takeoff hand-over) / 0.05 climbs / 0.08 descents, cross-track 0.43 / 0.36 /
0.30 m.  The bug trap (sitl/worlds/bug_trap.json, seed 2) flown with the flight margin: 1.53 m true clearance,
cross-track 0.29 m, vertical 0.17 m."""
from __future__ import annotations

import os

import numpy as np
import pytest

from tests.closed_loop.planned_flight import fly, leg_errors

from gcs_scripts.planning.corridor import MAX_ACCEPTANCE_M, VEHICLE_RADIUS_M, flight_margin
from gcs_scripts.planning.flyable import plan_flyable
from gcs_scripts.planning.mission import path_to_mission
from sitl.world import World, load_world

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
LEGS = [[10, 10, 5], [40, 10, 5], [70, 10, 15], [70, 40, 15], [40, 40, 5], [10, 40, 5], [10, 70, 12], [40, 70, 3]]


def _judge(world, path, items, f):
    E = np.array(f.est)
    E[:, 2] -= f.home_up_m
    seq = np.array(f.seq)
    mask = (seq >= 2) & (seq < len(f.items) - 1)          # from the first waypoint to the landing
    zones = [max(1.0, it.acceptance_radius) for it in items]
    return leg_errors(path, E, mask=mask, zones_m=zones)


@pytest.fixture(scope="module")
def legs_flight():
    w = World(bounds=[0, 0, 1, 100, 100, 30], start=LEGS[0], goal=LEGS[-1], goal_radius=1, safety_radius=0.5,
              max_edge=10)
    items = path_to_mission(LEGS, (0, 0, 0), world=w, cruise_speed=4.0, takeoff=True, end_action=None,
                            max_acceptance=MAX_ACCEPTANCE_M)
    f = fly(w, items, seed=3)
    return w, items, f


def test_climbs_descents_and_level_legs_on_the_estimate(legs_flight):
    w, items, f = legs_flight
    assert f.crash is None and f.finished
    legs = _judge(w, LEGS, items, f)
    by = {}
    for L in legs:
        d = by.setdefault(L["kind"], [0.0, 0.0])
        d[0] = max(d[0], abs(L["dz"]))
        d[1] = max(d[1], L["xt"])
    print("\n[mission legs, estimate] " + "; ".join(f"{k}: vertical {v[0]:.2f} m, cross-track {v[1]:.2f} m"
                                                    for k, v in sorted(by.items())))
    assert set(by) == {"level", "climb", "descent"}
    assert all(L["n"] > 50 for L in legs)
    for kind, (dz, xt) in by.items():
        assert dz <= 0.3, f"{kind}: vertical {dz:.2f} m"
        assert xt <= 0.5, f"{kind}: cross-track {xt:.2f} m"


@pytest.mark.slow           # the same world flies end to end in tests/e2e/test_planned_missions_e2e.py
def test_bug_trap_mission_with_the_margin_keeps_its_clearance_on_truth():
    # Given the bug trap planned with the flight margin, When flown in process on the EKF
    w = load_world(os.path.join(ROOT, "sitl", "worlds", "bug_trap.json"))
    fp = plan_flyable(w, None, None, 2, max_iterations=3000)          # deterministic: iterations, no clock
    items = path_to_mission(fp.result.path, (0, 0, 0), world=w, cruise_speed=4.0, takeoff=True, end_action=None,
                            max_acceptance=MAX_ACCEPTANCE_M, safety_radius=w.safety_radius + flight_margin())
    f = fly(w, items, seed=2)
    T = np.array(f.truth)
    clr = float(w.distance(T[T[:, 2] > 0.5]).min())
    legs = _judge(w, fp.result.path, items, f)
    xt, dz = max(L["xt"] for L in legs), max(abs(L["dz"]) for L in legs)
    print(f"\n[bug trap] {fp.result.cost:.1f} m path, min true clearance {clr:.2f} m (planned >= "
          f"{fp.check.min_leg_clearance_m:.2f}), legs: cross-track {xt:.2f} m, vertical {dz:.2f} m on the estimate")
    # Then no crash, it finishes, the truth stays >= safety + vehicle radius away (the margin was not all used)
    assert f.crash is None and f.finished
    assert clr >= w.safety_radius + VEHICLE_RADIUS_M
    assert xt <= 0.5 and dz <= 0.3
