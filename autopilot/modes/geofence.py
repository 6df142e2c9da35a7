"""Geofence: polygons and circles (inclusion/exclusion), the home cylinder, and the breach prediction (pure).

PX4 ``navigator/geofence.cpp`` and ``geofence_breach_avoidance``, reduced to what a multicopter needs:

* The plan is the MAV_MISSION_TYPE_FENCE items (MAVLink mission protocol): a polygon is ``param1``
  consecutive NAV_FENCE_POLYGON_VERTEX_INCLUSION/EXCLUSION items (the vertex count is in each item's
  ``param1``), a circle one NAV_FENCE_CIRCLE_INCLUSION/EXCLUSION item with its radius in ``param1``;
  NAV_FENCE_RETURN_POINT is stored and ignored (PX4).  The areas are projected into the local NED frame of
  the origin (:func:`autopilot.frames.lla_to_ned`); altitudes of fence items are ignored (PX4).
* A position is inside the fence when it is inside every inclusion area and outside every exclusion area
  (PX4 ``isInsidePolygonOrCircle``), closer to home than ``GF_MAX_HOR_DIST`` and lower above home than
  ``GF_MAX_VER_DIST`` (0: off).  A circle of radius 0 (MAVSDK-Python's geofence example sends one as a
  placeholder) is stored and never breaches.
* Prediction (``GF_PREDICT``): the test point is the position plus the braking distance along the
  horizontal velocity, the distance a jerk-limited stop at ``MPC_ACC_HOR`` / ``MPC_JERK_AUTO`` needs
  (PX4 ``computeBrakingDistanceMultirotor``, without its extra 0.2 s check interval as the check runs
  every tick), and the altitude plus the vertical braking distance of a climb.  So the action fires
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

from autopilot.frames import lla_to_ned
from autopilot.mav_enums import MavCmd
from autopilot.params import INT32, ParamDef

PARAMS = (
    ParamDef("GF_PREDICT", 1, 0, 1, "", "Pre-emptive geofence triggering from the braking distance", INT32,
             ((0, "Disabled"), (1, "Enabled"))),
)


class FenceKind(Enum):
    """Kind of a fence area; the value is its MAV_CMD."""
    POLYGON_INCLUSION = int(MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION)      # 5001
    POLYGON_EXCLUSION = int(MavCmd.NAV_FENCE_POLYGON_VERTEX_EXCLUSION)      # 5002
    CIRCLE_INCLUSION = int(MavCmd.NAV_FENCE_CIRCLE_INCLUSION)               # 5003
    CIRCLE_EXCLUSION = int(MavCmd.NAV_FENCE_CIRCLE_EXCLUSION)               # 5004


_INCLUSION = (FenceKind.POLYGON_INCLUSION, FenceKind.CIRCLE_INCLUSION)
_CIRCLES = (FenceKind.CIRCLE_INCLUSION, FenceKind.CIRCLE_EXCLUSION)


class Violation(Enum):
    """What a position violates; the value completes "Geofence violation: ..." (PX4's texts)."""
    MAX_HOR_DIST = "exceeding maximum distance to Home"
    MAX_VER_DIST = "exceeding maximum altitude above Home"
    OUTSIDE_INCLUSION = "outside an inclusion area"
    INSIDE_EXCLUSION = "inside an exclusion area"


def _flight_text(v: Violation) -> str:
    """PX4's STATUSTEXT for a violation in flight (polygons and circles share one text there)."""
    if v in (Violation.OUTSIDE_INCLUSION, Violation.INSIDE_EXCLUSION):
        return "Geofence violation: approaching or outside geofence"
    return f"Geofence violation: {v.value}"


@dataclass(frozen=True)
class FenceArea:
    """One fence area in the local frame.

    Attributes
    ----------
    kind : FenceKind
        Polygon or circle, inclusion or exclusion.
    seq : int
        Sequence number of its first fence item.
    vertices_ne_m : tuple of (float, float)
        Polygon vertices (north, east), local NED, m; empty for a circle.
    center_ne_m : tuple of (float, float)
        Circle centre (north, east), local NED, m.
    radius_m : float
        Circle radius, m (0: a placeholder that never breaches).
    """
    kind: FenceKind
    seq: int
    vertices_ne_m: tuple = ()
    center_ne_m: tuple = (0.0, 0.0)
    radius_m: float = 0.0

    @property
    def inclusion(self) -> bool:
        """True for an inclusion area (the vehicle must stay inside)."""
        return self.kind in _INCLUSION

    def contains(self, north_m: float, east_m: float) -> bool:
        """Whether a point is inside the area (a circle's rim and beyond are outside).

        Parameters
        ----------
        north_m, east_m : float
            The point, local NED, m.

        Returns
        -------
        bool
        """
        if self.kind in _CIRCLES:
            dn, de = north_m - self.center_ne_m[0], east_m - self.center_ne_m[1]
            return dn * dn + de * de < self.radius_m * self.radius_m
        return point_in_polygon(north_m, east_m, self.vertices_ne_m)

    def allows(self, north_m: float, east_m: float) -> bool:
        """Whether a point respects the area: inside an inclusion, outside an exclusion, anywhere for radius 0.

        Parameters
        ----------
        north_m, east_m : float
            The point, local NED, m.

        Returns
        -------
        bool
        """
        if self.kind in _CIRCLES and not self.radius_m > 0.0:
            return True
        return self.contains(north_m, east_m) == self.inclusion


def point_in_polygon(north_m: float, east_m: float, vertices_ne_m) -> bool:
    """Even-odd ray test (W. R. Franklin's PNPOLY, as PX4 ``Geofence::insidePolygon``).

    Parameters
    ----------
    north_m, east_m : float
        The point, local NED, m.
    vertices_ne_m : sequence of (float, float)
        Polygon vertices (north, east), m, in order, not self-intersecting; closed implicitly.

    Returns
    -------
    bool
        True inside; fewer than 3 vertices are never inside.
    """
    n = len(vertices_ne_m)
    if n < 3:
        return False
    inside = False
    j = n - 1
    for i in range(n):
        ni, ei = vertices_ne_m[i]
        nj, ej = vertices_ne_m[j]
        if (ei >= east_m) != (ej >= east_m) and north_m <= (nj - ni) * (east_m - ei) / (ej - ei) + ni:
            inside = not inside
        j = i
    return inside


def areas_from_items(items, origin_lla: tuple) -> tuple[FenceArea, ...]:
    """Build the fence areas from stored fence items.

    Parameters
    ----------
    items : sequence of MissionItem
        MAV_MISSION_TYPE_FENCE items in seq order (``command``, ``param1``, ``lat_deg``, ``lon_deg``, ``seq``).
    origin_lla : tuple of 3 float
        Local frame origin (lat deg, lon deg, alt AMSL m).

    Returns
    -------
    tuple of FenceArea
        In plan order.  A polygon whose vertex count runs past the end of the plan, or whose count is below
        3, is dropped (PX4 skips a 0-vertex polygon; the upload already refuses fewer than 3).
    """
    lat0, lon0, alt0 = origin_lla

    def ne(it):
        n, e, _ = lla_to_ned(it.lat_deg, it.lon_deg, alt0, lat0, lon0, alt0)
        return (n, e)
    areas: list[FenceArea] = []
    i = 0
    while i < len(items):
        it = items[i]
        try:
            kind = FenceKind(int(it.command))
        except ValueError:           # return point (5000) or anything else: no area
            i += 1
            continue
        if kind in _CIRCLES:
            r = it.param1 if math.isfinite(it.param1) else 0.0
            areas.append(FenceArea(kind, it.seq, center_ne_m=ne(it), radius_m=max(0.0, r)))
            i += 1
            continue
        count = int(it.param1) if math.isfinite(it.param1) else 0
        if count < 3 or i + count > len(items):
            i += max(1, count)
            continue
        areas.append(FenceArea(kind, it.seq, vertices_ne_m=tuple(ne(v) for v in items[i:i + count])))
        i += count
    return tuple(areas)


def braking_distance_m(speed_m_s: float, accel_m_s2: float, jerk_m_s3: float) -> float:
    """Distance a jerk-limited stop from ``speed_m_s`` needs (starting at zero acceleration).

    Trapezoidal deceleration profile: with ``v > a^2/j`` it is ``v^2/(2a) + v a/(2j)``; below, the
    acceleration peaks at ``sqrt(v j)`` and the distance is ``v sqrt(v/j)``.

    Parameters
    ----------
    speed_m_s : float
        Speed now, m/s (its sign is ignored).
    accel_m_s2 : float
        Deceleration limit, m/s^2 (> 0).
    jerk_m_s3 : float
        Jerk limit, m/s^3 (> 0; inf: no jerk limit).

    Returns
    -------
    float
        Distance, m.
    """
    v = abs(speed_m_s)
    if v <= 0.0:
        return 0.0
    a, j = accel_m_s2, jerk_m_s3
    if not math.isfinite(j):
        return v * v / (2.0 * a)
    if v > a * a / j:
        return v * v / (2.0 * a) + v * a / (2.0 * j)
    return v * math.sqrt(v / j)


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
        """Why arming is refused, e.g. "geofence violation: inside an exclusion area" ('' when not breached)."""
        return f"geofence violation: {self.violation.value}" if self.breached else ""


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

    def __init__(self, params):
        self.p = params
        self.items: tuple = ()
        self.version = 0
        self.areas: tuple[FenceArea, ...] = ()
        self._origin: tuple | None = None
        self._triggered = False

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
            s = braking_distance_m(sp, p["MPC_ACC_HOR"], p["MPC_JERK_AUTO"])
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
        self._project(origin_lla)
        p = self.p
        if not self.areas and home_ned_m is None:
            self._triggered = False
            return CLEAR
        if not self.areas and not (p["GF_MAX_HOR_DIST"] > 0 or p["GF_MAX_VER_DIST"] > 0):
            self._triggered = False
            return CLEAR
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
