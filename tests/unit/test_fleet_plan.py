"""The fleet ground script plans with the flight margin, as ``fly_planned_mission`` does.

``gcs_scripts.fly_fleet.plan_layer`` on the demo forest: the path keeps the world's safety radius plus
``flight_margin()`` from the obstacles (RRT* given that clearance, the flown corridor checked); the goal
points keep it too; an impossible margin is refused with one line.
"""
from __future__ import annotations

import argparse
import os

import numpy as np
import pytest

from gcs_scripts.common import ScriptError
from gcs_scripts.fly_fleet import goal_points, parse_args, plan_layer
from gcs_scripts.planning.corridor import flight_margin
from sitl.world import load_world

WORLD = os.path.join(os.path.dirname(__file__), "..", "..", "sitl", "worlds", "demo_forest.json")


def _args(margin=None):
    return argparse.Namespace(plan_time=1.0, seed=0, margin=margin, speed=4.0)


def test_fleet_plan_keeps_the_flight_margin():
    world = load_world(WORLD)
    m = flight_margin()
    start = [float(world.start[0]), float(world.start[1]), 4.0]
    goals = goal_points(world, 3, clearance=world.safety_radius + m)
    path, margin = plan_layer(world, start, [goals[1][0], goals[1][1], 4.0], _args(), 1)
    dense = np.concatenate([np.linspace(a, b, max(2, int(np.linalg.norm(b - a) / 0.02)))
                            for a, b in zip(path[:-1], path[1:])])
    clear = float(np.min(world.distance(dense)))
    print(f"\nflight margin {margin:.2f} m; path {len(path)} points, closest obstacle {clear:.2f} m "
          f"(safety {world.safety_radius:g} + margin {m:.2f} = {world.safety_radius + m:.2f})")
    assert margin == m and m > 0
    assert clear >= world.safety_radius + m - 0.02          # sampled every 2 cm
    assert all(float(world.distance(np.asarray(g, float))) >= world.safety_radius + m for g in goals[1:])


def test_fleet_plan_refuses_an_impossible_margin():
    world = load_world(WORLD)
    start = [float(world.start[0]), float(world.start[1]), 4.0]
    with pytest.raises(ScriptError, match="no flyable plan"):
        plan_layer(world, start, [float(world.goal[0]), float(world.goal[1]), 4.0], _args(margin=50.0), 0)


def test_fleet_margin_option():
    assert parse_args(["--world", WORLD, "--margin", "0.5"]).margin == 0.5
    with pytest.raises(SystemExit):
        parse_args(["--world", WORLD, "--margin", "-1"])


def test_fleet_urls_one_per_vehicle():
    from gcs_scripts.fly_fleet import Vehicle
    a = parse_args(["--world", WORLD, "--url", "udpin://127.0.0.1:15001", "--url", "udpin://127.0.0.1:15002"])
    assert a.count == 2 and a.url == ["udpin://127.0.0.1:15001", "udpin://127.0.0.1:15002"]
    assert Vehicle(1, 1, a.url[1]).url == "udpin://127.0.0.1:15002"
    assert Vehicle(1, 4).url == "udpin://127.0.0.1:14544"
    assert parse_args(["--world", WORLD]).count == 3 and parse_args(["--world", WORLD]).url is None
    with pytest.raises(SystemExit):
        parse_args(["--world", WORLD, "--count", "3", "--url", "udpin://127.0.0.1:15001"])
