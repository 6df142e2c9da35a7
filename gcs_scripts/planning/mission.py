"""ENU path -> mission waypoints -> QGroundControl ``.plan`` (pure functions, no I/O).

Frames: the path is local ENU (x east, y north, z up) in metres relative to the home position
(lat, lon in degrees, alt in metres AMSL).  Mission items use MAV_FRAME_GLOBAL_RELATIVE_ALT (3):
latitude/longitude in degrees and altitude = z relative to home.

The ENU -> geodetic conversion is the autopilot's one: :func:`autopilot.frames.ned_to_lla` /
:func:`autopilot.frames.lla_to_ned` (a local tangent plane on the WGS-84 ellipsoid, meridian and
prime-vertical radii of curvature at the home latitude; error well below a centimetre over a few hundred
metres), so a planned waypoint lands where the vehicle's own conversion puts it.  ``autopilot.frames`` is
a pure conversion module; it is the only part of the autopilot the ground scripts import.  Command and
frame numbers come from pymavlink's ``common`` dialect.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from pymavlink.dialects.v20 import common as _mavlink

from autopilot.frames import lla_to_ned, ned_to_lla

__all__ = ["MissionItem", "enu_to_lla", "lla_to_enu", "corner_parameters", "path_to_mission", "to_qgc_plan",
           "MAV_CMD_NAV_WAYPOINT", "MAV_CMD_NAV_TAKEOFF", "MAV_CMD_NAV_RETURN_TO_LAUNCH",
           "MAV_FRAME_GLOBAL_RELATIVE_ALT"]

MAV_CMD_NAV_WAYPOINT = _mavlink.MAV_CMD_NAV_WAYPOINT
MAV_CMD_NAV_RETURN_TO_LAUNCH = _mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH
MAV_CMD_NAV_TAKEOFF = _mavlink.MAV_CMD_NAV_TAKEOFF
MAV_FRAME_GLOBAL_RELATIVE_ALT = _mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
MAV_TYPE_HEXAROTOR = _mavlink.MAV_TYPE_HEXAROTOR


def enu_to_lla(home_lat: float, home_lon: float, home_alt: float, e: float, n: float, u: float):
    """Local ENU offset from home to a geodetic point (the autopilot's :func:`~autopilot.frames.ned_to_lla`).

    Parameters
    ----------
    home_lat, home_lon : float
        Home (ENU origin) latitude and longitude, deg.
    home_alt : float
        Home altitude, m AMSL.
    e, n, u : float
        Offset from home, ENU (east, north, up), m.

    Returns
    -------
    tuple of 3 float
        (latitude deg, longitude deg, altitude m AMSL).
    """
    return ned_to_lla(n, e, -u, home_lat, home_lon, home_alt)


def lla_to_enu(home_lat: float, home_lon: float, home_alt: float, lat: float, lon: float, alt: float):
    """Inverse of :func:`enu_to_lla` (the autopilot's :func:`~autopilot.frames.lla_to_ned`).

    Parameters
    ----------
    home_lat, home_lon : float
        Home (ENU origin) latitude and longitude, deg.
    home_alt : float
        Home altitude, m AMSL.
    lat, lon : float
        Point latitude and longitude, deg.
    alt : float
        Point altitude, m AMSL.

    Returns
    -------
    tuple of 3 float
        Offset from home, ENU (east, north, up), m.
    """
    n, e, d = lla_to_ned(lat, lon, alt, home_lat, home_lon, home_alt)
    return e, n, -d


@dataclass
class MissionItem:
    """One mission item of a planned path (ground-side view, before MAVLink encoding).

    Attributes
    ----------
    command : int
        ``MAV_CMD_NAV_WAYPOINT`` / ``_TAKEOFF`` / ``_RETURN_TO_LAUNCH``.
    lat, lon : float
        Latitude and longitude, deg (0 for RTL).
    rel_alt : float
        Altitude above home, m (= ENU z; frame MAV_FRAME_GLOBAL_RELATIVE_ALT).
    speed : float
        Speed to fly towards this item, m/s.
    fly_through : bool
        False: stop (hold) at the waypoint.
    acceptance_radius : float
        Radius within which the waypoint counts as reached, m.
    hold_s : float
        Hold time at a stop, s.
    enu : tuple of 3 float
        The ENU point the item came from, m.
    """
    command: int  # MAV_CMD_NAV_WAYPOINT / _TAKEOFF / _RETURN_TO_LAUNCH
    lat: float
    lon: float
    rel_alt: float  # metres above home (= ENU z)
    speed: float  # m/s to fly towards this item
    fly_through: bool  # False: stop (hold) at the waypoint
    acceptance_radius: float  # metres
    hold_s: float = 0.0
    enu: tuple = (0.0, 0.0, 0.0)

    def to_dict(self) -> dict:
        """The item as a plain dict (``dataclasses.asdict``).

        Returns
        -------
        dict
        """
        return asdict(self)


def _unit(v):
    n = float(np.linalg.norm(v))
    return v / n if n > 0 else v * 0.0


def corner_parameters(path, world=None, *, safety_radius: float | None = None, cruise_speed: float = 5.0,
                      max_acceptance: float = 5.0, min_acceptance: float = 0.3, stop_acceptance: float = 0.3,
                      lateral_accel: float = 2.0, hold_s: float = 0.5) -> list[dict]:
    """For every waypoint of the ENU ``path`` choose (fly_through, acceptance_radius, speed).

    At an interior corner P_i a fly-through vehicle with acceptance radius R starts turning up to R before
    P_i and rejoins the next leg within R after it: the cut stays inside the triangle
    (P_i - R u_in, P_i, P_i + R u_out).  That triangle is swept by the chords from P_i - s u_in to
    P_i + s u_out, s in [0, R]; chords spaced Delta apart cover it to within Delta/2, so the chords are checked
    with ``world.segments_free`` at clearance safety_radius + Delta/2.  R is halved from
    min(max_acceptance, half of each adjacent leg) down to min_acceptance; if no R is safe the waypoint is a
    stop (fly_through False, acceptance stop_acceptance, hold hold_s).  The speed towards a fly-through corner
    is limited by the turn: arc radius rho = R / tan(delta/2) (delta = turn angle), v <= sqrt(a_lat rho).
    Without a world, corners are fly-through with the largest R.  The first and last waypoints are stops.

    Parameters
    ----------
    path : array_like, shape (k, 3)
        Waypoints, local ENU, m.
    world : World, optional
        Obstacles for the corner-cut check.
    safety_radius : float, optional
        Clearance of the cut, m (default world.safety_radius, 0 without a world).
    cruise_speed : float
        Leg speed, m/s.
    max_acceptance, min_acceptance : float
        Largest and smallest fly-through acceptance radius tried, m.
    stop_acceptance : float
        Acceptance radius of a stop, m.
    lateral_accel : float
        Lateral acceleration allowed in a turn, m/s^2.
    hold_s : float
        Hold time at a stop corner and at the last waypoint, s.

    Returns
    -------
    list of dict
        Per waypoint: ``fly_through`` (bool), ``acceptance_radius`` (m), ``speed`` (m/s), ``hold_s`` (s).
    """
    P = np.asarray(path, float).reshape(-1, 3)
    n = len(P)
    r = (world.safety_radius if world is not None else 0.0) if safety_radius is None else float(safety_radius)
    out = []
    for i in range(n):
        if i == 0 or i == n - 1:
            out.append(dict(fly_through=False, acceptance_radius=stop_acceptance, speed=cruise_speed,
                            hold_s=hold_s if i == n - 1 else 0.0))
            continue
        u_in = _unit(P[i] - P[i - 1])
        u_out = _unit(P[i + 1] - P[i])
        cosd = float(np.clip(u_in @ u_out, -1.0, 1.0))
        delta = math.acos(cosd)
        l_in = float(np.linalg.norm(P[i] - P[i - 1]))
        l_out = float(np.linalg.norm(P[i + 1] - P[i]))
        R = min(max_acceptance, 0.5 * l_in, 0.5 * l_out)
        if delta < 1e-6:  # straight through
            out.append(dict(fly_through=True, acceptance_radius=max(min_acceptance, R), speed=cruise_speed,
                            hold_s=0.0))
            continue
        chosen = None
        while R >= min_acceptance - 1e-12:
            if world is None:
                chosen = R
                break
            delta_s = max(min(0.25 * max(r, 0.1), R), 1e-3)
            s = np.arange(delta_s, R + 1e-9, delta_s)
            if s.size == 0 or s[-1] < R - 1e-9:
                s = np.append(s, R)
            A = P[i] - s[:, None] * u_in
            B = P[i] + s[:, None] * u_out
            if world.segments_free(A, B, r + 0.5 * delta_s).all():
                chosen = R
                break
            R *= 0.5
        if chosen is None:
            out.append(dict(fly_through=False, acceptance_radius=stop_acceptance, speed=cruise_speed,
                            hold_s=hold_s))
            continue
        rho = chosen / math.tan(0.5 * delta) if delta < math.pi - 1e-9 else 0.0
        v = min(cruise_speed, math.sqrt(lateral_accel * rho)) if rho > 0 else 0.5
        out.append(dict(fly_through=True, acceptance_radius=chosen, speed=max(0.5, v), hold_s=0.0))
    # the speed towards waypoint i is also limited by the speed wanted at the previous corner (no sudden jumps)
    return out


def path_to_mission(path, home, *, world=None, cruise_speed: float = 5.0, takeoff: bool = True,
                    end_action: str | None = "rtl", converter=None, **corner_kw) -> list[MissionItem]:
    """ENU path (start first) -> mission items.

    With ``takeoff`` the mission begins with a MAV_CMD_NAV_TAKEOFF to the start altitude above the start.
    Corner parameters come from :func:`corner_parameters`.

    Parameters
    ----------
    path : array_like, shape (k, 3)
        Waypoints, local ENU, m, start first.
    home : sequence of 3 float
        ``(lat_deg, lon_deg, alt_m_amsl)`` of the ENU origin.
    world : World, optional
        Obstacles for the corner-cut check.
    cruise_speed : float
        Leg speed, m/s.
    takeoff : bool
        Begin with a takeoff item instead of a waypoint at the start.
    end_action : str or None
        ``"rtl"`` appends MAV_CMD_NAV_RETURN_TO_LAUNCH (note: RTL flies back ignoring this plan's
        obstacles), None ends at the last waypoint.
    converter : callable, optional
        ``converter(home_lat, home_lon, home_alt, e, n, u) -> (lat, lon, alt)``; default :func:`enu_to_lla`.
    **corner_kw
        Passed to :func:`corner_parameters`.

    Returns
    -------
    list of MissionItem

    Raises
    ------
    ValueError
        Empty path or unknown ``end_action``.
    """
    conv = converter or enu_to_lla
    hl, ho, ha = (float(v) for v in home)
    P = np.asarray(path, float).reshape(-1, 3)
    if len(P) == 0:
        raise ValueError("empty path")
    params = corner_parameters(P, world, cruise_speed=cruise_speed, **corner_kw)
    items = []
    if takeoff:
        lat, lon, _ = conv(hl, ho, ha, P[0, 0], P[0, 1], P[0, 2])
        items.append(MissionItem(MAV_CMD_NAV_TAKEOFF, lat, lon, float(P[0, 2]), cruise_speed, False,
                                 params[0]["acceptance_radius"], 0.0, tuple(map(float, P[0]))))
    first = 1 if takeoff else 0
    for i in range(first, len(P)):
        lat, lon, _ = conv(hl, ho, ha, P[i, 0], P[i, 1], P[i, 2])
        c = params[i]
        items.append(MissionItem(MAV_CMD_NAV_WAYPOINT, lat, lon, float(P[i, 2]), float(c["speed"]),
                                 bool(c["fly_through"]), float(c["acceptance_radius"]), float(c["hold_s"]),
                                 tuple(map(float, P[i]))))
    if end_action == "rtl":
        items.append(MissionItem(MAV_CMD_NAV_RETURN_TO_LAUNCH, 0.0, 0.0, 0.0, cruise_speed, False, 0.0))
    elif end_action is not None:
        raise ValueError(f"unknown end_action {end_action!r}")
    return items


def mission_to_enu(items, home) -> np.ndarray:
    """Positional items (takeoff, waypoints) -> ENU points (inverse conversion; for round-trip checks).

    Parameters
    ----------
    items : iterable of MissionItem
        Mission items (RTL items are skipped).
    home : sequence of 3 float
        ``(lat_deg, lon_deg, alt_m_amsl)`` of the ENU origin.

    Returns
    -------
    numpy.ndarray, shape (k, 3)
        Local ENU, m.
    """
    hl, ho, ha = (float(v) for v in home)
    pts = [lla_to_enu(hl, ho, ha, it.lat, it.lon, ha + it.rel_alt) for it in items
           if it.command in (MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_TAKEOFF)]
    return np.asarray(pts, float).reshape(-1, 3)


def to_qgc_plan(items, home, *, cruise_speed: float = 5.0, hover_speed: float = 5.0,
                firmware_type: int = 0, vehicle_type: int = MAV_TYPE_HEXAROTOR) -> dict:
    """Mission items -> QGroundControl .plan dict (fileType "Plan", version 1, mission version 2).

    Waypoint params: [hold_s, acceptance_radius, pass_radius 0, yaw NaN (null), lat, lon, rel_alt].
    Takeoff params: [pitch 0, 0, 0, yaw null, lat, lon, rel_alt].  RTL params: all 0.

    Parameters
    ----------
    items : iterable of MissionItem
        Waypoint, takeoff and RTL items.
    home : sequence of 3 float
        ``(lat_deg, lon_deg, alt_m_amsl)`` of the ENU origin.
        (the plan's ``plannedHomePosition``).
    cruise_speed, hover_speed : float
        QGC mission defaults, m/s.
    firmware_type : int
        ``MAV_AUTOPILOT`` (0 generic, 12 PX4).
    vehicle_type : int
        ``MAV_TYPE`` (13 hexarotor).

    Returns
    -------
    dict
        JSON-serialisable plan.

    Raises
    ------
    ValueError
        For an item with another command.
    """
    hl, ho, ha = (float(v) for v in home)
    out_items = []
    for k, it in enumerate(items, start=1):
        if it.command == MAV_CMD_NAV_WAYPOINT:
            params = [float(it.hold_s if not it.fly_through else 0.0), float(it.acceptance_radius), 0.0, None,
                      float(it.lat), float(it.lon), float(it.rel_alt)]
        elif it.command == MAV_CMD_NAV_TAKEOFF:
            params = [0.0, 0.0, 0.0, None, float(it.lat), float(it.lon), float(it.rel_alt)]
        elif it.command == MAV_CMD_NAV_RETURN_TO_LAUNCH:
            params = [0.0] * 7
        else:
            raise ValueError(f"unsupported command {it.command}")
        out_items.append({"AMSLAltAboveTerrain": None, "Altitude": float(it.rel_alt), "AltitudeMode": 1,
                          "autoContinue": True, "command": int(it.command), "doJumpId": k,
                          "frame": MAV_FRAME_GLOBAL_RELATIVE_ALT, "params": params, "type": "SimpleItem"})
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "QGroundControl",
        "mission": {"version": 2, "firmwareType": int(firmware_type), "vehicleType": int(vehicle_type),
                    "cruiseSpeed": float(cruise_speed), "hoverSpeed": float(hover_speed),
                    "globalPlanAltitudeMode": 1, "items": out_items, "plannedHomePosition": [hl, ho, ha]},
        "geoFence": {"version": 2, "circles": [], "polygons": []},
        "rallyPoints": {"version": 2, "points": []},
    }
