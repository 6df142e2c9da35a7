"""One run's result (:class:`RunRecord`) and the judging on ground truth (pure numpy)."""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Outcome", "RunRecord", "RECORD_FIELDS", "polyline_distance", "judge_track"]

RECORD_FIELDS = ("seed", "outcome", "min_clearance_m", "max_cross_track_m", "landing_error_m", "flight_time_s",
                 "energy_wh")


class Outcome(str, enum.Enum):
    """How a run ended.

    COMPLETED: the mission ran to its end (landed and disarmed when it lands) with no failsafe and no crash.
    CRASHED: the simulator reported a crash (an obstacle touched, or a hard impact).
    FAILSAFE: no crash, but the mission did not complete: a failsafe took over, the mode left MISSION, the
    vehicle disarmed early, or the time limit ran out (``reason`` says which).
    ERROR: the run itself failed (an exception, or its worker process died).
    """
    COMPLETED = "completed"
    CRASHED = "crashed"
    FAILSAFE = "failsafe"
    ERROR = "error"


@dataclass
class RunRecord:
    """One run: the issue's fields (:data:`RECORD_FIELDS`) plus details for the report.

    Attributes
    ----------
    seed : int
        The run seed.
    outcome : Outcome
        How it ended.
    min_clearance_m : float
        Smallest true distance from the vehicle centre to an obstacle surface over the flight, m (inf: no
        obstacles; NaN: no flight).
    max_cross_track_m : float
        Largest true distance from the mission polyline while airborne, m.
    landing_error_m : float
        Horizontal true distance from the touchdown point to the mission's landing point, m (NaN: did not land
        or the mission does not land).
    flight_time_s : float
        Vehicle time from liftoff to touchdown (or to the end of the run), s.
    energy_wh : float
        Battery energy drawn from arming to the end (pack voltage x current), Wh.
    reason : str
        Why it ended so (crash text, failsafe, error), '' when completed.
    wind : str
        The drawn wind (``"3.2 m/s from 140 deg, gusts 0.8 m/s"``).
    fault : str
        The drawn failure (``"motor3:off@+12.4s"``) or ''.
    sim_time_s : float
        Vehicle seconds simulated (boot included), s.
    wall_s : float
        Wall seconds the run took on its worker, s.
    cpu_s : float
        CPU seconds of the worker thread that flew it, s (``time.thread_time``: independent of the machine's load).
    disarm_delay_s : float
        Vehicle time from touchdown (true ground contact) to the disarm, s (NaN: did not land): the land
        detector's delay plus the auto-disarm.
    track_enu : numpy.ndarray, shape (k, 3)
        The true track, world ENU, m, decimated (for the plots).
    """
    seed: int
    outcome: Outcome
    min_clearance_m: float = math.nan
    max_cross_track_m: float = math.nan
    landing_error_m: float = math.nan
    flight_time_s: float = math.nan
    energy_wh: float = math.nan
    reason: str = ""
    wind: str = ""
    fault: str = ""
    sim_time_s: float = 0.0
    wall_s: float = 0.0
    cpu_s: float = 0.0
    disarm_delay_s: float = math.nan
    track_enu: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.float32), repr=False)

    def to_dict(self) -> dict:
        """The issue's record: exactly :data:`RECORD_FIELDS` (non-finite numbers as None, JSON null).

        Returns
        -------
        dict
        """
        d = {}
        for k in RECORD_FIELDS:
            v = getattr(self, k)
            if isinstance(v, Outcome):
                v = v.value
            elif isinstance(v, float):
                v = round(v, 4) if math.isfinite(v) else None
            d[k] = v
        return d

    def details(self) -> dict:
        """The details beside the record (reason, draws, timing).

        Returns
        -------
        dict
        """
        return {"seed": self.seed, "reason": self.reason, "wind": self.wind, "fault": self.fault,
                "sim_time_s": round(self.sim_time_s, 3), "wall_s": round(self.wall_s, 3),
                "cpu_s": round(self.cpu_s, 3),
                "disarm_delay_s": round(self.disarm_delay_s, 3) if math.isfinite(self.disarm_delay_s) else None}


def polyline_distance(points, polyline) -> np.ndarray:
    """Distance from each point to the nearest point of a 3-D polyline.

    Parameters
    ----------
    points : array_like, shape (n, 3)
        Points, m.
    polyline : array_like, shape (k, 3)
        Vertices, m (k >= 1).

    Returns
    -------
    numpy.ndarray, shape (n,)
        Distances, m.
    """
    P = np.asarray(points, float).reshape(-1, 3)
    V = np.asarray(polyline, float).reshape(-1, 3)
    if len(V) == 1:
        return np.linalg.norm(P - V[0], axis=1)
    A, B = V[:-1], V[1:]
    AB = B - A
    L2 = np.maximum((AB * AB).sum(1), 1e-12)
    out = np.full(len(P), np.inf)
    for s in range(0, len(P), 4096):
        Q = P[s:s + 4096]
        t = np.clip(((Q[:, None, :] - A[None]) * AB[None]).sum(-1) / L2[None], 0.0, 1.0)
        C = A[None] + t[..., None] * AB[None]
        out[s:s + 4096] = np.sqrt(((Q[:, None, :] - C) ** 2).sum(-1)).min(1)
    return out


def judge_track(track_enu, airborne, world, polyline_enu, land_enu, landed: bool) -> tuple[float, float, float]:
    """Clearance, cross-track and landing error of a true track.

    Parameters
    ----------
    track_enu : array_like, shape (n, 3)
        True positions, world ENU, m.
    airborne : array_like of bool, shape (n,)
        Samples between liftoff and touchdown.
    world : World or None
        Obstacles.
    polyline_enu : array_like, shape (k, 3)
        The mission polyline, world ENU, m.
    land_enu : tuple of 3 float or None
        The mission's landing point, world ENU, m.
    landed : bool
        The vehicle touched down and disarmed (landing error is measured).

    Returns
    -------
    min_clearance_m, max_cross_track_m, landing_error_m : float
    """
    T = np.asarray(track_enu, float).reshape(-1, 3)
    air = np.asarray(airborne, bool)
    if not len(T):
        return math.nan, math.nan, math.nan
    clearance = float(np.min(world.distance(T))) if world is not None and world.n_obstacles else math.inf
    xt = float(np.max(polyline_distance(T[air], polyline_enu))) if air.any() else math.nan
    land = math.nan
    if landed and land_enu is not None:
        land = float(math.hypot(T[-1, 0] - land_enu[0], T[-1, 1] - land_enu[1]))
    return clearance, xt, land
