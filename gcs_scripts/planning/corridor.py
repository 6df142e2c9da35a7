"""The corridor a planned mission is actually flown in, checked against the obstacles (pure: numpy + the world).

A mission made from a planned polyline is not flown on the polyline: the vehicle has a body
(:data:`VEHICLE_RADIUS_M`), it tracks its reference with some cross-track and vertical error, the reference
is flown on the *estimate* (whose error the vehicle does not see), fly-through waypoints are cut inside their
acceptance radius, and the takeoff and the landing are vertical columns below the start and the goal.

Flight margin
-------------
The planner plans with ``world.safety_radius + margin`` where ``margin = vehicle radius + tracking
allowance`` (:func:`flight_margin`).  The allowance was measured in process (``bench/plans_tracking.py``, the
same flights as ``tests/closed_loop/test_mission_tracking.py``: lockstep, on the EKF, ``px4_gazebo`` sensor
noise, calm air, controllers on the estimate, judged against the simulator's truth) on MPC_XY_CRUISE 4 m/s
missions made by :func:`~.mission.path_to_mission` with the trajectory fixes of issue 14: ``legs``, a 210 m
path of level legs, 1:3 climbs and descents and 90 deg fly-through corners, and ``bug_trap``, an RRT* plan per
seed through the 100 m bug-trap world (``sitl/worlds/bug_trap.json``), 3 m fly-through radii
(``bench/plans_tracking.py --seeds 1 2 3``; loaded 2-core AMD EPYC, numbers are vehicle-time quantities):

=========  ====  ========  =======  ======  ======  =========  =========  =========  =========
mission    seed  xt_est m  dz lvl   dz clb  dz dsc  est_h max  est_h p99  est_v max  clearance
=========  ====  ========  =======  ======  ======  =========  =========  =========  =========
legs          1      0.42     0.21    0.07    0.10       0.39       0.35       0.08          -
bug_trap      1      0.28     0.17    0.10    0.11       0.37       0.33       0.07       1.50
legs          2      0.47     0.27    0.08    0.09       0.38       0.34       0.13          -
bug_trap      2      0.28     0.05    0.16    0.07       0.34       0.31       0.12       1.41
legs          3      0.43     0.26    0.05    0.08       0.35       0.31       0.11          -
bug_trap      3      1.03     0.02    0.19    0.06       0.31       0.29       0.11       1.73
=========  ====  ========  =======  ======  ======  =========  =========  =========  =========

* cross-track of the estimate from the leg, outside the corner zones (the acceptance radius around each
  waypoint, at least 1 m): 0.42-0.47 m on the legs path (after its 90 deg turns: the turn rejoins the next leg
  just beyond the zone), 0.28 m on two bug-trap plans; one bug-trap flight (seed 3) reached 1.03 m on one leg
  (its true clearance stayed 1.73 m).  Not reproduced: its RRT* plan was time-budgeted and not saved
  (``--save`` keeps them now); seed 3 re-flown with a new time-budgeted plan gave 0.12 m, deterministic
  4000-iteration plans of seeds 1 and 2 0.27 / 0.17 m, and 40 rehearsal runs in 0-5 m/s wind (bug trap, open
  wall) stayed within 0.64 m of the polyline in 3-D, corner cuts included;
* horizontal estimator error |estimate - truth| in the air: max 0.39 m, p99 <= 0.35 m;
* vertical error of the estimate (relative to home, the mission's altitude reference) from the leg: max
  0.27 m (the first level leg, after the takeoff is accepted 0.8 m short), <= 0.19 m on climbs and descents;
  estimator vertical error max 0.13 m;
* true clearance on the bug trap 1.41-1.73 m (safety + margin 1.65 m planned).

Hence :data:`DEFAULT_ALLOWANCE`: 0.5 m cross-track (the legs' max) + 0.35 m estimator error (its p99)
horizontally (margin 0.3 + 0.85 = 1.15 m), 0.3 m + 0.15 m vertically.  Wind and gusts are not in these numbers (a rehearsal
campaign, ``fly_planned_mission --rehearse N --rehearse-wind 0:5``, measures them for a given mission).

The corridor
------------
:func:`check_corridor` checks, with clearances sampled every :data:`STEP_M` along exact obstacle distances:

* every leg at ``safety + margin`` (the planner's own guarantee when it planned with that radius);
* every leg shifted up and down by the vertical allowance (the altitude tolerance), at ``safety + margin``
  too (the vehicle may be off vertically and horizontally at once);
* every fly-through corner's cut: the triangle (P - R u_in, P, P + R u_out) swept by its chords, at
  ``safety + margin`` (the trajectory generator's cut stays inside it; its overshoot beyond the acceptance
  zone, measured <= 0.5 m inside the next leg, is within the cross-track allowance);
* the takeoff column below the start and the landing column below the last waypoint at ``margin`` (the
  world's safety radius is a planning clearance; the columns are not planned).

:func:`corner_parameters_for` picks the corners' acceptance radii at that clearance (halving R, then a stop:
the denser repair: a stop turns on the spot), so the corners of a mission it made always pass.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from .mission import corner_parameters

__all__ = ["VEHICLE_RADIUS_M", "STEP_M", "MAX_ACCEPTANCE_M", "TrackingAllowance", "DEFAULT_ALLOWANCE", "flight_margin", "IssueKind",
           "CorridorIssue", "CorridorCheck", "CorridorError", "check_corridor", "corner_parameters_for"]

#: radius of the sphere around the vehicle's centre that may not touch an obstacle, m (the simulator's
#: ``SimConfig.vehicle_radius_m``: a 0.3 m sphere hitting an obstacle is a crash)
VEHICLE_RADIUS_M = 0.3
#: sampling step of the clearance checks, m (a sampled minimum is at most STEP_M / 2 above the true one)
STEP_M = 0.1
#: largest fly-through acceptance radius of a planned mission, m (MAVSDK's default; the turn's rejoin of the
#: next leg was measured within 0.43 m of it at 3 m, 0.49 m at 5 m)
MAX_ACCEPTANCE_M = 3.0


@dataclass(frozen=True)
class TrackingAllowance:
    """How far the flown track may stray from the planned polyline (see the module docstring).

    Attributes
    ----------
    cross_track_m : float
        Horizontal tracking error of the estimate from the leg, m.
    estimator_m : float
        Horizontal error of the estimate from the truth, m.
    vertical_m : float
        Vertical tracking error of the estimate from the leg, m.
    estimator_vertical_m : float
        Vertical error of the estimate (relative to home) from the truth, m.
    """
    cross_track_m: float = 0.5
    estimator_m: float = 0.35
    vertical_m: float = 0.3
    estimator_vertical_m: float = 0.15

    @property
    def horizontal_m(self) -> float:
        """Horizontal allowance, m: cross-track plus estimator error."""
        return self.cross_track_m + self.estimator_m

    @property
    def altitude_m(self) -> float:
        """Vertical allowance (the altitude tolerance), m."""
        return self.vertical_m + self.estimator_vertical_m


DEFAULT_ALLOWANCE = TrackingAllowance()


def flight_margin(vehicle_radius_m: float = VEHICLE_RADIUS_M,
                  allowance: TrackingAllowance = DEFAULT_ALLOWANCE) -> float:
    """The clearance added to the world's safety radius for planning: body plus horizontal allowance.

    Parameters
    ----------
    vehicle_radius_m : float
        Vehicle radius, m.
    allowance : TrackingAllowance
        Measured tracking and estimator errors.

    Returns
    -------
    float
        Margin, m.
    """
    return float(vehicle_radius_m) + allowance.horizontal_m


class IssueKind(Enum):
    """What part of the flown corridor is too close to an obstacle."""
    LEG = "leg"                 #: a leg of the polyline
    ALTITUDE = "altitude"       #: a leg shifted by the altitude tolerance
    CORNER = "corner"           #: the cut of a fly-through corner
    TAKEOFF = "takeoff"         #: the vertical climb from the ground below the start
    LANDING = "landing"         #: the vertical descent to the ground below the last waypoint


@dataclass(frozen=True)
class CorridorIssue:
    """One violation.

    Attributes
    ----------
    kind : IssueKind
        Which part of the corridor.
    index : int
        Leg index (leg i joins waypoints i and i + 1) or waypoint index (corner, takeoff, landing).
    clearance_m : float
        Sampled clearance there, m.
    required_m : float
        Clearance required, m.
    where_enu_m : tuple of 3 float
        The closest point, world ENU, m.
    """
    kind: IssueKind
    index: int
    clearance_m: float
    required_m: float
    where_enu_m: tuple

    def text(self) -> str:
        """One line for the pilot.

        Returns
        -------
        str
        """
        what = {IssueKind.LEG: f"leg {self.index}", IssueKind.ALTITUDE: f"leg {self.index} (altitude tolerance)",
                IssueKind.CORNER: f"the corner cut at waypoint {self.index}",
                IssueKind.TAKEOFF: "the takeoff column", IssueKind.LANDING: "the landing column"}[self.kind]
        x, y, z = self.where_enu_m
        return (f"{what} passes {self.clearance_m:.2f} m from an obstacle at ENU ({x:.1f}, {y:.1f}, {z:.1f}); "
                f"the flown corridor needs {self.required_m:.2f} m")


@dataclass
class CorridorCheck:
    """Result of :func:`check_corridor`.

    Attributes
    ----------
    issues : list of CorridorIssue
        Violations, worst (smallest clearance minus requirement) first.
    min_leg_clearance_m : float
        Smallest sampled clearance of the legs, m.
    """
    issues: list = field(default_factory=list)
    min_leg_clearance_m: float = math.inf

    @property
    def ok(self) -> bool:
        """No violation."""
        return not self.issues

    @property
    def reason(self) -> str:
        """One line: the worst violation ('' when ok)."""
        if not self.issues:
            return ""
        more = f" (and {len(self.issues) - 1} more)" if len(self.issues) > 1 else ""
        return self.issues[0].text() + more


class CorridorError(ValueError):
    """The mission cannot be made flyable; the message is one line."""


def _samples(a, b, step: float = STEP_M) -> np.ndarray:
    """Points every <= ``step`` from a to b (both included), shape (n, 3)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    n = max(1, int(math.ceil(float(np.linalg.norm(b - a)) / step)))
    t = np.linspace(0.0, 1.0, n + 1)[:, None]
    return a + t * (b - a)


