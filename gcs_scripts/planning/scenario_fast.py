"""A faster :meth:`sitl.world.World.from_dict` for the planner's timed call (:func:`world_from_dict`).

The planner's clock starts at the call, parsing included; on a world of 300 obstacles the general validator
(one checked call per number) took 1.7 ms of a first solution of a few milliseconds.  This reader accepts
only what ``World.from_dict`` accepts and builds the same World (same arrays, same normalised obstacle
list): every number must be a plain ``int`` or ``float`` (not ``bool``), finite, with the same range checks;
anything else, including every invalid input, goes to ``World.from_dict`` itself, which then accepts it or
raises its own error message.
"""
from __future__ import annotations

import math

from sitl.world import World

__all__ = ["world_from_dict"]

_KEYS = ("bounds", "start", "goal", "goal_radius", "safety_radius", "max_edge", "obstacles")


def _floats(v, n: int):
    """``[float(x) for x in v]`` if v is a list/tuple of n plain ints/floats, else None."""
    if type(v) not in (list, tuple) or len(v) != n:
        return None
    out = []
    for x in v:
        t = type(x)
        if t is not float and t is not int:
            return None
        out.append(float(x))
    return out


def _fast(d):
    """The World, or None where the general reader must decide."""
    if type(d) is not dict or any(k not in d for k in _KEYS) or ("frame" in d and d["frame"] != "ENU"):
        return None
    b, start, goal = _floats(d["bounds"], 6), _floats(d["start"], 3), _floats(d["goal"], 3)
    sc = _floats([d["goal_radius"], d["safety_radius"], d["max_edge"]], 3)
    obs = d["obstacles"]
    if b is None or start is None or goal is None or sc is None or type(obs) is not list:
        return None
    if not all(b[i] < b[i + 3] for i in range(3)) or not (sc[0] > 0 and sc[1] >= 0 and sc[2] > 0):
        return None
    bmin, bmax, cc, cr, cz0, cz1, norm = [], [], [], [], [], [], []
    allv = b + start + goal + sc
    for o in obs:
        if type(o) is not dict:
            return None
        t = o.get("type")
        if t == "box":
            if "min" not in o or "max" not in o:
                return None
            lo, hi = _floats(o["min"], 3), _floats(o["max"], 3)
            if lo is None or hi is None or lo[0] > hi[0] or lo[1] > hi[1] or lo[2] > hi[2]:
                return None
            bmin.append(lo)
            bmax.append(hi)
            allv.extend(lo)
            allv.extend(hi)
            norm.append({"type": "box", "min": lo, "max": hi})
        elif t == "cylinder":
            if any(k not in o for k in ("center", "radius", "zmin", "zmax")):
                return None
            c, q = _floats(o["center"], 2), _floats([o["radius"], o["zmin"], o["zmax"]], 3)
            if c is None or q is None or not q[0] > 0 or q[1] > q[2]:
                return None
            cc.append(c)
            cr.append(q[0])
            cz0.append(q[1])
            cz1.append(q[2])
            allv.extend(c)
            allv.extend(q)
            norm.append({"type": "cylinder", "center": c, "radius": q[0], "zmin": q[1], "zmax": q[2]})
        else:
            return None
    if not all(map(math.isfinite, allv)):
        return None
    name = d.get("name", "")
    return World(bounds=b, start=start, goal=goal, goal_radius=sc[0], safety_radius=sc[1], max_edge=sc[2],
                 box_mins=bmin, box_maxs=bmax, cyl_centers=cc, cyl_radii=cr, cyl_zmin=cz0, cyl_zmax=cz1,
                 name=str(name) if name is not None else "", source=None, obstacles=norm)


def world_from_dict(d, source: str = "<dict>") -> World:
    """``World.from_dict(d, source)``, faster for plainly valid input (see the module docstring).

    Parameters
    ----------
    d : dict
        World/scenario dict (local ENU, m).
    source : str
        Name used in error messages.

    Returns
    -------
    World

    Raises
    ------
    WorldError
        As ``World.from_dict`` (it handles every input this reader does not accept).
    """
    w = _fast(d)
    if w is None:
        return World.from_dict(d, source=source)
    w.source = source
    return w
