"""Geofence geometry (pure): fence areas in the local frame, the point-in-polygon test, the braking distance.

Used by :mod:`autopilot.modes.geofence` (the plan, the check and the prediction); see it for the semantics.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from autopilot.frames import lla_to_ned
from autopilot.mav_enums import MavCmd


class FenceKind(Enum):
    """Kind of a fence area; the value is its MAV_CMD."""
    POLYGON_INCLUSION = int(MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION)      # 5001
    POLYGON_EXCLUSION = int(MavCmd.NAV_FENCE_POLYGON_VERTEX_EXCLUSION)      # 5002
    CIRCLE_INCLUSION = int(MavCmd.NAV_FENCE_CIRCLE_INCLUSION)               # 5003
    CIRCLE_EXCLUSION = int(MavCmd.NAV_FENCE_CIRCLE_EXCLUSION)               # 5004


_INCLUSION = (FenceKind.POLYGON_INCLUSION, FenceKind.CIRCLE_INCLUSION)
_CIRCLES = (FenceKind.CIRCLE_INCLUSION, FenceKind.CIRCLE_EXCLUSION)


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
