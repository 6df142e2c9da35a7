"""gcs_scripts.planning.grid_seed (coarse lattice first solution) and the first-solution search of RRT*."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from gcs_scripts.planning import RRTStar, collide, lattice_jit, plan
from gcs_scripts.planning.core import as_world
from gcs_scripts.planning.grid_seed import lattice_path, lattice_shape
from gcs_scripts.planning.shortcut import path_length
from sitl.world import World

SCEN = Path(__file__).resolve().parents[2].parent / "shared" / "bench" / "planning" / "scenarios"
if not SCEN.exists():
    SCEN = Path("/work/shared/bench/planning/scenarios")
SCENARIOS = sorted(SCEN.glob("*.json"))


def _world(path) -> World:
    d = json.loads(Path(path).read_text())
    d.pop("reference", None)
    return World.from_dict(d, source=str(path))


def fine_validate(world, path, r, step=0.02):
    """Independent check: start, goal ball, bounds and exact clearance of samples every ``step`` m."""
    P = np.asarray(path, float)
    assert np.linalg.norm(P[0] - world.start) <= 1e-3
    assert np.linalg.norm(P[-1] - world.goal) <= world.goal_radius + 1e-6
    for a, b in zip(P[:-1], P[1:]):
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / step)))
        Q = a + (np.arange(n + 1) / n)[:, None] * (b - a)
        assert world.contains(Q, 1e-9).all()
        if world.n_obstacles:
            assert world.distance(Q).min() >= r - 1e-6


def test_lattice_shape_covers_bounds():
    shape, size = lattice_shape([0, 0, 0], [500, 12, 10], 12000)
    assert np.allclose(shape * size, [500, 12, 10])
    assert 6000 <= int(np.prod(shape)) <= 12000
    print("shape", shape, "cell size", size)


@pytest.mark.parametrize("name", ["02_forest40", "07_corridor500", "08_clutter300"])
def test_lattice_free_test_agrees_with_brute_force(name):
    """The lattice's free nodes (points_clear through the obstacle grid) = exact distance >= radius + h."""
    w = _world(SCEN / f"{name}.json")
    shape, size = lattice_shape(w.lo, w.hi, 3000)
    h = 0.5 * math.sqrt(float(size @ size))
    g = np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), -1).reshape(-1, 3)
    C = w.lo + (g + 0.5) * size
    fast = w.points_clear(C, w.safety_radius + h)
    brute = w.distance(C) >= w.safety_radius + h
    print(name, "free nodes", int(fast.sum()), "of", len(C))
    assert (fast == brute).all()


@pytest.mark.parametrize("name", ["01_open_wall", "03_urban_grid", "06_maze", "07_corridor500"])
def test_lattice_path_is_valid_and_deterministic(name):
    w = _world(SCEN / f"{name}.json")
    P = lattice_path(w, w.start, w.goal, w.safety_radius)
    assert P is not None
    fine_validate(w, P, w.safety_radius)
    assert np.array_equal(P, lattice_path(w, w.start, w.goal, w.safety_radius))


def test_lattice_misses_a_passage_finer_than_its_cells():
    """04's 0.6 m slot is finer than the lattice: None (the RRT-Connect search then finds it)."""
    w = _world(SCEN / "04_narrow_slot.json")
    assert lattice_path(w, w.start, w.goal, w.safety_radius, n_cells=3000) is None


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_first_solution_on_every_shared_world(path):
    """No clock: an iteration limit only, so the outcome is the same on any machine."""
    w = _world(path)
    p = RRTStar(w, w.start, w.goal, np.random.default_rng(0), radius=w.safety_radius)
    assert p.explore_bidirectional(max_iterations=30000)
    fine_validate(w, p.best_path(), w.safety_radius)
    print(path.stem, "iterations", p.iterations, "nodes", p.tree.n, "cost", round(p.best_cost(), 2))


def test_plan_is_deterministic_for_a_seed():
    w = _world(SCEN / "07_corridor500.json")
    a, b = (plan(w, time_budget_s=None, max_iterations=400, rng=np.random.default_rng(5)) for _ in range(2))
    assert a.success and b.success
    assert a.path == b.path and a.iterations == b.iterations
    fine_validate(w, a.path, w.safety_radius)


