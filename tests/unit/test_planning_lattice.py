"""gcs_scripts.planning.grid_seed (coarse lattice first solution) and the first-solution search of RRT*."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from gcs_scripts.planning import RRTStar, plan
from gcs_scripts.planning.grid_seed import lattice_path, lattice_shape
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