def _closest(world, pts):
    d = np.asarray(world.distance(pts), float).reshape(-1)
    k = int(np.argmin(d))
    return float(d[k]), tuple(float(v) for v in pts[k])


def _corner_chords(P, i: int, R: float, step: float = STEP_M) -> np.ndarray:
    """Sample points of the chords sweeping corner i's cut triangle with acceptance radius R, shape (n, 3)."""
    u_in = P[i] - P[i - 1]
    u_out = P[i + 1] - P[i]
    u_in = u_in / max(np.linalg.norm(u_in), 1e-12)
    u_out = u_out / max(np.linalg.norm(u_out), 1e-12)
    s = np.linspace(0.0, R, max(2, int(math.ceil(R / step)) + 1))
    pts = [_samples(P[i] - si * u_in, P[i] + si * u_out, step) for si in s]
    return np.concatenate(pts)


def check_corridor(world, path, corners, *, margin_m: float, allowance: TrackingAllowance = DEFAULT_ALLOWANCE,
                   vehicle_radius_m: float = VEHICLE_RADIUS_M, safety_radius_m: float | None = None,
                   ground_z_m: float = 0.0) -> CorridorCheck:
    """Check the corridor flown for ``path`` with per-waypoint ``corners`` (see the module docstring).

    Parameters
    ----------
    world : World
        Obstacles.
    path : array_like, shape (k, 3)
        Waypoints, world ENU, m (the first is the takeoff point, the last the landing point).
    corners : list of dict
        Per waypoint ``fly_through`` (bool) and ``acceptance_radius`` (m), as from
        :func:`~.mission.corner_parameters`.
    margin_m : float
        Flight margin, m (:func:`flight_margin`).
    allowance : TrackingAllowance
        Tracking and estimator errors (its ``altitude_m`` is the altitude tolerance).
    vehicle_radius_m : float
        Vehicle radius, m (part of ``margin_m``; kept for callers that pass it).
    safety_radius_m : float, optional
        Obstacle clearance of the plan, m (default ``world.safety_radius``).
    ground_z_m : float
        Height of the ground below the start and the goal, world ENU up, m.

    Returns
    -------
    CorridorCheck
    """
    P = np.asarray(path, float).reshape(-1, 3)
    r = world.safety_radius if safety_radius_m is None else float(safety_radius_m)
    need_leg = r + margin_m
    need_alt = need_leg
    need_col = margin_m
    out = CorridorCheck()
    dz = np.array([0.0, 0.0, allowance.altitude_m])
    for i in range(len(P) - 1):
        pts = _samples(P[i], P[i + 1])
        c, where = _closest(world, pts)
        out.min_leg_clearance_m = min(out.min_leg_clearance_m, c)
        if c < need_leg - 1e-9:
            out.issues.append(CorridorIssue(IssueKind.LEG, i, c, need_leg, where))
            continue
        c, where = _closest(world, np.concatenate([pts + dz, pts - dz]))
        if c < need_alt - 1e-9:
            out.issues.append(CorridorIssue(IssueKind.ALTITUDE, i, c, need_alt, where))
    for i in range(1, len(P) - 1):
        cp = corners[i]
        if not cp["fly_through"] or cp["acceptance_radius"] <= 0.0:
            continue
        R = min(float(cp["acceptance_radius"]), float(np.linalg.norm(P[i] - P[i - 1])),
                float(np.linalg.norm(P[i + 1] - P[i])))
        c, where = _closest(world, _corner_chords(P, i, R))
        if c < need_leg - 1e-9:
            out.issues.append(CorridorIssue(IssueKind.CORNER, i, c, need_leg, where))
    for kind, k in ((IssueKind.TAKEOFF, 0), (IssueKind.LANDING, len(P) - 1)):
        top = P[k]
        c, where = _closest(world, _samples((top[0], top[1], ground_z_m), top))
        if c < need_col - 1e-9:
            out.issues.append(CorridorIssue(kind, k, c, need_col, where))
    out.issues.sort(key=lambda s: s.clearance_m - s.required_m)
    return out


def corner_parameters_for(path, world, *, margin_m: float, safety_radius_m: float | None = None,
                          **kw) -> list[dict]:
    """:func:`~.mission.corner_parameters` with the cut checked at ``safety + margin`` (the flown corridor).

    Parameters
    ----------
    path : array_like, shape (k, 3)
        Waypoints, world ENU, m.
    world : World
        Obstacles.
    margin_m : float
        Flight margin, m.
    safety_radius_m : float, optional
        Obstacle clearance of the plan, m (default ``world.safety_radius``).
    **kw
        Passed to :func:`~.mission.corner_parameters` (cruise_speed, max_acceptance, ...).

    Returns
    -------
    list of dict
        Per waypoint ``fly_through``, ``acceptance_radius`` (m), ``speed`` (m/s), ``hold_s`` (s).
    """
    r = world.safety_radius if safety_radius_m is None else float(safety_radius_m)
    kw.setdefault("max_acceptance", MAX_ACCEPTANCE_M)
    return corner_parameters(path, world, safety_radius=r + margin_m, **kw)
