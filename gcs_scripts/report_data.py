"""Data for the flight report: series out of any PX4 ULog (pyulog), a QGC ``.plan``'s path, mode names.

Works on PX4's own logs and on ours (same topic and field names).  A topic or field that is missing gives
None, never an exception, so the report can say what it skipped.  Times are seconds since the log's start.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np
from pyulog import ULog

from autopilot.frames import lla_to_ned

#: PX4 ``vehicle_status.nav_state`` -> name (PX4 v1.15 ``vehicle_status.msg``)
NAV_STATE_NAMES = {
    0: "Manual", 1: "Altitude", 2: "Position", 3: "Mission", 4: "Hold", 5: "Return", 6: "Position slow",
    10: "Acro", 12: "Descend", 13: "Termination", 14: "Offboard", 15: "Stabilized", 17: "Takeoff", 18: "Land",
    19: "Follow target", 20: "Precision land", 21: "Orbit", 22: "VTOL takeoff",
}
#: the topics the report reads (loaded at once, everything else of the log is skipped)
TOPICS = (
    "vehicle_local_position", "vehicle_local_position_setpoint", "trajectory_setpoint",
    "vehicle_local_position_groundtruth", "vehicle_attitude", "vehicle_attitude_setpoint",
    "vehicle_attitude_groundtruth", "vehicle_angular_velocity", "vehicle_angular_velocity_groundtruth",
    "vehicle_rates_setpoint", "actuator_motors",
    "actuator_outputs", "estimator_status", "estimator_innovations", "battery_status", "vehicle_status",
)


@dataclass
class Log:
    """A parsed ULog reduced to what the report plots.

    Attributes
    ----------
    ulog : pyulog.ULog
        The parsed log (the report's topics only).
    t0_us : int
        The log's start timestamp, us (the time axis' zero).
    duration_s : float
        Length of the log, s.
    """
    ulog: ULog
    t0_us: int
    duration_s: float

    def topic(self, name: str):
        """The first instance (multi id 0 if present) of a topic, or None.

        Parameters
        ----------
        name : str
            PX4 topic name.

        Returns
        -------
        pyulog.ULog.Data or None
        """
        found = [d for d in self.ulog.data_list if d.name == name]
        return min(found, key=lambda d: d.multi_id) if found else None

    def series(self, name: str, *fields: str):
        """Time (s since the log start) and fields of a topic.

        Parameters
        ----------
        name : str
            PX4 topic name.
        *fields : str
            Field names as pyulog spells them (``"x"``, ``"q[0]"``).

        Returns
        -------
        tuple of numpy.ndarray or None
            ``(t_s, field1, field2, ...)`` as float arrays; None when the topic or any field is missing or
            the topic has no samples.
        """
        d = self.topic(name)
        if d is None or len(d.data["timestamp"]) == 0 or any(f not in d.data for f in fields):
            return None
        t = (d.data["timestamp"].astype(np.int64) - self.t0_us) * 1e-6
        return (t,) + tuple(d.data[f].astype(float) for f in fields)

    def info(self, key: str, default: str = "") -> str:
        """An info message of the log (``sys_name``, ``ver_sw``, ``ver_hw``, ...).

        Parameters
        ----------
        key : str
            Info key.
        default : str
            Returned when the log has no such key.

        Returns
        -------
        str
        """
        return str(self.ulog.msg_info_dict.get(key, default))

    def messages(self):
        """The logged messages (PX4 console/STATUSTEXT lines).

        Returns
        -------
        list of tuple of (float, str, str)
            ``(t_s, level, text)`` in log order.
        """
        return [((m.timestamp - self.t0_us) * 1e-6, m.log_level_str(), m.message.strip())
                for m in self.ulog.logged_messages]


def load(path: str) -> Log:
    """Parse a ULog for the report (only :data:`TOPICS` are read).

    Parameters
    ----------
    path : str
        The ``.ulg`` file.

    Returns
    -------
    Log
    """
    u = ULog(path, list(TOPICS), disable_str_exceptions=True)
    return Log(u, u.start_timestamp, (u.last_timestamp - u.start_timestamp) * 1e-6)


def quat_to_euler_deg(q0, q1, q2, q3):
    """ZYX Euler angles of quaternion arrays ``(w, x, y, z)``, body FRD -> NED.

    Parameters
    ----------
    q0, q1, q2, q3 : numpy.ndarray
        Quaternion components ``w, x, y, z``.

    Returns
    -------
    tuple of 3 numpy.ndarray
        Roll, pitch, yaw, deg.
    """
    roll = np.arctan2(2 * (q0 * q1 + q2 * q3), 1 - 2 * (q1 * q1 + q2 * q2))
    pitch = np.arcsin(np.clip(2 * (q0 * q2 - q3 * q1), -1.0, 1.0))
    yaw = np.arctan2(2 * (q0 * q3 + q1 * q2), 1 - 2 * (q2 * q2 + q3 * q3))
    return np.degrees(roll), np.degrees(pitch), np.degrees(yaw)


def mode_spans(log: Log):
    """The flight modes as time spans, from ``vehicle_status.nav_state``.

    Parameters
    ----------
    log : Log
        The log.

    Returns
    -------
    list of tuple of (float, float, int, str)
        ``(t_start_s, t_end_s, nav_state, name)``; empty without vehicle_status.
    """
    s = log.series("vehicle_status", "nav_state")
    if s is None:
        return []
    t, ns = s
    spans = []
    start = 0
    for i in range(1, len(t) + 1):
        if i == len(t) or ns[i] != ns[start]:
            end = t[i] if i < len(t) else max(t[-1], log.duration_s)
            k = int(ns[start])
            spans.append((float(t[start]), float(end), k, NAV_STATE_NAMES.get(k, f"nav_state {k}")))
            start = i
    return spans


def local_origin(log: Log):
    """The estimator's local NED origin (``vehicle_local_position.ref_lat/ref_lon/ref_alt``, last sample).

    Parameters
    ----------
    log : Log
        The log.

    Returns
    -------
    tuple of 3 float or None
        ``(lat_deg, lon_deg, alt_amsl_m)``; None when the log has none (or it is not set).
    """
    s = log.series("vehicle_local_position", "ref_lat", "ref_lon", "ref_alt")
    if s is None:
        return None
    _, lat, lon, alt = s
    ok = np.isfinite(lat) & np.isfinite(lon) & ((lat != 0) | (lon != 0))
    if not ok.any():
        return None
    i = np.flatnonzero(ok)[-1]
    return float(lat[i]), float(lon[i]), float(alt[i])


def _plan_points(items, home):
    """(lat, lon) of the plan's navigation items, in order (complex items' inner items too)."""
    pts = []
    for it in items:
        if it.get("type") == "ComplexItem":
            inner = it.get("TransectStyleComplexItem", {}).get("Items", [])
            pts += _plan_points(inner, home)
            continue
        cmd, p = it.get("command"), it.get("params") or []
        if cmd == 20:                                    # NAV_RETURN_TO_LAUNCH: back home
            pts.append(home[:2])
        elif len(p) >= 7 and p[4] is not None and p[5] is not None and (p[4] or p[5]) and cmd < 100:
            pts.append((float(p[4]), float(p[5])))
        elif cmd == 22:                                  # takeoff without coordinates: at home
            pts.append(home[:2])
    return pts


def plan_path_ne(path: str, origin):
    """The planned path of a QGroundControl ``.plan`` in a local frame, m.

    Parameters
    ----------
    path : str
        The ``.plan`` file (JSON: ``mission.items``, ``mission.plannedHomePosition``).
    origin : tuple of 3 float or None
        Local NED origin (lat deg, lon deg, alt m), e.g. :func:`local_origin`; None: the plan's home.

    Returns
    -------
    tuple of (numpy.ndarray, numpy.ndarray)
        North and east of home followed by every navigation item (RTL back to home), m.
    """
    with open(path, encoding="utf-8") as f:
        plan = json.load(f)
    mission = plan.get("mission", {})
    home = mission.get("plannedHomePosition") or [math.nan, math.nan, 0.0]
    pts = [tuple(home[:2])] + _plan_points(mission.get("items", []), home)
    o = origin if origin is not None else (home[0], home[1], 0.0)
    ne = [lla_to_ned(lat, lon, 0.0, o[0], o[1], 0.0)[:2] for lat, lon in pts if lat == lat]
    arr = np.array(ne, dtype=float).reshape(-1, 2)
    return arr[:, 0], arr[:, 1]
