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

from sitl.world import World

from .rrt import RRT
from .rrt_star import RRTStar
from .shortcut import path_length, polish

__all__ = ["PlanResult", "PlanningError", "plan", "as_world"]

ALGORITHMS = ("rrt", "rrt_star")


class PlanningError(ValueError):
    """Bad planning request (start/goal outside the bounds or in collision, unknown algorithm, ...)."""


@dataclass
class PlanResult:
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
        return {"path": self.path, "path_raw": self.path_raw, "t_first": self.t_first_s, "cost": self.cost,
                "iterations": self.iterations}


def as_world(world_or_scenario) -> World:
    if isinstance(world_or_scenario, World):
        return world_or_scenario
    if isinstance(world_or_scenario, dict):
        return World.from_dict(world_or_scenario, source=str(world_or_scenario.get("name") or "<dict>"))
    raise TypeError(f"expected a World or a scenario dict, got {type(world_or_scenario).__name__}")


def plan(world_or_scenario, start=None, goal=None, time_budget_s: float | None = 1.0,
         rng: np.random.Generator | None = None, *, algorithm: str = "rrt_star",
         max_iterations: int | None = None, postprocess: bool = True, goal_bias: float = 0.05,
         informed: bool = True, rewire_factor: float = 1.1, radius: float | None = None,
         rewire_before_solution: bool = False, bidirectional: bool = True,
         clock=time.perf_counter) -> PlanResult:
    """Plan a collision-free path from ``start`` to the ball of radius world.goal_radius around ``goal``.

    * ``world_or_scenario``: a :class:`sitl.world.World` or a scenario dict (validated).
    * ``start``/``goal``: ENU [x, y, z]; default: the world's.
    * ``time_budget_s``: wall-clock budget for the whole call (anytime: the best path found within it is
      returned).  ``None`` = no time limit (then ``max_iterations`` is required).
    * ``rng``: the only source of randomness.
    * ``algorithm``: "rrt" (stops at the first solution) or "rrt_star" (keeps improving).
    * ``radius``: clearance guaranteed along the path (default world.safety_radius).
    * ``postprocess``: shortcut + pull-tight the tree paths (each time the tree's best branch improves by
      > 1 %, and at the end); the shortest post-processed path is returned.
    * ``bidirectional`` (RRT* only, default True): find the first solution with the batched
      bidirectional RRT-Connect of ``connect.BatchConnect`` (vectorised Nearest/Steer/ObstacleFree per
      batch, dynamic-domain rejection, bridge-test samples for narrow passages) and continue RRT* on the
      merged, re-rooted tree; otherwise ``rewire_before_solution`` False grows a plain RRT until the first
      solution, True runs the textbook RRT* from the first iteration.
    """
    t0 = clock()
    if algorithm not in ALGORITHMS:
        raise PlanningError(f"unknown algorithm {algorithm!r}; expected one of {ALGORITHMS}")
    if time_budget_s is None and max_iterations is None:
        raise PlanningError("give time_budget_s or max_iterations")
    world = as_world(world_or_scenario)
    rng = np.random.default_rng() if rng is None else rng
    start = world.start if start is None else np.asarray(start, float).reshape(3)
    goal = world.goal if goal is None else np.asarray(goal, float).reshape(3)
    r = world.safety_radius if radius is None else float(radius)
    # build the broad-phase grid once, for the motion checks' (larger) conservative radius; the point
    # tests with radius r reuse it (a grid built for a larger margin is valid for a smaller one)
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

    def pp(path, cap):
        return polish(world, path, r, rng, goal=goal, goal_radius=world.goal_radius, deadline=cap, clock=clock)

    # ---- phase 1: search until the first solution (RRT stops there)
    reserve = 0.15 * budget if (postprocess and deadline is not None) else 0.0
    d1 = None if deadline is None else deadline - reserve
    if algorithm == "rrt_star" and bidirectional:
        d1 = None if deadline is None else deadline - 0.05 * budget
        planner.explore_bidirectional(deadline=d1, max_iterations=max_iterations, clock=clock, t0=t0)
    else:
        planner.run(max_iterations=max_iterations, deadline=d1, stop_when_solved=True, clock=clock, t0=t0)
    candidates = []  # post-processed solutions
    if algorithm == "rrt_star" and planner.solved:
        # ---- phase 2 (RRT*): improve.  Whenever the tree's best branch has improved by more than 1 %, it is
        # post-processed; the best post-processed cost tightens the informed set (c_best).
        last_polished = math.inf
        chunk = 64
        final_reserve = 0.2 * budget if postprocess else 0.0
        stop = None if deadline is None else deadline - final_reserve
        while True:
            left = remaining_iterations()
            if left == 0 or (stop is not None and clock() >= stop):
                break
            c_tree = planner.best_cost()
            if postprocess and c_tree < last_polished * 0.98:
                # quick intermediate polish (few rounds); its cost tightens the informed set
                cap = None if deadline is None else min(stop, clock() + 0.05 * budget)
                P = polish(world, planner.best_path(), r, rng, goal=goal, goal_radius=world.goal_radius,
                           deadline=cap, clock=clock, max_rounds=12)
                candidates.append(P)
                last_polished = c_tree
                planner.c_known = min(planner.c_known, path_length(P))
                continue
            planner.run(max_iterations=chunk if left is None else min(chunk, left), deadline=stop, clock=clock,
                        t0=t0)
    t_first = planner.t_first

    raw = planner.best_path()
    stats = {"rewires": getattr(planner, "rewires", 0), "near_radius": getattr(planner, "last_radius", None),
             "free_volume": getattr(planner, "free_volume", None), "n_nodes": planner.tree.n}
    tree = planner.tree
    common = dict(iterations=planner.iterations, collision_checks=planner.collision_checks, t_first_s=t_first,
                  algorithm=algorithm, nodes=tree.X[:tree.n].copy(), parents=tree.parent[:tree.n].copy(),
                  node_costs=tree.cost[:tree.n].copy(), stats=stats)
    if raw is None:
        return PlanResult(False, [], [], math.inf, math.inf, t_total_s=clock() - t0, **common)
    cost_raw = path_length(raw)
    final = raw
    if postprocess:
        # final polish: the best tree branch, then (time permitting) the best earlier candidate further
        if candidates:
            half = None if deadline is None else clock() + 0.5 * max(0.0, deadline - clock())
            candidates.append(pp(raw, half))
            best = min(candidates, key=path_length)
            candidates.append(pp(best, deadline))
        else:
            candidates.append(pp(raw, deadline))
        best_pp = min(candidates, key=path_length)
        final = best_pp if path_length(best_pp) < cost_raw else raw
    stats["n_polished"] = len(candidates)
    final = np.asarray(final, float)
    final[0] = start  # exact start
    return PlanResult(True, final.tolist(), np.asarray(raw).tolist(), path_length(final), cost_raw,
                      t_total_s=clock() - t0, **common)
