"""Rehearse, then fly: a campaign of the exact mission about to be uploaded, and the go/no-go verdict.

``fly_planned_mission --rehearse N`` builds the MAVSDK items, rehearses them here (N seeded in-process lockstep
flights on Dask, :func:`gcs_scripts.rehearsal.run_campaign`: the same items go through the vehicle's mission
protocol) and uploads only when :func:`judge` says go: the success rate at least ``min_success`` and the
smallest true clearance over all runs at least ``min_clearance_m`` (default the vehicle radius: a contact is a
crash).  ``--fly-anyway`` overrides a no-go.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from gcs_scripts.planning.corridor import VEHICLE_RADIUS_M

__all__ = ["GateThresholds", "GateVerdict", "judge", "rehearse_items"]


@dataclass(frozen=True)
class GateThresholds:
    """When a rehearsal lets the mission fly.

    Attributes
    ----------
    min_success : float
        Smallest success rate (completed runs / runs), 0..1.
    min_clearance_m : float
        Smallest true clearance to an obstacle over every run, m.
    """
    min_success: float = 1.0
    min_clearance_m: float = VEHICLE_RADIUS_M


@dataclass
class GateVerdict:
    """The go/no-go of a rehearsal.

    Attributes
    ----------
    go : bool
        The thresholds are met.
    reason : str
        One line: why not ('' on go).
    lines : list of str
        Summary for the pilot.
    """
    go: bool
    reason: str = ""
    lines: list = field(default_factory=list)


def judge(result, th: GateThresholds = GateThresholds()) -> GateVerdict:
    """Go/no-go from a campaign (pure).

    Parameters
    ----------
    result : CampaignResult
        From :func:`gcs_scripts.rehearsal.run_campaign` (``records``, ``success_rate``, ``min_clearance_m``,
        ``wilson_interval()``).
    th : GateThresholds
        Thresholds.

    Returns
    -------
    GateVerdict
    """
    n = len(result.records)
    if n == 0:
        return GateVerdict(False, "the rehearsal finished no run")
    rate = result.success_rate
    lo, hi = result.wilson_interval()
    clr = result.min_clearance_m
    done = sum(getattr(r.outcome, "value", r.outcome) == "completed" for r in result.records)
    lines = [f"rehearsal: {done}/{n} runs completed (success rate {rate:.0%}, 95 % Wilson interval "
             f"{lo:.0%}..{hi:.0%}); minimum true clearance {clr:.2f} m"]
    bad = [r for r in result.records if getattr(r.outcome, "value", r.outcome) != "completed"]
    for r in bad[:3]:
        lines.append(f"  seed {r.seed}: {getattr(r.outcome, 'value', r.outcome)}: {r.reason or '-'} ({r.wind})")
    if rate < th.min_success:
        worst = bad[0] if bad else None
        why = f"; seed {worst.seed}: {worst.reason}" if worst is not None and worst.reason else ""
        return GateVerdict(False, f"rehearsal success rate {rate:.0%} < {th.min_success:.0%} "
                                  f"({n - done} of {n} runs failed{why})", lines)
    if not (clr >= th.min_clearance_m) and not (math.isinf(clr) and clr > 0):
        return GateVerdict(False, f"rehearsal minimum true clearance {clr:.2f} m < {th.min_clearance_m:.2f} m",
                           lines)
    return GateVerdict(True, "", lines)


def rehearse_items(mavsdk_items, home_lla, world, runs: int, *, seed: int = 0, wind=(0.0, 0.0), gusts=(0.0, 0.0),
                   workers: int | None = None, scheduler: str | None = None, progress=None, **cond_kw):
    """Rehearse the MAVSDK items about to be uploaded (a campaign of ``runs`` flights).

    Parameters
    ----------
    mavsdk_items : sequence of mavsdk MissionItem
        The items, as ``fly_planned_mission`` uploads them.
    home_lla : tuple of 3 float
        The vehicle's home (lat deg, lon deg, alt m AMSL) they were made for.
    world : World
        Obstacles (the vehicle stands at the world's start).
    runs : int
        Flights.
    seed : int
        First run seed.
    wind, gusts : tuple of 2 float
        Mean wind speed and gust standard deviation ranges, m/s.
    workers : int or None
        LocalCluster worker processes (default one per core).
    scheduler : str or None
        Address of a running Dask scheduler.
    progress : callable or None
        ``progress(done, total, record)``.
    **cond_kw
        More :class:`gcs_scripts.rehearsal.Conditions` fields.

    Returns
    -------
    CampaignResult
    """
    from gcs_scripts.rehearsal import Conditions, mission_from_mavsdk_items, run_campaign
    mission = mission_from_mavsdk_items(mavsdk_items, home_lla, world, name=world.name or "mission")
    cond = Conditions(wind_m_s=tuple(wind), gust_std_m_s=tuple(gusts), **cond_kw)
    return run_campaign(mission, runs, seed=seed, conditions=cond, workers=workers, scheduler=scheduler,
                        progress=progress)
