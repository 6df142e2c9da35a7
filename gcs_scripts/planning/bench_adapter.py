"""Adapter to the shared planning benchmark harness:
``plan(scenario: dict, time_budget_s: float, seed: int) -> dict``."""
from __future__ import annotations

import numpy as np

from .core import plan as _plan


def plan(scenario: dict, time_budget_s: float, seed: int) -> dict:
    """RRT* (the default planner, with post-processing) for the shared benchmark harness.

    Parameters
    ----------
    scenario : dict
        Benchmark scenario (the world JSON format, local ENU, m).
    time_budget_s : float
        Wall-clock budget, s.
    seed : int
        Seed of the ``numpy.random.Generator``.

    Returns
    -------
    dict
        ``path`` and ``path_raw`` (lists of ENU points, m, or None), ``t_first`` (s), ``n_checks``,
        ``iterations``, ``cost`` (m), ``t_solve`` (s).
    """
    res = _plan(scenario, None, None, time_budget_s, np.random.default_rng(int(seed)), algorithm="rrt_star")
    return {"path": res.path or None, "path_raw": res.path_raw or None, "t_first": res.t_first_s,
            "n_checks": res.collision_checks, "iterations": res.iterations, "cost": res.cost,
            "t_solve": res.t_total_s}


def plan_rrt(scenario: dict, time_budget_s: float, seed: int) -> dict:
    """Plain RRT (first solution, then post-processing) for comparison.

    Parameters
    ----------
    scenario : dict
        Benchmark scenario (the world JSON format, local ENU, m).
    time_budget_s : float
        Wall-clock budget, s.
    seed : int
        Seed of the ``numpy.random.Generator``.

    Returns
    -------
    dict
        ``path`` and ``path_raw`` (lists of ENU points, m, or None), ``t_first`` (s), ``n_checks``,
        ``iterations``, ``cost`` (m).
    """
    res = _plan(scenario, None, None, time_budget_s, np.random.default_rng(int(seed)), algorithm="rrt")
    return {"path": res.path or None, "path_raw": res.path_raw or None, "t_first": res.t_first_s,
            "n_checks": res.collision_checks, "iterations": res.iterations, "cost": res.cost}
