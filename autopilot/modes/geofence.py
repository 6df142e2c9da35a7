"""Geofence: polygons and circles (inclusion/exclusion), the home cylinder, and the breach prediction (pure).

PX4 ``navigator/geofence.cpp`` and ``geofence_breach_avoidance``, reduced to what a multicopter needs:

* The plan is the MAV_MISSION_TYPE_FENCE items (MAVLink mission protocol): a polygon is ``param1``
  consecutive NAV_FENCE_POLYGON_VERTEX_INCLUSION/EXCLUSION items (the vertex count is in each item's
  ``param1``), a circle one NAV_FENCE_CIRCLE_INCLUSION/EXCLUSION item with its radius in ``param1``;
  NAV_FENCE_RETURN_POINT is stored and ignored (PX4).  The areas are projected into the local NED frame of
  the origin (:func:`autopilot.frames.lla_to_ned`); altitudes of fence items are ignored (PX4).
* A position is inside the fence when it is inside every inclusion area and outside every exclusion area
  (PX4 ``isInsidePolygonOrCircle``), closer to home than ``GF_MAX_HOR_DIST`` and lower above home than
  ``GF_MAX_VER_DIST`` (0: off).  A circle of radius 0 or NaN (a placeholder some ground stations send;
  PX4 stores it) is stored and never breaches.  Geometry: :mod:`autopilot.modes.geofence_geometry`.
* Prediction (``GF_PREDICT``): the test point is the position plus the braking distance along the
  horizontal velocity, the distance a jerk-limited stop at ``MPC_ACC_HOR`` / ``MPC_JERK_AUTO`` needs
  (PX4 ``computeBrakingDistanceMultirotor``, without its extra 0.2 s check interval as the check runs
  every commander pass, 8 ms), and the altitude plus the vertical braking distance of a climb.  So the action fires
  where braking still stops the vehicle at the boundary, not after it has crossed.

Deliberately unlike PX4: an area that does not contain home is kept (PX4 drops it with "Geofence
invalid, doesn't contain Home position"), so a vehicle that starts inside an exclusion area is refused
arming instead of silently losing the area.  ``GF_PREDICT`` defaults to 1 (PX4 v1.15: 0, experimental
there because of its loiter-point generation, which is not used here: the vehicle brakes and holds).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from autopilot.control.traj_math import braking_distance

from autopilot.modes.geofence_geometry import (FenceArea, FenceKind, areas_from_items,  # noqa: F401 (re-exported)
                                               braking_distance_m, point_in_polygon)
from autopilot.params import INT32, ParamDef

#: distance added to the predicted stop point, m (tracking and estimation error)
PREDICT_MARGIN_M = 1.0

PARAMS = (
    ParamDef("GF_PREDICT", 1, 0, 1, "", "Pre-emptive geofence triggering from the braking distance", INT32,
             ((0, "Disabled"), (1, "Enabled"))),
)


class Violation(Enum):
    """What a position violates; the value completes "Geofence violation: ..." (PX4's texts)."""
    MAX_HOR_DIST = "exceeding maximum distance to Home"
    MAX_VER_DIST = "exceeding maximum altitude above Home"
    OUTSIDE_INCLUSION = "outside an inclusion area"
    INSIDE_EXCLUSION = "inside an exclusion area"


#: why arming is refused, short enough for one STATUSTEXT after "Arming denied: " (50 characters)
_PREARM_REASON = {Violation.MAX_HOR_DIST: "geofence: too far from Home",
                  Violation.MAX_VER_DIST: "geofence: too high above Home",
                  Violation.OUTSIDE_INCLUSION: "outside a geofence inclusion area",
                  Violation.INSIDE_EXCLUSION: "inside a geofence exclusion area"}


def _flight_text(v: Violation) -> str:
    """PX4's STATUSTEXT for a violation in flight (polygons and circles share one text there)."""
    if v in (Violation.OUTSIDE_INCLUSION, Violation.INSIDE_EXCLUSION):
        return "Geofence violation: approaching or outside geofence"
    return f"Geofence violation: {v.value}"


@dataclass(frozen=True)
class GeofenceStatus:
    """The result of one geofence check.

    Attributes
    ----------
    breached : bool
        The current position violates the fence.
    predicted : bool
        The predicted stop point violates it (False with ``GF_PREDICT`` 0).
    violation : Violation or None
        The first violation found (current position first, then the prediction).
    rising : bool
        ``triggered`` became True at this check (for the pilot's text).
    test_point_ned_m : tuple of 3 float
        Where the prediction says the vehicle would stop, local NED, m.
    """
    breached: bool = False
    predicted: bool = False
    violation: Violation | None = None
    rising: bool = False
    test_point_ned_m: tuple = (0.0, 0.0, 0.0)

    @property
    def triggered(self) -> bool:
        """Breached or predicted: what the failsafe acts on."""
        return self.breached or self.predicted

    @property
    def text(self) -> str:
        """PX4's "Geofence violation: ..." text ('' when not triggered)."""
        return _flight_text(self.violation) if self.violation is not None else ""

    @property
    def prearm_reason(self) -> str:
        """Why arming is refused, e.g. "inside a geofence exclusion area" ('' when not breached)."""
        return _PREARM_REASON[self.violation] if self.breached else ""


CLEAR = GeofenceStatus()


class Geofence:
    """The fence plan and its check (state: the plan, its projection, the last result).

    Parameters
    ----------
    params : mapping of str to float
        Parameter store: ``GF_MAX_HOR_DIST``, ``GF_MAX_VER_DIST``, ``GF_PREDICT``, ``MPC_ACC_HOR``,
        ``MPC_JERK_AUTO``, ``MPC_ACC_DOWN_MAX`` (read at each check).

    Attributes
    ----------
    items : tuple of MissionItem
        The fence plan as uploaded.
    version : int
        Its version (the mission protocol's fence version).
    areas : tuple of FenceArea
        The plan in the local frame of the last origin (empty before an origin is known).
    """

    #: let a check with nothing to check mark :attr:`idle_version`; False: every pass calls :meth:`check`
    #: (tests/unit/test_commander_fast.py compares both over a flight)
    idle_skip = True

    def __init__(self, params):
        self.p = params
        self.items: tuple = ()
        self.version = 0
        self.areas: tuple[FenceArea, ...] = ()
        self._origin: tuple | None = None
        self._triggered = False
        self._max_version = None          # registry version of _max_on (None: read at every check)
        self._max_on = False              # GF_MAX_HOR_DIST or GF_MAX_VER_DIST is on (> 0)
        #: the registry version at which the last check found nothing to check (no plan, both GF_MAX_* off): until
        #: the plan, the origin object or the version changes, a check returns CLEAR and changes nothing, so the
        #: commander pass takes CLEAR without calling (see :attr:`idle_skip`); None: check
        self.idle_version = None

    def set_plan(self, items, version: int) -> None:
        """Take a new fence plan (the areas are rebuilt at the next check).

        Parameters
        ----------
        items : sequence of MissionItem
            MAV_MISSION_TYPE_FENCE items, seq order.
        version : int
            Plan version.
        """
        self.items = tuple(items)
        self.version = int(version)
        self._origin = None
        self.areas = ()
        self.idle_version = None

    def _project(self, origin_lla: tuple | None) -> None:
        if origin_lla is None or not self.items:
            self.areas = ()
            self._origin = origin_lla
            return
        if origin_lla != self._origin:
            self._origin = tuple(origin_lla)
            self.areas = areas_from_items(self.items, self._origin)

    def violation_at(self, pos_ned_m, home_ned_m) -> Violation | None:
        """The first violation of a point (home cylinder first, then the areas in plan order).

        Parameters
        ----------
        pos_ned_m : tuple of 3 float
            The point, local NED, m.
        home_ned_m : tuple of 3 float or None
            Home, local NED, m (None: the home cylinder is not checked).

        Returns
        -------
        Violation or None
        """
        p = self.p
        if home_ned_m is not None:
            max_hor, max_ver = p["GF_MAX_HOR_DIST"], p["GF_MAX_VER_DIST"]
            if max_hor > 0 and math.hypot(pos_ned_m[0] - home_ned_m[0], pos_ned_m[1] - home_ned_m[1]) > max_hor:
                return Violation.MAX_HOR_DIST
            if max_ver > 0 and home_ned_m[2] - pos_ned_m[2] > max_ver:
                return Violation.MAX_VER_DIST
        for a in self.areas:
            if not a.allows(pos_ned_m[0], pos_ned_m[1]):
                return Violation.OUTSIDE_INCLUSION if a.inclusion else Violation.INSIDE_EXCLUSION
        return None

    def test_point(self, pos_ned_m, vel_ned_m_s) -> tuple:
        """The predicted stop point: position plus the braking distances along the velocity.

        Parameters
        ----------
        pos_ned_m : tuple of 3 float
            Position, local NED, m.
        vel_ned_m_s : tuple of 3 float
            Velocity, local NED, m/s.

        Returns
        -------
        tuple of 3 float
            Local NED, m.  Down only moves for a climb (the altitude limit is an upper one).
        """
        p = self.p
        vn, ve, vd = vel_ned_m_s
        sp = math.hypot(vn, ve)
        n, e, d = pos_ned_m
        if sp > 1e-3:
            # where a HOLD brakes to (the navigator's stop point, PX4 calculate_breaking_stop): one formula
            jerk = p["MPC_JERK_AUTO"]
            # plus a 1 m margin, so the vehicle stops outside the fence despite tracking and estimation error
            s = braking_distance(sp, jerk, p["MPC_ACC_HOR"], 0.6 * jerk) + PREDICT_MARGIN_M
            n, e = n + vn / sp * s, e + ve / sp * s
        if vd < 0.0:
            d = d - braking_distance_m(vd, p["MPC_ACC_DOWN_MAX"], p["MPC_JERK_AUTO"])
        return (n, e, d)

    def check(self, pos_ned_m, vel_ned_m_s, home_ned_m, origin_lla) -> GeofenceStatus:
        """Check the position and (``GF_PREDICT``) the predicted stop point.

        Parameters
        ----------
        pos_ned_m : tuple of 3 float
            Position, local NED, m.
        vel_ned_m_s : tuple of 3 float
            Velocity, local NED, m/s.
        home_ned_m : tuple of 3 float or None
            Home, local NED, m.
        origin_lla : tuple of 3 float or None
            Local frame origin (lat deg, lon deg, alt AMSL m); None: no fence areas yet.

        Returns
        -------
        GeofenceStatus
            :data:`CLEAR` when nothing is configured.
        """
        if origin_lla is not self._origin or (self.areas and not self.items):
            self._project(origin_lla)           # (with the same origin object it would keep everything as it is)
        p = self.p
        if not self.areas:
            version = getattr(p, "version", None)          # the GF_MAX_* limits, read once per registry version
            if version is None or version != self._max_version:
                self._max_version = version
                self._max_on = p["GF_MAX_HOR_DIST"] > 0 or p["GF_MAX_VER_DIST"] > 0
            if home_ned_m is None or not self._max_on:
                self._triggered = False
                if not self._max_on and not self.items and version is not None and self.idle_skip:
                    self.idle_version = version             # CLEAR for any home until the plan, origin or version moves
                return CLEAR
        self.idle_version = None
        now = self.violation_at(pos_ned_m, home_ned_m)
        tp = tuple(pos_ned_m)
        ahead = None
        if int(p["GF_PREDICT"]):
            tp = self.test_point(pos_ned_m, vel_ned_m_s)
            ahead = self.violation_at(tp, home_ned_m)
        triggered = now is not None or ahead is not None
        rising = triggered and not self._triggered
        self._triggered = triggered
        return GeofenceStatus(now is not None, ahead is not None, now if now is not None else ahead, rising, tp)
