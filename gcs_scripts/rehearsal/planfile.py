"""QGroundControl ``.plan`` files: read one as a :class:`~gcs_scripts.rehearsal.mission.RehearsalMission`, write one.

A plan written by :func:`write_plan_file` carries, besides QGC's keys, a ``"rehearsal"`` entry (the simulator origin
and the spawn point, world ENU) so that ``--plan FILE --world W`` flies the campaign's mission bit for bit; QGC
ignores it.  A plan from elsewhere is flown from its ``plannedHomePosition``.
"""
from __future__ import annotations

import json
import math

from .mission import (_AMSL_FRAMES, _REL_FRAMES, FRAME_MISSION, NAN, MissionError, RehearsalMission, WireItem,
                      build_mission, mission_with_home)

__all__ = ["mission_from_plan_file", "write_plan_file", "plan_dict"]


def _param(v) -> float:
    return NAN if v is None else float(v)


def mission_from_plan_file(path: str, world=None) -> RehearsalMission:
    """A QGroundControl ``.plan`` file's mission (SimpleItems, as QGC uploads them), flown from its planned home.

    Parameters
    ----------
    path : str
        The ``.plan`` JSON file.
    world : World or None
        Obstacles; the vehicle then stands at the world's start, which is taken to be the plan's home.

    Returns
    -------
    RehearsalMission

    Raises
    ------
    MissionError
        Unreadable file, not a plan, a complex item (survey ...), or no positional item.
    """
    try:
        with open(path) as f:
            d = json.load(f)
        mission = d["mission"]
        home = tuple(float(v) for v in mission["plannedHomePosition"][:3])
        raw = mission["items"]
    except (OSError, ValueError, KeyError, TypeError, IndexError) as e:
        raise MissionError(f"--plan {path}: not a QGroundControl plan ({type(e).__name__}: {e})") from None
    items = []
    for k, it in enumerate(raw):
        if it.get("type") != "SimpleItem":
            raise MissionError(f"--plan {path}: item {k + 1} is a {it.get('type')!r} (only SimpleItems are supported)")
        p = [_param(v) for v in (list(it.get("params", [])) + [None] * 7)[:7]]
        frame = int(it.get("frame", FRAME_MISSION))
        glob = frame in _REL_FRAMES + _AMSL_FRAMES
        x = int(round(p[4] * 1e7)) if glob and math.isfinite(p[4]) else 0
        y = int(round(p[5] * 1e7)) if glob and math.isfinite(p[5]) else 0
        items.append(WireItem(frame, int(it["command"]), int(k == 0), int(bool(it.get("autoContinue", True))),
                              p[0], p[1], p[2], p[3], x, y, p[6]))
    name = str(path).rsplit("/", 1)[-1].rsplit(".", 1)[0]
    extra = d.get("rehearsal") or {}
    if "origin_lla" in extra and "spawn_enu" in extra:
        return build_mission(items, tuple(map(float, extra["origin_lla"])), tuple(map(float, extra["spawn_enu"])),
                             world, name)
    return mission_with_home(items, home, world, name)


def plan_dict(mission: RehearsalMission) -> dict:
    """The mission as a QGroundControl plan (SimpleItems, ``plannedHomePosition`` = home) plus ``"rehearsal"``.

    Parameters
    ----------
    mission : RehearsalMission

    Returns
    -------
    dict
        JSON-serialisable (NaN parameters as null, as QGC writes them).
    """
    def num(v):
        return None if v is None or (isinstance(v, float) and not math.isfinite(v)) else v

    items = []
    for k, w in enumerate(mission.items):
        glob = w.frame in _REL_FRAMES + _AMSL_FRAMES
        lat, lon = (w.x * 1e-7, w.y * 1e-7) if glob else (0.0, 0.0)
        items.append({"AMSLAltAboveTerrain": None, "Altitude": num(w.z), "AltitudeMode": 1,
                      "autoContinue": bool(w.autocontinue), "command": int(w.command), "doJumpId": k + 1,
                      "frame": int(w.frame), "type": "SimpleItem",
                      "params": [num(w.param1), num(w.param2), num(w.param3), num(w.param4), lat, lon, num(w.z)]})
    return {"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
            "mission": {"version": 2, "firmwareType": 12, "vehicleType": 13, "cruiseSpeed": 5.0, "hoverSpeed": 5.0,
                        "globalPlanAltitudeMode": 1, "items": items, "plannedHomePosition": list(mission.home_lla)},
            "geoFence": {"version": 2, "circles": [], "polygons": []}, "rallyPoints": {"version": 2, "points": []},
            "rehearsal": {"origin_lla": list(mission.origin_lla), "spawn_enu": list(mission.spawn_enu),
                          "world": getattr(mission.world, "source", None)}}


def write_plan_file(mission: RehearsalMission, path: str) -> None:
    """Write :func:`plan_dict` as JSON.

    Parameters
    ----------
    mission : RehearsalMission
    path : str
        The ``.plan`` file.
    """
    with open(path, "w") as f:
        json.dump(plan_dict(mission), f, indent=1)
        f.write("\n")
