"""The mission a campaign rehearses, as it goes on the wire: MISSION_ITEM_INT rows plus the geometry to judge by.

A :class:`RehearsalMission` is built once on the ground side and sent to every run:

* :func:`mission_from_mavsdk_items`: the MAVSDK ``MissionItem`` list a ground script would upload
  (``fly_planned_mission``'s), converted to MISSION_ITEM_INT exactly as MAVSDK 4's
  ``MissionImpl::convert_to_int_items`` does (NAV_TAKEOFF for a takeoff action, NAV_WAYPOINT with hold 0 / 0.5 s
  and the acceptance radius, a DO_CHANGE_SPEED after every item with a finite speed, NAV_LAND at z = 0 after a
  land action's waypoint);
* :func:`~gcs_scripts.rehearsal.planfile.mission_from_plan_file`: a QGroundControl ``.plan`` (its SimpleItems as
  QGC uploads them);
* :func:`mission_from_world`: plan with RRT* through a world and build ``fly_planned_mission``'s mission
  (the same planner call and path-to-mission conversion that script flies).

Frames: the world and the simulator share one local frame, world ENU (x east, y north, z up) about
``origin_lla``; the vehicle spawns on the ground at ``spawn_enu`` and its home is ``home_lla`` there.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as _m

from autopilot.frames import lla_to_ned, ned_to_lla

__all__ = ["WireItem", "RehearsalMission", "MissionError", "mission_from_mavsdk_items", "mission_from_world",
           "build_mission", "mission_with_home", "mavsdk_to_wire", "DEFAULT_ORIGIN_LLA"]

DEFAULT_ORIGIN_LLA = (47.397742, 8.545594, 488.0)   # sitl.lockstep.SimConfig's default home (world ENU origin)
NAN = float("nan")
FRAME_MISSION = _m.MAV_FRAME_MISSION
FRAME_REL_INT = _m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
_REL_FRAMES = (_m.MAV_FRAME_GLOBAL_RELATIVE_ALT, _m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
               _m.MAV_FRAME_GLOBAL_TERRAIN_ALT, _m.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)
_AMSL_FRAMES = (_m.MAV_FRAME_GLOBAL, _m.MAV_FRAME_GLOBAL_INT)
_POSITIONAL = (_m.MAV_CMD_NAV_WAYPOINT, _m.MAV_CMD_NAV_TAKEOFF, _m.MAV_CMD_NAV_LAND, _m.MAV_CMD_NAV_LOITER_UNLIM,
               _m.MAV_CMD_NAV_LOITER_TIME)


class MissionError(ValueError):
    """A mission that cannot be rehearsed (bad plan file, unreachable goal, ...): one line for the user."""


@dataclass(frozen=True)
class WireItem:
    """One MISSION_ITEM_INT as the ground station sends it (seq is its index in the plan).

    Attributes
    ----------
    frame : int
        MAV_FRAME of x, y, z.
    command : int
        MAV_CMD.
    current : int
        1 for the first item (MAVSDK, QGC), else 0.
    autocontinue : int
        1: continue automatically.
    param1, param2, param3, param4 : float
        Command parameters (NaN = unset).
    x, y : int
        Latitude, longitude, degE7 (global frames).
    z : float
        Altitude, m (above home in relative frames, AMSL in frames 0/5).
    """
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float


@dataclass(frozen=True)
class RehearsalMission:
    """Everything a run needs: the wire items, where the vehicle starts, the world and the polyline to judge by.

    Attributes
    ----------
    items : tuple of WireItem
        The plan, uploaded with the MAVLink mission protocol.
    origin_lla : tuple of 3 float
        World ENU origin (lat deg, lon deg, alt m AMSL) = the simulator's ``SimConfig.home_lla``.
    spawn_enu : tuple of 3 float
        Where the vehicle stands before takeoff, world ENU, m (z = 0: the ground).
    home_lla : tuple of 3 float
        The vehicle's home (geodetic of ``spawn_enu``), the reference of relative altitudes.
    polyline_enu : numpy.ndarray, shape (k, 3)
        The spawn point then every positional item, world ENU, m (cross-track reference).
    land_enu : tuple of 3 float or None
        Where the mission lands (its NAV_LAND), world ENU, m; None if it does not land.
    world : World or None
        Obstacles (:class:`sitl.world.World`), None for open air.
    name : str
        For reports.
    """
    items: tuple
    origin_lla: tuple
    spawn_enu: tuple
    home_lla: tuple
    polyline_enu: np.ndarray
    land_enu: tuple | None
    world: object = None
    name: str = "mission"

    @property
    def length_m(self) -> float:
        """Length of :attr:`polyline_enu`, m."""
        p = self.polyline_enu
        return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0

    @property
    def n_items(self) -> int:
        """Number of wire items."""
        return len(self.items)


def _finite_or(v, default: float) -> float:
    return float(v) if v is not None and math.isfinite(float(v)) else default


def _action_name(it) -> str:
    a = getattr(it, "vehicle_action", None)
    return getattr(a, "name", str(a or "NONE")).upper()


def mavsdk_to_wire(mission_items) -> list[WireItem]:
    """MAVSDK ``MissionItem`` list -> MISSION_ITEM_INT rows, as MAVSDK 4's ``convert_to_int_items`` (no RTL appended).

    Parameters
    ----------
    mission_items : sequence
        Objects with MAVSDK MissionItem's attributes (``latitude_deg``, ``longitude_deg``, ``relative_altitude_m``,
        ``speed_m_s``, ``is_fly_through``, ``acceptance_radius_m``, ``yaw_deg``, ``loiter_time_s``,
        ``vehicle_action`` with ``.name`` TAKEOFF / LAND / NONE); camera and gimbal fields are not supported.

    Returns
    -------
    list of WireItem
    """
    out: list[WireItem] = []

    def add(frame, cmd, p1, p2, p3, p4, x, y, z):
        out.append(WireItem(frame, cmd, int(not out), 1, p1, p2, p3, p4, x, y, z))

    for it in mission_items:
        lat, lon, alt = it.latitude_deg, it.longitude_deg, it.relative_altitude_m
        has_pos = all(v is not None and math.isfinite(float(v)) for v in (lat, lon, alt))
        x = int(round(float(lat) * 1e7)) if has_pos else 0
        y = int(round(float(lon) * 1e7)) if has_pos else 0
        action = _action_name(it)
        fly_through = bool(it.is_fly_through)
        if action == "TAKEOFF":
            add(FRAME_REL_INT, _m.MAV_CMD_NAV_TAKEOFF, NAN, NAN, NAN, NAN, x, y, float(alt))
        elif has_pos:
            acc = _finite_or(it.acceptance_radius_m, 3.0 if fly_through else 1.0)
            add(FRAME_REL_INT, _m.MAV_CMD_NAV_WAYPOINT, 0.0 if fly_through else 0.5, acc, 0.0,
                _finite_or(getattr(it, "yaw_deg", None), NAN), x, y, float(alt))
        speed = getattr(it, "speed_m_s", None)
        if speed is not None and math.isfinite(float(speed)):
            add(FRAME_MISSION, _m.MAV_CMD_DO_CHANGE_SPEED, 1.0, float(speed), -1.0, 0.0, 0, 0, NAN)
        loiter = _finite_or(getattr(it, "loiter_time_s", None), 0.0)
        if loiter > 0.0 and has_pos:
            add(FRAME_MISSION, _m.MAV_CMD_NAV_DELAY, loiter, -1.0, -1.0, -1.0, 0, 0, 0.0)
        if action == "LAND":
            add(FRAME_REL_INT, _m.MAV_CMD_NAV_LAND, NAN, NAN, NAN, NAN, x, y, 0.0)
    return out


def _item_enu(w: WireItem, origin_lla, home_alt_m: float):
    n, e, _ = lla_to_ned(w.x * 1e-7, w.y * 1e-7, origin_lla[2], *origin_lla)
    if w.frame in _AMSL_FRAMES:
        up = w.z - origin_lla[2]
    else:
        up = (0.0 if w.command == _m.MAV_CMD_NAV_LAND else w.z) + home_alt_m - origin_lla[2]
    return (e, n, up)


def build_mission(items, origin_lla, spawn_enu, world=None, name: str = "mission") -> RehearsalMission:
    """A :class:`RehearsalMission` from wire items and the spawn point (computes home, polyline, landing point).

    Parameters
    ----------
    items : sequence of WireItem
        The plan.
    origin_lla : tuple of 3 float
        World ENU origin (lat deg, lon deg, alt m AMSL).
    spawn_enu : tuple of 3 float
        Spawn point on the ground, world ENU, m.
    world : World or None
        Obstacles.
    name : str
        For reports.

    Returns
    -------
    RehearsalMission

    Raises
    ------
    MissionError
        An empty plan, or one without a positional item.
    """
    items = tuple(items)
    if not items:
        raise MissionError("the mission is empty")
    sx, sy, sz = (float(v) for v in spawn_enu)
    home = ned_to_lla(sy, sx, -sz, *origin_lla)
    pts, land = [(sx, sy, sz)], None
    for w in items:
        if w.command in _POSITIONAL and w.frame in _REL_FRAMES + _AMSL_FRAMES:
            p = _item_enu(w, origin_lla, home[2])
            if w.command == _m.MAV_CMD_NAV_TAKEOFF:
                pts.append((sx, sy, p[2]))          # PX4 climbs vertically to the takeoff altitude
            pts.append(p)
            if w.command == _m.MAV_CMD_NAV_LAND:
                land = p
    if len(pts) < 2:
        raise MissionError("the mission has no positional item (takeoff, waypoint, land)")
    return RehearsalMission(items, tuple(origin_lla), (sx, sy, sz), tuple(home), np.asarray(pts, float), land,
                            world, name)


def mission_from_mavsdk_items(mission_items, home_lla, world=None, name: str = "mission") -> RehearsalMission:
    """The mission a MAVSDK script uploads (``fly_planned_mission``), flown from ``home_lla``.

    Parameters
    ----------
    mission_items : sequence
        MAVSDK ``MissionItem`` objects (see :func:`mavsdk_to_wire`).
    home_lla : tuple of 3 float
        The vehicle's home (lat deg, lon deg, alt m AMSL) the items were made for.
    world : World or None
        The obstacle world (the vehicle then stands at its start, as ``python -m sitl --world`` puts it).
    name : str
        For reports.

    Returns
    -------
    RehearsalMission
    """
    return mission_with_home(mavsdk_to_wire(mission_items), home_lla, world, name)


def mission_with_home(items, home_lla, world=None, name: str = "mission") -> RehearsalMission:
    """A mission made for a vehicle whose home is ``home_lla``: in ``world`` it stands at the world's start.

    Without a world the simulator's origin is the home; with one, the origin is chosen so that the world's
    start (x, y, 0) is at ``home_lla`` (as ``python -m sitl --world`` places the vehicle).

    Parameters
    ----------
    items : sequence of WireItem
        The plan.
    home_lla : tuple of 3 float
        Home (lat deg, lon deg, alt m AMSL) the items were made for.
    world : World or None
        Obstacles.
    name : str
        For reports.

    Returns
    -------
    RehearsalMission
    """
    if world is None:
        return build_mission(items, tuple(home_lla), (0.0, 0.0, 0.0), None, name)
    sx, sy = float(world.start[0]), float(world.start[1])
    origin = ned_to_lla(-sy, -sx, 0.0, *home_lla)          # so that the spawn (sx, sy, 0) is at home_lla
    n, e, _ = lla_to_ned(home_lla[0], home_lla[1], home_lla[2], *origin)
    origin = ned_to_lla(n - sy, e - sx, 0.0, *origin)       # one correction step: sub-millimetre
    return build_mission(items, (origin[0], origin[1], float(home_lla[2])), (sx, sy, 0.0), world, name)


def mission_from_world(world, goal=None, *, budget_s: float = 1.0, seed: int = 1,
                       cruise_speed_m_s: float = 4.0, origin_lla=DEFAULT_ORIGIN_LLA) -> RehearsalMission:
    """Plan with RRT* through ``world`` and build the mission ``fly_planned_mission`` would upload.

    Uses ``fly_planned_mission.make_plan`` and ``build_mission`` (the same planner call and corner/corridor
    handling), with the vehicle at the world's start as ``python -m sitl --world`` places it.

    Parameters
    ----------
    world : World
        The obstacle world.
    goal : sequence of 3 float or None
        Goal, world ENU, m (default: the world's goal).
    budget_s : float
        RRT* time budget, s.
    seed : int
        Planner seed.
    cruise_speed_m_s : float
        Leg speed, m/s.
    origin_lla : tuple of 3 float
        World ENU origin (the simulator's home).

    Returns
    -------
    RehearsalMission

    Raises
    ------
    MissionError
        The goal is outside the world or in an obstacle, or no path was found (one line).
    """
    from gcs_scripts import fly_planned_mission as fpm     # MAVSDK script module: imported only when planning
    from gcs_scripts.common import ScriptError
    g = world.goal if goal is None else np.asarray(goal, float)
    if not world.contains(g):
        raise MissionError(f"goal {list(map(float, g))} unreachable: outside the world bounds")
    if world.point_collides(g):
        raise MissionError(f"goal {list(map(float, g))} unreachable: within the safety radius "
                           f"{world.safety_radius:g} m of an obstacle")
    try:
        res = fpm.make_plan(world, g, budget_s, seed)
    except (fpm.UsageError, ScriptError) as e:
        raise MissionError(f"goal {list(map(float, g))} unreachable: {e}") from None
    sx, sy = float(world.start[0]), float(world.start[1])
    home = ned_to_lla(sy, sx, 0.0, *origin_lla)
    _, mitems = fpm.build_mission(world, res, home, cruise_speed_m_s)
    m = build_mission(mavsdk_to_wire(mitems), tuple(origin_lla), (sx, sy, 0.0), world,
                      (world.name or "world"))
    return m
