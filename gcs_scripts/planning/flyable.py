"""A flyable plan: RRT* with the flight margin, corners chosen for the flown corridor, checked, repaired or refused.

    fp = plan_flyable(world, goal, time_budget_s=1.0, seed=1)       # raises PlanRefused (one line)
    fp.result.path, fp.corners, fp.margin_m, fp.log

Steps (pure apart from the planner's time budget):

1. the start and the goal must be ``safety + margin`` clear of the obstacles (else refused: lower ``--margin``);
2. RRT* plans with the clearance ``safety + margin`` (the planner's ``radius`` argument);
3. each corner's acceptance radius is the largest (halving from 5 m) whose cut keeps ``safety + margin``, else
   the corner becomes a stop (:func:`~.corridor.corner_parameters_for`);
4. :func:`~.corridor.check_corridor` checks the flown corridor; a leg that fails its altitude tolerance (or
   its clearance) is repaired by planning again with the clearance raised by the vertical allowance (a ball
   that large covers the vertical deviation too), up to ``max_replans`` times; a takeoff or landing column too
   close to an obstacle, or a corridor still failing, is refused.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .core import PlanningError, PlanResult, plan
from .corridor import (DEFAULT_ALLOWANCE, CorridorCheck, IssueKind, TrackingAllowance, check_corridor,
                       corner_parameters_for, flight_margin)

__all__ = ["FlyablePlan", "PlanRefused", "plan_flyable"]


class PlanRefused(ValueError):
    """No flyable mission: the one-line reason is the message."""


@dataclass
class FlyablePlan:
    """A plan whose flown corridor passed :func:`~.corridor.check_corridor`.

    Attributes
    ----------
    result : PlanResult
        The planner's result (``path`` world ENU, m).
    corners : list of dict
        Per waypoint ``fly_through``, ``acceptance_radius`` (m), ``speed`` (m/s), ``hold_s`` (s).
    check : CorridorCheck
        The passed check (its ``min_leg_clearance_m``).
    margin_m : float
        Flight margin, m.
    radius_m : float
        Clearance the planner was given, m (``safety + margin``, more after a repair).
    log : list of str
        One line per repair step.
    """
    result: PlanResult
    corners: list
    check: CorridorCheck
    margin_m: float
    radius_m: float
    log: list = field(default_factory=list)


def _clear_endpoints(world, start, goal, need: float, margin: float) -> None:
    for name, p in (("start", start), ("goal", goal)):
        d = float(world.distance(np.asarray(p, float)))
        if d < need:
            raise PlanRefused(f"the {name} {[round(float(v), 2) for v in p]} is {d:.2f} m from an obstacle; the "
                              f"flight margin needs {need:.2f} m (safety {need - margin:g} + margin {margin:.2f}; "
                              f"lower it with --margin)")


def plan_flyable(world, goal=None, time_budget_s: float = 1.0, seed: int = 1, *, margin_m: float | None = None,
                 allowance: TrackingAllowance = DEFAULT_ALLOWANCE, cruise_speed: float = 4.0,
                 max_replans: int = 2, planner=plan, **plan_kw) -> FlyablePlan:
    """Plan ``world.start -> goal`` so that the flown corridor keeps ``safety + margin`` (see the module docstring).

    Parameters
    ----------
    world : World
        Obstacles, bounds, start, safety radius.
    goal : array_like of 3 float, optional
        Goal, world ENU, m (default ``world.goal``).
    time_budget_s : float or None
        RRT* budget per attempt, s (None: give ``max_iterations`` for a deterministic plan).
    seed : int
        Planner seed (attempt k uses ``seed + k``).
    margin_m : float, optional
        Flight margin, m (default :func:`~.corridor.flight_margin`).
    allowance : TrackingAllowance
        Tracking and estimator errors for the corridor check.
    cruise_speed : float
        Leg speed, m/s (the corner speeds follow from it).
    max_replans : int
        Re-plans allowed to repair the corridor.
    planner : callable
        ``plan``-like callable (test hook).
    **plan_kw
        Passed to the planner.

    Returns
    -------
    FlyablePlan

    Raises
    ------
    PlanRefused
        Start or goal too close to an obstacle, no path within the budget, a takeoff/landing column too close,
        or the corridor still failing after the re-plans.
    """
    margin = flight_margin(allowance=allowance) if margin_m is None else float(margin_m)
    r = world.safety_radius
    goal = world.goal if goal is None else np.asarray(goal, float).reshape(3)
    _clear_endpoints(world, world.start, goal, r + margin, margin)
    radius = r + margin
    log: list[str] = []
    for attempt in range(max_replans + 1):
        try:
            res = planner(world, world.start, goal, time_budget_s, np.random.default_rng(seed + attempt),
                          radius=radius, **plan_kw)
        except PlanningError as e:
            raise PlanRefused(f"planning: {e}") from None
        if not res.success:
            within = f"{time_budget_s:g} s" if time_budget_s is not None else f"{plan_kw.get('max_iterations')} iterations"
            raise PlanRefused(f"RRT* found no path within {within} keeping {radius:.2f} m from the "
                              f"obstacles (safety {r:g} + margin {margin:.2f}{' + repair' if attempt else ''}); "
                              f"the passages may be too narrow for the vehicle (--margin to lower it)")
        corners = corner_parameters_for(res.path, world, margin_m=margin, cruise_speed=cruise_speed)
        check: CorridorCheck = check_corridor(world, res.path, corners, margin_m=margin, allowance=allowance)
        if check.ok:
            return FlyablePlan(res, corners, check, margin, radius, log)
        column = [i for i in check.issues if i.kind in (IssueKind.TAKEOFF, IssueKind.LANDING)]
        if column:
            raise PlanRefused(column[0].text())
        if attempt == max_replans:
            raise PlanRefused(check.reason)
        radius += allowance.altitude_m
        log.append(f"corridor: {check.reason}; planning again keeping {radius:.2f} m")
    raise PlanRefused("unreachable")          # pragma: no cover - the loop returns or raises
