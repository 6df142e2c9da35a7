"""Compiled planner components: collision kernels vs the World's numpy checks, the compiled RRT-Connect,
tree merging and the planner's determinism on the compiled path."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from gcs_scripts.planning import collide, collide_kernels, connect_jit, plan
from gcs_scripts.planning.connect import merge_trees, reroot
from gcs_scripts.planning.core import as_world
from gcs_scripts.planning.grid_seed import lattice_path
from gcs_scripts.planning.tree import Tree
from sitl.world import World

SCEN = Path("/work/shared/bench/planning/scenarios")
needs_scen = pytest.mark.skipif(not SCEN.is_dir(), reason="shared planning scenarios not present")
needs_jit = pytest.mark.skipif(collide.JIT is None, reason="numba not available (SITL_NO_NUMBA or missing)")


def _random_world(seed: int) -> World:
    rng = np.random.default_rng(seed)
    lo = rng.uniform(0, 30, (25, 3)) * [1, 1, 0.5]
    return World(bounds=(0, 0, 0, 40, 40, 20), start=(1, 1, 1), goal=(39, 39, 19), goal_radius=1.0,
                 safety_radius=0.5, max_edge=5.0, box_mins=lo, box_maxs=lo + rng.uniform(1, 6, (25, 3)),
                 cyl_centers=rng.uniform(0, 40, (15, 2)), cyl_radii=rng.uniform(0.3, 2.0, 15),
                 cyl_zmin=rng.uniform(0, 5, 15), cyl_zmax=rng.uniform(6, 20, 15))


def _samples(w: World, rng, n: int):
    A = w.lo + rng.random((n, 3)) * (w.hi - w.lo)
    B = A + rng.standard_normal((n, 3)) * 3.0  # some leave the bounds
    return A, B


@needs_jit
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_compiled_checks_agree_with_numpy_world(seed):
    w = _random_world(seed)
    fw = collide.FastWorld(w, 1.0)
    rng = np.random.default_rng(seed + 10)
    A, B = _samples(w, rng, 4000)
    for r in (0.0, 0.25, 0.5, 1.5):  # 1.5 m exceeds the grid margin: a grid for it is built
        seg_np, seg_jit = w.segments_free(A, B, r), fw.segments_free(A, B, r)
        pts_np, pts_jit = w.points_clear(A, r), fw.points_clear(A, r)
        print(f"r {r}: free segments {seg_np.mean():.2f}, clear points {pts_np.mean():.2f}")
        assert np.array_equal(seg_np, seg_jit)
        assert np.array_equal(pts_np, pts_jit)
        assert 0.05 < seg_np.mean() < 0.95  # the sample mixes free and blocked segments
    # broadcasting and the single-segment form
    assert np.array_equal(fw.segments_free(A[0], B[:50], 0.5), w.segments_free(A[0], B[:50], 0.5))
    assert fw.path_free(np.vstack([A[:1], B[:1]]), 0.5) == w.path_free(np.vstack([A[:1], B[:1]]), 0.5)


@needs_jit
def test_uncompiled_kernels_give_the_same_answers():
    w = _random_world(3)
    fw = collide.FastWorld(w, 1.0)
    G, F = fw.grid(collide.conservative_radius(0.5, 0.25))
    A, B = _samples(w, np.random.default_rng(4), 300)
    out_jit, out_py = np.empty(300, bool), np.empty(300, bool)
    rc = collide.conservative_radius(0.5, 0.25)
    K = collide_kernels
    K.segments_free(A, B, fw._lo, fw._hi, 0.25, rc, G, F, out_jit)
    # the pure-Python functions behind the dispatchers (callees compiled or not: same arithmetic)
    K.segments_free.py_func(A, B, fw._lo, fw._hi, 0.25, rc, G, F, out_py)
    assert np.array_equal(out_jit, out_py)
    assert np.array_equal(out_jit, w.segments_free(A, B, 0.5))


def test_fastworld_without_obstacles_or_numba_delegates():
    w = World(bounds=(0, 0, 0, 10, 10, 10), start=(1, 1, 1), goal=(9, 9, 9), goal_radius=1.0,
              safety_radius=0.5, max_edge=2.0)
    fw = collide.FastWorld(w, 0.6)
    assert not fw.jit
    A = np.array([[1.0, 1, 1], [5, 5, 5]])
    B = np.array([[9.0, 9, 9], [11, 5, 5]])
    assert fw.segments_free(A, B, 0.5).tolist() == [True, False]
    assert fw.goal_radius == 1.0 and fw.contains([5, 5, 5])


def test_merge_trees_keeps_both_trees_under_one_root():
    T1, T2 = Tree([0.0, 0, 0]), Tree([0.0, 0, 0])
    a = T1.add([1.0, 0, 0], 0, 1.0)
    T1.add([2.0, 0, 0], a, 2.0)
    b = T2.add([0.0, 1, 0], 0, 1.0)
    T2.add([0.0, 1, 1], b, 2.0)
    M = merge_trees(T1, T2)
    assert M.n == 5
    assert M.parent[:5].tolist() == [-1, 0, 1, 0, 3]
    assert np.allclose(M.path_to(4), [[0, 0, 0], [0, 1, 0], [0, 1, 1]])
    assert sorted(M.children[0]) == [1, 3]


@needs_jit
@needs_scen
@pytest.mark.parametrize("name", ["01_open_wall", "04_narrow_slot", "06_maze"])
def test_jit_connect_links_with_clear_edges_and_is_deterministic(name):
    w = as_world(json.loads((SCEN / f"{name}.json").read_text()))
    fw = collide.FastWorld(w, 1.1 * w.safety_radius)
    runs = []
    for _ in range(2):
        jc = connect_jit.JitConnect(fw, w.start, w.goal, np.random.default_rng(7), radius=w.safety_radius,
                                    eta=w.max_edge)
        assert jc.run(max_iterations=200000)
        runs.append(jc)
    a, b = runs
    assert a.link == b.link and a.iterations == b.iterations
    assert np.array_equal(a.X[:, :a.n.max()], b.X[:, :b.n.max()])
    T = reroot(a.trees[0], a.trees[1], a.link)
    gi = int(np.argmin(np.linalg.norm(T.X[:T.n] - w.goal, axis=1)))
    P = T.path_to(gi)
    print(f"{name}: {a.iterations} samples, nodes {a.n.tolist()}, path {len(P)} vertices")
    assert np.allclose(P[0], w.start) and np.allclose(P[-1], w.goal)
    assert w.path_free(P, w.safety_radius)  # checked by the numpy World, independently


@needs_jit
@needs_scen
def test_lattice_route_on_fastworld_is_valid_and_matches_numpy():
    w = as_world(json.loads((SCEN / "03_urban_grid.json").read_text()))
    r = w.safety_radius
    P_np = lattice_path(w, w.start, w.goal, r)
    P_jit = lattice_path(collide.FastWorld(w, 1.1 * r), w.start, w.goal, r)
    assert P_np is not None and P_jit is not None
    assert np.array_equal(P_np, P_jit)
    assert w.path_free(P_jit, r)


@needs_scen
def test_plan_on_the_compiled_path_is_deterministic_and_valid():
    w = as_world(json.loads((SCEN / "08_clutter300.json").read_text()))
    a, b = (plan(w, time_budget_s=None, max_iterations=3000, rng=np.random.default_rng(3)) for _ in range(2))
    assert a.success and b.success
    assert a.path == b.path and a.iterations == b.iterations
    P = np.asarray(a.path)
    # the polished path is valid exactly (fine samples against r), not always under the conservative r/2 test
    clear = min(float(w.distance(P[i] + np.linspace(0, 1, 200)[:, None] * (P[i + 1] - P[i])).min())
                for i in range(len(P) - 1))
    print(f"cost {a.cost:.1f} m, {a.iterations} iterations, {len(a.path)} waypoints, clearance {clear:.4f} m")
    assert clear >= w.safety_radius - 1e-6
    assert np.allclose(P[0], w.start) and np.linalg.norm(P[-1] - w.goal) <= w.goal_radius


@needs_jit
@needs_scen
def test_jit_connect_trees_do_not_depend_on_the_initial_capacity():
    # arrays that start small and double (status 3 before an iteration that might not fit) give the trees
    # of arrays allocated at the largest capacity from the start
    w = as_world(json.loads((SCEN / "04_narrow_slot.json").read_text()))
    fw = collide.FastWorld(w, 1.1 * w.safety_radius)
    runs = []
    for cap0 in (1 << 16, 64):
        jc = connect_jit.JitConnect(fw, w.start, w.goal, np.random.default_rng(2), radius=w.safety_radius,
                                    eta=w.max_edge, initial_capacity=cap0)
        assert jc.run(max_iterations=200000)
        runs.append(jc)
    a, b = runs
    n = int(a.n.max())
    print(f"{a.iterations} samples, nodes {a.n.tolist()}, arrays {a.X.shape[1]} vs {b.X.shape[1]} rows")
    assert b.X.shape[1] < a.X.shape[1] and n > 64
    assert a.link == b.link and a.iterations == b.iterations and a.collision_checks == b.collision_checks
    assert np.array_equal(a.X[:, :n], b.X[:, :n]) and np.array_equal(a.par[:, :n], b.par[:, :n])
    P = b.path()
    assert np.allclose(P[0], w.start) and np.allclose(P[-1], w.goal)
    assert w.path_free(P, w.safety_radius)


@needs_jit
@needs_scen
def test_compiled_pull_pass_agrees_with_its_source_and_keeps_paths_free():
    from gcs_scripts.planning import polishing
    from gcs_scripts.planning.lattice_jit import lattice_route
    w = as_world(json.loads((SCEN / "03_urban_grid.json").read_text()))
    r = w.safety_radius
    fw = collide.FastWorld(w, 1.1 * r)
    P0 = polishing._resample(lattice_route(fw, w.start, w.goal, r, n_cells=20000, h_weight=1.3), 2.0)
    rc = collide.conservative_radius(r, r / 2)
    G, F = fw.grid(rc)
    runs = []
    for fn in (polishing._PULL, polishing._PULL.py_func):
        P, alpha = P0.copy(), np.ones(len(P0))
        moved = [fn(P, alpha, k % 2, fw._lo, fw._hi, r / 2, rc * rc, G, F, np.asarray(w.goal, float),
                    w.goal_radius, np.empty(3), True) for k in range(6)]
        runs.append((P, alpha, moved))
    (Pa, aa, ma), (Pb, ab, mb) = runs
    print(f"moved per pass {ma}; length {polishing.path_length(P0):.2f} -> {polishing.path_length(Pa):.2f} m")
    assert ma == mb and np.array_equal(Pa, Pb) and np.array_equal(aa, ab)
    assert sum(ma) > 0 and polishing.path_length(Pa) < polishing.path_length(P0)
    assert w.segments_free(Pa[:-1], Pa[1:], r).all()  # every move was tested like World.segments_free
    assert np.linalg.norm(Pa[-1] - w.goal) <= w.goal_radius


def test_block_nearest_neighbour_gives_the_brute_force_answer():
    from gcs_scripts.planning import connect_kernel as CK
    rng = np.random.default_rng(5)
    for n in (1, 5, 31, 32, 33, 200):
        X = np.round(rng.random((n, 3)) * 20.0, 1)  # rounded: exact ties occur
        BB = np.empty((n // CK.BLOCK + 1, 6))
        BB[:, :3], BB[:, 3:] = np.inf, -np.inf
        for k in range(n):
            CK._box_add(BB, k, X[k])
        for p in np.round(rng.random((300, 3)) * 24.0 - 2.0, 1):
            assert CK._nearest_blocks(X, BB, n, p) == CK._nearest(X, n, p)