@pytest.mark.skipif(lattice_jit._ASTAR is None or not SCEN.is_dir(), reason="numba or the scenarios missing")
@pytest.mark.parametrize("name", ["03_urban_grid", "08_clutter300", "06_maze"])
def test_certified_lattice_route_is_exactly_clear_and_deterministic(name):
    w = as_world(json.loads((SCEN / f"{name}.json").read_text()))
    r = w.safety_radius
    fw = collide.FastWorld(w, 1.1 * r)
    P = lattice_jit.lattice_route(fw, w.start, w.goal, r, n_cells=20000, h_weight=1.3)
    Q = lattice_jit.lattice_route(fw, w.start, w.goal, r, n_cells=20000, h_weight=1.3)
    assert P is not None and np.array_equal(P, Q)
    assert np.allclose(P[0], w.start) and np.allclose(P[-1], w.goal)
    # exact clearance on fine samples (the certificate is exact: no conservative radius needed)
    S = np.vstack([P[i] + np.linspace(0, 1, 400)[:, None] * (P[i + 1] - P[i]) for i in range(len(P) - 1)])
    clear = float(w.distance(S).min())
    old = lattice_path(fw, w.start, w.goal, r)
    L_old = path_length(old) if old is not None else np.inf
    print(f"{name}: {len(P)} vertices, {path_length(P):.1f} m (coarse lattice {L_old:.1f} m), clearance {clear:.3f}")
    assert clear >= r - 1e-9 and w.contains(S).all()
    if name == "03_urban_grid":
        # the coarse lattice closes the 10 m streets (nodes need r + h = 9 m): its route climbs over the blocks;
        # the certified lattice stays in the streets, below the lowest block (25 m)
        print(f"highest vertex {P[:, 2].max():.1f} m (coarse lattice {old[:, 2].max():.1f} m)")
        assert P[:, 2].max() < 25.0 < old[:, 2].max()


@pytest.mark.skipif(lattice_jit._ASTAR is None or not SCEN.is_dir(), reason="numba or the scenarios missing")
def test_lattice_kernels_compiled_and_uncompiled_agree():
    w = as_world(json.loads((SCEN / "08_clutter300.json").read_text()))
    fw = collide.FastWorld(w, 1.1)
    lo, hi = np.asarray(w.lo, float), np.asarray(w.hi, float)
    shape, size = lattice_shape(lo, hi, 3000)
    cap = 1.0 + float(np.linalg.norm(size))
    G, F = fw.grid(cap)
    ids = np.arange(int(np.prod(shape)), dtype=np.int64)
    D1, D2 = np.full(ids.size, -1.0), np.full(ids.size, -1.0)
    o1, o2 = np.empty(ids.size), np.empty(ids.size)
    lattice_jit._CLEAR(ids, D1, lo, size, shape, cap, G, F, o1)
    lattice_jit._CLEAR.py_func(ids, D2, lo, size, shape, cap, G, F, o2)  # the Python source of the loop
    assert np.array_equal(o1, o2) and np.array_equal(D1, o1)
    # A*: the compiled search and its Python source give the same route
    offs = lattice_jit.neighbour_offsets(1)
    s_ids, g_ids = ids[o1 >= 1.0][:1], ids[o1 >= 1.0][-1:]
    p1, p2 = np.empty(ids.size, np.int64), np.empty(ids.size, np.int64)
    args = (lo, size, shape, 1.0, offs, s_ids, np.ones(1), g_ids, np.ones(1), np.asarray(w.goal, float), 1.3, cap, G, F)
    s1, s2 = np.zeros(2, np.int64), np.zeros(2, np.int64)
    u1 = lattice_jit._ASTAR(D1.copy(), *args, p1, s1)
    u2 = lattice_jit._ASTAR.py_func(D1.copy(), *args, p2, s2)
    assert u1 == u2 >= 0 and np.array_equal(p1, p2) and s1[1] == s2[1] > 0
    # against the World's exact distance, capped
    C = lo + (np.stack(np.unravel_index(ids, tuple(shape)), -1) + 0.5) * size
    assert np.allclose(o1, np.minimum(w.distance(C), cap), rtol=0, atol=1e-12)
