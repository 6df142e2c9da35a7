"""Where RTL goes and how high it flies there (PX4 v1.15 ``RTL::findRtlDestination`` / ``computeReturnAltitude``).

Pure functions, local NED frame:

* :func:`return_height_m` -- the return altitude above the destination: ``RTL_RETURN_ALT``, lowered near
  the destination by the ``RTL_CONE_ANG`` cone (only within ``RTL_MIN_DIST``), never below
  ``2 * NAV_ACC_RAD`` outside the acceptance radius, and never below the current altitude (RTL does not
  descend before it is over the destination).
* :func:`rally_points_ned` -- the rally points (MAV_CMD_NAV_RALLY_POINT items) placed in the local frame.
* :func:`choose_destination` -- home or the closest rally point as ``RTL_TYPE`` says.

``RTL_TYPE`` values (PX4 v1.15): 0 closest of home and the rally points; 1 closest rally point or mission
landing, home only when there is neither; 2 mission path (fast-forward to the landing, else reverse to
home; rally points ignored); 3 closest of home, mission landing and the rally points.  Following the
mission (type 2) and mission landings (types 1 and 3) are not implemented: those parts fall back to the
direct return, with a status text (see :class:`DestinationChoice`).
"""
from __future__ import annotations

import math
from enum import Enum, IntEnum
from typing import NamedTuple

from autopilot.mav_enums import MavCmd
from autopilot.modes.mission_geometry import item_to_local_ned

#: A rally point is taken only if it is this much closer than the best destination so far, m (PX4).
MIN_DIST_THRESHOLD_M = 2.0


class RtlType(IntEnum):
    """``RTL_TYPE`` values (PX4 v1.15 ``rtl_params.c``)."""
    HOME_OR_RALLY = 0           #: closest of home and the rally points, direct path
    LANDING_OR_RALLY = 1        #: closest rally point / mission landing other than home, direct path
    MISSION_PATH = 2            #: mission path to its landing, else reverse mission to home
    CLOSEST = 3                 #: closest of home, mission landing start and rally points


class DestinationKind(Enum):
    """What the chosen destination is."""
    HOME = "home"
    RALLY = "rally"


class RtlDestination(NamedTuple):
    """The RTL destination.

    Attributes
    ----------
    pos_ned_m : tuple of 3 float
        Landing point, local NED, m (its ``d`` is the ground the return altitude is measured from).
    yaw_rad : float
        Heading to take over the destination, rad (home: the heading when home was set; rally: NaN, keep).
    kind : DestinationKind
        Home or a rally point.
    rally_index : int
        Index of the rally point in the rally plan (-1 for home).
    """
    pos_ned_m: tuple
    yaw_rad: float
    kind: DestinationKind
    rally_index: int = -1


class DestinationChoice(NamedTuple):
    """The result of :func:`choose_destination`.

    Attributes
    ----------
    destination : RtlDestination
        Where to go.
    texts : tuple of str
        Status texts for the pilot (an ``RTL_TYPE`` part that is not implemented and its fallback).
    """
    destination: RtlDestination
    texts: tuple = ()


def return_height_m(dist_m: float, height_m: float, return_alt_m: float, cone_deg: float, min_dist_m: float,
                    acc_rad_m: float) -> float:
    """Return altitude above the destination (PX4 v1.15 ``RTL::computeReturnAltitude``, multicopter).

    With ``cone_deg`` > 0: ``return_alt_m``; within ``min_dist_m`` of the destination at most the cone's
    height ``dist_m / tan(cone)`` (half angle clamped to 1..89 deg); outside the acceptance radius at
    least ``2 * acc_rad_m``; inside it ``2 * dist_m``; finally clamped to [current height,
    ``return_alt_m``] (the current height wins when it is above ``return_alt_m``).  With ``cone_deg`` 0:
    ``max(height_m, return_alt_m)``.

    Parameters
    ----------
    dist_m : float
        Horizontal distance from the vehicle to the destination, m.
    height_m : float
        Vehicle altitude above the destination, m.
    return_alt_m : float
        ``RTL_RETURN_ALT``, m above the destination.
    cone_deg : float
        ``RTL_CONE_ANG``, half angle of the cone, deg (0: no cone).
    min_dist_m : float
        ``RTL_MIN_DIST``, radius within which the cone applies, m.
    acc_rad_m : float
        ``NAV_ACC_RAD``, horizontal acceptance radius, m.

    Returns
    -------
    float
        Return altitude above the destination, m.
    """
    if cone_deg <= 0:
        return max(height_m, return_alt_m)
    ret = return_alt_m
    if dist_m <= acc_rad_m:
        ret = 2.0 * dist_m
    else:
        if dist_m <= min_dist_m:
            half_angle_rad = math.radians(min(max(cone_deg, 1.0), 89.0))
            ret = min(dist_m / math.tan(half_angle_rad), ret)
        ret = max(ret, 2.0 * acc_rad_m)
    # PX4 math::constrain(val, lo, hi): lo wins when lo > hi
    return height_m if ret < height_m else min(ret, return_alt_m)


