"""Sampling-based path planning (RRT, RRT*) for the hexarotor, in the local ENU frame.

    from gcs_scripts.planning import plan
    res = plan(world_or_scenario_dict, start, goal, time_budget_s, np.random.default_rng(seed))
"""
from .core import PlanningError, PlanResult, as_world, plan
from .rrt import RRT
from .rrt_star import RRTStar, gamma_star, near_radius

__all__ = ["plan", "PlanResult", "PlanningError", "as_world", "RRT", "RRTStar", "gamma_star", "near_radius"]
