"""Mission item positions in the local NED frame (pure: no stack state, the origin and home are arguments)."""
from __future__ import annotations

from autopilot.frames import lla_to_ned
from autopilot.mav_enums import MavCmd, MavFrame
from autopilot.modes.home import Home


def item_to_local_ned(item, origin_lla: tuple | None, home: Home | None) -> tuple | None:
    """Local NED target of a mission item, or None if it carries no position.

    Parameters
    ----------
    item : MISSION_ITEM_INT-like
        ``frame``, ``command``, ``x``/``y`` (lat/lon, deg * 1e7, or local north/east, m) and ``z`` (altitude
        in the item's frame, m).  MAV_FRAME_MISSION, and a zero x/y on anything but a waypoint or takeoff,
        mean "no position".
    origin_lla : tuple of 3 float or None
        Origin of the local frame: latitude, deg; longitude, deg; altitude AMSL, m.  None: no position.
    home : Home or None
        Home; relative (and terrain, flat ground) altitudes are above ``home.alt_amsl_m``, or above the
        origin without a home.

    Returns
    -------
    tuple of 3 float or None
        Target, local NED, m.
    """
    o = origin_lla
    if o is None:
        return None
    frame = item.frame
    if frame == MavFrame.MISSION or (item.x == 0 and item.y == 0
                                     and item.command not in (MavCmd.NAV_WAYPOINT, MavCmd.NAV_TAKEOFF)):
        return None
    if frame == MavFrame.LOCAL_NED:
        return (float(item.x), float(item.y), float(item.z))
    lat, lon = item.x * 1e-7, item.y * 1e-7
    z = item.z
    if frame in (MavFrame.GLOBAL, MavFrame.GLOBAL_INT):
        alt = z
    else:                   # 3, 6 relative; 10, 11 terrain (flat ground: same as relative)
        alt = (home.alt_amsl_m if home else o[2]) + z
    n, e, d = lla_to_ned(lat, lon, alt, *o)
    return (n, e, d)