def rally_points_ned(items, origin_lla: tuple | None, home) -> list:
    """Rally points (MAV_CMD_NAV_RALLY_POINT items) in the local NED frame.

    Parameters
    ----------
    items : iterable of MISSION_ITEM_INT-like
        The rally plan (``frame``, ``command``, ``x``/``y`` degE7, ``z`` m in the item's frame).
    origin_lla : tuple of 3 float or None
        Local frame origin (lat deg, lon deg, alt AMSL m); None: no points.
    home : Home or None
        Home (relative altitudes are above it).

    Returns
    -------
    list of (int, tuple of 3 float)
        (index in the plan, position local NED m) for every rally point with a position.
    """
    out = []
    for i, it in enumerate(items):
        if it.command != MavCmd.NAV_RALLY_POINT:
            continue
        ned = item_to_local_ned(it, origin_lla, home)
        if ned is not None and all(math.isfinite(v) for v in ned):
            out.append((i, ned))
    return out


def _hdist(a, b) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


def choose_destination(pos_ned_m, home, rally, rtl_type: int, mission_has_landing: bool = False,
                       has_mission: bool = False) -> DestinationChoice:
    """Home or a rally point, as ``RTL_TYPE`` says (PX4 v1.15 ``RTL::findRtlDestination``, multicopter).

    Types 0 and 3: the closest of home and the rally points; 1: the closest rally point, home only without
    one; 2: home (rally points are ignored).  A rally point must be :data:`MIN_DIST_THRESHOLD_M` closer
    than the best choice so far.  Unknown values act as 0.

    Parameters
    ----------
    pos_ned_m : tuple of 3 float
        Vehicle position, local NED, m.
    home : Home
        Home (``ned_m``, ``yaw_rad``).
    rally : list of (int, tuple of 3 float)
        Rally points from :func:`rally_points_ned`.
    rtl_type : int
        ``RTL_TYPE``.
    mission_has_landing : bool
        The mission has a landing pattern (DO_LAND_START): types 1 and 3 would consider it (not
        implemented: a text says so).
    has_mission : bool
        A mission is loaded: type 2 would follow it (not implemented: a text says so).

    Returns
    -------
    DestinationChoice
        The destination and any status texts.
    """
    best = RtlDestination(tuple(home.ned_m), home.yaw_rad, DestinationKind.HOME)
    texts = []
    if rtl_type == RtlType.MISSION_PATH:
        if has_mission:
            texts.append("RTL: mission path return not supported, returning directly")
        return DestinationChoice(best, tuple(texts))
    if rtl_type in (RtlType.LANDING_OR_RALLY, RtlType.CLOSEST) and mission_has_landing:
        texts.append("RTL: mission landing not supported, returning directly")
    min_dist = math.inf if rtl_type == RtlType.LANDING_OR_RALLY else _hdist(pos_ned_m, home.ned_m)
    for index, ned in rally:
        d = _hdist(pos_ned_m, ned)
        if d + MIN_DIST_THRESHOLD_M < min_dist:
            min_dist = d
            best = RtlDestination(tuple(ned), math.nan, DestinationKind.RALLY, index)
    return DestinationChoice(best, tuple(texts))
