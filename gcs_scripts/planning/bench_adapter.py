"""Adapter to the shared planning benchmark harness:
``plan(scenario: dict, time_budget_s: float, seed: int) -> dict``."""
from __future__ import annotations

import numpy as np

from .core import plan as _plan


def plan(scenario: dict, time_budget_s: float, seed: int) -> dict:
    res = _plan(scenario, None, None, time_budget_s, np.random.default_rng(int(seed)), algorithm="rrt_star")
    return {"path": res.path or None, "path_raw": res.path_raw or None, "t_first": res.t_first_s,
            "n_checks": res.collision_checks, "iterations": res.iterations, "cost": res.cost,
            "t_solve": res.t_total_s}


def plan_rrt(scenario: dict, time_budget_s: float, seed: int) -> dict:
    """Plain RRT (first solution, then post-processing) for comparison."""
    res = _plan(scenario, None, None, time_budget_s, np.random.default_rng(int(seed)), algorithm="rrt")
    return {"path": res.path or None, "path_raw": res.path_raw or None, "t_first": res.t_first_s,
            "n_checks": res.collision_checks, "iterations": res.iterations, "cost": res.cost}
