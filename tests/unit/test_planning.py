"""gcs_scripts.planning: RRT / RRT* behaviour, near radius, rewiring, determinism, validity, missions."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from gcs_scripts.planning import RRT, RRTStar, gamma_star, near_radius, plan
from gcs_scripts.planning.mission import (MAV_CMD_NAV_RETURN_TO_LAUNCH, MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_WAYPOINT,
                                          corner_parameters, enu_to_lla, lla_to_enu, mission_to_enu,
                                          path_to_mission, to_qgc_plan)
from gcs_scripts.planning.shortcut import path_length
from sitl.world import World

# the shared planning scenarios sit beside the repository (../shared), as on CI
SCEN = Path(__file__).resolve().parents[2].parent / "shared" / "bench" / "planning" / "scenarios"
if not SCEN.exists():
    SCEN = Path("/work/shared/bench/planning/scenarios")
OPEN = {"name": "open", "bounds": [0, 0, 0, 50, 50, 20], "start": [5, 5, 5], "goal": [45, 40, 12],
        "goal_radius": 1.0, "safety_radius": 0.5, "max_edge": 5.0, "obstacles": []}
WALL = {**OPEN, "name": "wall", "obstacles": [{"type": "box", "min": [24, -1, 0], "max": [26, 35, 25]},
                                               {"type": "cylinder", "center": [35, 20], "radius": 2, "zmin": 0,
                                                "zmax": 30}]}


def fine_validate(world, path, r, step=0.01):
    """Independent validator: start, goal ball, bounds and clearance of samples every `step` metres."""
    P = np.asarray(path, float)
    assert np.linalg.norm(P[0] - world.start) <= 1e-3
    assert np.linalg.norm(P[-1] - world.goal) <= world.goal_radius + 1e-6
    for a, b in zip(P[:-1], P[1:]):
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / step)))
        Q = a + (np.arange(n + 1) / n)[:, None] * (b - a)
        assert world.contains(Q, 1e-9).all()
        if world.n_obstacles:
            assert world.distance(Q).min() >= r - 1e-6


def test_near_radius_formula():
    d = 3
    mu = 1000.0
    g = gamma_star(mu, d)
    assert g == pytest.approx(2 * (1 + 1 / d) ** (1 / d) * (mu / (4 / 3 * math.pi)) ** (1 / d))
    n = 500
    assert near_radius(n, g, 100.0) == pytest.approx(g * (math.log(n) / n) ** (1 / 3))
    assert near_radius(n, g, 0.5) == 0.5  # capped by eta
    assert near_radius(1, g, 2.0) == 2.0
    w = World.from_dict(OPEN)
    p = RRTStar(w, w.start, w.goal, np.random.default_rng(0), rewire_factor=1.0, informed=False)
    assert p.free_volume == pytest.approx(w.volume)  # open world: everything is free
    assert p.near_radius(400) == pytest.approx(min(gamma_star(w.volume) * (math.log(400) / 400) ** (1 / 3), 5.0))


def _grow(cls, seed, iters, **kw):
    w = World.from_dict(OPEN)
    p = cls(w, w.start, w.goal, np.random.default_rng(seed), **kw)
    p.run(max_iterations=iters)
    return p


def test_rrt_star_not_worse_than_rrt_and_converges():
    straight = float(np.linalg.norm(np.array(OPEN["goal"]) - OPEN["start"]))
    for seed in (0, 1, 2):
        a = _grow(RRT, seed, 2500)
        b = _grow(RRTStar, seed, 2500, informed=False)
        assert a.solved and b.solved
        assert b.best_cost() <= a.best_cost() + 1e-9
    # tree cost approaches the straight line (minus the goal ball) as iterations grow
    c1 = _grow(RRTStar, 3, 300).best_cost()
    c2 = _grow(RRTStar, 3, 3000).best_cost()
    assert c2 < c1
    assert c2 <= 1.08 * straight
    assert _grow(RRT, 3, 3000).best_cost() > c2  # RRT does not improve once it has a path


def test_rewiring_propagates_costs_to_descendants():
    w = World.from_dict(WALL)
    p = RRTStar(w, w.start, w.goal, np.random.default_rng(5))
    p.run(max_iterations=3000)
    T = p.tree
    assert p.rewires > 100
    n = T.n
    par = T.parent[:n]
    assert par[0] == -1 and (par[1:] >= 0).all() and (par[1:] < n).all()
    edge = np.linalg.norm(T.X[1:n] - T.X[par[1:]], axis=1)
    assert np.allclose(T.cost[1:n], T.cost[par[1:]] + edge, rtol=0, atol=1e-9)
    # children lists are consistent with parent pointers and the tree is acyclic (all reach the root)
    for i in range(n):
        for c in T.children[i]:
            assert par[c] == i
    assert sum(len(c) for c in T.children[:n]) == n - 1
    assert len(T.depth_first(0)) == n
    # every tree edge is collision-free
    assert w.segments_free(T.X[par[1:]], T.X[1:n], w.safety_radius * 0.999).all()


def test_determinism_with_seed_and_iterations():
    r1 = plan(WALL, None, None, None, np.random.default_rng(7), max_iterations=800)
    r2 = plan(WALL, None, None, None, np.random.default_rng(7), max_iterations=800)
    r3 = plan(WALL, None, None, None, np.random.default_rng(8), max_iterations=800)
    assert r1.success and r1.path == r2.path and r1.path_raw == r2.path_raw
    assert np.array_equal(r1.nodes, r2.nodes) and np.array_equal(r1.parents, r2.parents)
    assert r1.iterations == r2.iterations == 800
    # another seed grows another tree (the best branch may be the seed-independent lattice route on both)
    assert r3.nodes.shape != r1.nodes.shape or not np.array_equal(r3.nodes, r1.nodes)


def test_plan_result_and_postprocessing_on_wall():
    w = World.from_dict(WALL)
    res = plan(w, None, None, None, np.random.default_rng(3), max_iterations=1500)
    assert res.success and res.algorithm == "rrt_star"
    fine_validate(w, res.path, w.safety_radius)
    fine_validate(w, res.path_raw, w.safety_radius)
    assert res.cost == pytest.approx(path_length(res.path))
    assert res.cost <= res.cost_raw + 1e-9
    assert res.nodes.shape == (len(res.parents), 3) and res.t_first_s is not None
    rrt = plan(w, None, None, None, np.random.default_rng(3), algorithm="rrt", max_iterations=1500,
               postprocess=False)
    assert rrt.success and rrt.path == rrt.path_raw


@pytest.mark.parametrize("name", ["01_open_wall", "04_narrow_slot"])
def test_shared_scenarios_paths_valid(name):
    f = SCEN / f"{name}.json"
    if not f.exists():
        pytest.skip("shared scenarios not available")
    sc = json.loads(f.read_text())
    ref = sc.pop("reference")["cost"]
    w = World.from_dict(sc)
    ok = 0
    for seed in range(2):
        res = plan(sc, None, None, 1.5, np.random.default_rng(seed))   # generous: validity, not speed
        if res.success:
            ok += 1
            fine_validate(w, res.path, w.safety_radius, step=0.02)
            fine_validate(w, res.path_raw, w.safety_radius, step=0.02)
            assert res.cost >= ref * 0.999  # cannot beat the (near-)optimal reference
    assert ok >= 1


def test_enu_lla_round_trip():
    home = (47.397742, 8.545594, 488.0)
    for e, n, u in [(0, 0, 0), (100.0, -50.0, 20.0), (-300.0, 400.0, 5.0)]:
        lat, lon, alt = enu_to_lla(*home, e, n, u)
        assert alt == pytest.approx(home[2] + u)
        e2, n2, u2 = lla_to_enu(*home, lat, lon, alt)
        assert (e2, n2, u2) == pytest.approx((e, n, u), abs=1e-6)
    lat, _, _ = enu_to_lla(*home, 0.0, 111.2, 0.0)
    assert lat - home[0] == pytest.approx(0.001, rel=0.01)  # ~111 km per degree of latitude
    _, lon, _ = enu_to_lla(*home, 75.4, 0.0, 0.0)
    assert lon - home[1] == pytest.approx(0.001, rel=0.01)  # 111.3 km * cos(47.4 deg) per degree of longitude


def test_path_to_mission_round_trip_and_corners():
    home = (47.0, 8.0, 400.0)
    w = World.from_dict(WALL)
    path = [[5, 5, 5], [20, 30, 10], [30, 38, 10], [45, 40, 12]]
    items = path_to_mission(path, home, world=w, cruise_speed=6.0)
    assert items[0].command == MAV_CMD_NAV_TAKEOFF and items[-1].command == MAV_CMD_NAV_RETURN_TO_LAUNCH
    assert [it.command for it in items[1:-1]] == [MAV_CMD_NAV_WAYPOINT] * 3
    back = mission_to_enu(items, home)
    assert np.allclose(back, path, atol=1e-6)
    assert items[-2].fly_through is False  # stop at the last waypoint
    # a corner hugging an obstacle cannot be cut: stop there; an open corner is flown through
    # bends over the north side of the cylinder (inflated surface at y = 22.5): the vertex has 0.6 m clearance,
    # any cut of the corner moves towards the cylinder
    tight = [[28, 21.5, 5], [35, 22.6, 5], [42, 21.5, 5], [45, 40, 12]]
    assert w.path_free(tight)
    cp = corner_parameters(tight, w)
    assert cp[1]["fly_through"] is False
    cp_open = corner_parameters(path, w)
    assert cp_open[1]["fly_through"] and cp_open[1]["acceptance_radius"] > 0.3
    assert cp_open[1]["speed"] <= 5.0
    # the chosen cut triangle is really clear
    R = cp_open[1]["acceptance_radius"]
    P = np.asarray(path, float)
    u_in = (P[1] - P[0]) / np.linalg.norm(P[1] - P[0])
    u_out = (P[2] - P[1]) / np.linalg.norm(P[2] - P[1])
    s = np.linspace(0, R, 50)
    lam = np.linspace(0, 1, 50)
    T = P[1] + (lam[None, :, None] * s[:, None, None] * u_out - (1 - lam[None, :, None]) * s[:, None, None] * u_in)
    assert w.distance(T.reshape(-1, 3)).min() >= w.safety_radius


def test_qgc_plan_structure():
    home = (47.0, 8.0, 400.0)
    items = path_to_mission([[0, 0, 5], [10, 0, 5], [10, 10, 8]], home)
    p = to_qgc_plan(items, home)
    json.dumps(p)  # serialisable
    assert p["fileType"] == "Plan" and p["version"] == 1
    m = p["mission"]
    assert m["version"] == 2 and m["plannedHomePosition"] == [47.0, 8.0, 400.0]
    assert p["geoFence"]["version"] == 2 and p["rallyPoints"]["version"] == 2
    assert [it["command"] for it in m["items"]] == [22, 16, 16, 20]
    for k, it in enumerate(m["items"], start=1):
        assert it["type"] == "SimpleItem" and it["frame"] == 3 and len(it["params"]) == 7
        assert it["doJumpId"] == k and it["autoContinue"] is True
    wp = m["items"][2]
    assert wp["params"][4:] == pytest.approx([items[2].lat, items[2].lon, 8.0])
    assert wp["params"][1] == pytest.approx(items[2].acceptance_radius)


def test_distinct_routes_and_polish_many_are_collision_free():
    from gcs_scripts.planning.routes import distinct_routes
    from gcs_scripts.planning.polishing import polish_many
    w = World.from_dict(WALL)
    p = RRTStar(w, w.start, w.goal, np.random.default_rng(4))
    p.run(max_iterations=1500)
    assert p.solved
    T = p.tree
    R = distinct_routes(w, T.X[:T.n], T.parent[:T.n], w.goal, w.goal_radius, w.safety_radius)
    assert 1 <= len(R) <= 6
    costs = [path_length(P) for P in R]
    assert costs == sorted(costs)
    assert costs[0] <= p.best_cost() + 1e-9  # the roadmap contains the tree
    for P in R:
        fine_validate(w, P, w.safety_radius, step=0.02)
    best = polish_many(w, R + [p.best_path()], w.safety_radius, np.random.default_rng(0), goal=w.goal,
                       goal_radius=w.goal_radius)
    fine_validate(w, best, w.safety_radius, step=0.02)
    assert path_length(best) <= costs[0] + 1e-9


def test_fast_scenario_reader_builds_the_same_world_and_the_same_errors():
    import copy
    import json
    from pathlib import Path

    from gcs_scripts.planning.scenario_fast import _fast, world_from_dict
    from sitl.world import WorldError
    scen = sorted(Path("/work/shared/bench/planning/scenarios").glob("*.json")) or []
    dicts = [json.loads(p.read_text()) for p in scen] + [copy.deepcopy(WALL)]
    for d in dicts:
        a, b = World.from_dict(copy.deepcopy(d), source="s"), world_from_dict(copy.deepcopy(d), source="s")
        assert _fast(d) is not None  # plainly valid: the fast path built it
        assert a.to_dict() == b.to_dict() and a.obstacles == b.obstacles and (a.name, a.source) == (b.name, b.source)
        for x, y in zip((*a.boxes, *a.cylinders, a.bounds, a.start, a.goal),
                        (*b.boxes, *b.cylinders, b.bounds, b.start, b.goal)):
            assert x.dtype == y.dtype and np.array_equal(x, y)
    # anything unusual goes to World.from_dict: the same acceptance, the same error messages
    base = copy.deepcopy(WALL)
    base["obstacles"] = [{"type": "box", "min": [1, 2, 0], "max": [3, 4, 5]},
                         {"type": "cylinder", "center": [8, 8], "radius": 1.0, "zmin": 0, "zmax": 9}]
    bad = [("obstacles", 0, "min", [True, 2, 0]), ("obstacles", 0, "min", ["1", 2, 0]),
           ("obstacles", 0, "max", [3, 4, float("nan")]), ("obstacles", 0, "max", [0, 4, 5]),
           ("obstacles", 1, "radius", 0.0), ("obstacles", 1, "zmax", -1), ("obstacles", 1, "type", "cone"),
           ("obstacles", 1, "center", [8, 8, 8])]
    n_err = 0
    for key, i, field, val in bad:
        d = copy.deepcopy(base)
        d[key][i][field] = val
        try:
            ref = World.from_dict(copy.deepcopy(d), source="s").to_dict()
        except WorldError as e:
            with pytest.raises(WorldError) as got:
                world_from_dict(d, source="s")
            assert str(got.value) == str(e)
            n_err += 1
        else:
            assert world_from_dict(d, source="s").to_dict() == ref
    assert n_err == len(bad)
    d = copy.deepcopy(base)
    d["goal_radius"] = np.float64(1.0)  # a float subclass: not the fast path, accepted by World.from_dict
    assert _fast(d) is None and world_from_dict(d).to_dict() == World.from_dict(d).to_dict()
