"""The planning entry point: ``plan(world_or_scenario, start, goal, time_budget_s, rng, *, algorithm)``.

Purity: the result depends only on the inputs and on the ``numpy.random.Generator``.  The only clock is
``clock`` (default ``time.perf_counter``), used solely to respect the time budget; pass
``time_budget_s=None`` together with ``max_iterations`` for a run that is fully deterministic.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from sitl.world import World, conservative_radius

from .collide import FastWorld
from .rrt import RRT
from .rrt_star import RRTStar
from .routes import distinct_routes
from .scenario_fast import world_from_dict
from .polishing import polish, polish_many
from .shortcut import path_length

__all__ = ["PlanResult", "PlanningError", "plan", "as_world"]

ALGORITHMS = ("rrt", "rrt_star")
FINAL_RESERVE = 0.3  # fraction of the budget kept for the final post-processing (routes + polish)
FINAL_POLISHED = 3  # polished candidates that enter the final post-processing
SEED_POLISH = (0.05, 12)  # each first route's polish: at most this fraction of the budget and these rounds


class PlanningError(ValueError):
    """Bad planning request (start/goal outside the bounds or in collision, unknown algorithm, ...)."""


@dataclass
class PlanResult:
    """Outcome of :func:`plan`.  All coordinates local ENU, metres.

    Attributes
    ----------
    success : bool
        A path reaching the goal ball was found.
    path : list of list of 3 float
        ``[[x, y, z], ...]``, start first, last point inside the goal ball; ``[]`` on failure.
    path_raw : list of list of 3 float
        The tree branch before post-processing.
    cost : float
        Length of ``path``, m (inf on failure).
    cost_raw : float
        Length of ``path_raw``, m (inf on failure).
    iterations : int
        Planner iterations run.
    collision_checks : int
        Edges (segments) tested for collision.
    t_first_s : float or None
        Time from the call to the first solution, s (``clock`` time); None if none.
    t_total_s : float
        Duration of the call, s.
    algorithm : str
        ``"rrt"`` or ``"rrt_star"``.
    nodes : numpy.ndarray, shape (n, 3)
        The final tree's nodes, m.
    parents : numpy.ndarray of int64, shape (n,)
        Parent index of each node, -1 for the root.
    node_costs : numpy.ndarray, shape (n,)
        Cost-to-come of each node along the tree, m.
    stats : dict
        Diagnostics (routes, polish passes, rewires, near radius, free volume, node count).
    """
    success: bool
    path: list  # [[x, y, z], ...] ENU, start first, last point inside the goal ball; [] on failure
    path_raw: list  # the tree branch before post-processing
    cost: float  # length of ``path`` (inf on failure)
    cost_raw: float
    iterations: int
    collision_checks: int  # edges tested
    t_first_s: float | None  # time from the call to the first solution
    t_total_s: float
    algorithm: str
    nodes: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 3)))  # (n, 3) tree nodes
    parents: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0, np.int64))  # -1 = root
    node_costs: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    stats: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """The benchmark-harness view of the result.

        Returns
        -------
        dict
            ``path``, ``path_raw``, ``t_first`` (s), ``cost`` (m), ``iterations``.
        """
        return {"path": self.path, "path_raw": self.path_raw, "t_first": self.t_first_s, "cost": self.cost,
                "iterations": self.iterations}


def as_world(world_or_scenario) -> World:
    """A :class:`sitl.world.World` from a World or a scenario dict.

    Parameters
    ----------
    world_or_scenario : World or dict
        A World (returned as is) or a scenario dict (validated as :meth:`World.from_dict` does:
        :func:`scenario_fast.world_from_dict`).

    Returns
    -------
    World

    Raises
    ------
    TypeError
        For any other type.
    WorldError
        For an invalid scenario dict.
    """
    if isinstance(world_or_scenario, World):
        return world_or_scenario
    if isinstance(world_or_scenario, dict):
        return world_from_dict(world_or_scenario, source=str(world_or_scenario.get("name") or "<dict>"))
    raise TypeError(f"expected a World or a scenario dict, got {type(world_or_scenario).__name__}")


def plan(world_or_scenario, start=None, goal=None, time_budget_s: float | None = 1.0,
         rng: np.random.Generator | None = None, *, algorithm: str = "rrt_star",
         max_iterations: int | None = None, postprocess: bool = True, goal_bias: float = 0.05,
         informed: bool = True, rewire_factor: float = 1.1, radius: float | None = None,
         rewire_before_solution: bool = False, bidirectional: bool = True, routes: bool = False,
         clock=time.perf_counter) -> PlanResult:
    """Plan a collision-free path from ``start`` to the ball of radius world.goal_radius around ``goal``.

    All positions are local ENU, metres.  Post-processing (``postprocess``): shortcut + pull-tight the
    tree paths (each time the tree's best branch improves by > 2 %, and at the end); at the end (RRT*)
    the best polished paths and the tree's best branch (with ``routes`` also a few distinct routes through
    the tree's nodes, ``routes.distinct_routes``), all polished by successive halving
    (``polishing.polish_many``); the shortest post-processed path is returned.  If that converges early,
    RRT* continues and it runs again.

    Parameters
    ----------
    world_or_scenario : World or dict
        A :class:`sitl.world.World` or a scenario dict (validated).
    start, goal : array_like of 3 float, optional
        ENU [x, y, z], m; default: the world's.
    time_budget_s : float or None
        Wall-clock budget for the whole call, s (anytime: the best path found within it is
        returned).  ``None`` = no time limit (then ``max_iterations`` is required).
    rng : numpy.random.Generator, optional
        The only source of randomness (default: an unseeded generator).
    algorithm : str
        ``"rrt"`` (stops at the first solution) or ``"rrt_star"`` (keeps improving).
    max_iterations : int, optional
        Iteration limit (with ``time_budget_s=None`` the run is fully deterministic).
    postprocess : bool
        Shortcut and polish the solutions (see above).
    goal_bias : float
        Probability of sampling the goal, 0..1.
    informed : bool
        RRT*: sample the informed set once a solution exists (Gammell et al. 2014).
    rewire_factor : float
        RRT*: ``gamma = rewire_factor * gamma*`` (> 1 for asymptotic optimality).
    radius : float, optional
        Clearance guaranteed along the path, m (default world.safety_radius).
    rewire_before_solution : bool
        RRT* without ``bidirectional``: False grows a plain RRT until the first solution, True runs
        the textbook RRT* from the first iteration.
    bidirectional : bool
        RRT* only, default True: find the first solution with the batched bidirectional
        RRT-Connect of ``connect.BatchConnect`` (vectorised Nearest/Steer/ObstacleFree per batch,
        dynamic-domain rejection, bridge-test samples for narrow passages) and continue RRT* on the
        merged, re-rooted tree.
    routes : bool
        RRT*: the final post-processing also polishes a few distinct routes through the tree's nodes
        (``routes.distinct_routes``).  Off by default: with the certified lattice routes among the first
        routes, the routes never won on the shared scenarios and their search took the polish's time
        (geo-mean 1.0138 with them, 1.0095 without, 3 seeds x 8 worlds at 0.2 s).
    clock : callable
        Returns seconds (default ``time.perf_counter``); used only for the time budget.

    Returns
    -------
    PlanResult
        ``success`` False (and an empty path) if no solution was found in the budget.

    Raises
    ------
    PlanningError
        Unknown algorithm, neither budget nor iteration limit, start/goal outside the bounds or
        start in collision.
    """
    t0 = clock()
    if algorithm not in ALGORITHMS:
        raise PlanningError(f"unknown algorithm {algorithm!r}; expected one of {ALGORITHMS}")
    if time_budget_s is None and max_iterations is None:
        raise PlanningError("give time_budget_s or max_iterations")
    base = as_world(world_or_scenario)
    rng = np.random.default_rng() if rng is None else rng
    start = base.start if start is None else np.asarray(start, float).reshape(3)
    goal = base.goal if goal is None else np.asarray(goal, float).reshape(3)
    r = base.safety_radius if radius is None else float(radius)
    # one broad-phase grid for the motion checks' (larger) conservative radius; the point tests with radius
    # r reuse it (a grid built for a larger margin is valid for a smaller one); compiled checks with numba
    world = FastWorld(base, conservative_radius(r, r / 2.0 if r > 0 else 0.05))
    world.segments_free(start, start, r)
    for nm, p in (("start", start), ("goal", goal)):
        if not world.contains(p):
            raise PlanningError(f"{nm} {list(map(float, p))} is outside the bounds")
    if not world.points_clear(start, r)[0]:
        raise PlanningError(f"start {list(map(float, start))} is closer than {r:g} m to an obstacle")

    budget = math.inf if time_budget_s is None else float(time_budget_s)
    deadline = None if time_budget_s is None else t0 + budget - min(0.004, 0.03 * budget)
    kw = dict(radius=r, goal_bias=goal_bias)
    if algorithm == "rrt":
        planner = RRT(world, start, goal, rng, **kw)
    else:
        planner = RRTStar(world, start, goal, rng, rewire_factor=rewire_factor, informed=informed,
                          rewire_before_solution=rewire_before_solution, **kw)

    def remaining_iterations():
        return None if max_iterations is None else max(0, max_iterations - planner.iterations)

    # ---- phase 1: search until the first solution (RRT stops there)
    reserve = 0.15 * budget if (postprocess and deadline is not None) else 0.0
    d1 = None if deadline is None else deadline - reserve
    if algorithm == "rrt_star" and bidirectional:
        # the first solution may use nearly the whole budget (a loaded machine can slow it several times);
        # a late solution still gets the greedy shortcut of the final post-processing
        d1 = None if deadline is None else deadline - 0.02 * budget
        planner.explore_bidirectional(deadline=d1, max_iterations=max_iterations, clock=clock, t0=t0)
    else:
        planner.run(max_iterations=max_iterations, deadline=d1, stop_when_solved=True, clock=clock, t0=t0)
    candidates = []  # post-processed solutions
    stats = {"n_routes": 0, "passes": 0}

    def improve(stop):
        """Phase 2 (RRT*): iterate until ``stop``.  Whenever the tree's best branch has improved by more than
        2 %, it gets a quick polish whose cost tightens the informed set (c_best)."""
        last_polished = planner.best_cost() if candidates else math.inf
        if postprocess and getattr(planner, "seed_paths", None):
            # alternative first routes (possibly other homotopy classes): polish each once
            for P0 in planner.seed_paths:
                cap = None if deadline is None else min(stop, clock() + SEED_POLISH[0] * budget)
                P = polish(world, P0, r, rng, goal=goal, goal_radius=world.goal_radius, deadline=cap,
                           clock=clock, max_rounds=SEED_POLISH[1])
                candidates.append(P)
                planner.c_known = min(planner.c_known, path_length(P))
            planner.seed_paths = []
            last_polished = planner.best_cost()
        chunk = 64
        while True:
            left = remaining_iterations()
            if left == 0 or (stop is not None and clock() >= stop):
                break
            c_tree = planner.best_cost()
            if postprocess and c_tree < last_polished * 0.98:
                cap = None if deadline is None else min(stop, clock() + 0.05 * budget)
                P = polish(world, planner.best_path(), r, rng, goal=goal, goal_radius=world.goal_radius,
                           deadline=cap, clock=clock, max_rounds=12)
                candidates.append(P)
                last_polished = c_tree
                planner.c_known = min(planner.c_known, path_length(P))
                continue
            planner.run(max_iterations=chunk if left is None else min(chunk, left), deadline=stop, clock=clock,
                        t0=t0)

    def finish():
        """Final post-processing: a few distinct routes through the tree's nodes (lazy roadmap over the
        tree, see routes.py), the tree's best branch and the best earlier polished path, polished by
        successive halving (the worse half of the candidates is dropped after each doubling of the rounds)."""
        raw = planner.best_path()
        paths = []
        tree = planner.tree
        if routes and algorithm == "rrt_star" and (deadline is None or clock() < deadline - 0.05 * budget):
            cap = None if deadline is None else clock() + 0.4 * max(0.0, deadline - clock())
            paths = distinct_routes(world, tree.X[:tree.n], tree.parent[:tree.n], goal, world.goal_radius, r,
                                    deadline=cap, clock=clock)
        stats["n_routes"] += len(paths)
        stats["passes"] += 1
        # primary candidate first: the best polished path so far (else the tree's best branch), then the next
        # best ones (a polish cut short by its time cap may have stopped in a better homotopy class)
        best = sorted(candidates, key=path_length)[:FINAL_POLISHED]
        paths = best[:1] + [raw] + best[1:] + paths
        P = polish_many(world, paths, r, rng, goal=goal, goal_radius=world.goal_radius, deadline=deadline,
                        clock=clock)
        candidates.append(P)
        planner.c_known = min(planner.c_known, path_length(P))

    if algorithm == "rrt_star" and planner.solved:
        final_reserve = FINAL_RESERVE * budget if postprocess else 0.0
        improve(None if deadline is None else deadline - final_reserve)
        if postprocess and deadline is not None:
            # anytime: when the post-processing converged early, spend the time left on more RRT* iterations
            # (in the informed set of the best polished path) and post-process again
            while True:
                ts = clock()
                finish()
                tpp = clock() - ts
                left = deadline - clock()
                if remaining_iterations() == 0 or left < max(1.5 * tpp, 0.08 * budget):
                    break
                improve(deadline - max(1.0 * tpp, 0.04 * budget))
    t_first = planner.t_first

    raw = planner.best_path()
    stats.update({"rewires": getattr(planner, "rewires", 0), "near_radius": getattr(planner, "last_radius", None),
                  "free_volume": getattr(planner, "free_volume", None), "n_nodes": planner.tree.n})
    tree = planner.tree
    common = dict(iterations=planner.iterations, collision_checks=planner.collision_checks, t_first_s=t_first,
                  algorithm=algorithm, nodes=tree.X[:tree.n].copy(), parents=tree.parent[:tree.n].copy(),
                  node_costs=tree.cost[:tree.n].copy(), stats=stats)
    if raw is None:
        return PlanResult(False, [], [], math.inf, math.inf, t_total_s=clock() - t0, **common)
    cost_raw = path_length(raw)
    final = raw
    if postprocess:
        if stats["passes"] == 0:
            finish()
        best_pp = min(candidates, key=path_length)
        final = best_pp if path_length(best_pp) < cost_raw else raw
    stats["n_polished"] = len(candidates)
    final = np.asarray(final, float)
    final[0] = start  # exact start
    return PlanResult(True, final.tolist(), np.asarray(raw).tolist(), path_length(final), cost_raw,
                      t_total_s=clock() - t0, **common)
